//! The measuring children: this binary re-executed with a hidden subcommand (`bench ping`,
//! `pong`, `sink`, `uds-ping`, `uds-pong`, `floor`). Their hot loops do not allocate and never
//! busy-wait.

use crate::cli::ChildArgs;
use crate::meter::{Meter, RtInfo};
use crate::BUDGET_NS;
use anyhow::{bail, Context, Result};
use ipc_types::services::{Inbox, Topic};
use ipc_types::{Header, StateSample, TorqueSample, TICK_NS};
use node::bus::{self, Bus};
use node::signals;
use node::startup::{self, Waited};
use node::time::{monotonic_ns, sleep_until_ns};
use std::fs::File;
use std::time::Duration;

/// The socket of a Unix-socket child is always this descriptor.
pub(crate) const UDS_FD: i32 = 3;

pub(crate) fn child_setup(a: &ChildArgs) -> RtInfo {
    signals::install_termination_handler();
    signals::die_with_parent();
    let o = node::rt::apply(a.core, a.rt, a.rt_priority);
    for w in &o.warnings {
        eprintln!("bench: warning: {w}");
    }
    RtInfo {
        pinned_core: o.pinned_core,
        fifo_priority: o.fifo_priority,
        locked_memory: o.locked_memory,
        warnings: o.warnings,
    }
}

pub(crate) fn write_result<R: serde::Serialize>(a: &ChildArgs, r: &R) -> Result<()> {
    let text = serde_json::to_string_pretty(r)?;
    match &a.result {
        Some(p) => std::fs::write(p, text).with_context(|| format!("cannot write {}", p.display())),
        None => {
            println!("{text}");
            Ok(())
        }
    }
}

/// Sleeps to tick k's absolute deadline `t0 + k · period` and returns (deadline, wake), or None
/// once SIGTERM arrived (before the sleep, or during it: that wake-up is no measurement).
pub(crate) fn sleep_to_tick(t0: u64, period: u64, k: u64) -> Option<(u64, u64)> {
    if signals::termination_requested() {
        return None;
    }
    let deadline = t0 + k * period;
    sleep_until_ns(deadline);
    let wake = monotonic_ns();
    (!signals::termination_requested()).then_some((deadline, wake))
}
/// Start-up only: waits until the ponger has subscribed to state and published torque.
fn wait_for_pong(bus: &Bus, state_subscribers: usize) -> Result<()> {
    let (mut subs, mut pubs) = (0, 0);
    let waited = startup::poll_until(Duration::from_secs(20), || {
        subs = bus.subscriber_count::<StateSample>(Topic::State)?;
        pubs = bus.publisher_count::<TorqueSample>(Topic::Torque)?;
        Ok::<_, anyhow::Error>(subs >= state_subscribers && pubs >= 1)
    })?;
    match waited {
        Waited::Ready => Ok(()),
        Waited::Interrupted => bail!("terminated during start-up"),
        Waited::TimedOut => {
            bail!("the ponger did not connect within 20 s ({subs} subscribers, {pubs} publishers)")
        }
    }
}

