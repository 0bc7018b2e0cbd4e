//! `freespace longterm`: the long-term map on rendered sequences, its accuracy figures
//! against their targets, its per-frame cost, and its outputs (layers, tracks, a ROS map).

use super::progress::bar;
use anyhow::Result;
use freespace_host::longterm::{self, CostMode, Options, Report};
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `freespace longterm`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Output folder (layers.gif, layers.png, tracks.jsonl, static_map.pgm/.yaml, figures.json).
    #[arg(short, long, default_value = "out/longterm")]
    pub out: PathBuf,
    /// Frames of the tracking and static sequence (10 per second).
    #[arg(long, default_value_t = 300)]
    pub frames: u32,
    /// Camera image width of the evaluation site (4:3).
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Map columns of the evaluation site (4:3 over the 8 x 6 m room).
    #[arg(long, default_value_t = 160)]
    pub cols: u32,
    /// Seed of the image noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Skip the cost measurement on the paper's configuration.
    #[arg(long)]
    pub no_cost: bool,
    /// Only measure and print the cost on the paper's configuration.
    #[arg(long, conflicts_with = "no_cost")]
    pub cost_only: bool,
    /// Print one JSON document with every figure on stdout (the text goes to stderr).
    #[arg(long)]
    pub json: bool,
}

/// Runs the scenarios (or the cost alone), prints every figure, and fails with exit code 1
/// when an accuracy target is missed.
pub fn run(a: Args) -> Result<()> {
    let cost = match (a.no_cost, a.cost_only) {
        (_, true) => CostMode::Only,
        (true, false) => CostMode::Skip,
        (false, false) => CostMode::Measure,
    };
    let opts = Options {
        out: a.out,
        frames: a.frames,
        width: a.width,
        cols: a.cols,
        seed: a.seed,
        cost,
    };
    let label = if cost == CostMode::Only {
        "cost"
    } else {
        "long-term"
    };
    if cost == CostMode::Only {
        eprintln!("cost on 4 x 640x480 -> 640x480 ...");
    }
    let pb = bar(0, label);
    let report = longterm::run(&opts, &pb)?;
    pb.finish_and_clear();
    let text = report.to_text();
    let outputs = match &report {
        Report::Evaluation { out, .. } => Some(format!("outputs in {}", out.display())),
        Report::Cost(_) => None,
    };
    let mut stdout = std::io::stdout().lock();
    if a.json {
        eprint!("{text}");
        if let Some(o) = &outputs {
            eprintln!("{o}");
        }
        writeln!(stdout, "{}", serde_json::to_string_pretty(&report)?)?;
    } else {
        write!(stdout, "{text}")?;
        if let Some(o) = &outputs {
            writeln!(stdout, "{o}")?;
        }
    }
    stdout.flush()?;
    report.check()?;
    Ok(())
}
