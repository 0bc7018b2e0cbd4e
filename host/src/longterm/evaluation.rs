//! The scenarios of the long-term map, run and scored against ground truth: tracking, heights
//! and the static layer on the demo scene with an object placed and left; a lighting ramp;
//! a sudden light switch; optionally the per-frame cost. [`evaluate`] returns every figure
//! ([`Figures`]) and [`Figures::check`] compares them with their targets.
//!
//! Uses [`super::pipeline`], [`super::scenario`], [`super::cost`], [`super::outputs`] and
//! [`crate::sim::scene`] for the ground truth.

use super::cost::{self, cost_text, Cost, COST_STEPS};
use super::outputs::Sequence;
use super::pipeline::{plane_luts, Pipeline, PipelineOptions, SiteLuts};
use super::scenario::{brighten, placed_object, refs, scene_at, Rig, PLACED_AT};
use super::{FPS, PLANES};
use crate::check::CheckFailed;
use crate::progress::Progress;
use crate::sim::scene::{self, Coverage, Scene};
use anyhow::{Context, Result};
use freespace_core::layers::background::BackgroundParams;
use freespace_core::layers::statics::StaticLayer;
use freespace_core::map::{Cell, Grid, OccupancyMap};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Largest mean distance of a track from its object, cells.
pub const POSITION_TARGET_CELLS: f64 = 1.5;
/// The placed object must be static within this factor of the static time.
pub const STATIC_SLACK: f64 = 1.1;
/// Largest share of floor cells falsely occupied under changing light, %.
pub const FALSE_TARGET_PCT: f64 = 1.0;

/// Sizes of an evaluation.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Camera image width (the height is 3/4 of it).
    pub width: u32,
    /// Map columns (rows are 3/4); cell size is the 8 m room over the columns.
    pub cols: u32,
    /// Frames of the tracking and static sequence.
    pub frames: u32,
    /// Seed of the image noise.
    pub seed: u64,
    /// Also measure the per-frame cost on the paper's configuration (4 x 640x480 -> 640x480).
    pub cost: bool,
    /// Write pictures, the JSON lines and the ROS map into this folder.
    pub out: Option<PathBuf>,
}

impl EvalOptions {
    /// Progress steps of [`evaluate`]: frames of every scenario (and of the cost).
    pub fn steps(&self) -> u64 {
        let relearn = BackgroundParams::default().relearn_frames as u32;
        let scenarios = self.frames + ramp_frames() + 20 + switch_at() + 3 * relearn;
        scenarios as u64 + if self.cost { COST_STEPS } else { 0 }
    }
}

/// Frames of the brightness ramp.
fn ramp_frames() -> u32 {
    (10.0 * FPS) as u32
}

/// Frame of the light switch.
fn switch_at() -> u32 {
    (3.0 * FPS) as u32
}

/// Every accuracy figure of the long-term map, and its cost when measured.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Figures {
    /// Layer cell size, mm.
    pub cell_mm: f64,
    /// Kernel cell size, mm.
    pub kernel_cell_mm: f64,
    /// Frames of the tracking sequence.
    pub frames: u32,
    /// Id switches of obstacles in view and more than two cells apart.
    pub id_switches: u32,
    /// Frames (object x frame) evaluated for tracking.
    pub track_samples: u32,
    /// Of those, frames without a confirmed track near the object.
    pub track_misses: u32,
    /// Mean position error of tracked obstacles, cells.
    pub mean_position_error_cells: f64,
    /// Mean height error, mm.
    pub mean_height_error_mm: f64,
    /// Largest height error, mm.
    pub max_height_error_mm: f64,
    /// Plane spacing, mm.
    pub plane_spacing_mm: f64,
    /// Per moving object: name, true height, mean estimated height (mm).
    pub heights: Vec<(String, f64, f64)>,
    /// Static time, s.
    pub static_time_s: f64,
    /// Time from placing the object to 90% of its footprint static, s.
    pub static_latency_s: Option<f64>,
    /// Largest number of static cells away from the placed object (walking people), any frame.
    pub static_cells_elsewhere: usize,
    /// Lighting ramp: largest share of floor cells falsely occupied, with adaptation, %.
    pub ramp_false_pct: f64,
    /// The same without adaptation, %.
    pub ramp_false_pct_fixed: f64,
    /// Sudden switch: frames until the cameras are trusted again and false occupancy is at
    /// most 1%.
    pub switch_recovery_frames: Option<u32>,
    /// The configured re-learn time, frames.
    pub relearn_frames: u32,
    /// Largest false occupancy of the active layer during the re-learning, %.
    pub switch_false_pct_during: f64,
    /// Per-frame cost of the layers over the kernel's time, paper configuration, %.
    pub cost_pct: Option<f64>,
    /// Per-stage times behind `cost_pct`, seconds.
    pub cost: Option<Cost>,
    /// The same with the layers at the kernel's cells (12.5 mm, no blocks), for comparison.
    pub cost_kernel_cells: Option<Cost>,
    /// Static layer survives save and load.
    pub static_round_trip: bool,
    /// What did not fit the obstacle capacities over the tracking sequence.
    pub slot_overflow: super::pipeline::SlotOverflow,
}

