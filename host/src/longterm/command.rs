//! `freespace longterm` as a library call: [`run`] takes [`Options`], evaluates (or only
//! measures the cost), writes the outputs folder and returns a [`Report`]; the command line
//! prints it and turns missed targets into its exit code ([`Report::check`]).
//!
//! Uses [`super::evaluation`] and [`super::cost`].

use super::cost::{self, CostFigures, COST_STEPS};
use super::evaluation::{evaluate, EvalOptions, Figures};
use crate::check::CheckFailed;
use crate::progress::Progress;
use anyhow::{Context, Result};
use std::path::PathBuf;

/// Whether the per-frame cost on the paper's configuration is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CostMode {
    /// Evaluate accuracy and measure the cost.
    Measure,
    /// Evaluate accuracy only.
    Skip,
    /// Measure the cost only (no scenarios, no outputs).
    Only,
}

/// What `freespace longterm` is asked to do.
#[derive(Debug, Clone)]
pub struct Options {
    /// Output folder: `layers.gif`, `layers.png`, `tracks.jsonl`, `static_map.pgm` + `.yaml`,
    /// `static_layer.bin`, `figures.json`.
    pub out: PathBuf,
    /// Frames of the tracking and static sequence.
    pub frames: u32,
    /// Camera image width of the evaluation site (4:3).
    pub width: u32,
    /// Map columns of the evaluation site (4:3 over the 8 x 6 m room).
    pub cols: u32,
    /// Seed of the image noise.
    pub seed: u64,
    /// The cost measurement.
    pub cost: CostMode,
}

/// What a run measured.
#[derive(Debug, Clone, serde::Serialize)]
#[serde(tag = "run", rename_all = "snake_case")]
pub enum Report {
    /// The scenarios ran: every figure, the targets missed, and where the outputs are.
    Evaluation {
        /// Every figure (also in `figures.json`).
        figures: Box<Figures>,
        /// Names of the accuracy targets missed (empty when all are met).
        missed: Vec<&'static str>,
        /// The outputs folder.
        out: PathBuf,
    },
    /// Only the per-frame cost was measured.
    Cost(Box<CostFigures>),
}

impl Report {
    /// The figures as text, each with its target.
    pub fn to_text(&self) -> String {
        match self {
            Report::Evaluation { figures, .. } => figures.to_text(),
            Report::Cost(c) => c.to_text(),
        }
    }

    /// Passes when every accuracy target is met ([`Figures::check`]); the cost alone has no
    /// check.
    pub fn check(&self) -> Result<(), CheckFailed> {
        match self {
            Report::Evaluation { figures, .. } => figures.check(),
            Report::Cost(_) => Ok(()),
        }
    }
}

/// Runs `freespace longterm`: the cost alone, or every scenario with the outputs written into
/// `opts.out` (created if needed), `figures.json` among them.
pub fn run(opts: &Options, progress: &dyn Progress) -> Result<Report> {
    if opts.cost == CostMode::Only {
        progress.set_length(COST_STEPS);
        return Ok(Report::Cost(Box::new(cost::costs(opts.seed, progress)?)));
    }
    let figures = evaluate(
        &EvalOptions {
            width: opts.width,
            cols: opts.cols,
            frames: opts.frames,
            seed: opts.seed,
            cost: opts.cost == CostMode::Measure,
            out: Some(opts.out.clone()),
        },
        progress,
    )?;
    let p = opts.out.join("figures.json");
    std::fs::write(&p, serde_json::to_string_pretty(&figures)?)
        .with_context(|| format!("{}: cannot write", p.display()))?;
    Ok(Report::Evaluation {
        missed: figures.missed(),
        figures: Box::new(figures),
        out: opts.out.clone(),
    })
}
