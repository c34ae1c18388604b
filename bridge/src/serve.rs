//! `bridge serve`: the stack's side. Mirrors the chosen services of a namespace out to
//! `ftc/<robot>/<namespace>/…` as a passive subscriber, on wire contract v2 (the paper's
//! two-joint stack, `supervisor run`) or v3 (an n-joint arm, `supervisor robot run`: every
//! sample validated against the arm's joint count and rate before it leaves).

use crate::keys::{self, Channel};
use crate::mirror::{self, Expect};
use crate::zconfig::{self, Role, ZenohArgs};
use ipc_types::services::Inbox;
use node::bus::Bus;
use node::signals;
use zenoh::Wait;

#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// The stack's iceoryx2 namespace.
    #[arg(long, default_value = ipc_types::services::DEFAULT_NAMESPACE)]
    pub namespace: String,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Services to mirror out, comma-separated: state, torque, fdi, gains, events (default:
    /// all of them; v3 has no events).
    #[arg(long, value_delimiter = ',', value_parser = Channel::parse)]
    pub services: Vec<Channel>,
    /// Wire contract of the stack: v2 (`supervisor run`, the paper's two joints) or v3
    /// (`supervisor robot run`: an n-joint arm; needs --joint-names and --rate).
    #[arg(long, value_enum, default_value_t = Contract::V2)]
    pub contract: Contract,
    /// v3: the arm's joint names, root to tip (their count is the n every sample must have;
    /// a peer gets them from the info key).
    #[arg(long, value_delimiter = ',', value_name = "A,B,..")]
    pub joint_names: Vec<String>,
    /// v3: the stack's tick rate, Hz (every state sample must have it).
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Pin the bridge (and the Zenoh threads it starts) to this core: the supervisor's, never
    /// the plant's.
    #[arg(long)]
    pub core: Option<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Contract {
    V2,
    V3,
}

/// What a v3 bridge mirrors: the arm it checks every sample against.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    pub names: Vec<String>,
    pub rate_hz: f64,
}

/// The services and, for v3, the arm, from the arguments; one line naming what is wrong.
pub fn plan(a: &ServeArgs) -> anyhow::Result<(Vec<Channel>, Option<Arm>)> {
    ipc_types::services::validate_namespace(&a.namespace).map_err(anyhow::Error::msg)?;
    if a.services.contains(&Channel::FdiIn) {
        anyhow::bail!(
            "fdi_in is the way in, not a service to mirror out: a remote fdi reaches the stack \
             through `bridge fdi-relay`, the fdi variant the supervisor swaps in"
        );
    }
    let arm = match a.contract {
        Contract::V2 => {
            if !a.joint_names.is_empty() || a.rate.is_some() {
                anyhow::bail!(
                    "--joint-names and --rate describe an n-joint arm: add --contract v3 (the \
                     v2 stack is the paper's two joints at 100 Hz)"
                );
            }
            None
        }
        Contract::V3 => {
            let n = a.joint_names.len();
            if !(1..=ipc_types::samples_v3::MAX_JOINTS).contains(&n) {
                anyhow::bail!("--contract v3 needs --joint-names with 1 to 8 names, got {n}");
            }
            if let Some(bad) = a.joint_names.iter().find(|j| j.trim().is_empty()) {
                anyhow::bail!("--joint-names: an empty joint name ('{bad}')");
            }
            let rate_hz = a
                .rate
                .filter(|r| r.is_finite() && *r > 0.0)
                .ok_or_else(|| anyhow::anyhow!("--contract v3 needs --rate HZ > 0"))?;
            if a.services.contains(&Channel::Events) {
                anyhow::bail!(
                    "--services events: the n-joint stack (v3) has no fault-command service; \
                     its channels are state, torque, fdi and gains"
                );
            }
            Some(Arm {
                names: a.joint_names.clone(),
                rate_hz,
            })
        }
    };
    let services = match (a.services.is_empty(), &arm) {
        (false, _) => a.services.clone(),
        (true, None) => Channel::OUT.to_vec(),
        (true, Some(_)) => Channel::OUT_V3.to_vec(),
    };
    Ok((services, arm))
}

/// The JSON the info key answers with: what a peer needs beside the documented layouts (the
/// contract, the joint names the samples do not carry, the rate, the payload sizes).
pub fn info_json(arm: &Arm, services: &[Channel]) -> String {
    use ipc_types::{FdiSampleV3, GainsSampleV3, StateSampleV3, TorqueSampleV3};
    let size = |c: Channel| match c {
        Channel::State => std::mem::size_of::<StateSampleV3>(),
        Channel::Torque => std::mem::size_of::<TorqueSampleV3>(),
        Channel::Fdi => std::mem::size_of::<FdiSampleV3>(),
        _ => std::mem::size_of::<GainsSampleV3>(),
    };
    let sizes: serde_json::Map<String, serde_json::Value> = services
        .iter()
        .map(|&c| (c.name().to_string(), size(c).into()))
        .collect();
    serde_json::json!({
        "contract": "v3",
        "layout_version": ipc_types::samples_v3::LAYOUT_VERSION_V3,
        "joints": arm.names,
        "rate_hz": arm.rate_hz,
        "sizes": sizes,
    })
    .to_string()
}

