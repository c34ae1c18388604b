//! `supervisor robot run --live ADDR` and `--bridge`: the live view (crate `live`,
//! `--contract v3`) and the Zenoh bridge (`bridge serve --contract v3`) of an n-joint run, as
//! `supervisor run --live` and `--bridge` start them for the two-joint stack: never real-time,
//! on the supervisor's core, subscribed before the plant starts, reaped with the run.

use ipc_types::services::Topic;
use ipc_types::StateSampleV3;
use node::bus::Bus;
use node::spawn::{self, ChildProc};
use std::path::Path;
use std::time::{Duration, Instant};

/// How long the consumers, then the view, may take to open their ports: as long as the plant
/// waits for its subscribers, since a third party's fdi (a Python process importing its
/// dynamics library) may take seconds.
const JOIN: Duration = Duration::from_secs(30);

/// Waits until the `consumers` the plant waits for are subscribed to the state, then spawns the
/// view and waits until it is subscribed too, so that the plant (told to wait for these
/// consumers only) starts with it: the view never stands in for a consumer, and it sees tick 0.
/// A view that cannot start (its port taken) fails the run here, by its log.
pub(crate) fn spawn<'a>(
    bus: &Bus,
    consumers: usize,
    addr: &str,
    names: impl Iterator<Item = &'a str>,
    rate_hz: f64,
    core: Option<usize>,
    logs: &Path,
) -> anyhow::Result<ChildProc> {
    let mut a = vec![
        "--contract".to_string(),
        "v3".into(),
        "--namespace".into(),
        bus.namespace.clone(),
        "--addr".into(),
        addr.to_string(),
        format!("--joint-names={}", names.collect::<Vec<_>>().join(",")),
        "--rate".into(),
        format!("{rate_hz:?}"),
    ];
    if let Some(c) = core {
        a.extend(["--core".into(), c.to_string()]);
    }
    spawn_passive(bus, consumers, "live", "live", "the live view", &a, logs)
}

/// `bridge serve --contract v3` on the run's namespace, the arm's joint names and rate, with
/// the user's `extra` arguments (`--bridge-arg`) last; started as the view is (see [`spawn`]).
/// A bridge that cannot start (its Zenoh port taken) fails the run before the plant starts.
pub(crate) fn spawn_bridge<'a>(
    bus: &Bus,
    consumers: usize,
    names: impl Iterator<Item = &'a str>,
    rate_hz: f64,
    core: Option<usize>,
    extra: &[String],
    logs: &Path,
) -> anyhow::Result<ChildProc> {
    let mut a = bridge_args(&bus.namespace, names, rate_hz, core);
    a.extend(extra.iter().cloned());
    spawn_passive(bus, consumers, "bridge", "bridge", "the bridge", &a, logs)
}

/// The bridge's command line before the user's own arguments.
pub(crate) fn bridge_args<'a>(
    namespace: &str,
    names: impl Iterator<Item = &'a str>,
    rate_hz: f64,
    core: Option<usize>,
) -> Vec<String> {
    let mut a = vec![
        "serve".to_string(),
        "--contract".into(),
        "v3".into(),
        "--namespace".into(),
        namespace.to_string(),
        format!("--joint-names={}", names.collect::<Vec<_>>().join(",")),
        "--rate".into(),
        format!("{rate_hz:?}"),
    ];
    if let Some(c) = core {
        a.extend(["--core".into(), c.to_string()]);
    }
    a
}

/// A passive subscriber of the run (`binary`, logged to `LOGS/NAME.log`): spawned once the
/// `consumers` are subscribed to the state, returned once it is subscribed too.
fn spawn_passive(
    bus: &Bus,
    consumers: usize,
    binary: &str,
    name: &str,
    what: &str,
    args: &[String],
    logs: &Path,
) -> anyhow::Result<ChildProc> {
    let subscribed = || bus.subscriber_count::<StateSampleV3>(Topic::State);
    let t0 = Instant::now();
    while subscribed()? < consumers {
        if t0.elapsed() > JOIN {
            anyhow::bail!(
                "only {} of {consumers} state consumers within {} s (their logs: {})",
                subscribed()?,
                JOIN.as_secs(),
                logs.display()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let exe = spawn::stack_binary(binary)?;
    let mut child = ChildProc::spawn(name, &exe, args, &logs.join(format!("{name}.log")))?;
    let t0 = Instant::now();
    while subscribed()? <= consumers {
        if let Some(st) = child.poll_exit() {
            anyhow::bail!(
                "{what} exited ({}); its log ends:\n{}",
                spawn::describe(&st),
                child.log_tail(8)
            );
        }
        if t0.elapsed() > JOIN {
            child.terminate(Duration::from_secs(2));
            anyhow::bail!("{what} did not subscribe within {} s", JOIN.as_secs());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(child)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_bridge_gets_the_contract_the_arm_and_the_supervisors_core() {
        let a = super::bridge_args("ns1", ["j1", "j2"].into_iter(), 1000.0, Some(0));
        assert_eq!(
            a,
            [
                "serve",
                "--contract",
                "v3",
                "--namespace",
                "ns1",
                "--joint-names=j1,j2",
                "--rate",
                "1000.0",
                "--core",
                "0"
            ]
        );
    }
}
