//! Payloads: one-way latency and CPU per sample at 100 Hz for each size, iceoryx2 zero-copy
//! (loan a slice, write in place, send) against a Unix stream socket (write into a buffer, the
//! kernel copies it in and out), both touching every byte on both sides, with a plain memcpy of
//! each size measured in the same run as the physical limit.

use super::fanout::close_all;
use super::kids::{CopyRate, MemcpyResult, RecvResult, SendResult};
use super::stats::{median, median_percentiles, ratio};
use super::{PayloadPoint, Payloads};
use crate::kid::Kid;
use crate::{tag, Ctx};
use anyhow::{bail, Context, Result};
use serde::de::DeserializeOwned;
use std::path::Path;
use std::time::Duration;

fn read<T: DeserializeOwned>(p: &Path) -> Result<T> {
    let t = std::fs::read_to_string(p).with_context(|| format!("no result at {}", p.display()))?;
    serde_json::from_str(&t).with_context(|| format!("{} is not a result", p.display()))
}

fn args(
    ctx: &Ctx,
    role: &str,
    ns: &str,
    core: Option<usize>,
    rt: bool,
    bytes: usize,
    res: &Path,
) -> Vec<String> {
    [
        vec![role.to_string(), "--bytes".into(), bytes.to_string()],
        ctx.child_args(ns, core, rt, res),
    ]
    .concat()
}

/// One run: (sender's result, receiver's result).
fn iceoryx2_run(ctx: &Ctx, rt: bool, bytes: usize, rep: usize) -> Result<(SendResult, RecvResult)> {
    let name = format!("scale-pl-iox-{bytes}-r{rep}");
    let ns = format!("bench-{}-{name}", std::process::id());
    let (sres, rres) = (
        ctx.raw.join(format!("{name}-send-{}.json", tag(rt))),
        ctx.raw.join(format!("{name}-recv-{}.json", tag(rt))),
    );
    let _ = std::fs::remove_file(&sres);
    let _ = std::fs::remove_file(&rres);
    let mut recv = Kid::spawn(
        "payload receiver",
        &ctx.exe,
        &args(
            ctx,
            "payload-recv",
            &ns,
            ctx.pinning.controller,
            rt,
            bytes,
            &rres,
        ),
        &ctx.raw.join(format!("{name}-recv-{}.log", tag(rt))),
        None,
        false,
    )?;
    let mut send = Kid::spawn(
        "payload sender",
        &ctx.exe,
        &args(
            ctx,
            "payload-send",
            &ns,
            ctx.pinning.plant,
            rt,
            bytes,
            &sres,
        ),
        &ctx.raw.join(format!("{name}-send-{}.log", tag(rt))),
        None,
        false,
    )?;
    send.wait_ok(ctx.timeout())?;
    // The last sample is read within a tick; then SIGTERM makes the receiver write its result.
    std::thread::sleep(Duration::from_millis(100));
    recv.stop(Duration::from_secs(5));
    Ok((read(&sres)?, read(&rres)?))
}

fn uds_run(ctx: &Ctx, rt: bool, bytes: usize, rep: usize) -> Result<(SendResult, RecvResult)> {
    let name = format!("scale-pl-uds-{bytes}-r{rep}");
    let (sres, rres) = (
        ctx.raw.join(format!("{name}-send-{}.json", tag(rt))),
        ctx.raw.join(format!("{name}-recv-{}.json", tag(rt))),
    );
    let _ = std::fs::remove_file(&sres);
    let _ = std::fs::remove_file(&rres);
    let mut fds = [0i32; 2];
    // SAFETY: socketpair writes two descriptors into the array we own.
    let rc = unsafe {
        libc::socketpair(
            libc::AF_UNIX,
            libc::SOCK_STREAM | libc::SOCK_CLOEXEC,
            0,
            fds.as_mut_ptr(),
        )
    };
    if rc != 0 {
        bail!("socketpair failed: {}", std::io::Error::last_os_error());
    }
    let spawned = (|| -> Result<(Kid, Kid)> {
        let recv = Kid::spawn(
            "socket payload receiver",
            &ctx.exe,
            &args(
                ctx,
                "uds-payload-recv",
                "x",
                ctx.pinning.controller,
                rt,
                bytes,
                &rres,
            ),
            &ctx.raw.join(format!("{name}-recv-{}.log", tag(rt))),
            Some(fds[1]),
            false,
        )?;
        let send = Kid::spawn(
            "socket payload sender",
            &ctx.exe,
            &args(
                ctx,
                "uds-payload-send",
                "x",
                ctx.pinning.plant,
                rt,
                bytes,
                &sres,
            ),
            &ctx.raw.join(format!("{name}-send-{}.log", tag(rt))),
            Some(fds[0]),
            false,
        )?;
        Ok((send, recv))
    })();
    close_all(&fds);
    let (mut send, mut recv) = spawned?;
    send.wait_ok(ctx.timeout())?;
    recv.wait_ok(Duration::from_secs(10))?;
    Ok((read(&sres)?, read(&rres)?))
}