fn ok(b: bool) -> &'static str {
    if b {
        "ok"
    } else {
        "MISSED"
    }
}

impl Figures {
    /// Track continuity: no id switches of objects apart.
    pub fn tracks_continuous(&self) -> bool {
        self.id_switches == 0
    }

    /// Position: the mean error is at most [`POSITION_TARGET_CELLS`].
    pub fn positions_accurate(&self) -> bool {
        self.mean_position_error_cells <= POSITION_TARGET_CELLS
    }

    /// Heights: the largest error is at most the plane spacing.
    pub fn heights_accurate(&self) -> bool {
        self.max_height_error_mm <= self.plane_spacing_mm
    }

    /// Static layer: the placed object is static within [`STATIC_SLACK`] times the static time.
    pub fn static_in_time(&self) -> bool {
        self.static_latency_s
            .is_some_and(|l| l <= STATIC_SLACK * self.static_time_s)
    }

    /// Static layer: walking people leave no static cells.
    pub fn static_only_placed(&self) -> bool {
        self.static_cells_elsewhere == 0
    }

    /// Lighting ramp: at most [`FALSE_TARGET_PCT`] of the floor falsely occupied.
    pub fn ramp_adapted(&self) -> bool {
        self.ramp_false_pct <= FALSE_TARGET_PCT
    }

    /// Light switch: recovered within the re-learn time.
    pub fn switch_recovered(&self) -> bool {
        self.switch_recovery_frames
            .is_some_and(|r| r <= self.relearn_frames)
    }

    /// Every accuracy target: the figure's name and whether it is met.
    pub fn targets(&self) -> [(&'static str, bool); 8] {
        [
            ("track continuity", self.tracks_continuous()),
            ("position error", self.positions_accurate()),
            ("height error", self.heights_accurate()),
            ("static latency", self.static_in_time()),
            ("static cells of walking people", self.static_only_placed()),
            ("static layer saved and loaded", self.static_round_trip),
            ("lighting ramp false occupancy", self.ramp_adapted()),
            ("light switch recovery", self.switch_recovered()),
        ]
    }

    /// The names of the targets missed.
    pub fn missed(&self) -> Vec<&'static str> {
        self.targets()
            .into_iter()
            .filter(|t| !t.1)
            .map(|t| t.0)
            .collect()
    }

    /// Passes when every accuracy target is met (the cost is reported, not checked: it
    /// depends on the machine and the build).
    pub fn check(&self) -> Result<(), CheckFailed> {
        let missed = self.missed();
        if missed.is_empty() {
            Ok(())
        } else {
            Err(CheckFailed(format!(
                "long-term map: {} of {} accuracy targets missed: {}",
                missed.len(),
                self.targets().len(),
                missed.join(", ")
            )))
        }
    }

