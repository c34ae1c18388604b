//! Start-up waits (never inside a tick): a process polls until the peers it needs are connected.

use crate::signals;
use std::time::{Duration, Instant};

/// How often a start-up wait looks again.
pub const POLL: Duration = Duration::from_millis(5);

/// How a start-up wait ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Waited {
    Ready,
    /// SIGTERM or SIGINT arrived first.
    Interrupted,
    TimedOut,
}

/// Calls `ready` every [`POLL`] until it returns true, a termination signal arrives, or
/// `timeout` passes; an error from `ready` ends the wait at once. The caller decides what an
/// interruption or a timeout means (its own message, or going on).
pub fn poll_until<E>(
    timeout: Duration,
    mut ready: impl FnMut() -> Result<bool, E>,
) -> Result<Waited, E> {
    let start = Instant::now();
    loop {
        if ready()? {
            return Ok(Waited::Ready);
        }
        if signals::termination_requested() {
            return Ok(Waited::Interrupted);
        }
        if start.elapsed() > timeout {
            return Ok(Waited::TimedOut);
        }
        std::thread::sleep(POLL);
    }
}

/// Start-up only: waits until `n` subscribers of `topic` are connected (the peers a publisher
/// must not start without: a sample sent before them is lost to them). `also` is asked on
/// every poll too, e.g. whether a child that should subscribe has died; its error ends the wait.
/// A termination signal ends it quietly.
pub fn wait_for_subscribers<T: crate::bus::Sample>(
    bus: &crate::bus::Bus,
    topic: ipc_types::services::Topic,
    n: usize,
    timeout: Duration,
    mut also: impl FnMut() -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    if n == 0 {
        return Ok(());
    }
    let mut have = 0;
    let waited = poll_until(timeout, || {
        also()?;
        have = bus.subscriber_count::<T>(topic)?;
        Ok::<_, anyhow::Error>(have >= n)
    })?;
    if waited == Waited::TimedOut {
        anyhow::bail!(
            "only {have} of {n} {} subscribers appeared within {} s",
            topic.suffix(),
            timeout.as_secs()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_on_ready_or_error_and_times_out_otherwise() {
        let mut n = 0;
        let r: Result<_, ()> = poll_until(Duration::from_secs(60), || {
            n += 1;
            Ok(n == 3)
        });
        assert_eq!((r, n), (Ok(Waited::Ready), 3));
        let r = poll_until(Duration::from_secs(60), || Err::<bool, _>("gone"));
        assert_eq!(r, Err("gone"));
        let r: Result<_, ()> = poll_until(Duration::ZERO, || Ok(false));
        assert_eq!(r, Ok(Waited::TimedOut));
    }
}
