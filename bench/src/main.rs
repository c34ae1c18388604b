//! `bench`: performance evidence for the stack, measured in one run on the same cores.
//!
//! 1. bare iceoryx2 ping-pong (`StateSample` → `TorqueSample`, the stack's bus, publisher +
//!    event notifier to the peer's inbox, listener `timed_wait`), the pinger ticking at absolute
//!    10 ms deadlines like the plant;
//! 2. the same payloads over a Unix `SOCK_SEQPACKET` socket pair, for reference;
//! 3. the timer floor at 10 ms: `cyclictest` (rt-tests) if installed, else a built-in
//!    `clock_nanosleep(TIMER_ABSTIME)` loop;
//! 4. the full stack (`supervisor run`), reading its `report.json` and `recording.csv`, with a
//!    host witness at the same time (`bench floor` at 1 ms on every core, FIFO rt_priority − 1
//!    with --rt) whose late wake-ups tell the host's stalls from the stack's own outliers
//!    (`--no-witness` turns it off).
//!
//! (1)–(3) run pinned like the stack's `[pinning]` (pinger = plant core, ponger = controller
//! core, timer floor = plant core), once under the default scheduler and once with SCHED_FIFO +
//! mlockall (the `--rt` analogue), so that every ratio compares like with like. The result is a
//! table on stdout and `DIR/bench.json`; docs/PERFORMANCE.md explains each row.
//!
//! The measuring children are this binary re-executed with a hidden subcommand (`bench ping`,
//! `pong`, `uds-ping`, `uds-pong`, `floor`). Their hot loops do not allocate (the HDR histograms
//! and the outlier buffers are allocated before the first tick) and never busy-wait: they sleep to
//! absolute deadlines and block in the listener or in `recv`.

mod children;
mod cli;
mod floor;
mod host;
mod json;
mod kid;
mod meter;
mod pingpong;
mod render;
mod scale;
mod stack;
mod witness;

use anyhow::{bail, Context, Result};
use clap::Parser;
use cli::{BenchOpts, Cli, Role};
use floor::{find_cyclictest, run_floor};
use host::{snapshot, uname, utc_now};
use ipc_types::TICK_NS;
use json::{judge, Bars, BenchJson, Investigation, Ratios, Variant};
use node::wake::WakeBackend;
use pingpong::{run_bare, run_iceoryx2, run_uds};
use render::render;
use stack::run_stack;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;
use supervisor::config::Config;

/// Values above this are listed as outliers.
const OUTLIER_NS: u64 = 1_000_000;
/// Outliers kept per measurement (counted beyond that).
const OUTLIER_CAP: usize = 512;
/// Ticks run before recording in the bench's own ping-pongs and floor (connections, page faults).
const WARMUP_TICKS: u64 = 100;
/// The answer must arrive this long after the deadline, as the plant's default `budget_us`.
const BUDGET_NS: u64 = 5_000_000;

fn main() {
    let cli = Cli::parse();
    let r = match &cli.role {
        None => bench(&cli.opts),
        Some(Role::Ping(a)) => children::ping(a),
        Some(Role::Pong(a)) => children::pong(a),
        Some(Role::UdsPing(a)) => children::uds_ping(a),
        Some(Role::UdsPong(a)) => children::uds_pong(a),
        Some(Role::Floor(a)) => children::floor(a),
        Some(Role::Sink(a)) => children::sink(a),
        Some(Role::Viewer(a)) => scale::kids::viewer(a),
        Some(Role::UdsViewer(a)) => scale::kids::uds_viewer(a),
        Some(Role::PayloadSend(a)) => scale::kids::payload_send(a),
        Some(Role::PayloadRecv(a)) => scale::kids::payload_recv(a),
        Some(Role::UdsPayloadSend(a)) => scale::kids::uds_payload_send(a),
        Some(Role::UdsPayloadRecv(a)) => scale::kids::uds_payload_recv(a),
        Some(Role::Memcpy(a)) => scale::kids::memcpy(a),
    };
    if let Err(e) = r {
        eprintln!("bench: error: {e:#}");
        std::process::exit(1);
    }
}

