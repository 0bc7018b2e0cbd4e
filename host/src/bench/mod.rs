//! `freespace bench`: the kernel's speed, as ratios measured in one run (the paper's section 5.1
//! and figure 14; A. Hoover and B. D. Olsen, "A real-time occupancy map from multiple video
//! streams").
//!
//! For each configuration it builds a site (the demo's camera poses, scaled), its LUT, and
//! frames from the synthetic renderer, then measures maps per second of every variant on one
//! core, a plain read of the bytes the kernel touches (the memory limit), and the three
//! parallel decompositions on every core. Machines are noisy: only ratios within one run mean
//! something, never the absolute figures of another day.
//!
//! | file | what lives there |
//! |---|---|
//! | `config.rs` | the configurations and the sites built for them |
//! | `frames.rs` | the live frames of a configuration, the frame pool beyond the caches |
//! | `timing.rs` | timing on a shared machine: medians of batches, interleaved rounds |
//! | `memory.rs` | the memory limit: a plain read of the bytes the kernel touches |
//! | `numpy.rs` | the numpy + OpenCV way of the same map, timed by `python3` when present |
//! | `team.rs` | the parallel decompositions and the worker team that runs them |
//! | `measure.rs` | the figures of one configuration, LUT generation time |
//! | `sweep.rs` | the threshold sweep and its plot |
//! | `mod.rs` | the whole run, its report and `bench.json` |
//! | `soak.rs` | the soak run: kernel and long-term layers for many frames, allocations, peak memory |
//!
//! May use [`crate::sim`], [`crate::setup`] and [`crate::progress`]; prints nothing (the
//! figures go to the caller as [`Event`]s and in the returned [`BenchReport`]).

mod config;
mod frames;
mod measure;
mod memory;
mod numpy;
pub mod soak;
mod sweep;
mod team;
mod timing;

pub use config::{configs, make_site, Config};
pub use measure::{lutgen_seconds, run_config, ConfigResult};
pub use memory::read_bytes;
/// The plot font, for the other plots of the crate.
pub(crate) use sweep::FONT;
pub use sweep::{plot_sweep, tau_sweep, FontError, TauSweep};
pub use team::{balanced_rows, with_team, Decomposition, Team};
pub use timing::{time_interleaved, time_per_call};

use crate::progress::Progress;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// What `freespace bench` is asked to do.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Output folder for `bench.json` and `tau.png`.
    pub out: PathBuf,
    /// Time spent measuring each figure.
    pub budget: Duration,
    /// Worker threads of the parallel runs (default: every core).
    pub threads: usize,
    /// Configurations to run, by name (empty: all).
    pub only: Vec<String>,
    /// Skip the threshold sweep and its plot.
    pub no_sweep: bool,
}

/// Everything `freespace bench` measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchReport {
    /// CPU model, as the kernel reports it.
    pub cpu: String,
    /// Per configuration.
    pub configs: Vec<ConfigResult>,
    /// LUT generation of configuration (a) on one core, seconds (target < 0.2).
    pub lutgen_a_one_core_s: f64,
    /// The threshold sweep of configuration (a).
    pub tau_sweep: Option<TauSweep>,
}

/// A figure of the benchmark as soon as it is measured, for a caller that shows them while
/// the run goes on.
#[derive(Debug, Clone, Copy)]
pub enum Event<'a> {
    /// The configurations are chosen and measuring begins.
    Start {
        /// CPU model.
        cpu: &'a str,
        /// Worker threads of the parallel runs.
        threads: usize,
    },
    /// One configuration's figures.
    Config(&'a ConfigResult),
    /// LUT generation of configuration (a) on one core.
    LutGeneration {
        /// Seconds (the best of three).
        seconds: f64,
    },
    /// The threshold sweep, and where its plot was written.
    Sweep {
        /// The sweep.
        sweep: &'a TauSweep,
        /// The plot (`tau.png`).
        plot: &'a Path,
    },
}

/// The CPU model from `/proc/cpuinfo`, or `unknown`.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Runs the benchmark: every chosen configuration, LUT generation, the threshold sweep and
/// its plot (`tau.png`), then writes the report as `bench.json` and returns it. `progress`
/// sees every step's name; `on_event` receives every figure as soon as it is measured.
pub fn run(
    opts: &BenchOptions,
    progress: &dyn Progress,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<BenchReport> {
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("{}: cannot create", opts.out.display()))?;
    let all = configs();
    let chosen: Vec<&Config> = all
        .iter()
        .filter(|c| opts.only.is_empty() || opts.only.iter().any(|o| o == c.name))
        .collect();
    if chosen.is_empty() {
        anyhow::bail!(
            "no configuration named {:?}; choose from a, b, c, d, noise",
            opts.only
        );
    }
    let cpu = cpu_model();
    on_event(Event::Start {
        cpu: &cpu,
        threads: opts.threads,
    });
    let mut results = Vec::new();
    for cfg in chosen {
        let r = run_config(cfg, opts.budget, opts.threads, progress)?;
        on_event(Event::Config(&r));
        results.push(r);
    }
    progress.set_message("LUT generation");
    let lutgen_a = lutgen_seconds(&all[0])?;
    on_event(Event::LutGeneration { seconds: lutgen_a });
    let sweep = if opts.no_sweep {
        None
    } else {
        let s = tau_sweep(&all[0], opts.budget / 2, opts.threads, progress)?;
        let png = opts.out.join("tau.png");
        plot_sweep(&s, &png)?;
        on_event(Event::Sweep {
            sweep: &s,
            plot: &png,
        });
        Some(s)
    };
    let report = BenchReport {
        cpu,
        configs: results,
        lutgen_a_one_core_s: lutgen_a,
        tau_sweep: sweep,
    };
    let json = opts.out.join("bench.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("{}: cannot write", json.display()))?;
    Ok(report)
}
