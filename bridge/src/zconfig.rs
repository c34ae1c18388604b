//! The Zenoh session every bridge command opens: mode, endpoints, robot name, and the settings
//! that keep its traffic where it may go.
//!
//! Multicast scouting is always off (it sends to 224.0.0.224): peers find each other only through
//! the endpoints given here. Gossip stays on, but it only travels over sessions already open and
//! only tells of the endpoints peers listen on, so with loopback endpoints it stays on loopback.

use clap::{Args, ValueEnum};

/// Where the stack's bridge listens unless told otherwise, and where the other commands connect.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default)]
pub enum Mode {
    /// Talks to the peers it connects to or that connect to it.
    #[default]
    Peer,
    /// Talks only through the one router or peer it connects to.
    Client,
    /// Routes for others.
    Router,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// The Zenoh options every bridge command takes.
#[derive(Debug, Clone, Args)]
pub struct ZenohArgs {
    /// Zenoh mode (default: peer for `serve`; client for the commands that connect to it, so
    /// that the bridge routes between them: Zenoh peers do not forward for other peers).
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable; `none`: listen nowhere).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// The robot this stack drives: the second chunk of every key (default: the host name).
    #[arg(long)]
    pub robot: Option<String>,
}

/// Which side of a link a command usually is: the stack's bridge listens, the rest connect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Listener,
    Connector,
}

/// The endpoints in force: what was given, else the role's default.
pub fn endpoints(a: &ZenohArgs, role: Role) -> (Vec<String>, Vec<String>) {
    let given_listen = !a.listen.is_empty();
    let mut listen: Vec<String> = a.listen.iter().filter(|e| *e != "none").cloned().collect();
    let mut connect = a.connect.clone();
    match role {
        Role::Listener if !given_listen => listen.push(DEFAULT_ENDPOINT.into()),
        Role::Connector if connect.is_empty() && !given_listen => {
            connect.push(DEFAULT_ENDPOINT.into())
        }
        _ => {}
    }
    (listen, connect)
}

/// The settings the session is opened with, as (key, JSON5 value) pairs over Zenoh's defaults.
pub fn settings(a: &ZenohArgs, role: Role) -> Vec<(&'static str, String)> {
    let (listen, connect) = endpoints(a, role);
    let mode = a.mode.unwrap_or(match role {
        Role::Listener => Mode::Peer,
        Role::Connector => Mode::Client,
    });
    let list = |v: &[String]| serde_json::to_string(v).expect("strings serialize");
    vec![
        ("mode", format!("\"{}\"", mode.as_str())),
        // Always set, even empty: a router's default listens on every interface.
        ("listen/endpoints", list(&listen)),
        ("connect/endpoints", list(&connect)),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "true".into()),
        ("scouting/gossip/multihop", "false".into()),
        // A dropped link is retried within a second of its return.
        (
            "connect/retry",
            "{period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2}".into(),
        ),
        // A cut link is noticed in 3 s instead of 10.
        ("transport/link/tx/lease", "3000".into()),
        ("transport/link/tx/keep_alive", "4".into()),
    ]
}

/// How often a command that connects tries again while its endpoint is not up.
const RETRY_OPEN: std::time::Duration = std::time::Duration::from_millis(500);

/// Opens the Zenoh session. A connecting command waits for its endpoint (a Zenoh client refuses
/// to open without one), trying again every 0.5 s until it is up or the process is told to stop.
pub fn open(a: &ZenohArgs, role: Role) -> anyhow::Result<zenoh::Session> {
    use zenoh::Wait;
    let mut cfg = zenoh::Config::default();
    for (k, v) in settings(a, role) {
        cfg.insert_json5(k, &v)
            .map_err(|e| anyhow::anyhow!("zenoh setting {k} = {v}: {e}"))?;
    }
    let mut told = false;
    loop {
        match zenoh::open(cfg.clone()).wait() {
            Ok(s) => return Ok(s),
            Err(e) if role == Role::Connector && !node::signals::termination_requested() => {
                if !told {
                    eprintln!("bridge: waiting for {:?}: {e}", endpoints(a, role).1);
                    told = true;
                }
                std::thread::sleep(RETRY_OPEN);
            }
            Err(e) => anyhow::bail!("cannot open the zenoh session: {e}"),
        }
    }
}

/// The robot name in force, checked.
pub fn robot(a: &ZenohArgs) -> anyhow::Result<String> {
    let r = a.robot.clone().unwrap_or_else(crate::keys::default_robot);
    crate::keys::validate_robot(&r).map_err(anyhow::Error::msg)?;
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(listen: &[&str], connect: &[&str]) -> ZenohArgs {
        ZenohArgs {
            mode: None,
            listen: listen.iter().map(|s| s.to_string()).collect(),
            connect: connect.iter().map(|s| s.to_string()).collect(),
            robot: None,
        }
    }

    fn get(s: &[(&'static str, String)], k: &str) -> String {
        s.iter().find(|(key, _)| *key == k).unwrap().1.clone()
    }

    #[test]
    fn defaults_stay_on_loopback_without_multicast() {
        let s = settings(&args(&[], &[]), Role::Listener);
        assert_eq!(get(&s, "listen/endpoints"), r#"["tcp/127.0.0.1:7447"]"#);
        assert_eq!(get(&s, "connect/endpoints"), "[]");
        assert_eq!(get(&s, "scouting/multicast/enabled"), "false");
        assert_eq!(get(&s, "mode"), r#""peer""#);
        let c = settings(&args(&[], &[]), Role::Connector);
        assert_eq!(get(&c, "listen/endpoints"), "[]");
        assert_eq!(get(&c, "connect/endpoints"), r#"["tcp/127.0.0.1:7447"]"#);
        assert_eq!(get(&c, "mode"), r#""client""#);
        assert_eq!(get(&c, "scouting/multicast/enabled"), "false");
    }

    #[test]
    fn given_endpoints_replace_the_defaults() {
        let (l, c) = endpoints(&args(&["none"], &["tcp/127.0.0.2:7447"]), Role::Listener);
        assert!(l.is_empty());
        assert_eq!(c, ["tcp/127.0.0.2:7447"]);
        let (l, c) = endpoints(&args(&["tcp/127.0.0.1:7500"], &[]), Role::Connector);
        assert_eq!(l, ["tcp/127.0.0.1:7500"]);
        assert!(c.is_empty());
    }

    #[test]
    fn every_setting_is_one_zenoh_accepts() {
        for mode in [Mode::Peer, Mode::Client, Mode::Router] {
            let mut a = args(&[], &["tcp/127.0.0.1:7001"]);
            a.mode = Some(mode);
            let mut cfg = zenoh::Config::default();
            for (k, v) in settings(&a, Role::Connector) {
                cfg.insert_json5(k, &v)
                    .unwrap_or_else(|e| panic!("{k}: {e}"));
            }
            // A router's own default would listen on every interface.
            let listen = cfg.get_json("listen/endpoints").unwrap();
            assert!(!listen.contains("::"), "{listen}");
        }
    }
}
