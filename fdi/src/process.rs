//! The fdi process: wakes on the plant's state notification, runs a [`crate::Diagnoser`] on state k and
//! torque k − 1, publishes the fdi sample for tick k and wakes the supervisor.
//!
//! Any program that follows the same contract can stand in for it (docs/FDI-CONTRACT.md).

use crate::methods::{self, Method};
use crate::no_torque;
use ipc_types::services::{Inbox, Topic};
use ipc_types::{validate, FdiSample, StateSample, TorqueSample};
use node::bus::{self, Bus};
use node::cli::CommonArgs;
use node::signals;
use node::time::monotonic_ns;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// manfis (the best M-ANFIS variant), manfis-paper (the paper's variant) or observer.
    #[arg(long, default_value = "manfis", value_parser = Method::parse)]
    pub method: Method,
    /// Model file (default: the model built into this binary).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Instance id carried in every sample; the supervisor tells instances apart by it.
    #[arg(long, default_value_t = 1)]
    pub instance: u32,
    /// Test hook: misbehave on purpose (nan-after:N, stale-after:N, crash-after:N, hang-after:N,
    /// invalid-after:N (valid = 0), layout-version:V, isolated-joint:J, ignore-term:S (go on
    /// serving for S seconds after SIGTERM)).
    #[arg(long, hide = true)]
    pub misbehave: Option<String>,
    /// Misdiagnose on purpose, over the method's real output (the FTC safety layer's test
    /// fdi): wrong-joint, alpha-half, alpha-double, late[:S], flip[:S],
    /// false-alarm[:T[:J[:A]]], false-flip[:T] (docs/FTC.md, "Misdiagnosis").
    #[arg(long, value_parser = crate::lie::Lie::parse)]
    pub lie: Option<crate::lie::Lie>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Misbehave {
    None,
    NanAfter(u64),
    StaleAfter(u64),
    CrashAfter(u64),
    HangAfter(u64),
    InvalidAfter(u64),
    LayoutVersion(u32),
    IsolatedJoint(u32),
    IgnoreTerm(u64),
}

fn parse_misbehave(s: &Option<String>) -> anyhow::Result<Misbehave> {
    let Some(s) = s else {
        return Ok(Misbehave::None);
    };
    let (kind, n) = s
        .split_once(':')
        .ok_or_else(|| anyhow::anyhow!("--misbehave '{s}' must be kind:N"))?;
    let n: u64 = n
        .parse()
        .map_err(|_| anyhow::anyhow!("--misbehave '{s}': '{n}' is not a tick count"))?;
    Ok(match kind {
        "nan-after" => Misbehave::NanAfter(n),
        "stale-after" => Misbehave::StaleAfter(n),
        "crash-after" => Misbehave::CrashAfter(n),
        "hang-after" => Misbehave::HangAfter(n),
        "invalid-after" => Misbehave::InvalidAfter(n),
        "layout-version" => Misbehave::LayoutVersion(n as u32),
        "isolated-joint" => Misbehave::IsolatedJoint(n as u32),
        "ignore-term" => Misbehave::IgnoreTerm(n),
        _ => anyhow::bail!("--misbehave kind '{kind}' is unknown"),
    })
}

const IDLE_WAKE: Duration = Duration::from_millis(200);
/// Longest wait for a tick's fan-out before creating the ports (two ticks).
const JOIN_ALIGN: Duration = Duration::from_millis(25);
const TORQUE_RING: usize = 8;

