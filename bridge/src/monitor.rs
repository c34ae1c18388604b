//! `bridge monitor`: a live status line per robot from the Zenoh keys alone (what
//! `supervisor monitor --zenoh` runs).

use crate::keys::{self, Channel};
use crate::mirror;
use crate::wire;
use crate::zconfig::{self, Role, ZenohArgs};
use ipc_types::{FdiSample, StateSample};
use std::collections::BTreeMap;
use std::io::Write;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, clap::Args)]
pub struct MonitorArgs {
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Seconds between status lines.
    #[arg(long, default_value_t = 1.0)]
    pub every: f64,
    /// Stop after this many seconds (default: until interrupted).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// What one robot's stack last said.
#[derive(Debug, Default)]
struct View {
    state: Option<StateSample>,
    fdi: Option<FdiSample>,
    /// State samples since the last line.
    states_in_window: u64,
    last_heard: Option<Instant>,
}

/// Every robot seen, by (robot, namespace).
#[derive(Debug, Default)]
pub struct Board {
    views: BTreeMap<(String, String), View>,
    window_start: Option<Instant>,
}

/// A robot whose state has not come for this long is shown as silent.
const SILENT: Duration = Duration::from_secs(1);

impl Board {
    /// Takes in one payload; false if it is not a state or fdi sample of this stack's layout.
    pub fn take(&mut self, key: &str, payload: &[u8], now: Instant) -> bool {
        let Some((robot, ns, ch)) = keys::parse_key(key) else {
            return false;
        };
        let v = self
            .views
            .entry((robot.to_string(), ns.to_string()))
            .or_default();
        match ch {
            Channel::State => match wire::from_bytes::<StateSample>(payload) {
                Ok(s) => {
                    v.state = Some(s);
                    v.states_in_window += 1;
                    v.last_heard = Some(now);
                    true
                }
                Err(_) => false,
            },
            Channel::Fdi => match wire::from_bytes::<FdiSample>(payload) {
                Ok(f) => {
                    v.fdi = Some(f);
                    true
                }
                Err(_) => false,
            },
            _ => false,
        }
    }

    /// One line per robot, and a new counting window.
    pub fn lines(&mut self, now: Instant) -> Vec<String> {
        let window = self
            .window_start
            .replace(now)
            .map(|s| now.duration_since(s).as_secs_f64())
            .unwrap_or(0.0);
        self.views
            .iter_mut()
            .map(|((robot, ns), v)| {
                let rate = if window > 0.0 {
                    v.states_in_window as f64 / window
                } else {
                    0.0
                };
                v.states_in_window = 0;
                line(robot, ns, v, rate, now)
            })
            .collect()
    }
}

fn line(robot: &str, ns: &str, v: &View, rate: f64, now: Instant) -> String {
    let mut out = format!("robot {robot} ns {ns}:");
    match &v.state {
        Some(s) => {
            out += &format!(
                " tick {} t {:.2} s rate {rate:.1} Hz misses {} safety {}",
                s.header.tick, s.t, s.deadline_misses, s.safety_mode
            )
        }
        None => out += " no state yet",
    }
    match &v.fdi {
        Some(f) => {
            let iso = match f.isolated_joint {
                0 => "-".to_string(),
                j => j.to_string(),
            };
            out += &format!(
                " alarm {} isolated {iso} alpha_hat {:.3},{:.3} fdi_tick {}",
                f.alarm, f.alpha_hat[0], f.alpha_hat[1], f.header.tick
            );
        }
        None => out += " no fdi yet",
    }
    if let Some(h) = v.last_heard {
        let age = now.duration_since(h);
        if age > SILENT {
            out += &format!(" SILENT {:.1} s", age.as_secs_f64());
        }
    }
    out
}

pub fn run(a: &MonitorArgs) -> anyhow::Result<()> {
    node::signals::install_termination_handler();
    let filter = match &a.zenoh.robot {
        Some(r) => {
            keys::validate_robot(r).map_err(anyhow::Error::msg)?;
            r.clone()
        }
        None => "*".into(),
    };
    if !(a.every > 0.0 && a.every.is_finite()) {
        anyhow::bail!("--every must be a positive number of seconds");
    }
    let session = zconfig::open(&a.zenoh, Role::Connector)?;
    let keys: Vec<String> = [Channel::State, Channel::Fdi]
        .iter()
        .map(|c| format!("{}/{filter}/*/{}", keys::ROOT, c.name()))
        .collect();
    let (_subs, rx) = mirror::subscribe(&session, &keys)?;
    let start = Instant::now();
    let every = Duration::from_secs_f64(a.every);
    let mut next = start + every;
    let mut board = Board::default();
    board.lines(start);
    let mut stdout = std::io::stdout();
    while !node::signals::termination_requested()
        && a.duration.is_none_or(|d| start.elapsed().as_secs_f64() < d)
    {
        let now = Instant::now();
        if now >= next {
            let lines = board.lines(now);
            if lines.is_empty() {
                writeln!(stdout, "no robot seen yet on {}", keys.join(", "))?;
            }
            for l in lines {
                writeln!(stdout, "{l}")?;
            }
            stdout.flush()?;
            next += every;
            continue;
        }
        match rx.recv_timeout(next - now) {
            Ok((key, payload)) => {
                board.take(&key, &payload, Instant::now());
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(e) => anyhow::bail!("the zenoh subscription ended: {e}"),
        }
    }
    drop(_subs);
    use zenoh::Wait;
    let _ = session.close().wait();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Header;

    #[test]
    fn a_line_per_robot_with_rate_alarm_and_isolation() {
        let mut b = Board::default();
        let t0 = Instant::now();
        b.lines(t0);
        for k in 0..50u64 {
            let s = StateSample {
                header: Header::new(k, 0),
                deadline_misses: 2,
                ..Default::default()
            };
            assert!(b.take("ftc/arm1/ftc/state", wire::to_bytes(&s), t0));
        }
        let f = FdiSample {
            header: Header::new(49, 1),
            alarm: 1,
            isolated_joint: 1,
            alpha_hat: [0.5, 0.0],
            ..Default::default()
        };
        assert!(b.take("ftc/arm1/ftc/fdi", wire::to_bytes(&f), t0));
        assert!(!b.take("ftc/arm1/ftc/state", &[0u8; 3], t0));
        let s2 = StateSample {
            header: Header::new(7, 0),
            ..Default::default()
        };
        assert!(b.take("ftc/arm2/x/state", wire::to_bytes(&s2), t0));
        let lines = b.lines(t0 + Duration::from_millis(500));
        assert_eq!(lines.len(), 2);
        assert!(
            lines[0].starts_with("robot arm1 ns ftc: tick 49"),
            "{}",
            lines[0]
        );
        assert!(lines[0].contains("rate 100.0 Hz misses 2"), "{}", lines[0]);
        assert!(
            lines[0].contains("alarm 1 isolated 1 alpha_hat 0.500,0.000"),
            "{}",
            lines[0]
        );
        assert!(lines[1].contains("no fdi yet"), "{}", lines[1]);
        // Nothing more for 2 s: the robots show as silent, at rate 0.
        let later = b.lines(t0 + Duration::from_millis(2500));
        assert!(later[0].contains("rate 0.0 Hz"), "{}", later[0]);
        assert!(later[0].contains("SILENT 2.5 s"), "{}", later[0]);
    }
}
