//! The scale measurements' children: passive viewers (iceoryx2 and Unix socket), the payload
//! senders and receivers, and the memcpy loop. Like the other children their loops allocate
//! nothing (buffers sized before the first tick) and block in waits and sleeps, never spin.

use super::stats::{checksum, fill, fill_uninit, HDR_WORDS};
use crate::children::{child_setup, recv_into, sleep_to_tick, write_result, UDS_FD};
use crate::cli::ChildArgs;
use crate::meter::RtInfo;
use anyhow::{bail, Context, Result};
use iceoryx2::prelude::*;
use ipc_types::services::{Inbox, Topic};
use ipc_types::{StateSample, TICK_NS};
use node::bus::{self, Bus};
use node::signals;
use node::startup::{self, Waited};
use node::time::monotonic_ns;
use report::metrics::{Hist, Percentiles};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// A viewer's record: per tick, state publish → this viewer's receipt (ns; 0 = never got it).
#[derive(Debug, Default, Serialize, Deserialize)]
pub(crate) struct ViewerResult {
    pub(crate) delays_ns: Vec<u64>,
}

fn record(delays: &mut [u64], tick: u64, stamp: u64) {
    if let Some(d) = delays.get_mut(tick as usize) {
        if *d == 0 {
            *d = monotonic_ns().saturating_sub(stamp).max(1);
        }
    }
}

/// A passive viewer as the live view is one: a state subscriber woken on the supervisor's
/// inbox. Runs until SIGTERM, then writes its record.
pub(crate) fn viewer(a: &ChildArgs) -> Result<()> {
    let _rt = child_setup(a);
    let bus = Bus::new(&a.namespace, &format!("viewer-{}", a.index))?;
    let inbox = bus.listener(Inbox::Supervisor)?;
    let state = bus.subscriber::<StateSample>(Topic::State)?;
    let mut delays = vec![0u64; (a.warmup + a.ticks) as usize];
    while !signals::termination_requested() {
        let _ = bus::wait(&inbox, Duration::from_millis(200));
        while let Ok(Some(s)) = state.receive() {
            record(&mut delays, s.header.tick, s.header.stamp_ns);
        }
    }
    write_result(a, &ViewerResult { delays_ns: delays })
}

/// The same viewer behind a Unix socket (descriptor 3): blocks in `recv` until the pinger's EOF.
pub(crate) fn uds_viewer(a: &ChildArgs) -> Result<()> {
    let _rt = child_setup(a);
    let mut delays = vec![0u64; (a.warmup + a.ticks) as usize];
    let mut s = StateSample::default();
    loop {
        match recv_into(UDS_FD, &mut s) {
            Ok(0) => break,
            Ok(_) => record(&mut delays, s.header.tick, s.header.stamp_ns),
            Err(libc::EINTR) if !signals::termination_requested() => continue,
            Err(libc::EINTR) => break,
            Err(e) => bail!("recv failed: {}", std::io::Error::from_raw_os_error(e)),
        }
    }
    write_result(a, &ViewerResult { delays_ns: delays })
}

/// What a payload sender hands back.
#[derive(Debug, Default, Serialize, Deserialize)]
pub(crate) struct SendResult {
    /// Start of the write → the send call (the sender's pass over every byte).
    pub(crate) write_us: Percentiles,
    pub(crate) sent: u64,
    /// The process's CPU time over the recorded ticks (ns).
    pub(crate) cpu_ns: u64,
    pub(crate) rt: RtInfo,
}

/// The sender's meters: the write time of each recorded tick, and its CPU from the first one.
struct SendMeter {
    write: Hist,
    sent: u64,
    cpu0: Option<u64>,
    warmup: u64,
}

impl SendMeter {
    fn new(warmup: u64) -> Self {
        Self {
            write: Hist::default(),
            sent: 0,
            cpu0: None,
            warmup,
        }
    }

    /// At the top of tick `k`: the CPU count starts with the first recorded tick.
    fn tick(&mut self, k: u64) {
        if k == self.warmup {
            self.cpu0 = Some(node::rt::process_cpu_ns());
        }
    }

    /// After tick `k`'s send: its write took `t0` → `t1`.
    fn record(&mut self, k: u64, t0: u64, t1: u64) {
        if k >= self.warmup {
            self.write.record_ns(t1 - t0);
            self.sent += 1;
        }
    }

