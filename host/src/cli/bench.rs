//! `freespace bench`: the kernel benchmark.

use super::out::outln;
use super::progress::Bar;
use anyhow::Result;
use freespace_host::bench::{self, Event};
use std::path::PathBuf;
use std::time::Duration;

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
    /// Print the report (as in bench.json) as one JSON document on standard output; the
    /// figures as text go to standard error.
    #[arg(long)]
    json: bool,
}

/// Runs the benchmark and prints its figures as they are measured.
pub fn run(a: Args) -> Result<()> {
    if cfg!(debug_assertions) {
        eprintln!("warning: this is a debug build; run `cargo run --release -p freespace-host -- bench` for real figures");
    }
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let opts = bench::BenchOptions {
        out: a.out,
        budget: Duration::from_millis(a.budget_ms),
        threads,
        only: a.only,
        no_sweep: a.no_sweep,
    };
    // Prose goes to standard output, or to standard error when that carries the JSON.
    let json = a.json;
    let say = |text: &str| {
        if json {
            eprint!("{text}");
        } else {
            super::out::text_or_exit(format_args!("{text}"));
        }
    };
    let spinner = indicatif::ProgressBar::new_spinner();
    spinner.enable_steady_tick(Duration::from_millis(120));
    let pb = Bar(spinner);
    let report = bench::run(&opts, &pb, &mut |e| pb.suspend(|| say(&event_text(e))))?;
    pb.finish_and_clear();
    say(&format!(
        "wrote {}\n",
        opts.out.join("bench.json").display()
    ));
    if json {
        outln!("{}", serde_json::to_string_pretty(&report)?)?;
    }
    Ok(())
}

/// The lines printed for a figure of the benchmark.
fn event_text(e: Event<'_>) -> String {
    match e {
        Event::Start { cpu, threads } => {
            format!("cpu: {cpu}; {threads} worker threads for the parallel runs\n")
        }
        Event::Config(r) => r.to_text(),
        Event::LutGeneration { seconds } => format!(
            "LUT generation for (a) on one core: {:.0} ms (target < 200 ms)\n",
            seconds * 1e3
        ),
        Event::Sweep { sweep, plot } => format!(
            "maps per second against tau (config a), plotted in {}:\n{}",
            plot.display(),
            sweep.to_text()
        ),
    }
}
