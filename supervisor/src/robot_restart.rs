//! A dead n-joint fdi restarted in a running `supervisor robot run`, as the two-joint stack's
//! restart policy does: the exit is reaped and recorded, dead iceoryx2 nodes are cleaned, and
//! after a back-off (20 ms, doubling up to 64×) the same command starts again. Until the new
//! process has diagnosed for the warm-up, the diagnosis in force stays in force: a fresh observer
//! sees no fault for its first ticks, and that is not a cleared fault, so the compensation of an
//! isolated joint is held through the silence instead of ramping away. In lockstep the ticks in
//! between are acknowledged on their states, so the arm never waits for a process that is not
//! there.

use serde::Serialize;
use std::time::{Duration, Instant};

const BACKOFF: Duration = Duration::from_millis(20);

/// report.json's `restarts` entries.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub(crate) struct RestartRecord {
    /// The newest tick seen when the death was noticed.
    pub(crate) tick: u64,
    pub(crate) process: &'static str,
    pub(crate) reason: String,
    /// From the death noticed to the first tick answered by the new process again (ms).
    pub(crate) recovery_ms: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    Up,
    /// Dead; the new process starts at this instant.
    Waiting(Instant),
    /// Started, not yet answering: its outputs from this tick on are acted on (None until its
    /// first output fixes it).
    Warming(Option<u64>),
}

pub(crate) struct FdiRestarts {
    max: u32,
    warmup_ticks: u64,
    stage: Stage,
    died: Option<Instant>,
    pub(crate) records: Vec<RestartRecord>,
    /// Ticks acknowledged, or passed, without a diagnosis to act on.
    pub(crate) missing_ticks: u64,
}

impl FdiRestarts {
    pub(crate) fn new(max: u32, warmup_s: f64, rate_hz: f64) -> Self {
        Self {
            max,
            warmup_ticks: (warmup_s * rate_hz).round() as u64,
            stage: Stage::Up,
            died: None,
            records: Vec::new(),
            missing_ticks: 0,
        }
    }

    /// The fdi exited at the newest tick `tick`: true if it is to be restarted (the record
    /// kept), false if the policy is spent.
    pub(crate) fn died(&mut self, tick: u64, reason: String) -> bool {
        if self.records.len() as u32 >= self.max {
            return false;
        }
        let backoff = BACKOFF * 2u32.pow((self.records.len() as u32).min(6));
        self.records.push(RestartRecord {
            tick,
            process: "fdi",
            reason,
            recovery_ms: None,
        });
        let now = Instant::now();
        self.died = Some(now);
        self.stage = Stage::Waiting(now + backoff);
        true
    }

    /// The back-off is over: start the new process now.
    pub(crate) fn start_due(&self) -> bool {
        matches!(self.stage, Stage::Waiting(at) if Instant::now() >= at)
    }

    pub(crate) fn started(&mut self) {
        self.stage = Stage::Warming(None);
    }

    /// No diagnosis to act on: the fdi is dead, starting or warming up.
    pub(crate) fn down(&self) -> bool {
        self.stage != Stage::Up
    }

    /// Whether the output of tick `k` is acted on. While the new process warms up it is not;
    /// its first output fixes the tick it takes over at. `answered` is the newest tick already
    /// answered (by a diagnosis, or on its state while the fdi was away): an output of that
    /// tick or older is the dead process's last word, or comes after its tick was answered, and
    /// each tick is answered once.
    pub(crate) fn acts_on(&mut self, k: u64, answered: Option<u64>) -> bool {
        let late = answered.is_some_and(|a| k <= a);
        match self.stage {
            Stage::Up => true,
            Stage::Waiting(_) => false,
            Stage::Warming(None) if late => false,
            Stage::Warming(None) => {
                self.stage = Stage::Warming(Some(k + self.warmup_ticks));
                self.up_if(k, late)
            }
            Stage::Warming(Some(_)) => self.up_if(k, late),
        }
    }

    fn up_if(&mut self, k: u64, late: bool) -> bool {
        let Stage::Warming(Some(from)) = self.stage else {
            return false;
        };
        if k < from || late {
            return false;
        }
        self.stage = Stage::Up;
        if let (Some(r), Some(d)) = (self.records.last_mut(), self.died) {
            r.recovery_ms = Some(d.elapsed().as_secs_f64() * 1e3);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restarted_fdi_answers_after_its_warm_up_and_not_before() {
        let mut r = FdiRestarts::new(2, 0.005, 1000.0);
        assert!(r.acts_on(100, None) && !r.down());
        assert!(r.died(101, "killed by signal 9 (SIGKILL)".into()));
        assert!(r.down() && !r.acts_on(101, Some(100)));
        r.stage = Stage::Waiting(Instant::now());
        assert!(r.start_due());
        r.started();
        // The dead process's last output, received late, is not the new one's first.
        assert!(!r.acts_on(100, Some(100)));
        // The new process's first output (tick 130) starts a 5-tick warm-up.
        assert!(!r.acts_on(130, Some(100)));
        assert!((131..135).all(|k| !r.acts_on(k, Some(100))));
        // Tick 135 was answered on its state before the new process's output of it came: the
        // new process takes over at the next tick, so no tick is answered twice.
        assert!(!r.acts_on(135, Some(135)) && r.down());
        assert!(r.acts_on(136, Some(135)) && !r.down());
        assert!(r.records[0].recovery_ms.is_some());
    }

    #[test]
    fn the_back_off_doubles_and_the_policy_runs_out() {
        let mut r = FdiRestarts::new(2, 0.0, 1000.0);
        let t0 = Instant::now();
        assert!(r.died(1, "exit code 1".into()));
        let Stage::Waiting(a) = r.stage else { panic!() };
        assert!(a >= t0 + BACKOFF && a < t0 + 2 * BACKOFF);
        r.started();
        assert!(r.acts_on(5, Some(1)));
        assert!(r.died(9, "exit code 1".into()));
        let Stage::Waiting(b) = r.stage else { panic!() };
        assert!(b >= Instant::now() + BACKOFF && b <= Instant::now() + 2 * BACKOFF);
        assert!(!r.died(10, "exit code 1".into()), "a third restart of two");
        assert_eq!(r.records.len(), 2);
    }
}
