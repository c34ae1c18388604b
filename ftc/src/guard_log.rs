//! The safety monitor's decisions as events: what it allowed, refused or reverted, and why.
//! The log has a fixed capacity so that recording a decision inside the tick allocates nothing;
//! the supervisor drains it every tick, so it only fills if a drain is skipped.

use ipc_types::{guard, validate, GuardEventSample, Header};
use serde::Serialize;

/// What the monitor decided about a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// The rule's target on the joint acts (possibly capped).
    Allowed,
    /// The rule asks, the monitor refuses for now (not latched).
    Vetoed,
    /// A check failed: the joint is back on the baseline for the lockout time.
    Reverted,
    /// Near a limit: what is in force is held, nothing may grow.
    Held,
    /// The rule no longer asks anything of the joint.
    Released,
}

impl Verdict {
    /// The name in report.json and in the recording's events.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Allowed => "allowed",
            Verdict::Vetoed => "vetoed",
            Verdict::Reverted => "reverted",
            Verdict::Held => "held",
            Verdict::Released => "released",
        }
    }

    /// Its code on the wire ([`ipc_types::guard`]).
    pub fn code(self) -> u32 {
        match self {
            Verdict::Allowed => guard::ALLOWED,
            Verdict::Vetoed => guard::VETOED,
            Verdict::Held => guard::HELD,
            Verdict::Reverted => guard::REVERTED,
            Verdict::Released => guard::RELEASED,
        }
    }

    fn from_code(code: u32) -> Option<Self> {
        [
            Verdict::Allowed,
            Verdict::Vetoed,
            Verdict::Held,
            Verdict::Reverted,
            Verdict::Released,
        ]
        .into_iter()
        .find(|v| v.code() == code)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// The supervisor's residual agrees there is a deficit on the joint.
    Plausible,
    /// Allowed, but not as the rule asked (clamped to the band, the drive limit or comp_max).
    Capped,
    /// The supervisor's residual shows no deficit on the joint.
    NoDeficit,
    /// Compensation did not take its share of the deficit away within verify_s of acting.
    DeficitStayed,
    /// This joint's tracking error (0-based joint in the payload) grew past its bound.
    ErrorGrew(u8),
    /// A joint is near its velocity limit, or its braking distance reaches a position limit.
    NearLimit,
    /// The rule released the joint (cleared alarm, re-targeted).
    RuleReleased,
}

impl Reason {
    pub fn text(self) -> String {
        match self {
            Reason::Plausible => "the supervisor's residual shows the deficit".into(),
            Reason::Capped => {
                "clamped to the band around the supervisor's estimate, or to the torque limit"
                    .into()
            }
            Reason::NoDeficit => "the supervisor's residual shows no deficit on this joint".into(),
            Reason::DeficitStayed => {
                "compensation did not remove its share of the deficit within verify_s".into()
            }
            Reason::ErrorGrew(i) => format!("joint {}'s tracking error grew", i + 1),
            Reason::NearLimit => "a joint is near a velocity or position limit".into(),
            Reason::RuleReleased => "the rule released the joint".into(),
        }
    }