    fn finish(&self, a: &ChildArgs, rt: RtInfo) -> Result<()> {
        write_result(
            a,
            &SendResult {
                write_us: self.write.percentiles(),
                sent: self.sent,
                cpu_ns: self
                    .cpu0
                    .map_or(0, |c| node::rt::process_cpu_ns().saturating_sub(c)),
                rt,
            },
        )
    }
}

/// What a payload receiver hands back.
#[derive(Debug, Default, Serialize, Deserialize)]
pub(crate) struct RecvResult {
    /// The send call → the whole payload in the receiver's hands (the transport).
    pub(crate) one_way_us: Percentiles,
    /// The start of the sender's write → the receiver's checksum done (write, send, read).
    pub(crate) end_to_end_us: Percentiles,
    /// The receiver's pass over every byte.
    pub(crate) read_us: Percentiles,
    pub(crate) received: u64,
    /// Samples whose checksum or length did not match: must be 0.
    pub(crate) corrupt: u64,
    pub(crate) cpu_ns: u64,
    pub(crate) rt: RtInfo,
}

/// The receiver's meters, allocated before the first sample.
struct RecvMeter {
    one_way: Hist,
    e2e: Hist,
    read: Hist,
    received: u64,
    corrupt: u64,
    cpu0: Option<u64>,
    warmup: u64,
}

impl RecvMeter {
    fn new(warmup: u64) -> Self {
        Self {
            one_way: Hist::default(),
            e2e: Hist::default(),
            read: Hist::default(),
            received: 0,
            corrupt: 0,
            cpu0: None,
            warmup,
        }
    }

    /// One sample: `words` is the whole payload (header first), `t2` when it was in hand.
    #[inline]
    fn sample(&mut self, words: &[u64], t2: u64) {
        let sum = checksum(&words[HDR_WORDS.min(words.len())..]);
        let t3 = monotonic_ns();
        if words.len() < HDR_WORDS {
            self.corrupt += 1;
            return;
        }
        let (tick, t0, t1, want, len) = (words[0], words[1], words[2], words[3], words[4]);
        if tick < self.warmup {
            return;
        }
        if self.cpu0.is_none() {
            self.cpu0 = Some(node::rt::process_cpu_ns());
        }
        if sum != want || len as usize != words.len() {
            self.corrupt += 1;
            return;
        }
        self.received += 1;
        self.one_way.record_ns(t2.saturating_sub(t1));
        self.e2e.record_ns(t3.saturating_sub(t0));
        self.read.record_ns(t3.saturating_sub(t2));
    }

    fn result(&self, rt: RtInfo) -> RecvResult {
        RecvResult {
            one_way_us: self.one_way.percentiles(),
            end_to_end_us: self.e2e.percentiles(),
            read_us: self.read.percentiles(),
            received: self.received,
            corrupt: self.corrupt,
            cpu_ns: self
                .cpu0
                .map(|c| node::rt::process_cpu_ns().saturating_sub(c))
                .unwrap_or(0),
            rt,
        }
    }
}

fn words_of(a: &ChildArgs) -> Result<usize> {
    if !a.bytes.is_multiple_of(8) || a.bytes < 8 * (HDR_WORDS + 1) {
        bail!("--bytes {} is not a payload size", a.bytes);
    }
    Ok(a.bytes / 8)
}

type PayloadFactory =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u64], ()>;

/// The payload service of a namespace: one publisher, one subscriber, no history.
fn payload_service(bus: &Bus) -> Result<PayloadFactory> {
    let name = format!("{}/payload", bus.namespace);
    let sn: ServiceName = name
        .as_str()
        .try_into()
        .map_err(|e| anyhow::anyhow!("service name {name}: {e:?}"))?;
    bus.node
        .service_builder(&sn)
        .publish_subscribe::<[u64]>()
        .max_publishers(1)
        .max_subscribers(1)
        .subscriber_max_buffer_size(2)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("cannot open {name}: {e:?}"))
}