    /// The figures as text, each with its target.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "long-term map, {} frames at {FPS} fps, layer cells of {} mm over kernel cells of {} mm",
            self.frames, self.cell_mm, self.kernel_cell_mm
        );
        s += &self.tracking_text();
        let o = &self.slot_overflow;
        let _ = writeln!(
            s,
            "obstacle capacity: {} frames overflowed, {} runs and {} obstacles dropped",
            o.frames, o.runs_dropped, o.obstacles_dropped
        );
        s += &self.static_text();
        s += &self.lighting_text();
        match (&self.cost, &self.cost_kernel_cells) {
            (Some(c), Some(k)) => s += &cost_text(c, k),
            _ => {
                let _ = writeln!(s, "per-frame cost: not measured (--no-cost)");
            }
        }
        s
    }

    fn tracking_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "track continuity: {} id switches over {} object-frames apart by > 2 cells ({} without a track) (target 0) {}",
            self.id_switches,
            self.track_samples,
            self.track_misses,
            ok(self.tracks_continuous())
        );
        let _ = writeln!(
            s,
            "position error: mean {:.2} cells (target <= {POSITION_TARGET_CELLS}) {}",
            self.mean_position_error_cells,
            ok(self.positions_accurate())
        );
        let _ = writeln!(
            s,
            "height error: mean {:.0} mm, max {:.0} mm (target <= plane spacing {:.0} mm) {}",
            self.mean_height_error_mm,
            self.max_height_error_mm,
            self.plane_spacing_mm,
            ok(self.heights_accurate())
        );
        for (n, t, e) in &self.heights {
            let _ = writeln!(s, "  {n}: true {t:.0} mm, estimated {e:.0} mm");
        }
        s
    }

    fn static_text(&self) -> String {
        let mut s = String::new();
        match self.static_latency_s {
            Some(l) => {
                let _ = writeln!(
                    s,
                    "static: placed object static after {l:.1} s for a static time of {:.1} s (target <= {:.1} s) {}",
                    self.static_time_s,
                    STATIC_SLACK * self.static_time_s,
                    ok(self.static_in_time())
                );
            }
            None => {
                let _ = writeln!(s, "static: placed object never became static MISSED");
            }
        }
        let _ = writeln!(
            s,
            "static: walking people: {} static cells away from the placed object (target 0) {}",
            self.static_cells_elsewhere,
            ok(self.static_only_placed())
        );
        let _ = writeln!(
            s,
            "static layer saved and loaded back identical: {}",
            ok(self.static_round_trip)
        );
        s
    }

    fn lighting_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "lighting ramp +20% over 10 s: {:.3}% of floor cells falsely occupied at most (target <= {FALSE_TARGET_PCT}%) {} (fixed backgrounds: {:.1}%)",
            self.ramp_false_pct,
            ok(self.ramp_adapted()),
            self.ramp_false_pct_fixed
        );
        match self.switch_recovery_frames {
            Some(r) => {
                let _ = writeln!(
                    s,
                    "light switch (-40%): recovered in {r} frames ({:.1} s), re-learn time {} frames (target <= it) {}; active layer during re-learning: {:.3}% falsely occupied",
                    r as f64 / FPS,
                    self.relearn_frames,
                    ok(self.switch_recovered()),
                    self.switch_false_pct_during
                );
            }
            None => {
                let _ = writeln!(s, "light switch: never recovered MISSED");
            }
        }
        s
    }
}

/// Gap between two boxes' footprints (0 when they overlap), mm.
fn gap(a: &scene::Aabb, b: &scene::Aabb) -> f64 {
    let dx = (a.min[0] - b.max[0]).max(b.min[0] - a.max[0]).max(0.0);
    let dy = (a.min[1] - b.max[1]).max(b.min[1] - a.max[1]).max(0.0);
    dx.hypot(dy)
}

/// Share (%) of seen floor cells occupied in `test` but free in `reference`.
fn false_pct(test: &OccupancyMap<Vec<u8>>, reference: &OccupancyMap<Vec<u8>>) -> f64 {
    let mut seen = 0usize;
    let mut wrong = 0usize;
    for (t, r) in test.cells().zip(reference.cells()) {
        if r != Cell::Unknown {
            seen += 1;
            wrong += (t == Cell::Occupied && r == Cell::Free) as usize;
        }
    }
    100.0 * wrong as f64 / seen.max(1) as f64
}