/// The plant's half of the bare iceoryx2 ping-pong: the plant's tick without the simulation.
pub(crate) fn ping(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let bus = Bus::with_wake(&a.namespace, "ping", a.wake)?;
    let inbox = bus.listener(Inbox::Plant)?;
    let torque_sub = bus.subscriber::<TorqueSample>(Topic::Torque)?;
    let state_pub = bus.publisher::<StateSample>(Topic::State)?;
    let wake_pong = bus.waker(&[Inbox::Controller])?;
    let fanout = a.fanout.as_str();
    // The fdi's and the supervisor's inboxes, notified as the plant does (or after the answer).
    // viewers: passive viewers on the supervisor's inbox, woken after the answer as the plant
    // wakes the supervisor (docs/ARCHITECTURE.md, rule 3).
    let extra = match fanout {
        "none" => bus.waker(&[])?,
        "viewers" => bus.waker(&[Inbox::Supervisor])?,
        _ => bus.waker(&[Inbox::Fdi, Inbox::Supervisor])?,
    };
    // interleaved: tick k runs fan-out mode k % 3 (0 bare, 1 stack, 2 deferred), so that the
    // three compare under the same load.
    let interleaved = fanout == "interleaved";
    let fixed_mode = match fanout {
        "stack" => 1,
        "deferred" | "viewers" => 2,
        _ => 0,
    };
    wait_for_pong(&bus, 1 + a.sinks)?;

    let mut meters = [Meter::new(), Meter::new(), Meter::new()];
    let total = a.warmup + a.ticks;
    let t0 = monotonic_ns() + 2 * TICK_NS;
    for k in 0..total {
        let Some((deadline, wake)) = sleep_to_tick(t0, TICK_NS, k) else {
            break;
        };
        let s = StateSample {
            header: Header::new(k, 0),
            deadline_ns: deadline,
            wake_ns: wake,
            ..Default::default()
        };
        let mode = if interleaved {
            (k % 3) as usize
        } else {
            fixed_mode
        };
        let stamp = bus::publish(&state_pub, s).map_err(anyhow::Error::msg)?;
        wake_pong.wake();
        if mode == 1 {
            extra.wake();
        }
        let budget_end = deadline + BUDGET_NS;
        let mut answer: Option<(u64, u64)> = None; // (rtt, pong's publish stamp)
        loop {
            while let Ok(Some(t)) = torque_sub.receive() {
                if t.header.tick == k && answer.is_none() {
                    answer = Some((monotonic_ns().saturating_sub(stamp), t.header.stamp_ns));
                }
            }
            if answer.is_some() {
                break;
            }
            let now = monotonic_ns();
            if now >= budget_end || signals::termination_requested() {
                break;
            }
            let _ = bus::wait(&inbox, Duration::from_nanos(budget_end - now));
        }
        bus::drain(&inbox);
        if mode == 2 {
            extra.wake();
        }
        if k < a.warmup {
            continue;
        }
        let m = &mut meters[mode];
        m.tick(k, deadline, wake);
        match answer {
            Some((rtt, pong_stamp)) => {
                m.round_trip(k, rtt, pong_stamp.saturating_sub(stamp), stamp + rtt)
            }
            None => m.miss(k, monotonic_ns()),
        }
    }
    if interleaved {
        let mut r = meters[0].result(true, rt.clone());
        for (name, m) in ["bare", "stack_fanout", "deferred_fanout"]
            .iter()
            .zip(&meters)
        {
            r.modes.insert(name.to_string(), m.result(true, rt.clone()));
        }
        write_result(a, &r)
    } else {
        write_result(a, &meters[fixed_mode].result(true, rt))
    }
}

/// The controller's half: wakes on its inbox, answers the newest state with torque k.
pub(crate) fn pong(a: &ChildArgs) -> Result<()> {
    let _rt = child_setup(a);
    let bus = Bus::with_wake(&a.namespace, "pong", a.wake)?;
    // Listener and subscriber before the publisher: the pinger starts once it sees the publisher.
    let inbox = bus.listener(Inbox::Controller)?;
    let state_sub = bus.subscriber::<StateSample>(Topic::State)?;
    let wake_ping = bus.waker(&[Inbox::Plant])?;
    // As the controller: wake the plant, then the supervisor, before waiting again.
    let interleaved = a.fanout == "interleaved";
    let wake_sup = if a.fanout == "stack" || interleaved {
        Some(bus.waker(&[Inbox::Supervisor])?)
    } else {
        None
    };
    let torque_pub = bus.publisher::<TorqueSample>(Topic::Torque)?;
    while !signals::termination_requested() {
        let _ = bus::wait(&inbox, Duration::from_millis(200));
        let mut newest: Option<StateSample> = None;
        while let Ok(Some(s)) = state_sub.receive() {
            newest = Some(*s);
        }
        let Some(s) = newest else { continue };
        let t = TorqueSample {
            header: Header::new(s.header.tick, 0),
            state_stamp_ns: s.header.stamp_ns,
            ..Default::default()
        };
        bus::publish(&torque_pub, t).map_err(anyhow::Error::msg)?;
        wake_ping.wake();
        if let Some(n) = &wake_sup {
            if !interleaved || s.header.tick % 3 == 1 {
                n.wake();
            }
        }
    }
    Ok(())
}

