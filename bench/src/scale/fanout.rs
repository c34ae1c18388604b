//! Subscribers: the state→torque round trip and the state's delivery to the last subscriber
//! with N passive viewers, iceoryx2 (viewers subscribed to the state service and woken on the
//! supervisor's inbox after the round trip, as the plant does) against the same fan-out over
//! Unix sockets (the pinger sends each viewer its own copy after the answer).

use super::kids::ViewerResult;
use super::stats::{last_delivery, median_percentiles, ratio};
use super::{SubPoint, Subscribers};
use crate::kid::Kid;
use crate::meter::read_result;
use crate::{tag, Ctx};
use anyhow::{bail, Context, Result};
use report::metrics::Percentiles;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// One run of one point: (round trip, delivery to the last subscriber, lost deliveries).
struct Run {
    rtt: Percentiles,
    last: Percentiles,
    lost: u64,
    misses: u64,
}

fn viewer_args(ctx: &Ctx, role: &str, ns: &str, i: usize, res: &Path) -> Vec<String> {
    [
        vec![role.to_string(), "--index".into(), i.to_string()],
        // Viewers run under the default scheduler on the supervisor's core, as a live view would.
        ctx.child_args(ns, ctx.pinning.supervisor, false, res),
    ]
    .concat()
}

fn read_viewers(paths: &[PathBuf]) -> Result<Vec<Vec<u64>>> {
    paths
        .iter()
        .map(|p| {
            let t = std::fs::read_to_string(p)
                .with_context(|| format!("no viewer result at {}", p.display()))?;
            Ok(serde_json::from_str::<ViewerResult>(&t)?.delays_ns)
        })
        .collect()
}

fn iceoryx2_run(ctx: &Ctx, rt: bool, n: usize, rep: usize) -> Result<Run> {
    let name = format!("scale-sub-iox-{n}-r{rep}");
    let ns = format!("bench-{}-{name}", std::process::id());
    let res = ctx.raw.join(format!("{name}-{}.json", tag(rt)));
    let unused = ctx.raw.join("unused");
    let mut kids = vec![];
    let mut vres = vec![];
    for i in 0..n {
        let p = ctx.raw.join(format!("{name}-viewer{i}-{}.json", tag(rt)));
        let _ = std::fs::remove_file(&p);
        kids.push(Kid::spawn(
            &format!("viewer {i}"),
            &ctx.exe,
            &viewer_args(ctx, "viewer", &ns, i, &p),
            &ctx.raw.join(format!("{name}-viewer{i}-{}.log", tag(rt))),
            None,
            false,
        )?);
        vres.push(p);
    }
    let fan = |fanout: &str| {
        vec![
            "--fanout".to_string(),
            fanout.to_string(),
            "--sinks".into(),
            n.to_string(),
        ]
    };
    // No viewers: the bare pair (nobody to wake after the answer).
    let fanout = if n == 0 { "none" } else { "viewers" };
    let mut pong = Kid::spawn(
        "iceoryx2 ponger",
        &ctx.exe,
        &[
            vec!["pong".to_string()],
            ctx.child_args(&ns, ctx.pinning.controller, rt, &unused),
            fan(fanout),
        ]
        .concat(),
        &ctx.raw.join(format!("{name}-pong-{}.log", tag(rt))),
        None,
        false,
    )?;
    let _ = std::fs::remove_file(&res);
    let mut ping = Kid::spawn(
        "iceoryx2 pinger",
        &ctx.exe,
        &[
            vec!["ping".to_string()],
            ctx.child_args(&ns, ctx.pinning.plant, rt, &res),
            fan(fanout),
        ]
        .concat(),
        &ctx.raw.join(format!("{name}-ping-{}.log", tag(rt))),
        None,
        false,
    )?;
    ping.wait_ok(ctx.timeout())?;
    pong.stop(Duration::from_secs(3));
    for k in &mut kids {
        k.stop(Duration::from_secs(3));
    }
    finish(ctx, &res, &vres)
}

fn finish(ctx: &Ctx, res: &Path, vres: &[PathBuf]) -> Result<Run> {
    let r = read_result(res)?;
    let rtt = r.round_trip_us.unwrap_or_default();
    let (last, lost) = if vres.is_empty() {
        // The only subscriber is the ponger: its delivery is the forward leg.
        (r.forward_us.unwrap_or_default(), 0)
    } else {
        let v = read_viewers(vres)?;
        let w = crate::WARMUP_TICKS as usize;
        let (h, lost) = last_delivery(&v, w, w + ctx.ticks as usize);
        (h.percentiles(), lost)
    };
    Ok(Run {
        rtt,
        last,
        lost,
        misses: r.misses,
    })
}

fn socketpair(kind: i32) -> Result<[i32; 2]> {
    let mut fds = [0i32; 2];
    // SAFETY: socketpair writes two descriptors into the array we own.
    let rc = unsafe {
        libc::socketpair(
            libc::AF_UNIX,
            kind | libc::SOCK_CLOEXEC,
            0,
            fds.as_mut_ptr(),
        )
    };
    if rc != 0 {
        bail!("socketpair failed: {}", std::io::Error::last_os_error());
    }
    Ok(fds)
}

