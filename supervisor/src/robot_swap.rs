//! `supervisor robot run --swap-at T`: the n-joint fdi swapped at run time without losing a
//! tick. At T a second `fdi robot` (instance 1, with `--swap-model` or the same model) joins the
//! running stack. Its observer starts on the first state it sees (tick j), as any process that
//! joins late does, and diagnoses beside the first for the warm-up, so that a fault the first
//! has isolated is isolated again before the handover. The diagnosis of every tick before
//! j + warm-up is the first's, of every tick from it on the candidate's; once the first tick of
//! the candidate's has been acted on, the first fdi is stopped. Each tick's diagnosis comes from
//! exactly one process, whichever of the two publishes first.

use ipc_types::FdiSampleV3;
use node::spawn::ChildProc;
use serde::Serialize;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A candidate that has not diagnosed a tick this long after its start never joined.
pub(crate) const JOIN_TIMEOUT: Duration = Duration::from_secs(10);

/// The plan of a swap and how far it got.
pub(crate) struct RobotSwap {
    at_s: f64,
    warmup_ticks: u64,
    /// The candidate's program and arguments (its `--instance` is appended at its start).
    program: PathBuf,
    args: Vec<String>,
    spawned: Option<Instant>,
    /// The first fdi's instance, from its outputs; the candidate's, the next one.
    first_instance: Option<u32>,
    instance: Option<u32>,
    /// Lockstep: the first tick whose acknowledgement waits for the candidate to join.
    hold_from: Option<u64>,
    join_tick: Option<u64>,
    switch_tick: Option<u64>,
    /// The last tick acted on from the first fdi.
    last_first: Option<u64>,
    /// Candidate outputs before the switch: its warm-up, received and not acted on.
    warmup_outputs: u64,
    /// Outputs of either process for a tick the other one owns.
    ignored: u64,
    /// The first fdi, once the candidate's diagnosis has acted: stopped, reaped at the end.
    pub(crate) retired: Option<ChildProc>,
}

/// report.json's `swap`.
#[derive(Debug, Serialize, PartialEq)]
pub(crate) struct SwapReport {
    pub(crate) requested_s: f64,
    /// The first tick the candidate diagnosed (its observer started there).
    pub(crate) join_tick: Option<u64>,
    /// The first tick whose diagnosis was the candidate's.
    pub(crate) switch_tick: Option<u64>,
    pub(crate) warmup_outputs: u64,
    /// Outputs received for a tick the other process owned (not acted on).
    pub(crate) ignored_outputs: u64,
}

impl RobotSwap {
    pub(crate) fn new(
        at_s: f64,
        warmup_s: f64,
        rate_hz: f64,
        program: PathBuf,
        args: Vec<String>,
    ) -> Self {
        Self {
            at_s,
            warmup_ticks: (warmup_s * rate_hz).round() as u64,
            program,
            args,
            spawned: None,
            first_instance: None,
            instance: None,
            hold_from: None,
            join_tick: None,
            switch_tick: None,
            last_first: None,
            warmup_outputs: 0,
            ignored: 0,
            retired: None,
        }
    }

    /// The candidate is to be started now (simulated time `t` of the newest state).
    pub(crate) fn due(&self, t: f64) -> bool {
        self.spawned.is_none() && t + 1e-9 >= self.at_s
    }

    /// The candidate's command line, now that it starts: its instance is the one after the
    /// first fdi's (a third party's fdi may not use 0), so their outputs are told apart.
    pub(crate) fn start(&mut self) -> (PathBuf, Vec<String>) {
        self.spawned = Some(Instant::now());
        let instance = self.first_instance.map_or(1, |i| i.wrapping_add(1));
        self.instance = Some(instance);
        self.args
            .extend(["--instance".into(), instance.to_string()]);
        (self.program.clone(), self.args.clone())
    }

    /// The candidate's command line as it was started: once it has taken over, a restart
    /// starts it again, with its instance.
    pub(crate) fn command(&self) -> (PathBuf, Vec<String>) {
        (self.program.clone(), self.args.clone())
    }

    /// Lockstep: the stack waits (its acknowledgement of tick `from` on is withheld) until the
    /// candidate has joined, so that it joins on tick `from` itself, the newest state when it
    /// subscribes: the join tick is the request's, and the run is repeatable.
    pub(crate) fn hold_from(&mut self, from: u64) {
        self.hold_from = Some(from);
    }

    /// The acknowledgement of tick `k` waits for the candidate.
    pub(crate) fn holds(&self, k: u64) -> bool {
        self.join_tick.is_none() && self.hold_from.is_some_and(|h| k >= h)
    }

    /// The stack is held for the candidate's join.
    pub(crate) fn holding(&self) -> bool {
        self.join_tick.is_none() && self.hold_from.is_some()
    }

    /// A started candidate that has not diagnosed a single tick within [`JOIN_TIMEOUT`].
    pub(crate) fn never_joined(&self) -> bool {
        self.join_tick.is_none() && self.spawned.is_some_and(|s| s.elapsed() > JOIN_TIMEOUT)
    }

    /// Whether the diagnosis `f` is the one the supervisor acts on for its tick. The
    /// candidate's first output fixes the switch: `warmup` ticks on, and never at or before a
    /// tick already answered from the first fdi (its outputs may run ahead of the candidate's).
    pub(crate) fn acts_on(&mut self, f: &FdiSampleV3) -> bool {
        let k = f.header.tick;
        let candidate = self.instance == Some(f.header.instance);
        if !candidate {
            self.first_instance.get_or_insert(f.header.instance);
        }
        if candidate && self.switch_tick.is_none() {
            let after = self.last_first.map_or(0, |l| l + 1);
            self.join_tick = Some(k);
            self.switch_tick = Some((k + self.warmup_ticks).max(after));
        }
        let acts = match self.switch_tick {
            None => !candidate,
            Some(s) => candidate == (k >= s),
        };
        if acts && !candidate {
            self.last_first = Some(k);
        }
        if !acts {
            if candidate {
                self.warmup_outputs += 1;
            } else {
                self.ignored += 1;
            }
        }
        acts
    }

