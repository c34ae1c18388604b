//! The Zenoh key expressions of a robot's stack: `ftc/<robot>/<namespace>/<channel>`.
//!
//! One iceoryx2 namespace is one stack; the robot name tells stacks on different machines apart
//! (two robots may both run the default namespace). docs/INTERFACES.md lists the channels.

use ipc_types::services::Topic;

/// First chunk of every key the stack publishes.
pub const ROOT: &str = "ftc";

/// What a key carries: one iceoryx2 service mirrored out, or the way back in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// `NS/state` out (StateSample).
    State,
    /// `NS/torque` out (TorqueSample): a remote fdi needs it beside the state.
    Torque,
    /// `NS/fdi` out (FdiSample): whatever fdi the supervisor listens to, local or relayed.
    Fdi,
    /// `NS/gains` out (GainsSample).
    Gains,
    /// `NS/faults` out (FaultCommand): the joint-fault commands of the scenario.
    Events,
    /// In: fdi outputs of a remote diagnosis, for the stack's `NS/fdi` (through `bridge
    /// fdi-relay`, the variant the supervisor swaps in).
    FdiIn,
}

impl Channel {
    /// The channels a stack's bridge mirrors out by default.
    pub const OUT: [Channel; 5] = [
        Channel::State,
        Channel::Torque,
        Channel::Fdi,
        Channel::Gains,
        Channel::Events,
    ];

    /// The channels a v3 (n-joint) stack's bridge mirrors out by default: it has no fault
    /// commands on the bus (the n-joint plant takes its faults on its command line).
    pub const OUT_V3: [Channel; 4] = [
        Channel::State,
        Channel::Torque,
        Channel::Fdi,
        Channel::Gains,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Channel::State => "state",
            Channel::Torque => "torque",
            Channel::Fdi => "fdi",
            Channel::Gains => "gains",
            Channel::Events => "events",
            Channel::FdiIn => "fdi_in",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        Ok(match s {
            "state" => Channel::State,
            "torque" => Channel::Torque,
            "fdi" => Channel::Fdi,
            "gains" => Channel::Gains,
            "events" => Channel::Events,
            "fdi_in" => Channel::FdiIn,
            _ => {
                return Err(format!(
                    "unknown service '{s}' (state, torque, fdi, gains, events)"
                ))
            }
        })
    }

    /// The iceoryx2 service behind the channel.
    pub fn topic(self) -> Topic {
        match self {
            Channel::State => Topic::State,
            Channel::Torque => Topic::Torque,
            Channel::Fdi | Channel::FdiIn => Topic::Fdi,
            Channel::Gains => Topic::Gains,
            Channel::Events => Topic::Faults,
        }
    }
}

/// A robot name as a key chunk: the namespace's alphabet, so no Zenoh wildcard or separator.
pub fn validate_robot(robot: &str) -> Result<(), String> {
    ipc_types::services::validate_namespace(robot)
        .map_err(|e| e.replacen("namespace", "robot name", 1))
}

/// `ftc/<robot>/<namespace>/<channel>`.
pub fn key(robot: &str, namespace: &str, channel: Channel) -> String {
    format!("{ROOT}/{robot}/{namespace}/{}", channel.name())
}

/// Last chunk of the key a v3 bridge answers queries on with the arm's description (JSON).
pub const INFO: &str = "info";

/// `ftc/<robot>/<namespace>/info`: not a sample channel (`parse_key` does not take it).
pub fn info_key(robot: &str, namespace: &str) -> String {
    format!("{ROOT}/{robot}/{namespace}/{INFO}")
}

/// The robot, namespace and channel of a key this stack publishes; None for any other key.
pub fn parse_key(key: &str) -> Option<(&str, &str, Channel)> {
    let mut it = key.split('/');
    let (root, robot, ns, ch) = (it.next()?, it.next()?, it.next()?, it.next()?);
    if root != ROOT || it.next().is_some() {
        return None;
    }
    Some((robot, ns, Channel::parse(ch).ok()?))
}

/// The default robot name: this machine's host name, made a valid key chunk.
pub fn default_robot() -> String {
    let raw = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let name: String = raw
        .trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .take(64)
        .collect();
    if name.is_empty() {
        "robot".into()
    } else {
        name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip() {
        for ch in Channel::OUT.into_iter().chain([Channel::FdiIn]) {
            let k = key("arm1", "ftc", ch);
            assert_eq!(parse_key(&k), Some(("arm1", "ftc", ch)));
        }
        assert_eq!(key("arm1", "ns", Channel::State), "ftc/arm1/ns/state");
        assert_eq!(parse_key("ftc/a/b/state/x"), None);
        assert_eq!(parse_key("other/a/b/state"), None);
        assert_eq!(parse_key("ftc/a/b/nope"), None);
        assert_eq!(info_key("arm1", "ns"), "ftc/arm1/ns/info");
        assert_eq!(parse_key(&info_key("arm1", "ns")), None);
    }

    #[test]
    fn robot_names_keep_to_one_key_chunk() {
        assert!(validate_robot("arm-1.lab").is_ok());
        assert!(validate_robot("a/b").unwrap_err().contains("robot name"));
        assert!(validate_robot("*").is_err());
        assert!(validate_robot(&default_robot()).is_ok());
    }
}