pub fn run(a: &ServeArgs) -> anyhow::Result<()> {
    let (services, arm) = plan(a)?;
    signals::install_termination_handler();
    let robot = zconfig::robot(&a.zenoh)?;
    // Before the session opens: the threads Zenoh starts inherit the affinity.
    for w in node::rt::apply(a.core, false, 0).warnings {
        eprintln!("bridge: warning: {w}");
    }
    let cpu0 = node::procstat::sample(std::process::id());
    let session = zconfig::open(&a.zenoh, Role::Listener)?;
    let bus = Bus::new(&a.namespace, "bridge")?;
    let key = |c| keys::key(&robot, &a.namespace, c);
    let mut outs = services
        .iter()
        .map(|&c| match &arm {
            None => mirror::out(&bus, &session, c, key(c)),
            Some(arm) => {
                let expect = Expect {
                    joints: arm.names.len(),
                    rate_hz: arm.rate_hz,
                };
                mirror::out_v3(&bus, &session, c, key(c), expect)
            }
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    // v3: the arm's description on a queryable, answered on Zenoh's threads.
    let _info = match &arm {
        None => None,
        Some(arm) => {
            let (k, body) = (
                keys::info_key(&robot, &a.namespace),
                info_json(arm, &services),
            );
            let reply_key = k.clone();
            Some(
                session
                    .declare_queryable(k.clone())
                    .callback(move |q| {
                        let _ = q.reply(reply_key.clone(), body.clone()).wait();
                    })
                    .wait()
                    .map_err(|e| anyhow::anyhow!("cannot declare the zenoh queryable {k}: {e}"))?,
            )
        }
    };
    let (listen, connect) = zconfig::endpoints(&a.zenoh, Role::Listener);
    eprintln!(
        "bridge: {} → {}/{robot}/{}/{{{}}} (listen {listen:?}, connect {connect:?})",
        a.namespace,
        keys::ROOT,
        a.namespace,
        services
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(",")
    );
    if let Some(arm) = &arm {
        eprintln!(
            "bridge: contract v3, {} joints ({}) at {} Hz, every sample validated; info on {}",
            arm.names.len(),
            arm.names.join(","),
            arm.rate_hz,
            keys::info_key(&robot, &a.namespace)
        );
    }
    // The supervisor's inbox: the plant rings it once torque k is in (state k and torque k are
    // both there) and every fdi rings it with its output.
    let counts = mirror::run_out(&bus, Inbox::Supervisor, &mut outs, &|| {
        signals::termination_requested()
    })?;
    eprintln!(
        "bridge: {} samples mirrored out, {} refused",
        counts.passed, counts.refused
    );
    // Its own cost, every thread (Zenoh's too), for docs/PERFORMANCE.md.
    if let (Some(a0), Some(a1)) = (cpu0, node::procstat::sample(std::process::id())) {
        eprintln!(
            "bridge: CPU {:.2} % of a core over {:.1} s",
            node::procstat::cpu_pct(&a0, &a1),
            a1.at.duration_since(a0.at).as_secs_f64()
        );
    }
    drop(_info);
    drop(outs);
    drop(bus);
    let _ = session.close().wait();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        serve: ServeArgs,
    }

    fn plan_of(args: &[&str]) -> anyhow::Result<(Vec<Channel>, Option<Arm>)> {
        let cli = Cli::try_parse_from(std::iter::once("serve").chain(args.iter().copied()))?;
        plan(&cli.serve)
    }

    #[test]
    fn v3_needs_the_arm_and_mirrors_four_services() {
        let (s, arm) =
            plan_of(&["--contract", "v3", "--joint-names=a,b,c", "--rate", "500"]).unwrap();
        assert_eq!(
            s,
            [
                Channel::State,
                Channel::Torque,
                Channel::Fdi,
                Channel::Gains
            ]
        );
        assert_eq!(
            arm.as_ref().map(|a| (a.names.len(), a.rate_hz)),
            Some((3, 500.0))
        );
        let (s, arm) = plan_of(&[]).unwrap();
        assert_eq!(s, Channel::OUT);
        assert!(arm.is_none());
        for (args, want) in [
            (
                &["--contract", "v3", "--rate", "1000"][..],
                "1 to 8 names, got 0",
            ),
            (
                &["--contract", "v3", "--joint-names=a"][..],
                "--rate HZ > 0",
            ),
            (
                &["--contract", "v3", "--joint-names=a", "--rate", "nan"][..],
                "--rate HZ > 0",
            ),
            (
                &[
                    "--contract",
                    "v3",
                    "--joint-names=a,b,c,d,e,f,g,h,i",
                    "--rate",
                    "1",
                ][..],
                "got 9",
            ),
            (
                &[
                    "--contract",
                    "v3",
                    "--joint-names=a",
                    "--rate",
                    "1",
                    "--services",
                    "events",
                ][..],
                "no fault-command service",
            ),
            (&["--rate", "1000"][..], "add --contract v3"),
            (&["--services", "fdi_in"][..], "the way in"),
        ] {
            let e = plan_of(args).unwrap_err().to_string();
            assert!(e.contains(want), "{args:?}: {e}");
        }
    }

    #[test]
    fn the_info_names_the_joints_rate_and_sizes() {
        let arm = Arm {
            names: vec!["j1".into(), "j2".into()],
            rate_hz: 1000.0,
        };
        let v: serde_json::Value =
            serde_json::from_str(&info_json(&arm, &Channel::OUT_V3)).unwrap();
        assert_eq!(v["contract"], "v3");
        assert_eq!(v["layout_version"], 3);
        assert_eq!(v["joints"], serde_json::json!(["j1", "j2"]));
        assert_eq!(v["rate_hz"], 1000.0);
        assert_eq!(v["sizes"]["state"], 424);
        assert_eq!(v["sizes"]["torque"], 192);
        assert_eq!(v["sizes"]["fdi"], 272);
        assert_eq!(v["sizes"]["gains"], 312);
    }
}