/// Stands in for the fdi or the supervisor: wakes on its inbox and drains what it subscribes to.
pub(crate) fn sink(a: &ChildArgs) -> Result<()> {
    let _rt = child_setup(a);
    let (inbox_id, name) = match a.inbox.as_str() {
        "fdi" => (Inbox::Fdi, "sink-fdi"),
        _ => (Inbox::Supervisor, "sink-supervisor"),
    };
    let bus = Bus::with_wake(&a.namespace, name, a.wake)?;
    let inbox = bus.listener(inbox_id)?;
    let torque_sub = if inbox_id == Inbox::Supervisor {
        Some(bus.subscriber::<TorqueSample>(Topic::Torque)?)
    } else {
        None
    };
    let state_sub = bus.subscriber::<StateSample>(Topic::State)?;
    let mut seen = 0u64;
    while !signals::termination_requested() {
        let _ = bus::wait(&inbox, Duration::from_millis(200));
        while let Ok(Some(s)) = state_sub.receive() {
            seen = seen.max(s.header.tick);
        }
        if let Some(t) = &torque_sub {
            while let Ok(Some(x)) = t.receive() {
                seen = seen.max(x.header.tick);
            }
        }
    }
    eprintln!("{name}: newest tick seen {seen}");
    Ok(())
}

pub(crate) fn as_bytes<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: T is one of the stack's #[repr(C)] samples: plain 8-byte fields, no padding.
    unsafe { std::slice::from_raw_parts(v as *const T as *const u8, std::mem::size_of::<T>()) }
}

/// Receives one datagram into `v`; returns the byte count or the errno.
pub(crate) fn recv_into<T: Copy>(fd: i32, v: &mut T) -> std::result::Result<usize, i32> {
    // SAFETY: writes at most size_of::<T>() bytes into `v`, whose every bit pattern is valid (u64
    // and f64 fields only).
    let n = unsafe {
        libc::recv(
            fd,
            v as *mut T as *mut libc::c_void,
            std::mem::size_of::<T>(),
            0,
        )
    };
    if n < 0 {
        Err(std::io::Error::last_os_error().raw_os_error().unwrap_or(0))
    } else {
        Ok(n as usize)
    }
}

fn send_from<T: Copy>(fd: i32, v: &T) -> std::result::Result<(), i32> {
    send_flags(fd, v, 0)
}

fn send_flags<T: Copy>(fd: i32, v: &T, flags: i32) -> std::result::Result<(), i32> {
    let b = as_bytes(v);
    // SAFETY: sends the bytes of a valid value on our own socket.
    let n = unsafe { libc::send(fd, b.as_ptr() as *const libc::c_void, b.len(), flags) };
    if n == b.len() as isize {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().raw_os_error().unwrap_or(0))
    }
}

pub(crate) fn uds_ping(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let fd = UDS_FD;
    // The budget as a receive timeout: the pinger blocks in recv like the ponger.
    let tv = libc::timeval {
        tv_sec: 0,
        tv_usec: (BUDGET_NS / 1000) as libc::suseconds_t,
    };
    // SAFETY: setsockopt with a valid timeval on our socket.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_RCVTIMEO,
            &tv as *const libc::timeval as *const libc::c_void,
            std::mem::size_of::<libc::timeval>() as libc::socklen_t,
        )
    };
    if rc != 0 {
        bail!(
            "fd {fd} is not the socket pair ({})",
            std::io::Error::last_os_error()
        );
    }
    let mut m = Meter::new();
    let mut answer = TorqueSample::default();
    let total = a.warmup + a.ticks;
    let t0 = monotonic_ns() + 2 * TICK_NS;
    for k in 0..total {
        let Some((deadline, wake)) = sleep_to_tick(t0, TICK_NS, k) else {
            break;
        };
        let mut s = StateSample {
            header: Header::new(k, 0),
            deadline_ns: deadline,
            wake_ns: wake,
            ..Default::default()
        };
        let stamp = monotonic_ns();
        s.header.stamp_ns = stamp;
        if let Err(e) = send_from(fd, &s) {
            bail!("send failed: {}", std::io::Error::from_raw_os_error(e));
        }
        let mut got: Option<(u64, u64)> = None;
        loop {
            match recv_into(fd, &mut answer) {
                Ok(0) => bail!("the ponger closed the socket"),
                Ok(_) if answer.header.tick == k => {
                    got = Some((monotonic_ns().saturating_sub(stamp), answer.header.stamp_ns));
                    break;
                }
                Ok(_) => continue, // a late answer to an earlier tick
                Err(libc::EINTR) if !signals::termination_requested() => continue,
                Err(_) => break, // EAGAIN: budget over (or terminated)
            }
        }
        // Viewers after the answer, as the iceoryx2 pinger wakes its viewers; a viewer whose
        // socket is full loses this sample rather than stalling the tick.
        for v in 0..a.viewers {
            let _ = send_flags(UDS_FD + 1 + v as i32, &s, libc::MSG_DONTWAIT);
        }
        if k < a.warmup {
            continue;
        }
        m.tick(k, deadline, wake);
        match got {
            Some((rtt, pong_stamp)) => {
                m.round_trip(k, rtt, pong_stamp.saturating_sub(stamp), stamp + rtt)
            }
            None => m.miss(k, monotonic_ns()),
        }
    }
    write_result(a, &m.result(true, rt))
}

