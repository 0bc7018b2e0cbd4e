//! The per-frame cost of the layers: the time of each stage of a frame ([`StepTime`]) and the
//! cost on the paper's configuration, 4 cameras of 640x480 onto a 640x480 map ([`costs`]),
//! as a share of the kernel's time. Its target: the layers take at most 20% of the kernel.
//!
//! Uses [`super::pipeline`] and [`super::scenario`].

use super::pipeline::{plane_luts, Pipeline, PipelineOptions, SiteLuts};
use super::scenario::{refs, scene_at, Rig};
use crate::progress::Progress;
use anyhow::Result;
use std::fmt::Write as _;

/// The layers' share of the kernel's time not to exceed, %.
pub const COST_TARGET_PCT: f64 = 20.0;
/// Frames of the cost measurement, each run three times per configuration.
const COST_FRAMES: u32 = 40;
/// Progress steps of [`costs`]: the frames rendered, then two configurations of three passes.
pub const COST_STEPS: u64 = COST_FRAMES as u64 * (1 + 2 * 3);

/// Seconds spent in one frame, by stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StepTime {
    /// Background adaptation of every camera (and the distrusted backgrounds).
    pub background: f64,
    /// The kernel (fast variant): the reference the layers' cost is measured against.
    pub kernel: f64,
    /// Kernel cells merged into layer cells ([`freespace_core::layers::blocks`]).
    pub blocks: f64,
    /// The temporal filter and the static layer, one pass over the cells
    /// ([`freespace_core::layers::active`]).
    pub active: f64,
    /// Obstacle extraction.
    pub obstacles: f64,
    /// Heights from the planes.
    pub heights: f64,
    /// Tracking.
    pub tracking: f64,
}

impl StepTime {
    /// Names of the layer stages, in the order of [`StepTime::stages`].
    pub const STAGES: [&'static str; 6] = [
        "background",
        "blocks",
        "filter + static",
        "obstacles",
        "heights",
        "tracking",
    ];

    /// The layer stages (everything but the kernel), in the order of [`StepTime::STAGES`].
    pub fn stages(&self) -> [f64; 6] {
        [
            self.background,
            self.blocks,
            self.active,
            self.obstacles,
            self.heights,
            self.tracking,
        ]
    }

    /// Each stage of `times` (the kernel's included), reduced by `reduce` over that stage's
    /// values.
    fn each(times: &[StepTime], reduce: impl Fn(Vec<f64>) -> f64) -> StepTime {
        let stage = |f: fn(&StepTime) -> f64| reduce(times.iter().map(f).collect());
        StepTime {
            background: stage(|t| t.background),
            kernel: stage(|t| t.kernel),
            blocks: stage(|t| t.blocks),
            active: stage(|t| t.active),
            obstacles: stage(|t| t.obstacles),
            heights: stage(|t| t.heights),
            tracking: stage(|t| t.tracking),
        }
    }

    /// Every layer on top of the kernel: the sum of the layer stages.
    pub fn layers(&self) -> f64 {
        self.stages().iter().sum()
    }
}

/// The per-frame cost of the layers on the paper's configuration: medians over frames,
/// seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Cost {
    /// Median time of each stage (the kernel's included).
    pub stages: StepTime,
    /// Median time of all layer stages together, per frame.
    pub layers: f64,
    /// Mean time of all layer stages together, per frame (heights run in some frames only).
    pub layers_mean: f64,
    /// Mean time of each stage (the kernel's included).
    pub means: StepTime,
    /// Side of the layer cells, mm.
    pub layer_cell_mm: f64,
}

impl Cost {
    /// The layers' time over the kernel's, %.
    pub fn percent(&self) -> f64 {
        100.0 * self.layers / self.stages.kernel
    }
}

/// The cost figures of one measurement, named as in the evaluation's figures.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CostFigures {
    /// Per-frame cost of the layers over the kernel's time, default layers, %.
    pub cost_pct: f64,
    /// Per-stage times behind `cost_pct`, seconds.
    pub cost: Cost,
    /// The same with the layers at the kernel's cells (no blocks), for comparison.
    pub cost_kernel_cells: Cost,
}

