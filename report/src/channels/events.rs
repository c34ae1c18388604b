//! The events channel (fault edges, detection, isolation, swaps, restarts, deadline misses,
//! guard decisions) and the tracker that derives them from the sample streams, so the recorder
//! and the live view tell the same story.

use super::{Channel, Field, Val};
use ipc_types::{FdiSample, StateSample};

/// What happened at a tick, as the events channel tells it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum EventKind {
    /// A joint's true fault factor changed to a non-zero value.
    #[default]
    FaultInjected,
    /// A joint's true fault factor went back to zero.
    FaultCleared,
    /// The selected fdi raised its alarm.
    Detection,
    /// The selected fdi isolated a joint.
    Isolation,
    /// Another fdi instance took over.
    Swap,
    /// The supervisor restarted a process.
    Restart,
    /// The plant counted deadline misses since the previous tick.
    DeadlineMiss,
    /// The FTC safety monitor allowed, vetoed, held, reverted or released a joint's rule.
    Guard,
}

impl EventKind {
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::FaultInjected => "fault_injected",
            EventKind::FaultCleared => "fault_cleared",
            EventKind::Detection => "detection",
            EventKind::Isolation => "isolation",
            EventKind::Swap => "swap",
            EventKind::Restart => "restart",
            EventKind::DeadlineMiss => "deadline_miss",
            EventKind::Guard => "guard",
        }
    }
}

/// One event. `detail` is free text (the restarted process, the fdi swapped to).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Event {
    pub tick: u64,
    pub t: f64,
    pub kind: EventKind,
    /// The joint concerned (0: none).
    pub joint: u64,
    /// α of a fault, α̂ of an isolation, the number of misses; 0 elsewhere.
    pub value: f64,
    pub detail: String,
}

pub const EVENTS: Channel<Event> = Channel {
    topic: "/events",
    schema_name: "ftc.Event.v1",
    doc:
        "Fault injected or cleared, detection, isolation, fdi swap, process restart, deadline miss, safety monitor decision",
    header: None,
    fields: &[
        field!("tick", |e| Val::U(e.tick), "the tick"),
        field!("t", |e| Val::F(e.t), "simulated time, s"),
        field!(
            "kind",
            |e| Val::S(e.kind.as_str()),
            "fault_injected, fault_cleared, detection, isolation, swap, restart, deadline_miss or guard"
        ),
        field!("joint", |e| Val::U(e.joint), "joint concerned (0: none)"),
        field!(
            "value",
            |e| Val::F(e.value),
            "alpha of a fault, alpha_hat of an isolation, number of deadline misses"
        ),
        field!(
            "detail",
            |e| Val::S(&e.detail),
            "free text: the process restarted, the fdi swapped to"
        ),
    ],
};

/// Derives the events a stream of samples shows: fault edges, detection and isolation of the
/// selected fdi, fdi instance changes and deadline misses. The recorder and the live view both
/// run it, so both tell the same story; restarts are known only to the supervisor.
#[derive(Debug, Clone, Default)]
pub struct EventTracker {
    alpha: [f64; 2],
    misses: Option<u64>,
    alarm: bool,
    isolated: u64,
    instance: Option<u32>,
}

impl EventTracker {
    /// Events of one state sample (call once per tick, in order).
    pub fn state(&mut self, s: &StateSample, mut emit: impl FnMut(Event)) {
        let ev = |kind, joint, value| Event {
            tick: s.header.tick,
            t: s.t,
            kind,
            joint,
            value,
            detail: String::new(),
        };
        for j in 0..2 {
            let a = s.fault_alpha[j];
            if a != self.alpha[j] {
                let kind = if a > 0.0 {
                    EventKind::FaultInjected
                } else {
                    EventKind::FaultCleared
                };
                emit(ev(kind, j as u64 + 1, a));
            }
        }
        self.alpha = s.fault_alpha;
        if let Some(m) = self.misses {
            if s.deadline_misses > m {
                emit(ev(
                    EventKind::DeadlineMiss,
                    0,
                    (s.deadline_misses - m) as f64,
                ));
            }
        }
        self.misses = Some(s.deadline_misses);
    }

    /// Events of one output of the selected fdi, with its tick's simulated time.
    pub fn fdi(&mut self, f: &FdiSample, t: f64, mut emit: impl FnMut(Event)) {
        let ev = |kind, joint, value| Event {
            tick: f.header.tick,
            t,
            kind,
            joint,
            value,
            detail: String::new(),
        };
        if self.instance.is_some_and(|i| i != f.header.instance) {
            emit(Event {
                detail: format!("fdi instance {}", f.header.instance),
                ..ev(EventKind::Swap, 0, 0.0)
            });
        }
        self.instance = Some(f.header.instance);
        let alarm = f.alarm == 1;
        if alarm && !self.alarm {
            emit(ev(EventKind::Detection, 0, 0.0));
        }
        let iso = f.isolated_joint as u64;
        if alarm && iso != 0 && iso != self.isolated {
            emit(ev(EventKind::Isolation, iso, f.alpha_hat[iso as usize - 1]));
        }
        self.alarm = alarm;
        self.isolated = if alarm { iso } else { 0 };
    }
}
