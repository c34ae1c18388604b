//! Stacks: N complete stacks (`supervisor run`, each its own namespace and process set) at once
//! on the machine's cores at 100 Hz. Stack i has the stack's pinning rotated by i cores, so the
//! plant/controller pairs alternate between the cores. Each stack's report.json gives its
//! deadline misses, tick jitter, round trip and CPU; the bare iceoryx2 pair is measured in the
//! same run as the round trip's limit.

use super::stats::{median_percentiles, ratio};
use super::{StackOne, StackPoint, Stacks};
use crate::host::{env_between, snapshot};
use crate::kid::Kid;
use crate::stack::{config_with, read_stack, supervisor_bin};
use crate::{tag, Ctx};
use anyhow::{Context, Result};
use std::time::Duration;

fn rotate(core: Option<usize>, by: usize, cores: usize) -> Option<usize> {
    core.map(|c| (c + by) % cores.max(1))
}

fn one_point(ctx: &Ctx, rt: bool, n: usize, secs: f64) -> Result<StackPoint> {
    let sup = supervisor_bin(ctx)?;
    let cores = node::rt::online_cores();
    let mut kids = vec![];
    let mut dirs = vec![];
    let a0 = snapshot();
    for i in 0..n {
        let name = format!("scale-stacks{n}-{i}-{}", tag(rt));
        let dir = ctx.opts.out.join(&name);
        let _ = std::fs::remove_file(dir.join("report.json"));
        let p = &ctx.pinning;
        let sets: Vec<(&str, &str, toml::Value)> = [
            ("plant", p.plant),
            ("controller", p.controller),
            ("fdi", p.fdi),
            ("supervisor", p.supervisor),
        ]
        .into_iter()
        .filter_map(|(k, c)| {
            rotate(c, i, cores).map(|c| ("pinning", k, toml::Value::Integer(c as i64)))
        })
        .collect();
        let cfg = config_with(ctx, &name, &sets)?;
        let mut args: Vec<String> = vec![
            "run".into(),
            "--duration".into(),
            format!("{secs}"),
            "--out".into(),
            dir.display().to_string(),
            "--namespace".into(),
            format!("bench-scale-{}-{n}-{i}", std::process::id()),
            "--no-plots".into(),
            "--quiet".into(),
        ];
        if rt {
            args.push("--rt".into());
        }
        if let Some(c) = &cfg {
            args.extend(["--config".into(), c.display().to_string()]);
        }
        kids.push(Kid::spawn(
            &format!("stack {i} of {n}"),
            &sup,
            &args,
            &ctx.raw.join(format!("{name}.log")),
            None,
            false,
        )?);
        dirs.push((dir, format!("{} {}", sup.display(), args.join(" "))));
    }
    let timeout = Duration::from_secs_f64(secs + 90.0);
    for k in &mut kids {
        k.wait_ok(timeout)?;
    }
    let env = env_between(&a0, &snapshot());
    let mut per_stack = vec![];
    for (dir, command) in dirs {
        let s = read_stack(ctx, &dir, command, String::new(), None, env.clone())
            .with_context(|| format!("stack in {}", dir.display()))?;
        per_stack.push(StackOne {
            report: s.report.clone(),
            deadline_misses: s.deadline_misses,
            lost_samples: s.lost_samples,
            ticks: s.ticks,
            tick_jitter_us: s.tick_jitter_us,
            state_to_torque_us: s.state_to_torque_us,
            cpu_pct: (s.processes.values().map(|p| p.cpu_pct).sum::<f64>() * 100.0).round() / 100.0,
            rt_refusals: s.rt_refusals.len(),
        });
    }
    let worst = |f: fn(&StackOne) -> f64| per_stack.iter().map(f).fold(0.0, f64::max);
    let misses: u64 = per_stack.iter().map(|s| s.deadline_misses).sum();
    let cpu_mean = per_stack.iter().map(|s| s.cpu_pct).sum::<f64>() / n.max(1) as f64;
    // The stacks' own CPU, not the cores' busy time: the machine may be shared.
    let own_total = per_stack.iter().map(|s| s.cpu_pct).sum::<f64>();
    let own_limit = super::SATURATED_CPU_PCT * cores as f64;
    Ok(StackPoint {
        stacks: n,
        duration_s: secs,
        deadline_misses: misses,
        lost_samples: per_stack.iter().map(|s| s.lost_samples).sum(),
        tick_jitter_p99_us_worst: worst(|s| s.tick_jitter_us.p99),
        tick_jitter_p999_us_worst: worst(|s| s.tick_jitter_us.p999),
        tick_jitter_max_us_worst: worst(|s| s.tick_jitter_us.max),
        state_to_torque_p99_us_worst: worst(|s| s.state_to_torque_us.p99),
        state_to_torque_p99_vs_bare: None,
        cpu_pct_per_stack: (cpu_mean * 100.0).round() / 100.0,
        busy_pct: env.busy_pct.clone(),
        saturated: misses > 0 || own_total >= own_limit,
        per_stack,
        env,
    })
}

pub(crate) fn run(ctx: &Ctx, rt: bool, counts: &[usize], secs: f64) -> Result<Stacks> {
    super::say("stacks: bare iceoryx2 pair (the round trip's limit)");
    let bare = crate::pingpong::run_bare(ctx, rt)?.round_trip_us;
    let mut points = vec![];
    for &n in counts {
        super::say(&format!("stacks: {n} stack(s) at once, {secs:.0} s"));
        let mut p = one_point(ctx, rt, n, secs)?;
        p.state_to_torque_p99_vs_bare = ratio(p.state_to_torque_p99_us_worst, bare.p99);
        points.push(p);
    }
    let saturation = points.iter().find(|p| p.saturated).map(|p| p.stacks);
    // Where the stacks' own CPU would reach the limit if it kept growing as at the last point.
    let cpu_limit_stacks = points.last().and_then(|p| {
        (p.cpu_pct_per_stack > 0.0).then(|| {
            (super::SATURATED_CPU_PCT * node::rt::online_cores() as f64 / p.cpu_pct_per_stack)
                .floor() as usize
        })
    });
    Ok(Stacks {
        counts: counts.to_vec(),
        cpu_limit_stacks,
        bare_pair_round_trip_us: median_percentiles(&[bare]),
        saturated_at: saturation,
        points,
    })
}