/// Runs every scenario and returns the figures (see the module documentation); advances
/// `progress` by [`EvalOptions::steps`] after announcing them.
pub fn evaluate(opts: &EvalOptions, progress: &dyn Progress) -> Result<Figures> {
    progress.set_length(opts.steps());
    let dir = tempfile::tempdir()?;
    let rig = Rig::new(opts.width, opts.cols, opts.seed, dir.path())?;
    let luts = plane_luts(&rig.site, true)?;
    let grid = PipelineOptions::default()
        .block_rule(&rig.site.grid)
        .grid(&rig.site.grid);
    let mut fig = Figures {
        cell_mm: grid.cell_size,
        kernel_cell_mm: rig.site.grid.cell_size,
        frames: opts.frames,
        plane_spacing_mm: (PLANES[1] - PLANES[0]) as f64,
        static_time_s: PipelineOptions::default().static_frames as f64 / FPS,
        relearn_frames: BackgroundParams::default().relearn_frames as u32,
        ..Figures::default()
    };
    static_sequence(&rig, &luts, &grid, opts, &mut fig, progress)?;
    let no_height = luts.floor_only()?;
    lighting_ramp(&rig, &no_height, &mut fig, progress)?;
    light_switch(&rig, &no_height, &mut fig, progress)?;
    if opts.cost {
        let c = cost::costs(opts.seed, progress)?;
        fig.cost_pct = Some(c.cost_pct);
        fig.cost = Some(c.cost);
        fig.cost_kernel_cells = Some(c.cost_kernel_cells);
    }
    Ok(fig)
}

/// Tracking, heights and the static layer: the demo's people, chair and robot, and an object
/// placed at [`PLACED_AT`] and left. Scores into `fig`; writes the outputs when asked.
fn static_sequence(
    rig: &Rig,
    luts: &SiteLuts,
    grid: &Grid,
    opts: &EvalOptions,
    fig: &mut Figures,
    progress: &dyn Progress,
) -> Result<()> {
    let mut p = Pipeline::new(
        &rig.site,
        luts,
        &rig.backgrounds,
        PipelineOptions::default(),
    )?;
    let mut score = TrackScore::new(rig.scene.obstacles.len());
    let placed_frame = (PLACED_AT * FPS) as u32;
    let mut sequence = opts
        .out
        .as_ref()
        .map(|_| Sequence::new(2, (640 / grid.cols).max(2)));
    let placed_box = placed_object().aabb(0);
    for f in 0..opts.frames {
        let scene = scene_at(&rig.scene, f, true);
        let live = rig.render(&scene, f, 1.0);
        p.step(&refs(&live))?;
        progress.advance(1);
        if let Some(s) = &mut sequence {
            s.push(&p, f);
        }
        if f >= placed_frame && fig.static_latency_s.is_none() && placed_static(rig, grid, &p, f) {
            fig.static_latency_s = Some((f - placed_frame) as f64 / FPS);
        }
        let elsewhere = static_elsewhere(grid, &p, &placed_box);
        fig.static_cells_elsewhere = fig.static_cells_elsewhere.max(elsewhere);
        if f >= 5 {
            let mut boxes = rig.scene.boxes(f);
            boxes.push(placed_box);
            score.frame(&p, &boxes, grid.cell_size);
        }
    }
    score.finish(&rig.scene, fig);
    fig.slot_overflow = p.slot_overflow;
    let saved = round_trip(&p, grid, fig)?;
    if let (Some(out), Some(sequence)) = (&opts.out, &sequence) {
        std::fs::create_dir_all(out)
            .with_context(|| format!("{}: cannot create", out.display()))?;
        let bin = out.join("static_layer.bin");
        std::fs::write(&bin, &saved).with_context(|| format!("{}: cannot write", bin.display()))?;
        sequence.write(out, &p, sequence.pictures().saturating_sub(1), 200)?;
    }
    Ok(())
}

