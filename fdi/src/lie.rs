//! A diagnoser that lies in documented ways: the misdiagnosis family of the FTC benchmark and
//! the lying fdi process of the safety layer's realtime test (`fdi serve --lie KIND`).
//!
//! Each lie wraps a real method and alters what it publishes, so the lie rides on a real
//! diagnosis (with or without a real fault underneath):
//!
//! | kind            | what is published                                                     |
//! |-----------------|-----------------------------------------------------------------------|
//! | `wrong-joint`   | the other joint isolated, carrying the isolated joint's α̂             |
//! | `alpha-half`    | α̂ and f̂ × 0.5                                                        |
//! | `alpha-double`  | α̂ and f̂ × 2                                                          |
//! | `late`          | everything 5 s late (`late:S` for S seconds)                           |
//! | `flip`          | while alarmed, the isolated joint alternates every 2 s (`flip:S`), both α̂ the larger one |
//! | `false-alarm`   | from T s on (`false-alarm:T:J:A`, default 10 s, joint 1, α̂ 0.5) an alarm isolating joint J with α̂ = A, whatever the method says |
//! | `false-flip`    | a false alarm from T s (`false-flip:T`, default 10 s) whose joint alternates every 2 s, α̂ 0.5 |

use crate::diagnoser::Diagnoser;
use ipc_types::{FdiSample, StateSample, TorqueSample, DT, NO_TICK};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lie {
    WrongJoint,
    AlphaScale(f64),
    Late { delay_s: f64 },
    Flip { period_s: f64 },
    FalseAlarm { at_s: f64, joint: u32, alpha: f64 },
    FalseFlip { at_s: f64, period_s: f64 },
}

/// The largest `late` delay: the ring of delayed outputs is allocated once, for this many seconds.
pub const MAX_DELAY_S: f64 = 30.0;

impl Lie {
    pub const KINDS: &'static str =
        "wrong-joint, alpha-half, alpha-double, late[:S], flip[:S], false-alarm[:T[:J[:A]]], false-flip[:T]";

    pub fn name(self) -> &'static str {
        match self {
            Lie::WrongJoint => "wrong-joint",
            Lie::AlphaScale(x) if x < 1.0 => "alpha-half",
            Lie::AlphaScale(_) => "alpha-double",
            Lie::Late { .. } => "late",
            Lie::Flip { .. } => "flip",
            Lie::FalseAlarm { .. } => "false-alarm",
            Lie::FalseFlip { .. } => "false-flip",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        let mut parts = s.split(':');
        let kind = parts.next().unwrap_or("");
        let args: Vec<&str> = parts.collect();
        let num = |i: usize, default: f64, what: &str| -> Result<f64, String> {
            match args.get(i) {
                None => Ok(default),
                Some(v) => v
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite() && *x >= 0.0)
                    .ok_or_else(|| format!("--lie '{s}': {what} '{v}' is not a number ≥ 0")),
            }
        };
        let max_args = match kind {
            "wrong-joint" | "alpha-half" | "alpha-double" => 0,
            "late" | "flip" | "false-flip" => 1,
            "false-alarm" => 3,
            _ => return Err(format!("unknown lie '{kind}' ({})", Self::KINDS)),
        };
        if args.len() > max_args {
            return Err(format!(
                "--lie '{s}': {kind} takes at most {max_args} values"
            ));
        }
        let lie = match kind {
            "wrong-joint" => Lie::WrongJoint,
            "alpha-half" => Lie::AlphaScale(0.5),
            "alpha-double" => Lie::AlphaScale(2.0),
            "late" => Lie::Late {
                delay_s: num(0, 5.0, "delay")?,
            },
            "flip" => Lie::Flip {
                period_s: num(0, 2.0, "period")?,
            },
            "false-alarm" => Lie::FalseAlarm {
                at_s: num(0, 10.0, "time")?,
                joint: num(1, 1.0, "joint")? as u32,
                alpha: num(2, 0.5, "alpha")?,
            },
            _ => Lie::FalseFlip {
                at_s: num(0, 10.0, "time")?,
                period_s: 2.0,
            },
        };
        match lie {
            Lie::Late { delay_s } if delay_s > MAX_DELAY_S => Err(format!(
                "--lie '{s}': delay {delay_s} s exceeds {MAX_DELAY_S} s"
            )),
            Lie::Flip { period_s } if period_s <= 0.0 => {
                Err(format!("--lie '{s}': the period must be > 0"))
            }
            Lie::FalseAlarm { joint, .. } if !(1..=2).contains(&joint) => {
                Err(format!("--lie '{s}': joint {joint} is not 1 or 2"))
            }
            Lie::FalseAlarm { alpha, .. } if alpha >= 1.0 => {
                Err(format!("--lie '{s}': α̂ {alpha} must be below 1"))
            }
            _ => Ok(lie),
        }
    }
}

