//! `fdi-lab`: the paper's protocol around M-ANFIS, offline: `train`, `eval`, `dataset`, and
//! MATLAB-style `anfis fit` / `anfis predict` on CSV files. `fdi train …` forwards here.
//!
//! This file holds the command line's top level and its dispatch; each subcommand's options and
//! body are in [`cli`] (`eval --protocol v3` in `cli_v3`, `eval --recordings` in
//! `recordings_cli`).

mod cli;
mod cli_v3;
mod recordings_cli;

use anyhow::Result;
use clap::{Parser, Subcommand};
use cli::anfis::{cmd_fit, cmd_predict, AnfisCmd};
use cli::dataset::{cmd_dataset, DatasetArgs};
// `cli_v3` reaches these through `super::`.
use cli::eval::{cmd_eval, eval_inputs, EvalArgs};
use cli::parse_rules;
use cli::train::{cmd_train, TrainArgs};

#[derive(Parser)]
#[command(
    name = "fdi-lab",
    version,
    about = "Offline training and evaluation of fault detection and isolation for the two-link arm"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Train the M-ANFIS estimators and approximators, calibrate them and the observer, write a
    /// model file.
    Train(TrainArgs),
    /// Evaluate on a protocol's test split (writes DIR/eval.json, DIR/eval.txt and
    /// DIR/cases.json; v2 also the figures).
    Eval(Box<EvalArgs>),
    /// Export the estimators' training data as CSV.
    Dataset(DatasetArgs),
    /// Fit or apply a single ANFIS on CSV data (like MATLAB's anfis / evalfis).
    Anfis {
        #[command(subcommand)]
        cmd: AnfisCmd,
    },
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = dispatch(cli.cmd) {
        // One line: the error and its causes joined.
        eprintln!("fdi-lab: error: {e:#}");
        std::process::exit(1);
    }
}

fn dispatch(cmd: Cmd) -> Result<()> {
    match cmd {
        Cmd::Train(a) => cmd_train(a),
        Cmd::Eval(a) => cmd_eval(*a),
        Cmd::Dataset(a) => cmd_dataset(a),
        Cmd::Anfis { cmd } => match cmd {
            AnfisCmd::Fit(a) => cmd_fit(*a),
            AnfisCmd::Predict { model, data } => cmd_predict(model, data),
        },
    }
}

#[cfg(test)]
node::no_clashing_arguments!(Cli);
