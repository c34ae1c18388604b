//! The new fdi's outputs against the recorded ones: tick by tick (bit for bit on the fields the
//! supervisor acts on and plots), and as a diagnosis (first alarm, isolation, α̂, alarms before
//! the recorded fault) beside the recording's ground truth when it has one.

use ipc_types::{FdiSample, StateSample, DT};
use serde::Serialize;

/// One diagnoser's story over the recording.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Side {
    pub fdi: String,
    /// Simulated time of the first alarm, s.
    pub first_alarm_t: Option<f64>,
    /// First alarm after the recorded fault's onset, s after it.
    pub detection_delay_s: Option<f64>,
    /// The first joint isolated (0: none) and when, s.
    pub isolated_joint: u32,
    pub isolation_t: Option<f64>,
    /// α̂ of the isolated joint at the last tick (0: none isolated then).
    pub alpha_hat_last: f64,
    /// Ticks with the alarm raised before the recorded fault (all ticks when there is none).
    pub alarm_ticks_before_fault: u64,
}

/// The recording's ground truth: its first fault.
#[derive(Debug, Clone, Serialize)]
pub struct Fault {
    pub t: f64,
    pub joint: u32,
    pub alpha: f64,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct Comparison {
    /// Ticks that had a recorded fdi output to compare with.
    pub compared: u64,
    /// Of those, the ticks whose new output equals the recorded one bit for bit.
    pub identical: u64,
    /// The first tick that differs and its first differing field.
    pub first_difference: Option<(u64, String)>,
    pub fault: Option<Fault>,
    pub recorded: Option<Side>,
    pub replayed: Side,
}

#[derive(Debug, Default)]
struct Track {
    side: Side,
    any: bool,
}

impl Track {
    fn add(&mut self, t: f64, fault_t: Option<f64>, f: &FdiSample) {
        self.any = true;
        let alarm = f.alarm == 1;
        if alarm && self.side.first_alarm_t.is_none() {
            self.side.first_alarm_t = Some(t);
        }
        if alarm && fault_t.is_none_or(|ft| t + 1e-9 < ft) {
            self.side.alarm_ticks_before_fault += 1;
        }
        if let Some(ft) = fault_t {
            if alarm && t + 1e-9 >= ft && self.side.detection_delay_s.is_none() {
                self.side.detection_delay_s = Some(t - ft);
            }
        }
        if alarm && f.isolated_joint != 0 && self.side.isolated_joint == 0 {
            self.side.isolated_joint = f.isolated_joint;
            self.side.isolation_t = Some(t);
        }
        self.side.alpha_hat_last = match f.isolated_joint {
            j @ (1 | 2) if alarm => f.alpha_hat[j as usize - 1],
            _ => 0.0,
        };
    }
}

/// What the comparison looks at, in the order a difference is named.
fn differs(a: &FdiSample, b: &FdiSample) -> Option<&'static str> {
    let bits = |x: &[f64; 2], y: &[f64; 2]| {
        x[0].to_bits() != y[0].to_bits() || x[1].to_bits() != y[1].to_bits()
    };
    if bits(&a.r_q, &b.r_q) {
        return Some("r_q");
    }
    if bits(&a.r_qd, &b.r_qd) {
        return Some("r_qd");
    }
    if bits(&a.r_q_dot, &b.r_q_dot) {
        return Some("r_q_dot");
    }
    if bits(&a.f_hat, &b.f_hat) {
        return Some("f_hat");
    }
    if bits(&a.alpha_hat, &b.alpha_hat) {
        return Some("alpha_hat");
    }
    if a.alarm != b.alarm {
        return Some("alarm");
    }
    if a.isolated_joint != b.isolated_joint {
        return Some("isolated_joint");
    }
    if a.detection_tick != b.detection_tick {
        return Some("detection_tick");
    }
    if a.valid != b.valid {
        return Some("valid");
    }
    None
}

/// Accumulates the comparison tick by tick.
#[derive(Debug, Default)]
pub struct Comparer {
    c: Comparison,
    recorded: Track,
    replayed: Track,
    alpha: [f64; 2],
    fault_t: Option<f64>,
}