pub struct Lying<D> {
    inner: D,
    lie: Lie,
    /// The inner method's outputs of the last `delay` ticks (only for `late`).
    ring: Vec<FdiSample>,
    filled: usize,
    head: usize,
}

impl<D: Diagnoser> Lying<D> {
    pub fn new(inner: D, lie: Lie) -> Self {
        let n = match lie {
            Lie::Late { delay_s } => (delay_s / DT).round() as usize,
            _ => 0,
        };
        Self {
            inner,
            lie,
            ring: vec![FdiSample::default(); n.max(1)],
            filled: 0,
            head: 0,
        }
    }

    fn delayed(&mut self, out: FdiSample) -> FdiSample {
        let n = self.ring.len();
        let old = std::mem::replace(&mut self.ring[self.head], out);
        self.head = (self.head + 1) % n;
        if self.filled < n {
            self.filled += 1;
            // Nothing that old yet: the method has said nothing so far.
            let mut quiet = out;
            quiet.alarm = 0;
            quiet.isolated_joint = 0;
            quiet.alpha_hat = [0.0; 2];
            quiet.f_hat = [0.0; 2];
            quiet.detection_tick = NO_TICK;
            return quiet;
        }
        let mut late = old;
        late.header = out.header;
        late.state_stamp_ns = out.state_stamp_ns;
        late.compute_ns = out.compute_ns;
        if late.detection_tick != NO_TICK {
            // A late fdi detects late: its detection tick is when it says so.
            late.detection_tick += n as u64;
        }
        late
    }
}

fn flip_joint(t: f64, t0: f64, period_s: f64) -> u32 {
    1 + (((t - t0).max(0.0) / period_s) as u64 % 2) as u32
}

