//! Command-line options every stack process shares.

use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};

/// SCHED_FIFO priority of `--rt` unless told otherwise.
pub const DEFAULT_RT_PRIORITY: i32 = 80;

/// The stack's clock: `--clock` on every process's command line and `run.clock` in the
/// supervisor's config, under the same names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Clock {
    /// The hard 100 Hz tick on CLOCK_MONOTONIC deadlines.
    #[default]
    Realtime,
    /// The plant advances as soon as tick k is answered: deterministic, faster than real time.
    Lockstep,
}

impl Clock {
    pub fn as_str(self) -> &'static str {
        match self {
            Clock::Realtime => "realtime",
            Clock::Lockstep => "lockstep",
        }
    }
}

#[derive(Debug, Clone, Args)]
pub struct CommonArgs {
    /// Prefix of every iceoryx2 service, so that several stacks (or tests) run side by side.
    #[arg(long, default_value = ipc_types::services::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// realtime: hard 100 Hz tick; lockstep: deterministic, as fast as the slowest process.
    #[arg(long, value_enum, default_value_t = Clock::Realtime)]
    pub clock: Clock,
    /// Pin the process to this core.
    #[arg(long)]
    pub core: Option<usize>,
    /// SCHED_FIFO + mlockall (warns and goes on where refused).
    #[arg(long)]
    pub rt: bool,
    /// SCHED_FIFO priority with --rt.
    #[arg(long, default_value_t = DEFAULT_RT_PRIORITY)]
    pub rt_priority: i32,
    /// How the plant and the controller wake each other: futex (shared memory) or socket
    /// (iceoryx2's default); every process of one stack must use the same.
    #[arg(long, value_enum, default_value_t = crate::wake::WakeBackend::default())]
    pub wake: crate::wake::WakeBackend,
}

impl CommonArgs {
    /// Validates the namespace and applies pinning / RT, printing what was refused.
    pub fn setup(&self, process: &str) -> Result<crate::rt::RtOutcome, String> {
        ipc_types::services::validate_namespace(&self.namespace)?;
        crate::signals::install_termination_handler();
        let out = crate::rt::apply(self.core, self.rt, self.rt_priority);
        for w in &out.warnings {
            eprintln!("{process}: warning: {w}");
        }
        Ok(out)
    }
}

/// Parses "a,b" into two finite numbers (joint 1, joint 2), for the processes' pair options.
pub fn parse_pair(s: &str) -> Result<[f64; 2], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f64>()
                .map_err(|_| format!("'{x}' is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [a, b] if a.is_finite() && b.is_finite() => Ok([*a, *b]),
        _ => Err(format!("'{s}' must be two finite numbers: joint1,joint2")),
    }
}

/// [`parse_pair`] for quantities that cannot be negative (gains).
pub fn parse_nonneg_pair(s: &str) -> Result<[f64; 2], String> {
    let v = parse_pair(s)?;
    if v.iter().any(|x| *x < 0.0) {
        return Err(format!(
            "'{s}' must be two non-negative numbers: joint1,joint2"
        ));
    }
    Ok(v)
}

/// The argument clashes clap's own debug assertions would panic on at start-up, checked in any
/// build: those assertions are compiled out of a release binary, where two arguments sharing an
/// id or a `--long` name parse without an error and one of them silently never gets its value
/// (the suite runs in release). Every command and subcommand, recursively; one line per clash.
pub fn clashes(cmd: &clap::Command) -> Vec<String> {
    let mut out = vec![];
    let mut ids = std::collections::BTreeMap::<&str, usize>::new();
    let mut longs = std::collections::BTreeMap::<&str, usize>::new();
    let mut shorts = std::collections::BTreeMap::<char, usize>::new();
    for a in cmd.get_arguments() {
        *ids.entry(a.get_id().as_str()).or_default() += 1;
        for l in a
            .get_long()
            .into_iter()
            .chain(a.get_all_aliases().into_iter().flatten())
        {
            *longs.entry(l).or_default() += 1;
        }
        if let Some(s) = a.get_short() {
            *shorts.entry(s).or_default() += 1;
        }
    }
    let name = cmd.get_name();
    out.extend(
        ids.iter()
            .filter(|(_, n)| **n > 1)
            .map(|(id, n)| format!("{name}: argument id '{id}' used {n} times")),
    );
    out.extend(
        longs
            .iter()
            .filter(|(_, n)| **n > 1)
            .map(|(l, n)| format!("{name}: --{l} defined {n} times")),
    );
    out.extend(
        shorts
            .iter()
            .filter(|(_, n)| **n > 1)
            .map(|(s, n)| format!("{name}: -{s} defined {n} times")),
    );
    for sub in cmd.get_subcommands() {
        out.extend(clashes(sub));
    }
    out
}

/// A binary's test that its command line has no [`clashes`]: `node::no_clashing_arguments!(Cli);`
/// at the end of its main.rs, with the type that derives `clap::Parser`.
#[macro_export]
macro_rules! no_clashing_arguments {
    ($cli:ty) => {
        #[cfg(test)]
        #[test]
        fn no_two_arguments_share_a_name() {
            let c = <$cli as clap::CommandFactory>::command();
            assert_eq!($crate::cli::clashes(&c), Vec::<String>::new());
        }
    };
}

#[cfg(test)]
mod clash_tests {
    #[test]
    fn two_arguments_of_one_name_are_a_clash_in_a_release_build_too() {
        #[derive(clap::Args)]
        struct Inner {
            #[arg(long)]
            payload: Option<String>,
        }
        #[derive(clap::Parser)]
        struct Outer {
            #[command(flatten)]
            inner: Inner,
            #[arg(long)]
            payload: Option<String>,
            #[arg(long)]
            other: bool,
        }
        let got = super::clashes(&<Outer as clap::CommandFactory>::command());
        assert!(
            got.iter().any(|l| l.contains("'payload' used 2 times")),
            "{got:?}"
        );
        assert!(
            got.iter().any(|l| l.contains("--payload defined 2 times")),
            "{got:?}"
        );
        assert_eq!(got.len(), 2, "{got:?}");
    }
}
