//! `fdi`: the fdi process of the stack (`fdi serve`).
//!
//! The offline commands of the paper's protocol (`train`, `eval`, `dataset`, `anfis fit|predict`)
//! live in the `fdi-lab` binary so that the process that runs inside the tick links none of the
//! training and evaluation code; `fdi train …` is forwarded to `fdi-lab train …` beside this
//! binary, so both spellings work.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::os::unix::process::CommandExt;

#[derive(Parser)]
#[command(
    name = "fdi",
    version,
    about = "Fault detection and isolation for the two-link arm: the fdi process",
    after_help = "Offline commands (forwarded to fdi-lab): train, eval, dataset, anfis fit, anfis predict"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run as the fdi process of the stack.
    Serve(fdi::process::ServeArgs),
    /// Run as the n-joint fdi process (any URDF arm, wire contract v3): the momentum observer.
    Robot(Box<fdi::robot_process::RobotServeArgs>),
    #[command(external_subcommand)]
    Lab(Vec<String>),
}

fn main() {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Serve(args) => fdi::process::serve(&args),
        Cmd::Robot(args) => fdi::robot_process::serve(&args),
        Cmd::Lab(args) => forward_to_lab(&args),
    };
    if let Err(e) = r {
        // One line: the error and its causes joined.
        eprintln!("fdi: error: {e:#}");
        std::process::exit(1);
    }
}

/// Replaces this process by `fdi-lab ARGS…` from the same directory (exec, so exit codes,
/// signals and output are fdi-lab's own).
fn forward_to_lab(args: &[String]) -> Result<()> {
    let me = std::env::current_exe().context("cannot locate the fdi binary")?;
    let lab = me.with_file_name("fdi-lab");
    if !lab.is_file() {
        anyhow::bail!(
            "'{}' is an offline command of fdi-lab, which is not at {} (cargo build --release -p fdi-lab)",
            args.first().map(String::as_str).unwrap_or(""),
            lab.display()
        );
    }
    let err = std::process::Command::new(&lab).args(args).exec();
    Err(err).with_context(|| format!("cannot run {}", lab.display()))
}

node::no_clashing_arguments!(Cli);