pub fn serve(args: &ServeArgs) -> anyhow::Result<()> {
    args.common
        .setup(&format!("fdi[{}]", args.instance))
        .map_err(anyhow::Error::msg)?;
    let method = args.method;
    let misbehave = parse_misbehave(&args.misbehave)?;
    let mut diag = methods::build(method, args.model.as_deref(), args.instance)?;
    if let Some(lie) = args.lie {
        diag = Box::new(crate::lie::Lying::new(diag, lie));
    }

    let bus = Bus::with_wake(
        &args.common.namespace,
        &format!("fdi-{}", args.instance),
        args.common.wake,
    )?;
    let inbox = bus.listener(Inbox::Fdi)?;
    let announcer = bus.announcer()?;
    announcer.announce();
    // Joining a running stack (a swap candidate, a restart): each port the plant or the
    // controller sends to is created right after a tick's fan-out and then announced, so that
    // they connect to it in the slack that follows rather than inside the next round trip.
    // Creating a port takes milliseconds here (iceoryx2 writes and fsyncs its descriptor), so
    // one port per slack. A stack that is not ticking yet (its plant waits for this process)
    // sends no fan-out: each wait ends after two ticks.
    let state_sub = join(&inbox, &announcer, || {
        bus.subscriber::<StateSample>(Topic::State)
    })?;
    let torque_sub = join(&inbox, &announcer, || {
        bus.subscriber::<TorqueSample>(Topic::Torque)
    })?;
    let fdi_out = bus.outlet::<FdiSample>(Topic::Fdi, &[Inbox::Supervisor])?;

    let mut torques = [no_torque(); TORQUE_RING];
    let mut order = validate::TickOrder::default();
    let mut answered = 0u64;
    let mut rejected = 0u64;
    let mut stale: Option<FdiSample> = None;

    let mut term_seen: Option<u64> = None;
    while !signals::termination_requested() || ignoring_term(misbehave, &mut term_seen) {
        let _ = bus::wait(&inbox, IDLE_WAKE);
        while let Ok(Some(s)) = state_sub.receive() {
            let s = *s;
            // Torque k − 1 was published before state k, so once state k is here so is its
            // torque; drain after each state, not once per wake, or a state that arrives while
            // we work would meet a ring without its torque.
            while let Ok(Some(t)) = torque_sub.receive() {
                let t = *t;
                if validate::torque(&t).is_ok() {
                    torques[t.header.tick as usize % TORQUE_RING] = t;
                } else {
                    rejected += 1;
                }
            }
            if validate::state(&s).is_err() || order.accept(s.header.tick).is_err() {
                rejected += 1;
                continue;
            }
            let k = s.header.tick;
            let prev = k
                .checked_sub(1)
                .map(|p| torques[p as usize % TORQUE_RING])
                .filter(|t| Some(t.header.tick) == k.checked_sub(1))
                .unwrap_or_else(no_torque);
            let c0 = monotonic_ns();
            let mut out = diag.step(&s, &prev);
            out.compute_ns = monotonic_ns() - c0;
            match misbehave {
                Misbehave::NanAfter(n) if answered >= n => out.f_hat[0] = f64::NAN,
                Misbehave::InvalidAfter(n) if answered >= n => out.valid = 0,
                Misbehave::LayoutVersion(v) => out.header.layout_version = v,
                Misbehave::IsolatedJoint(j) => out.isolated_joint = j,
                Misbehave::StaleAfter(n) if answered >= n => {
                    out = *stale.get_or_insert(out);
                }
                Misbehave::CrashAfter(n) if answered >= n => std::process::abort(),
                Misbehave::HangAfter(n) if answered >= n => loop {
                    std::thread::sleep(Duration::from_secs(1));
                    if signals::termination_requested() {
                        return Ok(());
                    }
                },
                _ => {}
            }
            fdi_out.send(out).map_err(anyhow::Error::msg)?;
            answered += 1;
        }
    }
    // Leaving: drop the ports first, then say so, so that the plant and the controller release
    // their connections to them between ticks.
    drop((state_sub, torque_sub, fdi_out));
    announcer.announce();
    eprintln!(
        "fdi[{}] {}: {answered} ticks answered, {rejected} samples rejected",
        args.instance,
        method.name()
    );
    Ok(())
}

/// Creates one port the plant or the controller sends to, right after a tick's fan-out (or two
/// ticks of waiting for one), and announces it.
fn join<T>(
    inbox: &bus::Inboxes,
    announcer: &bus::PortsAnnouncer,
    create: impl FnOnce() -> Result<T, bus::BusError>,
) -> anyhow::Result<T> {
    // Fan-outs that came while the last port was being made are old news: wait for a new one.
    bus::drain(inbox);
    let _ = bus::wait(inbox, JOIN_ALIGN);
    let port = create()?;
    announcer.announce();
    Ok(port)
}

/// For `ignore-term:S`: true while the SIGTERM that arrived is to be ignored (for S seconds, so
/// that a supervisor that never SIGKILLs cannot leave this process behind for good). Says on
/// stderr (the process's log) when SIGTERM arrived, for the test that times the SIGKILL.
fn ignoring_term(m: Misbehave, seen: &mut Option<u64>) -> bool {
    let Misbehave::IgnoreTerm(secs) = m else {
        return false;
    };
    let now = monotonic_ns();
    let since = *seen.get_or_insert_with(|| {
        eprintln!(
            "fdi: ignoring SIGTERM: pid {} monotonic_ns {now}",
            std::process::id()
        );
        now
    });
    now - since < secs.saturating_mul(1_000_000_000)
}