/// Whether 90% of the placed object's fully covered cells are static at `frame`.
fn placed_static(rig: &Rig, grid: &Grid, p: &Pipeline<'_>, frame: u32) -> bool {
    let only_placed = Scene {
        obstacles: vec![placed_object()],
        ..rig.scene.clone()
    };
    let t = scene::ground_truth(grid, &only_placed, frame);
    let full: Vec<usize> = (0..grid.cell_count())
        .filter(|&i| t.coverage[i] == Coverage::Full)
        .collect();
    let st = full.iter().filter(|&&i| p.statics.is_static(i)).count();
    !full.is_empty() && st * 10 >= full.len() * 9
}

/// Static cells more than a metre away from the placed object's box.
fn static_elsewhere(grid: &Grid, p: &Pipeline<'_>, placed: &scene::Aabb) -> usize {
    let margin = 1000.0;
    (0..grid.cell_count())
        .filter(|&i| p.statics.is_static(i))
        .filter(|&i| {
            let (x, y) = grid.cell_centre(
                (i % grid.cols as usize) as u32,
                (i / grid.cols as usize) as u32,
            );
            !(x > placed.min[0] - margin
                && x < placed.max[0] + margin
                && y > placed.min[1] - margin
                && y < placed.max[1] + margin)
        })
        .count()
}

/// Saves the static layer and loads it back; records whether it survived (and is not empty).
/// Returns the saved bytes.
fn round_trip(p: &Pipeline<'_>, grid: &Grid, fig: &mut Figures) -> Result<Vec<u8>> {
    let mut saved = vec![0u8; p.statics.saved_len()];
    p.statics.save(&mut saved)?;
    let mut restored = StaticLayer::new(grid.cols, grid.rows, 1, 1, vec![0u16; grid.cell_count()])?;
    restored.load(&saved)?;
    fig.static_round_trip = (0..grid.cell_count())
        .all(|i| restored.is_static(i) == p.statics.is_static(i))
        && p.statics.static_count() > 0;
    Ok(saved)
}

/// The tracking and height scores of the moving objects, gathered frame by frame.
struct TrackScore {
    /// Per object: the id of the track that followed it last, while it was apart.
    last_id: Vec<Option<u32>>,
    err_sum: f64,
    err_n: u32,
    samples: u32,
    misses: u32,
    switches: u32,
    /// Height errors, mm.
    h_err: Vec<f64>,
    /// Per object: its estimated heights, mm.
    h_per: Vec<Vec<f64>>,
}

impl TrackScore {
    fn new(moving: usize) -> TrackScore {
        TrackScore {
            last_id: vec![None; moving],
            err_sum: 0.0,
            err_n: 0,
            samples: 0,
            misses: 0,
            switches: 0,
            h_err: Vec::new(),
            h_per: vec![Vec::new(); moving],
        }
    }

    /// Scores a frame: `boxes` are the true boxes, the moving objects first, then the placed
    /// one; `cell` the layer cell size, mm.
    fn frame(&mut self, p: &Pipeline<'_>, boxes: &[scene::Aabb], cell: f64) {
        for k in 0..self.last_id.len() {
            let b = boxes[k];
            let apart = boxes
                .iter()
                .enumerate()
                .all(|(j, o)| j == k || gap(&b, o) > 2.0 * cell);
            if apart {
                self.object(k, p, boxes, cell);
            } else {
                self.last_id[k] = None;
            }
        }
    }