/// iceoryx2 sender: at each 10 ms deadline loans a slice of `--bytes`, writes every word in
/// place (pattern of the tick, its checksum, the stamps into the header), sends and wakes the
/// receiver. No copy: the receiver reads the same pages.
pub(crate) fn payload_send(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let words = words_of(a)?;
    let bus = Bus::new(&a.namespace, "payload-send")?;
    let svc = payload_service(&bus)?;
    let publisher = svc
        .publisher_builder()
        .initial_max_slice_len(words)
        .allocation_strategy(AllocationStrategy::Static)
        .max_loaned_samples(1)
        .create()
        .map_err(|e| anyhow::anyhow!("payload publisher: {e:?}"))?;
    let wake = bus.waker(&[Inbox::Controller])?;
    let waited = startup::poll_until(Duration::from_secs(20), || {
        Ok::<_, anyhow::Error>(svc.dynamic_config().number_of_subscribers() >= 1)
    })?;
    if !matches!(waited, Waited::Ready) {
        bail!("the payload receiver did not subscribe within 20 s");
    }
    let mut m = SendMeter::new(a.warmup);
    let t_start = monotonic_ns() + 2 * TICK_NS;
    for k in 0..a.warmup + a.ticks {
        if sleep_to_tick(t_start, TICK_NS, k).is_none() {
            break;
        }
        m.tick(k);
        let t0 = monotonic_ns();
        let mut s = publisher
            .loan_slice_uninit(words)
            .map_err(|e| anyhow::anyhow!("loan failed: {e:?}"))?;
        let p = s.payload_mut();
        let sum = fill_uninit(&mut p[HDR_WORDS..], k);
        let t1 = monotonic_ns();
        for (w, v) in p.iter_mut().zip([k, t0, t1, sum, words as u64]) {
            w.write(v);
        }
        // SAFETY: fill_uninit wrote every word after the header, the loop above the header.
        let s = unsafe { s.assume_init() };
        s.send()
            .map_err(|e| anyhow::anyhow!("send failed: {e:?}"))?;
        wake.wake();
        m.record(k, t0, t1);
    }
    m.finish(a, rt)
}

/// iceoryx2 receiver: wakes on its inbox, reads every word of each sample in place (checksum)
/// and releases it. Runs until SIGTERM, then writes its result.
pub(crate) fn payload_recv(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let words = words_of(a)?;
    let bus = Bus::new(&a.namespace, "payload-recv")?;
    let inbox = bus.listener(Inbox::Controller)?;
    let svc = payload_service(&bus)?;
    let sub = svc
        .subscriber_builder()
        .buffer_size(2)
        .create()
        .map_err(|e| anyhow::anyhow!("payload subscriber: {e:?}"))?;
    let mut m = RecvMeter::new(a.warmup);
    while !signals::termination_requested() {
        let _ = bus::wait(&inbox, Duration::from_millis(200));
        while let Ok(Some(s)) = sub.receive() {
            let t2 = monotonic_ns();
            let p = s.payload();
            if p.len() != words {
                m.corrupt += 1;
                continue;
            }
            m.sample(p, t2);
        }
    }
    write_result(a, &m.result(rt))
}

/// `write` until every byte is gone (a stream socket takes a large payload in pieces).
fn write_all(fd: i32, mut b: &[u8]) -> std::result::Result<(), i32> {
    while !b.is_empty() {
        // SAFETY: sends from a valid buffer on our own socket.
        let n = unsafe {
            libc::send(
                fd,
                b.as_ptr() as *const libc::c_void,
                b.len(),
                libc::MSG_NOSIGNAL,
            )
        };
        if n < 0 {
            let e = std::io::Error::last_os_error().raw_os_error().unwrap_or(0);
            if e == libc::EINTR && !signals::termination_requested() {
                continue;
            }
            return Err(e);
        }
        b = &b[n as usize..];
    }
    Ok(())
}

/// `recv` until `b` is full; Ok(false) at EOF before the first byte.
fn read_exact(fd: i32, b: &mut [u8]) -> std::result::Result<bool, i32> {
    let mut got = 0;
    while got < b.len() {
        // SAFETY: receives into the unfilled tail of a buffer we own.
        let n = unsafe {
            libc::recv(
                fd,
                b[got..].as_mut_ptr() as *mut libc::c_void,
                b.len() - got,
                0,
            )
        };
        if n == 0 {
            return if got == 0 {
                Ok(false)
            } else {
                Err(libc::EPIPE)
            };
        }
        if n < 0 {
            let e = std::io::Error::last_os_error().raw_os_error().unwrap_or(0);
            if e == libc::EINTR && !signals::termination_requested() {
                continue;
            }
            return Err(e);
        }
        got += n as usize;
    }
    Ok(true)
}