pub(crate) fn close_all(fds: &[i32]) {
    for &fd in fds {
        // SAFETY: closing descriptors we created and no longer use.
        unsafe { libc::close(fd) };
    }
}

fn uds_run(ctx: &Ctx, rt: bool, n: usize, rep: usize) -> Result<Run> {
    let name = format!("scale-sub-uds-{n}-r{rep}");
    let res = ctx.raw.join(format!("{name}-{}.json", tag(rt)));
    let _ = std::fs::remove_file(&res);
    let mut pairs = vec![socketpair(libc::SOCK_SEQPACKET)?];
    for _ in 0..n {
        match socketpair(libc::SOCK_SEQPACKET) {
            Ok(p) => pairs.push(p),
            Err(e) => {
                close_all(&pairs.concat());
                return Err(e);
            }
        }
    }
    let spawned = (|| -> Result<(Kid, Kid, Vec<Kid>, Vec<PathBuf>)> {
        let mut viewers = vec![];
        let mut vres = vec![];
        for i in 0..n {
            let p = ctx.raw.join(format!("{name}-viewer{i}-{}.json", tag(rt)));
            let _ = std::fs::remove_file(&p);
            viewers.push(Kid::spawn(
                &format!("socket viewer {i}"),
                &ctx.exe,
                &viewer_args(ctx, "uds-viewer", "x", i, &p),
                &ctx.raw.join(format!("{name}-viewer{i}-{}.log", tag(rt))),
                Some(pairs[1 + i][1]),
                false,
            )?);
            vres.push(p);
        }
        let pong = Kid::spawn(
            "socket ponger",
            &ctx.exe,
            &[
                vec!["uds-pong".to_string()],
                ctx.child_args("x", ctx.pinning.controller, rt, &ctx.raw.join("unused")),
            ]
            .concat(),
            &ctx.raw.join(format!("{name}-pong-{}.log", tag(rt))),
            Some(pairs[0][1]),
            false,
        )?;
        let ping_fds: Vec<i32> = pairs.iter().map(|p| p[0]).collect();
        let ping = Kid::spawn_fds(
            "socket pinger",
            &ctx.exe,
            &[
                vec!["uds-ping".to_string(), "--viewers".into(), n.to_string()],
                ctx.child_args("x", ctx.pinning.plant, rt, &res),
            ]
            .concat(),
            &ctx.raw.join(format!("{name}-ping-{}.log", tag(rt))),
            &ping_fds,
            false,
        )?;
        Ok((ping, pong, viewers, vres))
    })();
    // The children hold their ends now: each sees EOF when the pinger exits.
    close_all(&pairs.concat());
    let (mut ping, mut pong, mut viewers, vres) = spawned?;
    ping.wait_ok(ctx.timeout())?;
    pong.stop(Duration::from_secs(3));
    for v in &mut viewers {
        // EOF ends a viewer; the grace is for its result file.
        v.wait_ok(Duration::from_secs(10))?;
    }
    finish(ctx, &res, &vres)
}

/// Every point of the section, `repeats` times, the points interleaved within each round so
/// that a change of the machine's load hits all of them alike.
pub(crate) fn run(ctx: &Ctx, rt: bool, viewers: &[usize], repeats: usize) -> Result<Subscribers> {
    let mut runs: Vec<[Vec<Run>; 2]> = viewers.iter().map(|_| [vec![], vec![]]).collect();
    for rep in 0..repeats {
        for (i, &n) in viewers.iter().enumerate() {
            super::say(&format!(
                "subscribers: {n} viewer(s), iceoryx2 and Unix socket, round {}/{repeats}",
                rep + 1
            ));
            runs[i][0].push(iceoryx2_run(ctx, rt, n, rep)?);
            runs[i][1].push(uds_run(ctx, rt, n, rep)?);
        }
    }
    let mut points = vec![];
    for (i, &n) in viewers.iter().enumerate() {
        for (t, transport) in ["iceoryx2", "unix_socket"].iter().enumerate() {
            let r = &runs[i][t];
            points.push(SubPoint {
                viewers: n,
                transport: transport.to_string(),
                round_trip_us: median_percentiles(&r.iter().map(|x| x.rtt).collect::<Vec<_>>()),
                delivery_last_us: median_percentiles(&r.iter().map(|x| x.last).collect::<Vec<_>>()),
                round_trip_p99_runs: r.iter().map(|x| x.rtt.p99).collect(),
                lost_deliveries: r.iter().map(|x| x.lost).sum(),
                misses: r.iter().map(|x| x.misses).sum(),
                p99_vs_bare: None,
            });
        }
    }
    // Each transport's 0-viewer point is its bare pair.
    let bare: Vec<(String, f64)> = points
        .iter()
        .filter(|p| p.viewers == 0)
        .map(|p| (p.transport.clone(), p.round_trip_us.p99))
        .collect();
    for p in &mut points {
        if let Some((_, b)) = bare.iter().find(|(t, _)| *t == p.transport) {
            p.p99_vs_bare = ratio(p.round_trip_us.p99, *b);
        }
    }
    Ok(Subscribers {
        viewers: viewers.to_vec(),
        points,
    })
}