    /// Scores object `k`, apart from the others: the nearest confirmed track within its
    /// radius and three cells follows it; its height counts when its blob holds no other
    /// object.
    fn object(&mut self, k: usize, p: &Pipeline<'_>, boxes: &[scene::Aabb], cell: f64) {
        let b = boxes[k];
        let c = [(b.min[0] + b.max[0]) / 2.0, (b.min[1] + b.max[1]) / 2.0];
        let radius = (b.max[0] - b.min[0]).hypot(b.max[1] - b.min[1]) / 2.0 + 3.0 * cell;
        let near = p
            .confirmed()
            .map(|t| {
                (
                    t,
                    (t.position[0] as f64 - c[0]).hypot(t.position[1] as f64 - c[1]),
                )
            })
            .filter(|(_, d)| *d <= radius)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        self.samples += 1;
        let Some((t, d)) = near else {
            self.misses += 1;
            return;
        };
        if self.last_id[k].is_some_and(|id| id != t.id) {
            self.switches += 1;
        }
        self.last_id[k] = Some(t.id);
        self.err_sum += d / cell;
        self.err_n += 1;
        // A height is the blob's: judge it only when the blob holds no other object.
        let shared = t
            .obstacle
            .and_then(|o| p.obstacles().get(o as usize))
            .is_none_or(|o| {
                boxes.iter().enumerate().any(|(j, q)| {
                    j != k
                        && q.min[0] < o.aabb[2] as f64
                        && q.max[0] > o.aabb[0] as f64
                        && q.min[1] < o.aabb[3] as f64
                        && q.max[1] > o.aabb[1] as f64
                })
            });
        if let (Some(h), false) = (t.height, shared) {
            self.h_err.push((h as f64 - b.max[2]).abs());
            self.h_per[k].push(h as f64);
        }
    }

    /// The scores into `fig`; `scene` names the moving objects.
    fn finish(self, scene: &Scene, fig: &mut Figures) {
        fig.id_switches = self.switches;
        fig.track_samples = self.samples;
        fig.track_misses = self.misses;
        fig.mean_position_error_cells = self.err_sum / self.err_n.max(1) as f64;
        fig.mean_height_error_mm = self.h_err.iter().sum::<f64>() / self.h_err.len().max(1) as f64;
        fig.max_height_error_mm = self.h_err.iter().copied().fold(0.0, f64::max);
        fig.heights = scene
            .obstacles
            .iter()
            .zip(&self.h_per)
            .map(|(o, h)| {
                (
                    o.name.clone(),
                    o.size[2],
                    h.iter().sum::<f64>() / h.len().max(1) as f64,
                )
            })
            .collect();
    }
}

/// Fixed backgrounds (the paper's), the reference of the lighting scenarios.
fn fixed() -> PipelineOptions {
    PipelineOptions {
        adapt: false,
        ..PipelineOptions::default()
    }
}

/// Lighting ramp: +20% over 10 s, people moving; against fixed light and backgrounds.
fn lighting_ramp(
    rig: &Rig,
    luts: &SiteLuts,
    fig: &mut Figures,
    progress: &dyn Progress,
) -> Result<()> {
    let ramp_frames = ramp_frames();
    let new = |opts| Pipeline::new(&rig.site, luts, &rig.backgrounds, opts);
    let mut reference = new(fixed())?;
    let mut adapted = new(PipelineOptions::default())?;
    let mut unadapted = new(fixed())?;
    for f in 0..ramp_frames + 20 {
        let gain = 1.0 + 0.2 * (f as f64 / ramp_frames as f64).min(1.0);
        let live = rig.render(&rig.scene, f, 1.0);
        let lit: Vec<Vec<u8>> = live.iter().map(|l| brighten(l, gain)).collect();
        reference.step(&refs(&live))?;
        adapted.step(&refs(&lit))?;
        unadapted.step(&refs(&lit))?;
        progress.advance(1);
        fig.ramp_false_pct = fig
            .ramp_false_pct
            .max(false_pct(&adapted.active, &reference.active));
        fig.ramp_false_pct_fixed = fig
            .ramp_false_pct_fixed
            .max(false_pct(&unadapted.active, &reference.active));
    }
    Ok(())
}

