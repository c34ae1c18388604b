//! `bridge monitor`: a live status line per robot from the Zenoh keys alone (what
//! `supervisor monitor --zenoh` runs), for a two-joint (v2) or n-joint (v3) robot alike.

use crate::keys::{self, Channel};
use crate::mirror;
use crate::wire;
use crate::zconfig::{self, Role, ZenohArgs};
use ipc_types::samples_v3::MAX_JOINTS;
use ipc_types::validate_v3;
use ipc_types::{FdiSample, FdiSampleV3, StateSample, StateSampleV3};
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

/// A state of either wire contract: the two-joint stack's (v2) or an n-joint arm's (v3).
// One per robot, overwritten in place: boxing the v3 one would allocate at the tick rate.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
enum State {
    V2(StateSample),
    V3(StateSampleV3),
}

#[derive(Debug)]
enum Fdi {
    V2(FdiSample),
    V3(FdiSampleV3),
}

/// What one robot's stack last said.
#[derive(Debug, Default)]
struct View {
    state: Option<State>,
    fdi: Option<Fdi>,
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
    /// Takes in one payload; false if it is not a state or fdi sample of either contract, or is
    /// a v3 one that fails validation.
    pub fn take(&mut self, key: &str, payload: &[u8], now: Instant) -> bool {
        let Some((robot, ns, ch)) = keys::parse_key(key) else {
            return false;
        };
        let v = self
            .views
            .entry((robot.to_string(), ns.to_string()))
            .or_default();
        match ch {
            Channel::State => match decode_state(payload) {
                Some(s) => {
                    v.state = Some(s);
                    v.states_in_window += 1;
                    v.last_heard = Some(now);
                    true
                }
                None => false,
            },
            Channel::Fdi => match decode_fdi(payload) {
                Some(f) => {
                    v.fdi = Some(f);
                    true
                }
                None => false,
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

// The contract is told by the payload's size, as `wire::state_header` tells it; `from_bytes`
// then refuses a payload of that size whose layout_version is the other contract's.
fn decode_state(b: &[u8]) -> Option<State> {
    if b.len() == std::mem::size_of::<StateSampleV3>() {
        let s = wire::from_bytes::<StateSampleV3>(b).ok()?;
        // The monitor knows no arm of its own: the sample's joint count and rate stand in for
        // the --joint-names and --rate a v3 `bridge serve` checks against, so a NaN, an
        // out-of-range n or a non-zero unused entry is refused as the bridge refuses it.
        let rate_ok = s.rate_hz.is_finite() && s.rate_hz > 0.0;
        (rate_ok && validate_v3::state(&s, s.joints as usize, s.rate_hz).is_ok())
            .then_some(State::V3(s))
    } else {
        wire::from_bytes::<StateSample>(b).ok().map(State::V2)
    }
}

fn decode_fdi(b: &[u8]) -> Option<Fdi> {
    if b.len() == std::mem::size_of::<FdiSampleV3>() {
        let f = wire::from_bytes::<FdiSampleV3>(b).ok()?;
        validate_v3::fdi(&f, f.joints as usize)
            .is_ok()
            .then_some(Fdi::V3(f))
    } else {
        wire::from_bytes::<FdiSample>(b).ok().map(Fdi::V2)
    }
}

/// `a,b,…` at three decimals: α̂ of each joint in use.
fn joint_list(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.3}"))
        .collect::<Vec<_>>()
        .join(",")
}

fn isolated(j: u32) -> String {
    match j {
        0 => "-".to_string(),
        j => j.to_string(),
    }
}

fn line(robot: &str, ns: &str, v: &View, rate: f64, now: Instant) -> String {
    let mut out = format!("robot {robot} ns {ns}:");
    match &v.state {
        Some(State::V2(s)) => {
            out += &format!(
                " tick {} t {:.2} s rate {rate:.1} Hz misses {} safety {}",
                s.header.tick, s.t, s.deadline_misses, s.safety_mode
            )
        }
        Some(State::V3(s)) => {
            out += &format!(
                " tick {} t {:.3} s rate {rate:.1} Hz misses {} safety {} joints {}",
                s.header.tick, s.t, s.deadline_misses, s.safety_mode, s.joints
            )
        }
        None => out += " no state yet",
    }
    match &v.fdi {
        Some(Fdi::V2(f)) => {
            out += &format!(
                " alarm {} isolated {} alpha_hat {} fdi_tick {}",
                f.alarm,
                isolated(f.isolated_joint),
                joint_list(&f.alpha_hat),
                f.header.tick
            );
        }
        Some(Fdi::V3(f)) => {
            // Validation bounded joints to 1..=MAX_JOINTS.
            let n = (f.joints as usize).min(MAX_JOINTS);
            out += &format!(
                " alarm {} isolated {} alpha_hat {} fdi_tick {}",
                f.alarm,
                isolated(f.isolated_joint),
                joint_list(&f.alpha_hat[..n]),
                f.header.tick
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
    use ipc_types::samples_v3::header_v3;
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

    fn panda_state(tick: u64) -> StateSampleV3 {
        let mut s = StateSampleV3 {
            header: header_v3(tick),
            t: tick as f64 / 1000.0,
            rate_hz: 1000.0,
            joints: 7,
            deadline_misses: 1,
            ..Default::default()
        };
        s.q[..7].copy_from_slice(&[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]);
        s
    }

    fn panda_fdi(tick: u64) -> FdiSampleV3 {
        let mut f = FdiSampleV3 {
            header: header_v3(tick),
            joints: 7,
            alarm: 1,
            isolated_joint: 3,
            alarm_s: 1.1,
            payload_change_s: -1.0,
            ..Default::default()
        };
        f.alpha_hat[2] = 0.312;
        f.alpha_fit[2] = 0.97;
        f
    }

    #[test]
    fn a_seven_joint_arm_shows_every_joints_alpha_hat() {
        let mut b = Board::default();
        let t0 = Instant::now();
        b.lines(t0);
        for k in 735..=1234 {
            assert!(b.take(
                "ftc/panda/ftc-robot/state",
                wire::to_bytes(&panda_state(k)),
                t0
            ));
        }
        assert!(b.take(
            "ftc/panda/ftc-robot/fdi",
            wire::to_bytes(&panda_fdi(1234)),
            t0
        ));
        assert_eq!(
            b.lines(t0 + Duration::from_millis(500)),
            [
                "robot panda ns ftc-robot: tick 1234 t 1.234 s rate 1000.0 Hz misses 1 safety 0 \
              joints 7 alarm 1 isolated 3 alpha_hat \
              0.000,0.000,0.312,0.000,0.000,0.000,0.000 fdi_tick 1234"
            ]
        );
    }

    #[test]
    fn a_v3_sample_of_the_wrong_size_or_failing_validation_is_not_taken() {
        let mut b = Board::default();
        let t0 = Instant::now();
        let key = "ftc/panda/ftc-robot/state";
        let good = panda_state(5);
        assert!(!b.take(key, &wire::to_bytes(&good)[..423], t0));
        let mut nan = good;
        nan.q[2] = f64::NAN;
        let (mut none, mut nine, mut unused, mut v2) = (good, good, good, good);
        none.joints = 0;
        nine.joints = 9;
        unused.q[7] = 0.1; // beyond the 7 joints in use
        v2.header.layout_version = 2;
        for s in [nan, none, nine, unused, v2] {
            assert!(!b.take(key, wire::to_bytes(&s), t0), "{s:?}");
        }
        let fkey = "ftc/panda/ftc-robot/fdi";
        let mut f = panda_fdi(5);
        assert!(!b.take(fkey, &wire::to_bytes(&f)[..271], t0));
        f.joints = 9;
        assert!(!b.take(fkey, wire::to_bytes(&f), t0));
        f.joints = 2; // isolated joint 3 of a 2-joint arm
        assert!(!b.take(fkey, wire::to_bytes(&f), t0));
        assert_eq!(
            b.lines(t0),
            ["robot panda ns ftc-robot: no state yet no fdi yet"]
        );
    }

    #[test]
    fn a_v2_and_a_v3_robot_share_a_board_a_line_each() {
        let mut b = Board::default();
        let t0 = Instant::now();
        b.lines(t0);
        let v2 = StateSample {
            header: Header::new(7, 0),
            ..Default::default()
        };
        assert!(b.take("ftc/arm1/ftc/state", wire::to_bytes(&v2), t0));
        assert!(b.take(
            "ftc/panda/ftc-robot/state",
            wire::to_bytes(&panda_state(9)),
            t0
        ));
        let lines = b.lines(t0 + Duration::from_secs(1));
        assert_eq!(
            lines,
            [
                "robot arm1 ns ftc: tick 7 t 0.00 s rate 1.0 Hz misses 0 safety 0 no fdi yet",
                "robot panda ns ftc-robot: tick 9 t 0.009 s rate 1.0 Hz misses 1 safety 0 \
                 joints 7 no fdi yet"
            ]
        );
    }
}
