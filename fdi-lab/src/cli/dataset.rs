//! `fdi-lab dataset`: export the estimators' training data as CSV.

use super::ProtocolArgs;
use anyhow::{bail, Context, Result};
use clap::Args;
use fdi_lab::dataset::{healthy_rows, par_map, simulate, write_csv, Row};
use fdi_lab::protocol::{Protocol, FAULT_TIME, TRAIN};
use fdi_lab::training::Bars;
use std::io::Write;
use std::path::PathBuf;

#[derive(Args)]
pub(crate) struct DatasetArgs {
    /// CSV file to write.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    protocol: ProtocolArgs,
    /// Every n-th tick (the estimators are trained on every 5th, from 1 s on).
    #[arg(long, default_value_t = 5)]
    stride: u64,
    /// Also export the faulty runs (f1..f6) of the training trajectories.
    #[arg(long)]
    faulty: bool,
    #[arg(long)]
    quiet: bool,
}

pub(crate) fn cmd_dataset(a: DatasetArgs) -> Result<()> {
    let alphas = a.protocol.alphas()?;
    if a.stride == 0 {
        bail!("--stride must be at least 1");
    }
    let protocol = Protocol::new(a.protocol.seed(), &alphas);
    let bars = Bars::new(!a.quiet);
    let faulty = if a.faulty {
        protocol.faulty_cases(TRAIN)
    } else {
        vec![]
    };
    let pb = bars.bar((TRAIN.len() + faulty.len()) as u64, "simulate");
    let mut rows = healthy_rows(&protocol, TRAIN, 1.0, a.stride, 2, || pb.inc(1));
    let stride = a.stride;
    let more: Vec<Vec<Row>> = par_map(
        &faulty,
        2,
        |_, c| {
            simulate(&protocol, c, None, |r, _| {
                (r.t >= 1.0 && r.tick % stride == 0).then_some(*r)
            })
        },
        || pb.inc(1),
    );
    pb.finish_and_clear();
    rows.extend(more.into_iter().flatten());
    let f = std::fs::File::create(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let mut w = std::io::BufWriter::new(f);
    write_csv(&mut w, &rows).with_context(|| format!("cannot write {}", a.out.display()))?;
    w.flush()?;
    println!(
        "wrote {} rows to {} (healthy runs of trajectories {}-{}{}, every {} ticks from 1 s; faults at {} s)",
        rows.len(),
        a.out.display(),
        TRAIN.start,
        TRAIN.end - 1,
        if a.faulty { " and their faulty runs" } else { "" },
        a.stride,
        FAULT_TIME
    );
    Ok(())
}