/// Everything the measurements share.
struct Ctx {
    opts: BenchOpts,
    exe: PathBuf,
    raw: PathBuf,
    ticks: u64,
    pinning: supervisor::config::Pinning,
    /// The plant's torque budget (`[plant] budget_us`): a miss's interval.
    budget_ns: u64,
    cyclictest: Option<(PathBuf, String)>,
    notes: Vec<String>,
    /// The wake-up backend of the measurement under way (`--wake`, or socket for the
    /// comparisons of [`Ctx::with_wake`]).
    wake: std::cell::Cell<WakeBackend>,
}

impl Ctx {
    fn child_args(&self, ns: &str, core: Option<usize>, rt: bool, result: &Path) -> Vec<String> {
        let mut a = vec![
            "--namespace".into(),
            ns.into(),
            "--ticks".into(),
            self.ticks.to_string(),
            "--result".into(),
            result.display().to_string(),
            "--wake".into(),
            self.wake.get().as_str().into(),
        ];
        if let Some(c) = core {
            a.extend(["--core".into(), c.to_string()]);
        }
        if rt {
            a.extend([
                "--rt".into(),
                "--rt-priority".into(),
                self.opts.rt_priority.to_string(),
            ]);
        }
        a
    }

    /// Runs `f` with the iceoryx2 children and the stack on `wake`.
    fn with_wake<R>(&self, wake: WakeBackend, f: impl FnOnce() -> R) -> R {
        let before = self.wake.replace(wake);
        let r = f();
        self.wake.set(before);
        r
    }

    fn timeout(&self) -> Duration {
        Duration::from_secs_f64((self.ticks + WARMUP_TICKS) as f64 * TICK_NS as f64 / 1e9 + 60.0)
    }
}

fn tag(rt: bool) -> &'static str {
    if rt {
        "rt"
    } else {
        "default"
    }
}

fn measure_variant(
    ctx: &Ctx,
    rt: bool,
    step: &mut usize,
    steps: usize,
    fdi: &str,
) -> Result<Variant> {
    let name = if rt {
        format!("SCHED_FIFO {} + mlockall", ctx.opts.rt_priority)
    } else {
        "default scheduling".to_string()
    };
    let secs = ctx.ticks as f64 / 100.0;
    let mut say = |what: &str| {
        *step += 1;
        eprintln!(
            "bench: [{}/{steps}] {what}, {name}, {secs:.0} s (load {:.2})",
            *step,
            snapshot().load[0]
        );
    };
    say(&format!(
        "timer floor ({})",
        if ctx.cyclictest.is_some() {
            "cyclictest"
        } else {
            "built-in"
        }
    ));
    let timer_floor = run_floor(ctx, rt)?;
    say(&format!(
        "bare iceoryx2 ping-pong ({} wake-ups)",
        ctx.wake.get().as_str()
    ));
    let bare_iceoryx2 = run_bare(ctx, rt)?;
    let bare_iceoryx2_socket = if ctx.wake.get() == WakeBackend::Socket {
        None
    } else {
        say("bare iceoryx2 ping-pong (socket wake-ups, iceoryx2's default)");
        Some(ctx.with_wake(WakeBackend::Socket, || run_bare(ctx, rt))?)
    };
    say("Unix socket ping-pong");
    let uds = run_uds(ctx, rt)?;
    let stack = if ctx.opts.skip_stack {
        None
    } else {
        say("full stack (supervisor run)");
        let mut s = run_stack(ctx, rt, fdi, "stack", None, false)?;
        if !ctx.opts.no_witness {
            say("full stack again, with the host witness");
            s.witnessed_run = Some(Box::new(run_stack(
                ctx,
                rt,
                fdi,
                "stack-witnessed",
                None,
                true,
            )?));
        }
        Some(s)
    };
    let stack_socket =
        if ctx.opts.skip_stack || !ctx.opts.compare_wake || ctx.wake.get() == WakeBackend::Socket {
            None
        } else {
            say("full stack with --wake socket");
            Some(ctx.with_wake(WakeBackend::Socket, || {
                run_stack(ctx, rt, fdi, "stack-socket", None, false)
            })?)
        };
    let mut v = Variant {
        sched: name,
        wake: ctx.wake.get().as_str().to_string(),
        timer_floor,
        bare_iceoryx2,
        bare_iceoryx2_socket,
        uds,
        stack,
        stack_socket,
        ratios: Ratios::default(),
        bars: Bars::default(),
        refused: vec![],
    };
    judge(&mut v);
    Ok(v)
}

