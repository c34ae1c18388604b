//! `supervisor robot run --live ADDR`: the live view (crate `live`, `--contract v3`) of an
//! n-joint run, as `supervisor run --live` starts it for the two-joint stack: never real-time,
//! on the supervisor's core, reaped with the run.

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
    let exe = spawn::stack_binary("live")?;
    let mut live = ChildProc::spawn("live", &exe, &a, &logs.join("live.log"))?;
    let t0 = Instant::now();
    while subscribed()? <= consumers {
        if let Some(st) = live.poll_exit() {
            anyhow::bail!(
                "the live view exited ({}); its log ends:\n{}",
                spawn::describe(&st),
                live.log_tail(8)
            );
        }
        if t0.elapsed() > JOIN {
            live.terminate(Duration::from_secs(2));
            anyhow::bail!(
                "the live view did not subscribe within {} s",
                JOIN.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(live)
}