    /// A stable identifier for reports and scripts.
    pub fn code(self) -> &'static str {
        match self {
            Reason::Plausible => "plausible",
            Reason::Capped => "capped",
            Reason::NoDeficit => "no-deficit",
            Reason::DeficitStayed => "deficit-stayed",
            Reason::ErrorGrew(_) => "error-grew",
            Reason::NearLimit => "near-limit",
            Reason::RuleReleased => "released",
        }
    }

    /// Its code on the wire and the joint it names (1-based; 0: none), [`ipc_types::guard`].
    pub fn wire(self) -> (u32, u32) {
        match self {
            Reason::Plausible => (guard::PLAUSIBLE, 0),
            Reason::Capped => (guard::CAPPED, 0),
            Reason::NoDeficit => (guard::NO_DEFICIT, 0),
            Reason::DeficitStayed => (guard::DEFICIT_STAYED, 0),
            Reason::ErrorGrew(i) => (guard::ERROR_GREW, i as u32 + 1),
            Reason::NearLimit => (guard::NEAR_LIMIT, 0),
            Reason::RuleReleased => (guard::RULE_RELEASED, 0),
        }
    }

    fn from_wire(code: u32, joint: u32) -> Option<Self> {
        Some(match code {
            guard::PLAUSIBLE => Reason::Plausible,
            guard::CAPPED => Reason::Capped,
            guard::NO_DEFICIT => Reason::NoDeficit,
            guard::DEFICIT_STAYED => Reason::DeficitStayed,
            guard::ERROR_GREW => Reason::ErrorGrew(u8::try_from(joint.checked_sub(1)?).ok()?),
            guard::NEAR_LIMIT => Reason::NearLimit,
            guard::RULE_RELEASED => Reason::RuleReleased,
            _ => return None,
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardEvent {
    pub tick: u64,
    /// Time of the tick whose state the decision was made on (s).
    pub t: f64,
    /// 1-based joint.
    pub joint: u8,
    pub verdict: Verdict,
    pub reason: Reason,
    /// The figure behind the decision: the own α̂ (allowed, vetoed), the deficit (deficit
    /// stayed) or the tracking error in rad (error grew).
    pub value: f64,
}

impl GuardEvent {
    /// `VERDICT: why`, the `detail` of the decision's event in recording.mcap and the live view.
    pub fn detail(&self) -> String {
        format!("{}: {}", self.verdict.name(), self.reason.text())
    }

    /// The decision as the supervisor publishes it on `NS/guard`: `state_stamp_ns` is the stamp
    /// of its tick's state, `seq` the number of decisions made so far, this one included.
    pub fn to_sample(&self, state_stamp_ns: u64, seq: u64) -> GuardEventSample {
        let (reason, reason_joint) = self.reason.wire();
        GuardEventSample {
            header: Header::new(self.tick, 0),
            state_stamp_ns,
            t: self.t,
            joint: self.joint as u32,
            verdict: self.verdict.code(),
            reason,
            reason_joint,
            value: self.value,
            seq,
        }
    }

    /// The decision a received sample carries, once [`validate::guard_event`] accepts it.
    pub fn from_sample(s: &GuardEventSample) -> Result<Self, validate::SampleError> {
        validate::guard_event(s)?;
        let invalid = |field, value: u32| validate::SampleError::Invalid {
            field,
            value: value as u64,
        };
        Ok(Self {
            tick: s.header.tick,
            t: s.t,
            joint: u8::try_from(s.joint).map_err(|_| invalid("joint", s.joint))?,
            verdict: Verdict::from_code(s.verdict).ok_or(invalid("verdict", s.verdict))?,
            reason: Reason::from_wire(s.reason, s.reason_joint)
                .ok_or(invalid("reason", s.reason))?,
            value: s.value,
        })
    }
}

const CAPACITY: usize = 64;

#[derive(Debug, Clone)]
pub struct GuardLog {
    events: [Option<GuardEvent>; CAPACITY],
    len: usize,
    pub dropped: u64,
}

impl Default for GuardLog {
    fn default() -> Self {
        Self {
            events: [None; CAPACITY],
            len: 0,
            dropped: 0,
        }
    }
}

impl GuardLog {
    pub fn push(&mut self, e: GuardEvent) {
        if self.len == CAPACITY {
            self.dropped += 1;
            return;
        }
        self.events[self.len] = Some(e);
        self.len += 1;
    }

    pub fn drain(&mut self, mut f: impl FnMut(&GuardEvent)) {
        for e in self.events[..self.len].iter_mut() {
            if let Some(e) = e.take() {
                f(&e);
            }
        }
        self.len = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VERDICTS: [Verdict; 5] = [
        Verdict::Allowed,
        Verdict::Vetoed,
        Verdict::Held,
        Verdict::Reverted,
        Verdict::Released,
    ];
    const REASONS: [Reason; 8] = [
        Reason::Plausible,
        Reason::Capped,
        Reason::NoDeficit,
        Reason::DeficitStayed,
        Reason::ErrorGrew(0),
        Reason::ErrorGrew(1),
        Reason::NearLimit,
        Reason::RuleReleased,
    ];

    /// The wire's names are report.json's: a viewer that reads the codes with
    /// `ipc_types::guard` tells the same as the report.
    #[test]
    fn the_wire_codes_name_what_the_report_names() {
        for v in VERDICTS {
            let name = guard::VERDICTS.iter().find(|(c, _)| *c == v.code());
            assert_eq!(name.map(|n| n.1), Some(v.name()), "{v:?}");
        }
        for r in REASONS {
            let name = guard::REASONS.iter().find(|(c, _)| *c == r.wire().0);
            assert_eq!(name.map(|n| n.1), Some(r.code()), "{r:?}");
        }
    }

    /// Every decision the monitor can make crosses the wire and comes back the same, with the
    /// same detail text, and the validator accepts it; the pairs the monitor never makes are
    /// refused.
    #[test]
    fn every_decision_round_trips_through_its_sample() {
        let mut crossed = 0;
        for verdict in VERDICTS {
            for reason in REASONS {
                let e = GuardEvent {
                    tick: 751,
                    t: 7.51,
                    joint: 2,
                    verdict,
                    reason,
                    value: 0.4856641395412693,
                };
                let s = e.to_sample(123_456, 9);
                assert_eq!(
                    (s.header.tick, s.state_stamp_ns, s.seq, s.t, s.value),
                    (751, 123_456, 9, 7.51, e.value)
                );
                let fits = guard::reason_fits(verdict.code(), reason.wire().0);
                match GuardEvent::from_sample(&s) {
                    Ok(back) => {
                        assert!(fits, "{verdict:?} {reason:?} accepted");
                        assert_eq!(back, e);
                        assert_eq!(back.detail(), e.detail());
                        crossed += 1;
                    }
                    Err(err) => assert!(!fits, "{verdict:?} {reason:?}: {err}"),
                }
            }
        }
        // allowed ×2, vetoed, held, reverted ×3 (deficit, error on joint 1, on joint 2), released
        assert_eq!(crossed, 8);
        let e = GuardEvent {
            tick: 1,
            t: 0.01,
            joint: 1,
            verdict: Verdict::Reverted,
            reason: Reason::ErrorGrew(1),
            value: 0.03,
        };
        assert_eq!(e.to_sample(0, 1).reason_joint, 2);
        assert_eq!(e.detail(), "reverted: joint 2's tracking error grew");
        // A veto without a figure: NaN crosses as NaN.
        let nan = GuardEvent {
            verdict: Verdict::Vetoed,
            reason: Reason::NoDeficit,
            value: f64::NAN,
            ..e
        };
        assert!(GuardEvent::from_sample(&nan.to_sample(0, 2))
            .unwrap()
            .value
            .is_nan());
    }
}