fn investigate(
    ctx: &Ctx,
    rt: bool,
    step: &mut usize,
    steps: usize,
    fdi: &str,
    with_fdi: bool,
) -> Result<Investigation> {
    let name = if rt {
        format!("SCHED_FIFO {} + mlockall", ctx.opts.rt_priority)
    } else {
        "default scheduling".to_string()
    };
    let plant = ctx.pinning.plant.unwrap_or(0);
    let split_core = (0..node::rt::online_cores())
        .find(|&c| c != plant)
        .unwrap_or(plant);
    let mut say = |what: &str| {
        *step += 1;
        eprintln!(
            "bench: [{}/{steps}] investigation: {what}, {name} (load {:.2})",
            *step,
            snapshot().load[0]
        );
    };
    say("iceoryx2 ping-pong, bare / stack fan-out / deferred fan-out interleaved (3× duration)");
    let c = ctx.pinning.controller;
    let interleaved = run_iceoryx2(ctx, rt, "interleaved", with_fdi, c, "interleaved")?.1;
    say(&format!("iceoryx2 ping-pong, ponger on core {split_core}"));
    let split_cores = run_iceoryx2(ctx, rt, "none", false, Some(split_core), "split")?.0;
    let stack_split = if ctx.opts.skip_stack {
        None
    } else {
        say(&format!("stack with the controller on core {split_core}"));
        Some(run_stack(
            ctx,
            rt,
            fdi,
            "stack-split",
            Some(split_core),
            !ctx.opts.no_witness,
        )?)
    };
    Ok(Investigation {
        sched: name,
        with_fdi,
        interleaved,
        split_cores,
        split_core,
        stack_split,
    })
}

