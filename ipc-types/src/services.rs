//! Service names and the quality of service every process must agree on.
//!
//! iceoryx2 refuses to open a service with other limits than it was created with, so the limits
//! live in one place. They are sized for an fdi swap (two fdi publishers alive at once), for
//! restarts (ports of a dead node count until it is cleaned up), and for late joiners (a history
//! of one sample: a restarted controller gets the newest gains at once).

/// Default namespace prefix of every service.
pub const DEFAULT_NAMESPACE: &str = "ftc";

/// Limits of one publish/subscribe service.
#[derive(Debug, Clone, Copy)]
pub struct PubSubQos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    pub buffer: usize,
    pub history: usize,
}

const NODES: usize = 32;

/// Subscribers per pub/sub service: the stack's own (controller, two fdi during a swap, the
/// supervisor, the bridge) plus 16 passive viewers (docs/PERFORMANCE.md, "How the cost grows").
pub const MAX_SUBSCRIBERS: usize = 24;

/// Listeners per event service: every viewer listens on the supervisor's inbox.
pub const MAX_LISTENERS: usize = 24;

/// The publish/subscribe services of the stack.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    State,
    Torque,
    Fdi,
    Gains,
    Faults,
    ControlRequest,
    ControlResponse,
    /// The FTC safety monitor's decisions (supervisor → viewers).
    Guard,
}

impl Topic {
    pub const ALL: [Topic; 8] = [
        Topic::State,
        Topic::Torque,
        Topic::Fdi,
        Topic::Gains,
        Topic::Faults,
        Topic::ControlRequest,
        Topic::ControlResponse,
        Topic::Guard,
    ];

    pub fn suffix(self) -> &'static str {
        match self {
            Topic::State => "state",
            Topic::Torque => "torque",
            Topic::Fdi => "fdi",
            Topic::Gains => "gains",
            Topic::Faults => "faults",
            Topic::ControlRequest => "control/request",
            Topic::ControlResponse => "control/response",
            Topic::Guard => "guard",
        }
    }

    pub fn qos(self) -> PubSubQos {
        let base = PubSubQos {
            max_publishers: 4,
            max_subscribers: MAX_SUBSCRIBERS,
            max_nodes: NODES,
            // 64 ms at 1 kHz: the supervisor records every sample, and a host stall longer than
            // its buffer loses one (16 lost a state in a fresh-clone CI run whose VM stalled).
            buffer: 64,
            history: 1,
        };
        match self {
            // Up to two fdi instances during a swap, plus ports of a crashed candidate that the
            // supervisor has not cleaned up yet.
            Topic::Fdi => PubSubQos {
                max_publishers: 6,
                ..base
            },
            // Fault commands are replayed by the supervisor to a restarted plant, not by history.
            Topic::Faults => PubSubQos { history: 0, ..base },
            // Decisions are moments, not a state to resume from: a viewer that joins later sees
            // those from then on, as it does the fault commands.
            Topic::Guard => PubSubQos { history: 0, ..base },
            Topic::ControlRequest | Topic::ControlResponse => PubSubQos {
                max_publishers: 8,
                history: 0,
                ..base
            },
            _ => base,
        }
    }

    pub fn service_name(self, namespace: &str) -> String {
        format!("{namespace}/{}", self.suffix())
    }
}

/// Event services, one per receiving role ("inbox"): a notifier wakes every listener of its
/// service, so one service per receiver keeps wake-ups to the process that needs them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inbox {
    Plant,
    Controller,
    Fdi,
    Supervisor,
    Control,
}

impl Inbox {
    pub const ALL: [Inbox; 5] = [
        Inbox::Plant,
        Inbox::Controller,
        Inbox::Fdi,
        Inbox::Supervisor,
        Inbox::Control,
    ];

    pub fn service_name(self, namespace: &str) -> String {
        let s = match self {
            Inbox::Plant => "plant",
            Inbox::Controller => "controller",
            Inbox::Fdi => "fdi",
            Inbox::Supervisor => "supervisor",
            Inbox::Control => "control",
        };
        format!("{namespace}/wake/{s}")
    }
}

/// Event ids. A tick's events mean only "look at your subscribers" and carry the default id;
/// ids up to [`event::MAX`] are accepted so that peers which send another one still join.
pub mod event {
    pub const MAX: usize = 7;
    /// "My ports on your services were created or dropped": a process that joins or leaves the
    /// stack sends it to the plant's and the controller's inboxes, which then connect to the
    /// new ports (or release the old) at once, in their slack, instead of inside the next
    /// tick's round trip (iceoryx2 builds a connection when the sender next sends).
    pub const PORTS_CHANGED: usize = 1;
}

/// Checks a user-given namespace: iceoryx2 service names are paths, so keep it to a safe alphabet.
pub fn validate_namespace(ns: &str) -> Result<(), String> {
    if ns.is_empty() || ns.len() > 64 {
        return Err(format!("namespace '{ns}' must be 1 to 64 characters long"));
    }
    if let Some(c) = ns
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-' || *c == '.'))
    {
        return Err(format!(
            "namespace '{ns}' has the character '{c}'; use letters, digits, '_', '-' and '.'"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_the_namespace() {
        assert_eq!(Topic::State.service_name("a"), "a/state");
        assert_eq!(Inbox::Plant.service_name("b"), "b/wake/plant");
        assert_eq!(Topic::Guard.service_name("ftc"), "ftc/guard");
        assert_eq!(Topic::Guard.qos().history, 0);
        assert_ne!(
            Topic::State.service_name("a"),
            Topic::State.service_name("b")
        );
    }

    #[test]
    fn namespace_validation_names_the_problem() {
        assert!(validate_namespace("ftc-test_1").is_ok());
        assert!(validate_namespace("").unwrap_err().contains("1 to 64"));
        assert!(validate_namespace("a/b").unwrap_err().contains("'/'"));
    }
}