    /// The candidate's diagnosis has acted and the first fdi still runs: time to stop it.
    pub(crate) fn retire_due(&self, acted_tick: u64) -> bool {
        self.retired.is_none() && self.switch_tick.is_some_and(|s| acted_tick >= s)
    }

    pub(crate) fn report(&self) -> SwapReport {
        SwapReport {
            requested_s: self.at_s,
            join_tick: self.join_tick,
            switch_tick: self.switch_tick,
            warmup_outputs: self.warmup_outputs,
            ignored_outputs: self.ignored,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::samples_v3::header_v3;

    fn out(instance: u32, tick: u64) -> FdiSampleV3 {
        let mut f = FdiSampleV3 {
            header: header_v3(tick),
            ..Default::default()
        };
        f.header.instance = instance;
        f
    }

    #[test]
    fn every_tick_is_answered_by_exactly_one_process() {
        let mut s = RobotSwap::new(1.0, 0.005, 1000.0, "fdi".into(), vec![]);
        // The first fdi alone, then the candidate joins at tick 10: warm-up 5 ticks.
        for k in 0..10 {
            assert!(s.acts_on(&out(0, k)));
        }
        let (_, args) = s.start();
        assert_eq!(args[args.len() - 2..], ["--instance", "1"]);
        assert!(!s.acts_on(&out(1, 10)));
        assert_eq!((s.join_tick, s.switch_tick), (Some(10), Some(15)));
        let mut acted = vec![0u32; 20];
        for k in 10..20 {
            // Either order of arrival within a tick.
            for i in if k % 2 == 0 { [0, 1] } else { [1, 0] } {
                if (i, k) == (1, 10) {
                    continue;
                }
                if s.acts_on(&out(i, k)) {
                    acted[k as usize] += 1;
                    assert_eq!(i, u32::from(k >= 15), "tick {k}");
                }
            }
        }
        assert!(acted[10..].iter().all(|&a| a == 1), "{acted:?}");
        assert!(!s.retire_due(14) && s.retire_due(15));
        let r = s.report();
        assert_eq!((r.warmup_outputs, r.ignored_outputs), (5, 5));
    }

    #[test]
    fn the_switch_never_lands_on_a_tick_the_first_fdi_already_answered() {
        // The first fdi ran ahead: it answered up to tick 30 before the candidate's tick 10.
        let mut s = RobotSwap::new(0.0, 0.005, 1000.0, "fdi".into(), vec![]);
        for k in 0..=30 {
            assert!(s.acts_on(&out(0, k)));
        }
        s.start();
        assert!(!s.acts_on(&out(1, 10)));
        assert_eq!(s.switch_tick, Some(31));
        assert!(!s.acts_on(&out(1, 30)) && s.acts_on(&out(1, 31)));
        assert!(!s.acts_on(&out(0, 31)));
    }

    #[test]
    fn a_candidate_that_never_publishes_is_told_apart() {
        let mut s = RobotSwap::new(2.0, 0.5, 1000.0, "fdi".into(), vec![]);
        assert!(!s.due(1.5) && s.due(2.0));
        s.start();
        assert!(!s.never_joined());
        s.spawned = Some(Instant::now() - JOIN_TIMEOUT - Duration::from_secs(1));
        assert!(s.never_joined());
        s.acts_on(&out(1, 2000));
        assert!(!s.never_joined());
    }
}

#[cfg(test)]
mod instances {
    use super::*;
    use ipc_types::samples_v3::header_v3;

    #[test]
    fn a_first_fdi_of_instance_1_gets_a_candidate_of_instance_2() {
        // The Python example fdi writes instance 1 unless told otherwise.
        let mut s = RobotSwap::new(0.0, 0.0, 1000.0, "fdi".into(), vec![]);
        let mut f = FdiSampleV3 {
            header: header_v3(5),
            ..Default::default()
        };
        f.header.instance = 1;
        assert!(s.acts_on(&f));
        let (_, args) = s.start();
        assert_eq!(args, ["--instance", "2"]);
        // With no warm-up the candidate's first output (tick 6) is its switch.
        let mut c = f;
        (c.header.instance, c.header.tick) = (2, 6);
        assert!(s.acts_on(&c));
        f.header.tick = 6;
        assert!(
            !s.acts_on(&f),
            "the first's tick 6, answered by the candidate"
        );
    }
}

#[cfg(test)]
mod hold {
    use super::*;
    use ipc_types::samples_v3::header_v3;

    #[test]
    fn in_lockstep_the_stack_waits_for_the_candidate_to_join() {
        let mut s = RobotSwap::new(1.0, 0.5, 1000.0, "fdi".into(), vec![]);
        s.start();
        s.hold_from(1001);
        assert!(s.holding() && !s.holds(1000) && s.holds(1001));
        let mut f = FdiSampleV3 {
            header: header_v3(1001),
            ..Default::default()
        };
        f.header.instance = 1;
        assert!(!s.acts_on(&f));
        assert!(!s.holding() && !s.holds(1001));
        assert_eq!(s.report().join_tick, Some(1001));
    }
}