/// Sudden switch: lights down by 40% at 3 s.
fn light_switch(
    rig: &Rig,
    luts: &SiteLuts,
    fig: &mut Figures,
    progress: &dyn Progress,
) -> Result<()> {
    let switch_at = switch_at();
    let new = |opts| Pipeline::new(&rig.site, luts, &rig.backgrounds, opts);
    let mut reference = new(fixed())?;
    let mut adapted = new(PipelineOptions::default())?;
    for f in 0..switch_at + 3 * fig.relearn_frames {
        let gain = if f >= switch_at { 0.6 } else { 1.0 };
        let live = rig.render(&rig.scene, f, 1.0);
        let lit: Vec<Vec<u8>> = live.iter().map(|l| brighten(l, gain)).collect();
        reference.step(&refs(&live))?;
        adapted.step(&refs(&lit))?;
        progress.advance(1);
        if f < switch_at {
            continue;
        }
        if !adapted.trusted {
            fig.switch_false_pct_during = fig
                .switch_false_pct_during
                .max(false_pct(&adapted.active, &reference.active));
        } else if fig.switch_recovery_frames.is_none()
            && false_pct(&adapted.raw, &reference.raw) <= 1.0
        {
            fig.switch_recovery_frames = Some(f - switch_at);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lighting targets: the ramp leaves at most 1% falsely occupied, a light switch is
    /// recovered within the re-learn time with at most 1% falsely occupied meanwhile.
    fn assert_lighting(fig: &Figures) {
        assert!(fig.ramp_false_pct <= 1.0);
        assert!(fig
            .switch_recovery_frames
            .is_some_and(|r| r <= fig.relearn_frames));
        assert!(fig.switch_false_pct_during <= 1.0);
    }

    /// The evaluation of `freespace longterm` with `width`-pixel cameras over `frames` frames
    /// (50 mm cells, no cost measurement), printed.
    fn figures(width: u32, frames: u32) -> Figures {
        let fig = evaluate(
            &EvalOptions {
                width,
                cols: 160,
                frames,
                seed: 1,
                cost: false,
                out: None,
            },
            <dyn Progress>::none(),
        )
        .unwrap();
        eprintln!("{}", fig.to_text());
        fig
    }

    /// The accuracy targets on the rendered sequence of `freespace longterm` (640x480
    /// cameras, the demo's 50 mm cells, 300 frames).
    #[test]
    fn accuracy_targets() {
        let fig = figures(640, 300);
        assert_eq!(fig.id_switches, 0);
        assert!(
            fig.track_samples > 300 && fig.track_misses * 20 <= fig.track_samples,
            "{fig:?}"
        );
        assert!(fig.mean_position_error_cells <= 1.5);
        assert!(fig.max_height_error_mm <= fig.plane_spacing_mm);
        let l = fig
            .static_latency_s
            .expect("the placed object becomes static");
        assert!(
            l <= 1.1 * fig.static_time_s && l >= fig.static_time_s * 0.9,
            "{l}"
        );
        assert_eq!(fig.static_cells_elsewhere, 0);
        assert!(fig.static_round_trip);
        assert_lighting(&fig);
        assert!(fig.check().is_ok(), "{:?}", fig.missed());
    }

    /// The lighting targets where the ramp matters: with 320x240 cameras fixed backgrounds
    /// leave more than 1% of the floor falsely occupied, adaptation must not.
    #[test]
    fn lighting_targets_with_small_cameras() {
        let fig = figures(320, 140);
        assert!(
            fig.ramp_false_pct_fixed > 1.0,
            "the ramp matters without adaptation"
        );
        assert_lighting(&fig);
    }

    /// A missed target fails the check and is named in it.
    #[test]
    fn missed_targets_are_named() {
        let good = Figures {
            mean_position_error_cells: 0.5,
            plane_spacing_mm: 500.0,
            max_height_error_mm: 100.0,
            static_time_s: 10.0,
            static_latency_s: Some(10.5),
            static_round_trip: true,
            relearn_frames: 20,
            switch_recovery_frames: Some(12),
            ..Figures::default()
        };
        assert!(good.check().is_ok(), "{:?}", good.missed());
        assert!(!good.to_text().contains("MISSED"), "{}", good.to_text());
        let bad = Figures {
            id_switches: 2,
            static_latency_s: None,
            ..good
        };
        assert_eq!(bad.missed(), ["track continuity", "static latency"]);
        let e = bad.check().unwrap_err();
        assert!(
            e.0.contains("2 of 8") && e.0.contains("static latency"),
            "{e}"
        );
        assert_eq!(bad.to_text().matches("MISSED").count(), 2);
    }
}