fn as_bytes_mut(w: &mut [u64]) -> &mut [u8] {
    // SAFETY: any byte pattern is a valid u64; the length is the same memory in bytes.
    unsafe { std::slice::from_raw_parts_mut(w.as_mut_ptr() as *mut u8, w.len() * 8) }
}

/// Unix stream sender: the same pattern written into its own buffer, then sent as one frame
/// (header words first) with `send` — the kernel copies it in, the receiver's `recv` copies
/// it out.
pub(crate) fn uds_payload_send(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let words = words_of(a)?;
    let mut buf = vec![0u64; words];
    let mut m = SendMeter::new(a.warmup);
    let t_start = monotonic_ns() + 2 * TICK_NS;
    for k in 0..a.warmup + a.ticks {
        if sleep_to_tick(t_start, TICK_NS, k).is_none() {
            break;
        }
        m.tick(k);
        let t0 = monotonic_ns();
        let sum = fill(&mut buf[HDR_WORDS..], k);
        let t1 = monotonic_ns();
        buf[..HDR_WORDS].copy_from_slice(&[k, t0, t1, sum, words as u64]);
        if let Err(e) = write_all(UDS_FD, as_bytes_mut(&mut buf)) {
            if signals::termination_requested() {
                break;
            }
            bail!("send failed: {}", std::io::Error::from_raw_os_error(e));
        }
        m.record(k, t0, t1);
    }
    m.finish(a, rt)
}

/// Unix stream receiver: reads each frame into its buffer, then every word of it (checksum),
/// until the sender's EOF.
pub(crate) fn uds_payload_recv(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let words = words_of(a)?;
    let mut buf = vec![0u64; words];
    let mut m = RecvMeter::new(a.warmup);
    loop {
        match read_exact(UDS_FD, as_bytes_mut(&mut buf)) {
            Ok(false) => break,
            Ok(true) => {
                let t2 = monotonic_ns();
                m.sample(&buf, t2);
            }
            Err(_) if signals::termination_requested() => break,
            Err(e) => bail!("recv failed: {}", std::io::Error::from_raw_os_error(e)),
        }
    }
    write_result(a, &m.result(rt))
}

/// One size of the memcpy loop.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct CopyRate {
    pub(crate) bytes: usize,
    /// Median over 5 rounds of the time of one copy of `bytes` (ns).
    pub(crate) ns_per_copy: f64,
    pub(crate) gb_per_s: f64,
}

#[derive(Debug, Default, Serialize, Deserialize)]
pub(crate) struct MemcpyResult {
    pub(crate) sizes: Vec<CopyRate>,
    pub(crate) rt: RtInfo,
}

/// The physical limit beside the payload curve: a plain `copy_nonoverlapping` between two
/// buffers of each size, on the sender's core, repeated until 64 MiB have been copied per
/// round (the buffers stay in whatever cache level they fit).
pub(crate) fn memcpy(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let mut out = vec![];
    for &bytes in &a.sizes {
        if bytes == 0 {
            continue;
        }
        let src = vec![0x5au8; bytes];
        let mut dst = vec![0u8; bytes];
        let iters = ((64usize << 20) / bytes).max(8);
        let mut rounds = vec![];
        for _ in 0..5 {
            let t = Instant::now();
            for _ in 0..iters {
                // SAFETY: two distinct buffers of `bytes` bytes.
                unsafe {
                    std::ptr::copy_nonoverlapping(
                        std::hint::black_box(src.as_ptr()),
                        dst.as_mut_ptr(),
                        bytes,
                    )
                };
                std::hint::black_box(&mut dst);
            }
            rounds.push(t.elapsed().as_nanos() as f64 / iters as f64);
        }
        let ns = super::stats::median(&rounds);
        out.push(CopyRate {
            bytes,
            ns_per_copy: (ns * 100.0).round() / 100.0,
            gb_per_s: ((bytes as f64 / ns) * 100.0).round() / 100.0,
        });
    }
    write_result(a, &MemcpyResult { sizes: out, rt }).context("memcpy result")
}