impl CostFigures {
    /// The figures of the default layers `cost` and the layers at the kernel's cells.
    pub fn new(cost: Cost, kernel_cells: Cost) -> CostFigures {
        CostFigures {
            cost_pct: cost.percent(),
            cost,
            cost_kernel_cells: kernel_cells,
        }
    }

    /// The figures as text ([`cost_text`]).
    pub fn to_text(&self) -> String {
        cost_text(&self.cost, &self.cost_kernel_cells)
    }
}

/// The cost figures as text: the default layers (`c`) against the 20% target, per stage, and
/// the layers at the kernel's cells (`k`) for comparison.
pub fn cost_text(c: &Cost, k: &Cost) -> String {
    let mut s = String::new();
    let p = c.percent();
    let _ = writeln!(
        s,
        "per-frame cost, 4 x 640x480 -> 640x480 map, layers at {} mm: layers {:.3} ms vs kernel {:.3} ms = {p:.1}% (target <= {COST_TARGET_PCT}%) {}",
        c.layer_cell_mm,
        c.layers * 1e3,
        c.stages.kernel * 1e3,
        if p <= COST_TARGET_PCT { "ok" } else { "MISSED" }
    );
    for ((name, t), m) in StepTime::STAGES
        .iter()
        .zip(c.stages.stages())
        .zip(c.means.stages())
    {
        let _ = writeln!(
            s,
            "  {name}: {:.3} ms = {:.1}% of the kernel (mean {:.3} ms)",
            t * 1e3,
            100.0 * t / c.stages.kernel,
            m * 1e3
        );
    }
    let _ = writeln!(
        s,
        "  means over the frames: layers {:.3} ms vs kernel {:.3} ms = {:.1}%",
        c.layers_mean * 1e3,
        c.means.kernel * 1e3,
        100.0 * c.layers_mean / c.means.kernel
    );
    let _ = writeln!(
        s,
        "  for comparison, layers at the kernel's {} mm cells: {:.3} ms vs kernel {:.3} ms = {:.1}%",
        k.layer_cell_mm,
        k.layers * 1e3,
        k.stages.kernel * 1e3,
        k.percent()
    );
    s
}

/// The cost for the paper's configuration (4 cameras 640x480, 640x480 map) with the default
/// options, then with the layers at the kernel's cells, on the same 40 rendered frames of the
/// demo scene with the placed object, each run three times (the first pass warms up).
/// Advances `progress` by [`COST_STEPS`].
pub fn costs(seed: u64, progress: &dyn Progress) -> Result<CostFigures> {
    let dir = tempfile::tempdir()?;
    let rig = Rig::new(640, 640, seed, dir.path())?;
    let luts = plane_luts(&rig.site, true)?;
    let frames: Vec<Vec<Vec<u8>>> = (0..COST_FRAMES)
        .map(|f| {
            let live = rig.render(&scene_at(&rig.scene, f, true), f, 1.0);
            progress.advance(1);
            live
        })
        .collect();
    let c = cost(&rig, &luts, &frames, PipelineOptions::default(), progress)?;
    let kernel_cells = PipelineOptions {
        layer_cell: 0.0,
        ..PipelineOptions::default()
    };
    let k = cost(&rig, &luts, &frames, kernel_cells, progress)?;
    Ok(CostFigures::new(c, k))
}

/// The cost of a pipeline with `opts` on `rig` over `frames`, run three times (the first pass
/// warms up and is not counted): the median and the mean per stage and of the layers' total.
fn cost(
    rig: &Rig,
    luts: &SiteLuts,
    frames: &[Vec<Vec<u8>>],
    opts: PipelineOptions,
    progress: &dyn Progress,
) -> Result<Cost> {
    let mut p = Pipeline::new(&rig.site, luts, &rig.backgrounds, opts)?;
    let mut times = Vec::new();
    for pass in 0..3 {
        for fr in frames {
            let t = p.step(&refs(fr))?;
            if pass > 0 {
                times.push(t);
            }
        }
        progress.advance(frames.len() as u64);
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let layers = || times.iter().map(StepTime::layers).collect::<Vec<f64>>();
    Ok(Cost {
        stages: StepTime::each(&times, median),
        layers: median(layers()),
        layers_mean: mean(layers()),
        means: StepTime::each(&times, mean),
        layer_cell_mm: p.grid.cell_size,
    })
}