fn memcpy_run(ctx: &Ctx, rt: bool, sizes: &[usize], rep: usize) -> Result<Vec<CopyRate>> {
    let res = ctx
        .raw
        .join(format!("scale-memcpy-r{rep}-{}.json", tag(rt)));
    let _ = std::fs::remove_file(&res);
    let list = sizes
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let mut k = Kid::spawn(
        "memcpy loop",
        &ctx.exe,
        &[
            vec!["memcpy".to_string(), "--sizes".into(), list],
            ctx.child_args("x", ctx.pinning.plant, rt, &res),
        ]
        .concat(),
        &ctx.raw.join(format!("scale-memcpy-r{rep}-{}.log", tag(rt))),
        None,
        false,
    )?;
    k.wait_ok(Duration::from_secs(120))?;
    Ok(read::<MemcpyResult>(&res)?.sizes)
}

pub(crate) fn run(ctx: &Ctx, rt: bool, sizes: &[usize], repeats: usize) -> Result<Payloads> {
    type Runs = Vec<(SendResult, RecvResult)>;
    let mut runs: Vec<[Runs; 2]> = sizes.iter().map(|_| [vec![], vec![]]).collect();
    let mut copies: Vec<Vec<CopyRate>> = vec![];
    for rep in 0..repeats {
        super::say(&format!(
            "payload: memcpy loop, round {}/{repeats}",
            rep + 1
        ));
        copies.push(memcpy_run(ctx, rt, sizes, rep)?);
        for (i, &b) in sizes.iter().enumerate() {
            super::say(&format!(
                "payload: {}, iceoryx2 and Unix socket, round {}/{repeats}",
                super::stats::fmt_bytes(b),
                rep + 1
            ));
            runs[i][0].push(iceoryx2_run(ctx, rt, b, rep)?);
            runs[i][1].push(uds_run(ctx, rt, b, rep)?);
        }
    }
    let mut points = vec![];
    for (i, &bytes) in sizes.iter().enumerate() {
        let copy_ns = median(
            &copies
                .iter()
                .filter_map(|c| c.iter().find(|r| r.bytes == bytes).map(|r| r.ns_per_copy))
                .collect::<Vec<_>>(),
        );
        for (t, transport) in ["iceoryx2", "unix_socket"].iter().enumerate() {
            let r = &runs[i][t];
            let pct = |f: fn(&RecvResult) -> report::metrics::Percentiles| {
                median_percentiles(&r.iter().map(|(_, x)| f(x)).collect::<Vec<_>>())
            };
            let per_sample = |f: fn(&(SendResult, RecvResult)) -> (u64, u64)| {
                median(
                    &r.iter()
                        .map(|x| {
                            let (ns, n) = f(x);
                            if n > 0 {
                                ns as f64 / n as f64 / 1000.0
                            } else {
                                f64::NAN
                            }
                        })
                        .collect::<Vec<_>>(),
                )
            };
            let cpu_send = per_sample(|(s, _)| (s.cpu_ns, s.sent));
            let cpu_recv = per_sample(|(_, x)| (x.cpu_ns, x.received));
            let one_way = pct(|x| x.one_way_us);
            let sent: u64 = r.iter().map(|(s, _)| s.sent).sum();
            let received: u64 = r.iter().map(|(_, x)| x.received).sum();
            points.push(PayloadPoint {
                bytes,
                transport: transport.to_string(),
                one_way_us: one_way,
                end_to_end_us: pct(|x| x.end_to_end_us),
                write_us: median_percentiles(
                    &r.iter().map(|(s, _)| s.write_us).collect::<Vec<_>>(),
                ),
                read_us: pct(|x| x.read_us),
                cpu_us_per_sample_sender: round2(cpu_send),
                cpu_us_per_sample_receiver: round2(cpu_recv),
                cpu_us_per_sample: round2(cpu_send + cpu_recv),
                sent,
                lost: sent.saturating_sub(received),
                corrupt: r.iter().map(|(_, x)| x.corrupt).sum(),
                memcpy_us: (copy_ns / 1000.0 * 1e4).round() / 1e4,
                memcpy_gb_per_s: round2(bytes as f64 / copy_ns),
                one_way_p50_vs_memcpy: ratio(one_way.p50, copy_ns / 1000.0),
            });
        }
    }
    Ok(Payloads {
        sizes: sizes.to_vec(),
        socket: "AF_UNIX SOCK_STREAM socket pair, default buffers; one frame per sample \
                 (5 header words, then the payload), send() until written, recv() until read"
            .into(),
        points,
    })
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}