impl Comparer {
    pub fn add(&mut self, s: &StateSample, recorded: Option<&FdiSample>, new: &FdiSample) {
        if self.fault_t.is_none() {
            for j in 0..2 {
                if s.fault_alpha[j] > 0.0 && self.alpha[j] == 0.0 {
                    self.fault_t = Some(s.t);
                    self.c.fault = Some(Fault {
                        t: s.t,
                        joint: j as u32 + 1,
                        alpha: s.fault_alpha[j],
                    });
                    break;
                }
            }
        }
        self.alpha = s.fault_alpha;
        self.replayed.add(s.t, self.fault_t, new);
        if let Some(r) = recorded {
            self.recorded.add(s.t, self.fault_t, r);
            self.c.compared += 1;
            match differs(r, new) {
                None => self.c.identical += 1,
                Some(field) => {
                    self.c
                        .first_difference
                        .get_or_insert((s.header.tick, field.to_string()));
                }
            }
        }
    }

    pub fn finish(mut self, recorded_fdi: Option<String>, fdi: &str) -> Comparison {
        self.replayed.side.fdi = fdi.to_string();
        self.c.replayed = self.replayed.side;
        if self.recorded.any {
            self.recorded.side.fdi = recorded_fdi.unwrap_or_else(|| "recorded".into());
            self.c.recorded = Some(self.recorded.side);
        }
        self.c
    }
}

fn opt_s(v: &serde_json::Value) -> String {
    v.as_f64()
        .map(|x| format!("{x:.2} s"))
        .unwrap_or_else(|| "–".into())
}

/// The comparison as a text table: one column per diagnoser.
pub fn table(c: &serde_json::Value) -> String {
    let mut sides = vec![];
    if c["recorded"].is_object() {
        sides.push(("recorded", &c["recorded"]));
    }
    sides.push(("replayed", &c["replayed"]));
    let mut s = String::new();
    if let Some(f) = c["fault"].as_object() {
        s += &format!(
            "recorded fault: joint {} alpha {:.2} at t = {:.2} s\n",
            f["joint"],
            f["alpha"].as_f64().unwrap_or(0.0),
            f["t"].as_f64().unwrap_or(0.0)
        );
    }
    if let Some(d) = c["first_difference"].as_array() {
        s += &format!(
            "first difference: tick {} field {}\n",
            d[0],
            d[1].as_str().unwrap_or("?")
        );
    }
    let row = |label: &str, f: &dyn Fn(&serde_json::Value) -> String| {
        let mut line = format!("{label:<26}");
        for (_, v) in &sides {
            line += &format!("{:<22}", f(v));
        }
        line.trim_end().to_string() + "\n"
    };
    let mut head = format!("{:<26}", "");
    for (name, v) in &sides {
        head += &format!(
            "{:<22}",
            format!("{name} ({})", v["fdi"].as_str().unwrap_or("?"))
        );
    }
    s += head.trim_end();
    s += "\n";
    s += &row("first alarm", &|v| opt_s(&v["first_alarm_t"]));
    if c["fault"].is_object() {
        s += &row("detection delay", &|v| opt_s(&v["detection_delay_s"]));
    }
    s += &row("isolated joint", &|v| match v["isolated_joint"].as_u64() {
        Some(0) | None => "–".into(),
        Some(j) => format!("{j} at {}", opt_s(&v["isolation_t"])),
    });
    s += &row("alpha_hat at the end", &|v| {
        format!("{:.3}", v["alpha_hat_last"].as_f64().unwrap_or(0.0))
    });
    let known = c["fault"].is_object();
    let label = if known {
        "alarm ticks before fault"
    } else {
        "alarm ticks (no truth)"
    };
    s += &row(label, &|v| {
        format!(
            "{} ({:.2} s)",
            v["alarm_ticks_before_fault"],
            v["alarm_ticks_before_fault"].as_f64().unwrap_or(0.0) * DT
        )
    });
    s
}