fn bench(o: &BenchOpts) -> Result<()> {
    if o.scale {
        return scale_only(o);
    }
    if !(o.duration >= 1.0 && o.duration.is_finite()) {
        bail!("--duration must be at least 1 s (got {})", o.duration);
    }
    let mut want_default = false;
    let mut want_rt = false;
    for s in &o.sched {
        match s.trim() {
            "default" => want_default = true,
            "rt" => want_rt = true,
            other => bail!("--sched takes default and/or rt, not '{other}'"),
        }
    }
    let cfg = match &o.config {
        Some(p) => Config::load(p)?,
        None => Config::embedded(),
    };
    let fdi = if cfg.fdi_enabled() {
        cfg.fdi.active.clone()
    } else {
        "none".to_string()
    };
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create --out {}", o.out.display()))?;
    let raw = o.out.join("raw");
    std::fs::create_dir_all(&raw)?;
    let exe = std::env::current_exe().context("cannot find the bench binary")?;
    let cyclictest = if o.no_cyclictest {
        None
    } else {
        find_cyclictest()
    };
    let mut ctx = Ctx {
        opts: o.clone(),
        exe,
        raw,
        ticks: (o.duration * 100.0).round() as u64,
        pinning: cfg.pinning.clone(),
        budget_ns: cfg.plant.budget_us * 1000,
        cyclictest,
        notes: vec![],
        wake: std::cell::Cell::new(o.wake),
    };
    if ctx.cyclictest.is_none() {
        ctx.notes.push(
            "cyclictest (rt-tests) not found: the timer floor is the built-in clock_nanosleep loop"
                .into(),
        );
    }
    let socket_too = o.wake != WakeBackend::Socket;
    let per_variant = 3
        + usize::from(socket_too)
        + usize::from(!o.skip_stack)
            * (1 + usize::from(!o.no_witness) + usize::from(o.compare_wake && socket_too));
    let per_investigation = if o.investigate {
        3 + usize::from(!o.skip_stack)
    } else {
        0
    };
    let steps =
        (per_variant + per_investigation) * (usize::from(want_default) + usize::from(want_rt));
    let mut step = 0;
    let started = snapshot();
    let default_sched = if want_default {
        Some(measure_variant(&ctx, false, &mut step, steps, &fdi)?)
    } else {
        None
    };
    let rt_v = if want_rt {
        Some(measure_variant(&ctx, true, &mut step, steps, &fdi)?)
    } else {
        None
    };
    let mut investigation = vec![];
    if o.investigate {
        for rt in [false, true] {
            if (rt && want_rt) || (!rt && want_default) {
                // Mirror the stack run of the same scheduling: with an fdi only if it had one.
                let v = if rt {
                    rt_v.as_ref()
                } else {
                    default_sched.as_ref()
                };
                let with_fdi = match v.and_then(|v| v.stack.as_ref()) {
                    Some(st) => st.fdi != "none",
                    None => fdi != "none",
                };
                investigation.push(investigate(&ctx, rt, &mut step, steps, &fdi, with_fdi)?);
            }
        }
    }
    let ended = snapshot();
    for v in rt_v.iter().chain(default_sched.iter()) {
        if let Some(r) = &v.timer_floor.fallback_reason {
            ctx.notes.push(format!(
                "{}: cyclictest failed, the timer floor is the built-in loop: {r}",
                v.sched
            ));
        }
        if let Some(s) = &v.stack {
            if let Some(r) = &s.fdi_fallback_reason {
                ctx.notes.push(format!(
                    "{}: the stack ran without fdi ([fdi] active = \"none\") because the run with \
                     fdi '{fdi}' failed: {r}",
                    v.sched
                ));
            }
        }
    }
    ctx.notes.push(format!(
        "load average over the bench: {:.2} / {:.2} / {:.2} at start, {:.2} / {:.2} / {:.2} at end",
        started.load[0],
        started.load[1],
        started.load[2],
        ended.load[0],
        ended.load[1],
        ended.load[2]
    ));

    let mut host = BTreeMap::new();
    host.insert("uname".into(), uname());
    host.insert("cores_online".into(), node::rt::online_cores().to_string());
    let mut pinning = BTreeMap::new();
    pinning.insert("plant".into(), ctx.pinning.plant);
    pinning.insert("controller".into(), ctx.pinning.controller);
    pinning.insert("fdi".into(), ctx.pinning.fdi);
    pinning.insert("supervisor".into(), ctx.pinning.supervisor);
    let json = BenchJson {
        date_utc: utc_now(),
        command: std::env::args().collect::<Vec<_>>().join(" "),
        host,
        duration_s: o.duration,
        ticks_per_measurement: ctx.ticks,
        pinning,
        rt: rt_v,
        default_sched,
        investigation,
        notes: ctx.notes.clone(),
    };
    let path = o.out.join("bench.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    print!("{}", render(&json, &ctx));
    println!("bench.json: {}", path.display());
    Ok(())
}

/// `bench --scale`: only the scale sections, each child ticking for `--scale-duration`.
fn scale_only(o: &BenchOpts) -> Result<()> {
    scale::plan(o)?;
    let cfg = match &o.config {
        Some(p) => Config::load(p)?,
        None => Config::embedded(),
    };
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create --out {}", o.out.display()))?;
    let raw = o.out.join("raw");
    std::fs::create_dir_all(&raw)?;
    let ctx = Ctx {
        opts: o.clone(),
        exe: std::env::current_exe().context("cannot find the bench binary")?,
        raw,
        ticks: (o.scale_duration * 100.0).round() as u64,
        pinning: cfg.pinning.clone(),
        budget_ns: cfg.plant.budget_us * 1000,
        cyclictest: None,
        notes: vec![],
        wake: std::cell::Cell::new(o.wake),
    };
    scale::run_scale(&ctx)
}

node::no_clashing_arguments!(cli::Cli);