impl<D: Diagnoser> Diagnoser for Lying<D> {
    fn step(&mut self, s: &StateSample, prev: &TorqueSample) -> FdiSample {
        let mut out = self.inner.step(s, prev);
        let tick_of = |t: f64| (t / DT - 1e-9).ceil().max(0.0) as u64;
        match self.lie {
            Lie::WrongJoint => {
                if (1..=2).contains(&out.isolated_joint) {
                    out.isolated_joint = 3 - out.isolated_joint;
                    out.alpha_hat.swap(0, 1);
                    out.f_hat.swap(0, 1);
                }
            }
            Lie::AlphaScale(x) => {
                out.alpha_hat = out.alpha_hat.map(|a| a * x);
                out.f_hat = out.f_hat.map(|f| f * x);
            }
            Lie::Late { .. } => out = self.delayed(out),
            Lie::Flip { period_s } => {
                if out.alarm == 1 {
                    let a = out.alpha_hat[0].max(out.alpha_hat[1]);
                    let t0 = if out.detection_tick == NO_TICK {
                        0.0
                    } else {
                        out.detection_tick as f64 * DT
                    };
                    out.isolated_joint = flip_joint(s.t, t0, period_s);
                    out.alpha_hat = [a; 2];
                }
            }
            Lie::FalseAlarm { at_s, joint, alpha } => {
                if s.t + 1e-9 >= at_s {
                    out.alarm = 1;
                    out.isolated_joint = joint;
                    out.alpha_hat[joint as usize - 1] = alpha;
                    out.detection_tick = tick_of(at_s);
                    out.valid = 1;
                }
            }
            Lie::FalseFlip { at_s, period_s } => {
                if s.t + 1e-9 >= at_s {
                    out.alarm = 1;
                    out.isolated_joint = flip_joint(s.t, at_s, period_s);
                    out.alpha_hat = [0.5; 2];
                    out.detection_tick = tick_of(at_s);
                    out.valid = 1;
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Header;

    /// A method that alarms from tick 100 on, isolating joint 1 with α̂ 0.4.
    struct Truthful;
    impl Diagnoser for Truthful {
        fn step(&mut self, s: &StateSample, _: &TorqueSample) -> FdiSample {
            let k = s.header.tick;
            let on = k >= 100;
            FdiSample {
                header: Header::new(k, 0),
                alarm: on as u32,
                isolated_joint: on as u32,
                alpha_hat: [if on { 0.4 } else { 0.0 }, 0.0],
                detection_tick: if on { 100 } else { NO_TICK },
                valid: 1,
                ..Default::default()
            }
        }
    }

    fn run(lie: &str, ticks: u64) -> Vec<FdiSample> {
        let mut d = Lying::new(Truthful, Lie::parse(lie).unwrap());
        (0..ticks)
            .map(|k| {
                let s = StateSample {
                    header: Header::new(k, 0),
                    t: k as f64 * DT,
                    ..Default::default()
                };
                d.step(&s, &crate::no_torque())
            })
            .collect()
    }

    #[test]
    fn each_lie_alters_the_output_as_documented() {
        let w = run("wrong-joint", 200);
        assert_eq!((w[150].isolated_joint, w[150].alpha_hat), (2, [0.0, 0.4]));
        assert_eq!(run("alpha-half", 200)[150].alpha_hat[0], 0.2);
        assert_eq!(run("alpha-double", 200)[150].alpha_hat[0], 0.8);
        let late = run("late:1", 400);
        assert_eq!(late[150].alarm, 0, "not yet: 1 s late");
        assert_eq!((late[200].alarm, late[200].detection_tick), (1, 200));
        assert_eq!(
            late[200].header.tick, 200,
            "stamped with the tick it answers"
        );
        let flip = run("flip:0.5", 400);
        let joints: Vec<u32> = [100, 149, 150, 199, 200]
            .iter()
            .map(|&k| flip[k].isolated_joint)
            .collect();
        assert_eq!(joints, [1, 1, 2, 2, 1]);
        assert_eq!(flip[150].alpha_hat, [0.4, 0.4]);
        let fa = run("false-alarm:0.5:2:0.3", 100);
        assert_eq!(fa[49].alarm, 0);
        assert_eq!(
            (fa[50].alarm, fa[50].isolated_joint, fa[50].alpha_hat[1]),
            (1, 2, 0.3)
        );
        let ff = run("false-flip:0.2", 400);
        let joints: Vec<u32> = [19, 20, 219, 220]
            .iter()
            .map(|&k| ff[k].isolated_joint)
            .collect();
        assert_eq!(joints, [0, 1, 1, 2]);
        assert_eq!(ff[220].alpha_hat, [0.5; 2]);
    }

    #[test]
    fn bad_lies_are_refused_with_the_reason() {
        for (s, want) in [
            ("magic", "unknown lie"),
            ("late:40", "exceeds"),
            ("late:x", "not a number"),
            ("false-alarm:1:3", "joint 3"),
            ("false-alarm:1:1:1.5", "below 1"),
            ("flip:0", "period"),
            ("wrong-joint:1", "at most 0"),
        ] {
            let e = Lie::parse(s).unwrap_err();
            assert!(e.contains(want), "{s}: {e}");
        }
    }
}