pub(crate) fn uds_pong(a: &ChildArgs) -> Result<()> {
    let _rt = child_setup(a);
    let fd = UDS_FD;
    let mut s = StateSample::default();
    loop {
        match recv_into(fd, &mut s) {
            Ok(0) => return Ok(()), // the pinger is done
            Ok(_) => {}
            Err(libc::EINTR) => {
                if signals::termination_requested() {
                    return Ok(());
                }
                continue;
            }
            Err(e) => bail!("recv failed: {}", std::io::Error::from_raw_os_error(e)),
        }
        let t = TorqueSample {
            header: Header {
                stamp_ns: monotonic_ns(),
                ..Header::new(s.header.tick, 0)
            },
            state_stamp_ns: s.header.stamp_ns,
            ..Default::default()
        };
        if let Err(e) = send_from(fd, &t) {
            if e == libc::EPIPE || e == libc::ECONNRESET {
                return Ok(());
            }
            bail!("send failed: {}", std::io::Error::from_raw_os_error(e));
        }
    }
}

/// The thread's run-queue wait so far: the 2nd field of /proc/thread-self/schedstat (ns the
/// thread was runnable but another guest task had its core). Read with `pread` into a stack
/// buffer: no allocation.
struct RunQueue {
    file: File,
    last: Option<u64>,
}

impl RunQueue {
    fn open() -> Option<Self> {
        let mut r = Self {
            file: File::open("/proc/thread-self/schedstat").ok()?,
            last: None,
        };
        r.last = Some(r.read()?);
        Some(r)
    }

    fn read(&self) -> Option<u64> {
        use std::os::unix::fs::FileExt;
        let mut buf = [0u8; 96];
        let n = self.file.read_at(&mut buf, 0).ok()?;
        let text = std::str::from_utf8(&buf[..n]).ok()?;
        text.split_ascii_whitespace().nth(1)?.parse().ok()
    }

    /// The wait since the previous call (mostly: before the wake-up that just ran).
    #[inline]
    fn wait_since_last(&mut self) -> Option<u64> {
        let now = self.read()?;
        let d = self.last.map(|l| now.saturating_sub(l));
        self.last = Some(now);
        d
    }
}

/// The built-in timer floor: absolute deadlines every `--period-us` (10 ms), timer slack 1 ns,
/// wake − deadline. As the host witness it runs until SIGTERM and then writes its result.
pub(crate) fn floor(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let period = a.period_us.max(1) * 1000;
    let mut m = Meter::with(a.outlier_cap, a.outlier_us * 1000);
    let mut runq = if a.runq { RunQueue::open() } else { None };
    if a.runq && runq.is_none() {
        eprintln!("bench: warning: /proc/thread-self/schedstat is unreadable; no run-queue waits");
    }
    let total = a.warmup + a.ticks;
    let cpu0 = node::rt::process_cpu_ns();
    let t0 = monotonic_ns() + 2 * TICK_NS;
    for k in 0..total {
        let Some((deadline, wake)) = sleep_to_tick(t0, period, k) else {
            break;
        };
        let q = runq.as_mut().and_then(RunQueue::wait_since_last);
        if k >= a.warmup {
            m.tick_runq(k, deadline, wake, q);
        }
    }
    let mut r = m.result(false, rt);
    r.cpu_ns = Some(node::rt::process_cpu_ns().saturating_sub(cpu0));
    write_result(a, &r)
}
