//! `freespace bench`: the kernel benchmark.

use anyhow::Result;
use freespace_host::bench;
use std::path::PathBuf;

/// Arguments of `freespace bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(short, long, default_value = "out/bench")]
    out: PathBuf,
    /// Milliseconds spent measuring each figure.
    #[arg(long, default_value_t = 400)]
    budget_ms: u64,
    /// Worker threads for the parallel runs [default: every core].
    #[arg(long)]
    threads: Option<usize>,
    /// Only these configurations (a, b, c, d, noise).
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Skip the threshold sweep.
    #[arg(long)]
    no_sweep: bool,
}

/// Runs the benchmark and prints its figures.
pub fn run(a: Args) -> Result<()> {
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    bench::run(&bench::BenchOptions {
        out: a.out,
        budget: std::time::Duration::from_millis(a.budget_ms),
        threads,
        only: a.only,
        no_sweep: a.no_sweep,
    })?;
    Ok(())
}
