//! Spawning, stopping and reaping the bench's children: a `node::spawn::ChildProc` (log file,
//! tied to the bench's life) that is also killed and reaped when dropped.

use crate::children::UDS_FD;
use anyhow::{bail, Result};
use node::spawn::ChildProc;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::ExitStatus;
use std::time::{Duration, Instant};

/// Descriptors a child can be handed (the pinger of 16 viewers and its ponger: 17).
const MAX_FDS: usize = 32;
/// Where the handed descriptors are parked in the child before they are moved to 3, 4, …
const HIGH_FD: i32 = 200;

/// A child that is killed and reaped whatever happens to the bench.
pub(crate) struct Kid {
    proc: ChildProc,
}

impl Kid {
    /// Spawns `program args` with stdout and stderr into a fresh `log`. The child gets SIGTERM
    /// when the bench dies; `fd`, if given, becomes its descriptor 3; `timer_slack` sets its slack
    /// to 1 ns (inherited by exec: how cyclictest gets the stack's slack).
    pub(crate) fn spawn(
        name: &str,
        program: &Path,
        args: &[String],
        log: &Path,
        fd: Option<i32>,
        timer_slack: bool,
    ) -> Result<Self> {
        Self::spawn_fds(name, program, args, log, fd.as_slice(), timer_slack)
    }

    /// [`Kid::spawn`] with several descriptors: `fds[i]` becomes descriptor `3 + i`.
    pub(crate) fn spawn_fds(
        name: &str,
        program: &Path,
        args: &[String],
        log: &Path,
        fds: &[i32],
        timer_slack: bool,
    ) -> Result<Self> {
        if fds.len() > MAX_FDS {
            bail!("{name}: at most {MAX_FDS} descriptors can be handed to a child");
        }
        let mut given = [-1i32; MAX_FDS];
        given[..fds.len()].copy_from_slice(fds);
        let n = fds.len();
        // ChildProc appends (a restarted stack process continues its log); a bench child's log
        // is one run's.
        let _ = std::fs::remove_file(log);
        let configure = |cmd: &mut std::process::Command| {
            // SAFETY: only async-signal-safe calls (prctl, fcntl, dup2) run between fork and exec.
            unsafe {
                cmd.pre_exec(move || {
                    if timer_slack {
                        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
                    }
                    // First out of the way of the targets (a source may be another's target),
                    // then into place; dup2 clears close-on-exec on the copies.
                    let mut high = given;
                    for h in high.iter_mut().take(n) {
                        *h = libc::fcntl(*h, libc::F_DUPFD_CLOEXEC, HIGH_FD);
                        if *h < 0 {
                            return Err(std::io::Error::last_os_error());
                        }
                    }
                    for (i, &h) in high.iter().take(n).enumerate() {
                        if libc::dup2(h, UDS_FD + i as i32) < 0 {
                            return Err(std::io::Error::last_os_error());
                        }
                    }
                    Ok(())
                });
            }
        };
        // A child's *default* slack is its parent's current slack at fork, and cyclictest
        // resets its current slack to that default: so lower ours around the fork.
        // SAFETY: prctl on the calling thread with integer arguments only.
        let old_slack =
            timer_slack.then(|| unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) });
        if timer_slack {
            // SAFETY: as above.
            unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
        }
        let spawned = ChildProc::spawn_with(name, program, args, log, configure);
        if let Some(old) = old_slack.filter(|&s| s > 0) {
            // SAFETY: as above.
            unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, old as libc::c_ulong, 0, 0, 0) };
        }
        Ok(Self { proc: spawned? })
    }

    pub(crate) fn log(&self) -> &Path {
        &self.proc.log
    }

    pub(crate) fn log_tail(&self, lines: usize) -> String {
        self.proc.log_tail(lines)
    }

    /// Sends `sig` unless the child has been reaped.
    pub(crate) fn signal(&self, sig: i32) {
        self.proc.signal(sig);
    }

    /// Kills and reaps the child if it has not been reaped yet.
    fn kill(&mut self) {
        if self.proc.exit.is_none() {
            self.proc.signal(libc::SIGKILL);
            self.proc.exit = self.proc.child.wait().ok();
        }
    }

    /// Waits for the exit (polling every 100 ms: the bench itself is not measured); kills the
    /// child after `timeout`.
    fn wait(&mut self, timeout: Duration) -> Result<ExitStatus> {
        let start = Instant::now();
        loop {
            if let Some(s) = self.proc.poll_exit() {
                return Ok(s);
            }
            if start.elapsed() > timeout {
                self.kill();
                bail!(
                    "{} did not finish within {:.0} s and was killed; its log {} ends with:\n{}",
                    self.proc.name,
                    timeout.as_secs_f64(),
                    self.proc.log.display(),
                    self.log_tail(8)
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Waits for a clean exit, or fails with the end of the child's log.
    pub(crate) fn wait_ok(&mut self, timeout: Duration) -> Result<()> {
        let s = self.wait(timeout)?;
        if !s.success() {
            bail!(
                "{} failed ({s}); its log {} ends with:\n{}",
                self.proc.name,
                self.proc.log.display(),
                self.log_tail(12)
            );
        }
        Ok(())
    }

    /// SIGTERM, then SIGKILL after `grace`; always reaps.
    pub(crate) fn stop(&mut self, grace: Duration) {
        self.proc.terminate(grace);
        self.kill();
    }
}

impl Drop for Kid {
    fn drop(&mut self) {
        self.kill();
    }
}
