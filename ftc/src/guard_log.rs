//! The safety monitor's decisions as events: what it allowed, refused or reverted, and why.
//! The log has a fixed capacity so that recording a decision inside the tick allocates nothing;
//! the supervisor drains it every tick, so it only fills if a drain is skipped.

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
    /// This joint's tracking error (1-based joint in the payload) grew past its bound.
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
