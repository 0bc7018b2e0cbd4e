//! `freespace longterm`: the long-term map of issue 7 on rendered sequences with ground truth,
//! its outputs, and every figure of "Accuracy to reach".
//!
//! [`Pipeline`] runs one frame through the layers of [`freespace_core::layers`] in the order
//! documented there (kernel, adaptive backgrounds, blocks of kernel cells, temporal filter,
//! static layer, obstacles, tracking, heights from plane LUTs). [`plane_luts`] builds the
//! site's LUT file with the floor and the horizontal planes of [`PLANES`] (one file,
//! [`freespace_luts::LutStack`]). The scenarios of [`evaluate`] extend the demo scene: an
//! object placed and left (static layer), a 20% brightness ramp over 10 s and a sudden light
//! switch (background adaptation), all at [`FPS`] frames per second; brightness is applied to
//! the rendered pixels here, not in the renderer.
//!
//! Outputs people use: the static layer as a ROS `map_server` map ([`write_ros_map`]: PGM +
//! YAML), obstacles and tracks per frame as JSON lines ([`frame_json`]), and pictures of the
//! layers with track ids and heights ([`layers_image`]).

use crate::bench::{self, Config};
use crate::io::picture;
use crate::setup::lutgen;
use crate::setup::site::Site;
use crate::sim::scene::{self, CameraView, Coverage, Obstacle as SynthObstacle, Scene};
use anyhow::{bail, Context, Result};
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::layers::active::ActiveUpdate;
use freespace_core::layers::background::{
    self, AdaptiveBackground, BackgroundEvent, BackgroundParams,
};
use freespace_core::layers::blocks::{BlockRule, Blocks, Square};
use freespace_core::layers::filter::{FilterParams, TemporalFilter};
use freespace_core::layers::height::{self, Images, Plane};
use freespace_core::layers::obstacles::{Obstacle, ObstacleSet};
use freespace_core::layers::statics::StaticLayer;
use freespace_core::layers::tracking::{Track, TrackParams, TrackState, Tracker};
use freespace_core::map::{Cell, Grid, OccupancyMap};
use freespace_luts::{Lut, LutStack};
use image::{Rgb, RgbImage};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Frames per second of the rendered sequences (times in the issue are converted with it).
pub const FPS: f64 = 10.0;
/// Heights of the planes above the floor, mm (issue 7 item 3).
pub const PLANES: [f32; 4] = [500.0, 1000.0, 1500.0, 2000.0];
/// Run capacity of the obstacle extraction.
pub const MAX_RUNS: usize = 32768;
/// Most cameras of a site.
pub const MAX_CAMERAS: usize = 16;
/// Most planes of a site.
pub const MAX_PLANES: usize = 8;
/// Obstacles, largest first, that get a height.
pub const MAX_HEIGHTS: usize = 16;
/// Obstacle capacity.
pub const MAX_OBSTACLES: usize = 64;
/// Track capacity.
pub const MAX_TRACKS: usize = 64;

// ---------------------------------------------------------------------------------------------
// Plane LUTs.

/// The LUT file of a site for the long-term map: the floor record, then (with heights) one
/// plane record per height of [`PLANES`], in the one LUT format ([`freespace_luts::LutStack`]).
pub struct SiteLuts {
    /// The LUT file.
    pub bytes: Vec<u8>,
}

impl SiteLuts {
    /// The same LUT without its planes (no heights).
    pub fn floor_only(&self) -> Result<SiteLuts> {
        let stack = LutStack::parse(&self.bytes).context("site LUT")?;
        Ok(SiteLuts {
            bytes: stack.floor().as_bytes().to_vec(),
        })
    }
}

/// Generates the LUT file of `site`: the floor and, if `heights`, the planes of [`PLANES`].
pub fn plane_luts(site: &Site, heights: bool) -> Result<SiteLuts> {
    let planes: Vec<i32> = if heights {
        PLANES.iter().map(|&z| z as i32).collect()
    } else {
        Vec::new()
    };
    let (bytes, _) = lutgen::generate_stack(site, None, &planes, <dyn crate::Progress>::none())?;
    Ok(SiteLuts { bytes })
}

// ---------------------------------------------------------------------------------------------
// The pipeline.

/// Settings of a [`Pipeline`].
#[derive(Debug, Clone, Copy)]
pub struct PipelineOptions {
    /// Adapt backgrounds (off: the paper's fixed backgrounds).
    pub adapt: bool,
    /// Background adaptation parameters.
    pub background: BackgroundParams,
    /// Temporal filter parameters.
    pub filter: FilterParams,
    /// Frames occupied in a row before a cell is static.
    pub static_frames: u16,
    /// Frames free in a row before a static cell is released.
    pub release_frames: u16,
    /// Side of a layer cell, mm: the layers keep one cell per block of kernel cells about
    /// this wide ([`freespace_core::layers::blocks`]; the kernel's cells when they are at
    /// least as wide).
    pub layer_cell: f64,
    /// Smallest obstacle, mm² (100 x 100 mm by default).
    pub min_area: f64,
    /// Footprint cells sampled per obstacle and plane for its height.
    pub height_samples: usize,
    /// A track's height is estimated again every this many frames (at once when it has
    /// none): heights change slowly and their estimate is the costliest stage.
    pub height_every: u32,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        PipelineOptions {
            adapt: true,
            background: BackgroundParams::default(),
            filter: FilterParams::FREESPACE,
            static_frames: (10.0 * FPS) as u16,
            release_frames: (5.0 * FPS) as u16,
            layer_cell: 50.0,
            min_area: 10_000.0,
            height_samples: 8,
            height_every: 8,
        }
    }
}

impl PipelineOptions {
    /// How the kernel cells of `kernel` merge into layer cells of about
    /// [`PipelineOptions::layer_cell`].
    pub fn block_rule(&self, kernel: &Grid) -> BlockRule {
        BlockRule::for_cell_size(kernel.cell_size, self.layer_cell)
    }
}

/// Seconds spent in one frame, by stage (issue 7, "Per-frame cost of all of this").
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

    /// Everything of issue 7: the sum of the layer stages.
    pub fn layers(&self) -> f64 {
        self.stages().iter().sum()
    }
}

/// The long-term map of one site, over host storage (issue 7; [`freespace_core::layers`]).
pub struct Pipeline<'a> {
    /// The grid of the layers (one cell per block of kernel cells).
    pub grid: Grid,
    /// The kernel's grid, the site's.
    pub kernel_grid: Grid,
    blocks: Blocks,
    lut: Lut<'a>,
    planes: Vec<(f32, Lut<'a>)>,
    tau: Vec<u8>,
    opts: PipelineOptions,
    backgrounds: Vec<AdaptiveBackground<Vec<u16>, Vec<u8>>>,
    distrusted: Vec<Vec<u8>>,
    /// The frame's map from the kernel, on the kernel's grid.
    pub raw: OccupancyMap<Vec<u8>>,
    /// The frame's map on the layers' grid.
    pub cells: OccupancyMap<Vec<u8>>,
    /// The active layer (filtered).
    pub active: OccupancyMap<Vec<u8>>,
    filter: TemporalFilter<Vec<i8>>,
    update: ActiveUpdate<Vec<u64>>,
    /// Per obstacle of [`MAX_HEIGHTS`]: the footprint cells sampled for its height.
    samples: Vec<Vec<Square>>,
    /// The static layer.
    pub statics: StaticLayer<Vec<u16>>,
    obstacles: Box<ObstacleSet<MAX_RUNS, MAX_OBSTACLES>>,
    /// The tracker (temporary layer).
    pub tracker: Tracker<MAX_TRACKS>,
    min_cells: u32,
    /// Frames processed.
    pub frame: u32,
    /// Whether every camera was trusted in the last frame.
    pub trusted: bool,
    /// Background events of the last frame, per camera.
    pub events: Vec<BackgroundEvent>,
}

impl<'a> Pipeline<'a> {
    /// A pipeline for `site` with `luts`, starting from `backgrounds` (one per camera).
    pub fn new(
        site: &Site,
        luts: &'a SiteLuts,
        backgrounds: &[Vec<u8>],
        opts: PipelineOptions,
    ) -> Result<Pipeline<'a>> {
        let stack = LutStack::parse(&luts.bytes).context("site LUT")?;
        let lut = stack.floor();
        let planes: Vec<(f32, Lut<'a>)> =
            stack.planes().map(|p| (p.plane_z_mm() as f32, p)).collect();
        if site.cameras.len() > MAX_CAMERAS || planes.len() > MAX_PLANES {
            bail!(
                "at most {MAX_CAMERAS} cameras and {MAX_PLANES} planes, {} and {} given",
                site.cameras.len(),
                planes.len()
            );
        }
        let kernel_grid = site.grid;
        let rule = opts.block_rule(&kernel_grid);
        let blocks = Blocks::new(rule, kernel_grid.cols, kernel_grid.rows)?;
        let grid = rule.grid(&kernel_grid);
        let cells = grid.cell_count();
        let backgrounds = site
            .cameras
            .iter()
            .zip(backgrounds)
            .map(|(c, b)| {
                let n = b.len();
                // At rate 1 the background needs no 8.8 accumulator.
                let acc = if opts.background.rate_shift == 0 {
                    Vec::new()
                } else {
                    vec![0; n]
                };
                AdaptiveBackground::new(c.width, c.height, opts.background, b, acc, vec![0; n])
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Pipeline {
            grid,
            kernel_grid,
            blocks,
            tau: site.cameras.iter().map(|c| c.threshold).collect(),
            distrusted: backgrounds
                .iter()
                .map(|b| vec![0; b.image().len()])
                .collect(),
            events: vec![BackgroundEvent::Adapted; backgrounds.len()],
            backgrounds,
            raw: OccupancyMap::new(
                kernel_grid.cols,
                kernel_grid.rows,
                vec![0; kernel_grid.cell_count() + 1],
            )?,
            cells: OccupancyMap::new(grid.cols, grid.rows, vec![0; cells + 1])?,
            active: OccupancyMap::new(grid.cols, grid.rows, vec![0; cells + 1])?,
            filter: TemporalFilter::new(cells, opts.filter, vec![0; cells])?,
            update: ActiveUpdate::new(
                grid.cols,
                grid.rows,
                vec![0; ActiveUpdate::<Vec<u64>>::storage_len(grid.cols, grid.rows)],
            )?,
            samples: (0..MAX_HEIGHTS)
                .map(|_| Vec::with_capacity(opts.height_samples))
                .collect(),
            statics: StaticLayer::new(
                grid.cols,
                grid.rows,
                opts.static_frames,
                opts.release_frames,
                vec![0; cells],
            )?,
            obstacles: Box::new(ObstacleSet::new()),
            tracker: Tracker::new(TrackParams::for_cell_size(grid.cell_size as f32)),
            lut,
            planes,
            min_cells: (opts.min_area / (grid.cell_size * grid.cell_size))
                .ceil()
                .max(1.0) as u32,
            opts,
            frame: 0,
            trusted: true,
        })
    }

    /// The floor LUT.
    pub fn lut(&self) -> &Lut<'a> {
        &self.lut
    }

    /// The obstacles of the last frame.
    pub fn obstacles(&self) -> &[Obstacle] {
        self.obstacles.obstacles()
    }

    /// The background images.
    pub fn background_images(&self) -> Vec<&[u8]> {
        self.backgrounds.iter().map(|b| b.image()).collect()
    }

    /// Each camera's background for the kernel: its image, or [`background::fill_distrusted`]'s
    /// while it re-learns.
    fn background_refs<'s>(
        backgrounds: &'s [AdaptiveBackground<Vec<u16>, Vec<u8>>],
        distrusted: &'s [Vec<u8>],
    ) -> [&'s [u8]; MAX_CAMERAS] {
        let mut r: [&[u8]; MAX_CAMERAS] = [&[]; MAX_CAMERAS];
        for ((r, b), d) in r.iter_mut().zip(backgrounds).zip(distrusted) {
            *r = if b.trusted() { b.image() } else { d.as_slice() };
        }
        r
    }

    /// The kernel's map of `live` into [`Pipeline::raw`].
    fn map_frame(&mut self, live: &[&[u8]]) -> Result<()> {
        let bg_refs = Self::background_refs(&self.backgrounds, &self.distrusted);
        let bg_refs = &bg_refs[..self.backgrounds.len()];
        let frames = FrameSet::new(&self.lut, live, bg_refs)?.with_thresholds(&self.tau)?;
        compute(&frames, Variant::Fast, &mut self.raw)?;
        Ok(())
    }

    /// Runs one frame of live images (one per camera) through every layer; returns the time
    /// of each stage.
    pub fn step(&mut self, live: &[&[u8]]) -> Result<StepTime> {
        let mut time = StepTime::default();
        let mut clock = Instant::now();
        let mut lap = |slot: &mut f64| {
            let now = Instant::now();
            *slot = (now - clock).as_secs_f64();
            clock = now;
        };
        // Cameras still re-learning give the kernel no free evidence.
        let mut trusted = true;
        for (c, (bg, l)) in self.backgrounds.iter().zip(live).enumerate() {
            if !bg.trusted() {
                background::fill_distrusted(l, &mut self.distrusted[c]);
                trusted = false;
            }
        }
        self.map_frame(live)?;
        lap(&mut time.kernel);
        // Adapt after the kernel, which has just read these images: the rows blended are in
        // the cache. A camera whose light switched in this frame cannot be trusted in it
        // either, so the map is made again without its free evidence (rare: once a switch).
        if self.opts.adapt {
            let mut switched = false;
            for (c, (bg, l)) in self.backgrounds.iter_mut().zip(live).enumerate() {
                let was = bg.trusted();
                self.events[c] = bg.update(l, self.tau[c])?;
                if was && !bg.trusted() {
                    background::fill_distrusted(l, &mut self.distrusted[c]);
                    switched = true;
                }
            }
            if switched {
                trusted = false;
                self.map_frame(live)?;
            }
        }
        lap(&mut time.background);
        self.blocks.reduce(&self.raw, &mut self.cells)?;
        lap(&mut time.blocks);
        self.update.update(
            &self.cells,
            &mut self.filter,
            &mut self.statics,
            &mut self.active,
            trusted,
        )?;
        lap(&mut time.active);
        if trusted {
            let bg_refs = Self::background_refs(&self.backgrounds, &self.distrusted);
            let bg_refs = &bg_refs[..self.backgrounds.len()];
            self.obstacles.extract_mask(
                self.update.obstacle_mask(),
                self.grid.cols,
                &self.grid,
                self.min_cells,
            );
            lap(&mut time.obstacles);
            self.tracker.update(self.obstacles.obstacles());
            lap(&mut time.tracking);
            if !self.planes.is_empty() {
                let want = self.tracker.wants_height(self.opts.height_every);
                let footprints = Footprints {
                    blocks: &self.blocks,
                    per: self.opts.height_samples.max(1),
                    samples: &mut self.samples,
                };
                heights(
                    &mut self.obstacles,
                    want,
                    footprints,
                    &self.planes,
                    &self.tau,
                    live,
                    bg_refs,
                );
                for (k, o) in self.obstacles.obstacles().iter().enumerate() {
                    if want >> k & 1 == 1 {
                        self.tracker.set_height(k as u16, o.height);
                    }
                }
                // Every obstacle shows its track's latest height.
                let tracks = self.tracker.tracks();
                for (k, o) in self.obstacles.obstacles_mut().iter_mut().enumerate() {
                    if let Some(t) = tracks.iter().find(|t| t.obstacle == Some(k as u16)) {
                        o.height = t.height;
                    }
                }
            }
            lap(&mut time.heights);
        } else {
            self.tracker.coast();
            lap(&mut time.tracking);
        }
        self.trusted = trusted;
        self.frame += 1;
        Ok(time)
    }

    /// Absorbs the static objects into the backgrounds (issue 7 item 6, only on request):
    /// every pixel whose floor cell is static takes its live value, and the static cells are
    /// pinned. Returns the pixels changed.
    pub fn absorb_static(&mut self, live: &[&[u8]]) -> u32 {
        let mut changed = 0;
        for (c, (bg, l)) in self.backgrounds.iter_mut().zip(live).enumerate() {
            let Some(table) = self.lut.image_table(c) else {
                continue;
            };
            let (statics, blocks) = (&self.statics, &self.blocks);
            changed += bg.absorb(l, |i| {
                table
                    .get(i)
                    .and_then(|cell| blocks.block_of(cell as usize))
                    .is_some_and(|b| statics.is_static(b))
            });
        }
        self.statics.pin_static();
        changed
    }

    /// Confirmed tracks.
    pub fn confirmed(&self) -> impl Iterator<Item = &Track> {
        self.tracker.tracks().iter().filter(|t| t.id != 0)
    }
}

/// Where the sampled footprint cells of the obstacles go, and how many.
struct Footprints<'s> {
    /// Layer cells to kernel cells (a sample is a layer cell's block of kernel cells).
    blocks: &'s Blocks,
    per: usize,
    samples: &'s mut [Vec<Square>],
}

/// Heights of the obstacles of `want` (bit `i` for obstacle `i`; at most [`MAX_HEIGHTS`],
/// the largest) from the planes: each samples at most `per` of its footprint cells, evenly
/// along its runs, gathered in one pass over the runs.
#[allow(clippy::too_many_arguments)]
fn heights(
    obstacles: &mut ObstacleSet<MAX_RUNS, MAX_OBSTACLES>,
    want: u64,
    f: Footprints<'_>,
    plane_luts: &[(f32, Lut<'_>)],
    tau: &[u8],
    live: &[&[u8]],
    background: &[&[u8]],
) {
    let Some((_, first)) = plane_luts.first() else {
        return;
    };
    let want = want & ((1u64 << MAX_HEIGHTS) - 1);
    if want == 0 {
        return;
    }
    let mut stride = [1usize; MAX_HEIGHTS];
    let mut seen = [0usize; MAX_HEIGHTS];
    for (k, (s, o)) in stride.iter_mut().zip(obstacles.obstacles()).enumerate() {
        *s = (o.cells as usize).div_ceil(f.per).max(1);
        if let Some(v) = f.samples.get_mut(k) {
            v.clear();
        }
    }
    for r in obstacles.runs() {
        let k = r.obstacle as usize;
        if k >= 64 || want >> k & 1 == 0 {
            continue;
        }
        let (Some(v), Some(&st), Some(c0)) = (f.samples.get_mut(k), stride.get(k), seen.get_mut(k))
        else {
            continue;
        };
        let len = (r.end - r.start) as usize;
        // Cells numbered c0, c0 + 1, ... along the obstacle; keep multiples of the stride.
        let skip = (st - *c0 % st) % st;
        let base = r.row as usize * f.blocks.shape().0 as usize + r.start as usize;
        let room = f.per.saturating_sub(v.len());
        v.extend(
            (skip..len)
                .step_by(st)
                .take(room)
                .filter_map(|j| f.blocks.square_of(base + j)),
        );
        *c0 += len;
    }
    let mut planes = [Plane { z: 0.0, lut: first }; MAX_PLANES];
    for (p, (z, lut)) in planes.iter_mut().zip(plane_luts) {
        *p = Plane { z: *z, lut };
    }
    let planes = &planes[..plane_luts.len().min(MAX_PLANES)];
    let images = Images {
        live,
        background,
        tau,
    };
    for (k, (o, v)) in obstacles
        .obstacles_mut()
        .iter_mut()
        .zip(f.samples.iter())
        .enumerate()
    {
        if want >> k & 1 == 1 {
            o.height = height::estimate(planes, &images, v.iter().copied());
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Outputs.

/// Metadata of a ROS `map_server` map, as written in its YAML file.
#[derive(Debug, Clone, PartialEq)]
pub struct RosMap {
    /// Image file name, relative to the YAML file.
    pub image: String,
    /// Metres per cell.
    pub resolution: f64,
    /// Pose of the lower-left pixel: x, y (metres), yaw.
    pub origin: [f64; 3],
    /// 0: white is free.
    pub negate: u8,
    /// Occupied above this probability.
    pub occupied_thresh: f64,
    /// Free below this probability.
    pub free_thresh: f64,
    /// `trinary`.
    pub mode: String,
}

/// PGM value of an occupied (static) cell.
pub const ROS_OCCUPIED: u8 = 0;
/// PGM value of a free cell.
pub const ROS_FREE: u8 = 254;
/// PGM value of a cell never seen.
pub const ROS_UNKNOWN: u8 = 205;

/// Writes the static layer as `<stem>.pgm` and `<stem>.yaml` in `dir` (the format nav2's
/// `map_server` reads): static cells occupied, cells never seen unknown, the rest free; image
/// row 0 is the top of the map (highest y), the origin the lower-left corner in metres (world
/// millimetres / 1000). Returns the YAML path.
pub fn write_ros_map<S, A>(
    dir: &Path,
    stem: &str,
    grid: &Grid,
    statics: &StaticLayer<S>,
    active: &OccupancyMap<A>,
) -> Result<PathBuf>
where
    S: AsRef<[u16]> + AsMut<[u16]>,
    A: AsRef<[u8]> + AsMut<[u8]>,
{
    let (cols, rows) = (grid.cols as usize, grid.rows as usize);
    let mut pgm = format!("P5\n# freespace static layer\n{cols} {rows}\n255\n").into_bytes();
    for r in (0..rows).rev() {
        for c in 0..cols {
            let i = r * cols + c;
            pgm.push(if statics.is_static(i) {
                ROS_OCCUPIED
            } else if active.cell(i) == Some(Cell::Unknown) {
                ROS_UNKNOWN
            } else {
                ROS_FREE
            });
        }
    }
    let pgm_path = dir.join(format!("{stem}.pgm"));
    std::fs::write(&pgm_path, pgm)
        .with_context(|| format!("{}: cannot write", pgm_path.display()))?;
    let yaml = format!(
        "image: {stem}.pgm\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n",
        grid.cell_size / 1000.0,
        grid.origin_x / 1000.0,
        grid.origin_y / 1000.0
    );
    let yaml_path = dir.join(format!("{stem}.yaml"));
    std::fs::write(&yaml_path, yaml)
        .with_context(|| format!("{}: cannot write", yaml_path.display()))?;
    Ok(yaml_path)
}

/// Parses a binary PGM (`P5`, 8-bit): width, height and the pixels, row 0 first.
pub fn parse_pgm(bytes: &[u8]) -> Result<(u32, u32, Vec<u8>)> {
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if bytes.get(i) == Some(&b'#') {
            while i < bytes.len() && bytes[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        let s = i;
        while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if s == i {
            bail!("PGM header truncated");
        }
        fields.push(std::str::from_utf8(&bytes[s..i])?.to_string());
    }
    if fields[0] != "P5" {
        bail!("not a binary PGM (magic {})", fields[0]);
    }
    let (w, h, max): (u32, u32, u32) = (fields[1].parse()?, fields[2].parse()?, fields[3].parse()?);
    if max != 255 {
        bail!("PGM maxval {max}, expected 255");
    }
    let data = bytes.get(i + 1..).unwrap_or(&[]);
    if data.len() != w as usize * h as usize {
        bail!("PGM has {} pixels, header says {w}x{h}", data.len());
    }
    Ok((w, h, data.to_vec()))
}

/// Parses a ROS `map_server` YAML file (flat `key: value` lines, `origin` a list).
pub fn parse_ros_yaml(text: &str) -> Result<RosMap> {
    let mut get = std::collections::HashMap::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let Some((k, v)) = line.split_once(':') else {
            bail!("YAML line without a key: {line}")
        };
        get.insert(k.trim().to_string(), v.trim().to_string());
    }
    let field = |k: &str| {
        get.get(k)
            .cloned()
            .with_context(|| format!("YAML lacks `{k}`"))
    };
    let origin: Vec<f64> = field("origin")?
        .trim_start_matches('[')
        .trim_end_matches(']')
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()?;
    let [ox, oy, yaw] = origin[..] else {
        bail!("origin must have three numbers")
    };
    Ok(RosMap {
        image: field("image")?,
        resolution: field("resolution")?.parse()?,
        origin: [ox, oy, yaw],
        negate: field("negate")?.parse()?,
        occupied_thresh: field("occupied_thresh")?.parse()?,
        free_thresh: field("free_thresh")?.parse()?,
        mode: field("mode")?,
    })
}

fn state_name(s: TrackState) -> &'static str {
    match s {
        TrackState::Tentative => "tentative",
        TrackState::Confirmed => "confirmed",
        TrackState::Merged => "merged",
    }
}

/// One JSON line of a frame: its obstacles (centroid, boxes, area, cells, height, mm) and
/// confirmed tracks (id, state, position mm, velocity mm/s, age and last seen in frames,
/// height mm).
pub fn frame_json(p: &Pipeline<'_>) -> String {
    let obstacles: Vec<serde_json::Value> = p
        .obstacles()
        .iter()
        .map(|o| {
            serde_json::json!({
                "centroid": o.centroid,
                "aabb": o.aabb,
                "obb": {"centre": o.obb.centre, "half": o.obb.half, "angle": o.obb.angle},
                "area_mm2": o.area,
                "cells": o.cells,
                "height_mm": o.height,
            })
        })
        .collect();
    let tracks: Vec<serde_json::Value> = p
        .confirmed()
        .map(|t| {
            serde_json::json!({
                "id": t.id,
                "state": state_name(t.state),
                "position": t.position,
                "velocity_mm_s": [t.velocity[0] as f64 * FPS, t.velocity[1] as f64 * FPS],
                "age": t.age,
                "last_seen": t.last_seen,
                "half": t.half,
                "height_mm": t.height,
            })
        })
        .collect();
    serde_json::json!({
        "frame": p.frame.saturating_sub(1),
        "time_s": p.frame.saturating_sub(1) as f64 / FPS,
        "trusted": p.trusted,
        "static_cells": p.statics.static_count(),
        "obstacles": obstacles,
        "tracks": tracks,
    })
    .to_string()
}

/// A 3x5 pixel font for digits, `h`, `.` and `m`, one row per entry, 3 bits per row.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        'm' => [0, 0, 7, 7, 5],
        '#' => [5, 7, 5, 7, 5],
        _ => [0; 5],
    }
}

fn draw_text(img: &mut RgbImage, x: i64, y: i64, text: &str, scale: i64, colour: Rgb<u8>) {
    for (k, ch) in text.chars().enumerate() {
        let g = glyph(ch);
        for (r, bits) in g.iter().enumerate() {
            for c in 0..3 {
                if bits & (4 >> c) == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let px = x + (k as i64 * 4 + c) * scale + dx;
                        let py = y + r as i64 * scale + dy;
                        if px >= 0
                            && py >= 0
                            && (px as u32) < img.width()
                            && (py as u32) < img.height()
                        {
                            img.put_pixel(px as u32, py as u32, colour);
                        }
                    }
                }
            }
        }
    }
}

/// Colour of track `id` (a fixed palette).
pub fn track_colour(id: u32) -> Rgb<u8> {
    const P: [[u8; 3]; 6] = [
        [220, 50, 47],
        [38, 139, 210],
        [133, 153, 0],
        [211, 54, 130],
        [203, 75, 22],
        [42, 161, 152],
    ];
    Rgb(P[id as usize % P.len()])
}

/// The layers as a picture, `scale` pixels per cell, world y up: free white, unknown
/// blue-grey, active occupied light grey, static dark blue, obstacle cells in their track's
/// colour; each confirmed track's id and height (metres) written beside it.
pub fn layers_image(p: &Pipeline<'_>, scale: u32) -> RgbImage {
    let mut img = picture::map_image(&p.active, scale);
    let (cols, rows) = (p.grid.cols, p.grid.rows);
    let put_cell = |img: &mut RgbImage, i: usize, colour: Rgb<u8>| {
        let (c, r) = ((i % cols as usize) as u32, (i / cols as usize) as u32);
        for dy in 0..scale {
            for dx in 0..scale {
                img.put_pixel(c * scale + dx, (rows - 1 - r) * scale + dy, colour);
            }
        }
    };
    for i in 0..p.grid.cell_count() {
        if p.active.cell(i) == Some(Cell::Occupied) {
            put_cell(&mut img, i, Rgb([170, 170, 170]));
        }
        if p.statics.is_static(i) {
            put_cell(&mut img, i, Rgb([20, 40, 120]));
        }
    }
    for t in p.confirmed() {
        let Some(k) = t.obstacle else { continue };
        for i in p.obstacles.cells_of(k as usize, cols) {
            put_cell(&mut img, i, track_colour(t.id));
        }
    }
    for t in p.confirmed() {
        let cs = p.grid.cell_size as f32;
        let x =
            ((t.position[0] - p.grid.origin_x as f32) / cs + t.half[0] / cs) * scale as f32 + 2.0;
        let y = (rows as f32 - (t.position[1] - p.grid.origin_y as f32) / cs) * scale as f32 - 6.0;
        let mut label = format!("#{}", t.id);
        if let Some(h) = t.height {
            let _ = write!(label, " {:.1}m", h / 1000.0);
        }
        draw_text(&mut img, x as i64, y as i64, &label, 2, track_colour(t.id));
    }
    img
}

// ---------------------------------------------------------------------------------------------
// Scenes and evaluation.

/// The object placed and left in the static scenario: a 600 x 500 x 800 mm box in the room's
/// corner away from the demo's paths, appearing at [`PLACED_AT`] (in seconds).
pub fn placed_object() -> SynthObstacle {
    SynthObstacle {
        name: "placed box".into(),
        size: [600.0, 500.0, 800.0],
        shade: 30,
        path: vec![[7000.0, 900.0]],
        speed: 0.0,
        start: 0.0,
    }
}

/// When the placed object appears, seconds.
pub const PLACED_AT: f64 = 2.0;

/// The scene at `frame`: the demo's moving obstacles, and the placed object from
/// [`PLACED_AT`] on when `placed`.
pub fn scene_at(base: &Scene, frame: u32, placed: bool) -> Scene {
    let mut s = base.clone();
    if placed && frame as f64 >= PLACED_AT * FPS {
        s.obstacles.push(placed_object());
    }
    s
}

/// Scales pixel values by `gain` (a global brightness change applied after rendering).
pub fn brighten(pixels: &[u8], gain: f64) -> Vec<u8> {
    pixels
        .iter()
        .map(|&v| (v as f64 * gain).round().clamp(0.0, 255.0) as u8)
        .collect()
}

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
    /// Show progress.
    pub progress: bool,
}

/// Every figure of "Accuracy to reach" (issue 7).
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
}

impl Figures {
    /// The figures as text, each with its target.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let ok = |b: bool| if b { "ok" } else { "MISSED" };
        let _ = writeln!(
            s,
            "long-term map, {} frames at {FPS} fps, layer cells of {} mm over kernel cells of {} mm",
            self.frames, self.cell_mm, self.kernel_cell_mm
        );
        let _ = writeln!(
            s,
            "track continuity: {} id switches over {} object-frames apart by > 2 cells ({} without a track) (target 0) {}",
            self.id_switches,
            self.track_samples,
            self.track_misses,
            ok(self.id_switches == 0)
        );
        let _ = writeln!(
            s,
            "position error: mean {:.2} cells (target <= 1.5) {}",
            self.mean_position_error_cells,
            ok(self.mean_position_error_cells <= 1.5)
        );
        let _ = writeln!(
            s,
            "height error: mean {:.0} mm, max {:.0} mm (target <= plane spacing {:.0} mm) {}",
            self.mean_height_error_mm,
            self.max_height_error_mm,
            self.plane_spacing_mm,
            ok(self.max_height_error_mm <= self.plane_spacing_mm)
        );
        for (n, t, e) in &self.heights {
            let _ = writeln!(s, "  {n}: true {t:.0} mm, estimated {e:.0} mm");
        }
        match self.static_latency_s {
            Some(l) => {
                let _ = writeln!(
                    s,
                    "static: placed object static after {l:.1} s for a static time of {:.1} s (target <= {:.1} s) {}",
                    self.static_time_s,
                    1.1 * self.static_time_s,
                    ok(l <= 1.1 * self.static_time_s)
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
            ok(self.static_cells_elsewhere == 0)
        );
        let _ = writeln!(
            s,
            "static layer saved and loaded back identical: {}",
            ok(self.static_round_trip)
        );
        let _ = writeln!(
            s,
            "lighting ramp +20% over 10 s: {:.3}% of floor cells falsely occupied at most (target <= 1%) {} (fixed backgrounds: {:.1}%)",
            self.ramp_false_pct,
            ok(self.ramp_false_pct <= 1.0),
            self.ramp_false_pct_fixed
        );
        match self.switch_recovery_frames {
            Some(r) => {
                let _ = writeln!(
                    s,
                    "light switch (-40%): recovered in {r} frames ({:.1} s), re-learn time {} frames (target <= it) {}; active layer during re-learning: {:.3}% falsely occupied",
                    r as f64 / FPS,
                    self.relearn_frames,
                    ok(r <= self.relearn_frames),
                    self.switch_false_pct_during
                );
            }
            None => {
                let _ = writeln!(s, "light switch: never recovered MISSED");
            }
        }
        match (&self.cost, &self.cost_kernel_cells) {
            (Some(c), Some(k)) => s += &cost_text(c, k),
            _ => {
                let _ = writeln!(s, "per-frame cost: not measured (--no-cost)");
            }
        }
        s
    }
}

/// A site of the demo's cameras at `width` pixels and `cols` map columns (in `dir`).
pub fn eval_site(width: u32, cols: u32, dir: &Path) -> Result<(Site, Scene)> {
    let cfg = Config {
        name: "longterm",
        title: "long-term map evaluation",
        cameras: 4,
        width,
        height: width * 3 / 4,
        cols,
        rows: cols * 3 / 4,
        pool: false,
        noise: false,
    };
    bench::make_site(&cfg, dir)
}

struct Rig {
    site: Site,
    scene: Scene,
    views: Vec<CameraView>,
    backgrounds: Vec<Vec<u8>>,
}

impl Rig {
    fn new(width: u32, cols: u32, seed: u64, dir: &Path) -> Result<Rig> {
        let (site, mut scene) = eval_site(width, cols, dir)?;
        scene.seed = seed;
        let views = CameraView::for_site(&site, &scene);
        let backgrounds = views.iter().map(|v| v.background()).collect();
        Ok(Rig {
            site,
            scene,
            views,
            backgrounds,
        })
    }

    fn render(&self, scene: &Scene, frame: u32, gain: f64) -> Vec<Vec<u8>> {
        self.views
            .par_iter()
            .map(|v| {
                let r = v.render(scene, frame);
                if gain == 1.0 {
                    r.pixels
                } else {
                    brighten(&r.pixels, gain)
                }
            })
            .collect()
    }
}

fn refs(v: &[Vec<u8>]) -> Vec<&[u8]> {
    v.iter().map(|x| x.as_slice()).collect()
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

/// Runs every scenario and returns the figures (see the module documentation).
pub fn evaluate(opts: &EvalOptions) -> Result<Figures> {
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
    let say = |m: &str| {
        if opts.progress {
            eprintln!("{m}");
        }
    };

    // 1. Tracking, heights and the static layer: the demo's people, chair and robot, and an
    //    object placed at PLACED_AT and left.
    say("tracking, heights, static layer ...");
    let mut p = Pipeline::new(
        &rig.site,
        &luts,
        &rig.backgrounds,
        PipelineOptions::default(),
    )?;
    let moving = rig.scene.obstacles.len();
    let mut last_id: Vec<Option<u32>> = vec![None; moving];
    let (mut err_sum, mut err_n) = (0.0, 0u32);
    let mut h_err: Vec<f64> = Vec::new();
    let mut h_per: Vec<Vec<f64>> = vec![Vec::new(); moving];
    let placed_frame = (PLACED_AT * FPS) as u32;
    let mut jsonl = String::new();
    let mut gif = Vec::new();
    let placed_box = placed_object().aabb(0);
    for f in 0..opts.frames {
        let scene = scene_at(&rig.scene, f, true);
        let live = rig.render(&scene, f, 1.0);
        p.step(&refs(&live))?;
        if opts.out.is_some() {
            jsonl += &frame_json(&p);
            jsonl.push('\n');
            if f % 2 == 0 {
                gif.push(layers_image(&p, (640 / grid.cols).max(2)));
            }
        }
        // Static: are 90% of the placed object's fully covered cells static?
        if f >= placed_frame && fig.static_latency_s.is_none() {
            let only_placed = Scene {
                obstacles: vec![placed_object()],
                ..rig.scene.clone()
            };
            let t = scene::ground_truth(&grid, &only_placed, f);
            let full: Vec<usize> = (0..grid.cell_count())
                .filter(|&i| t.coverage[i] == Coverage::Full)
                .collect();
            let st = full.iter().filter(|&&i| p.statics.is_static(i)).count();
            if !full.is_empty() && st * 10 >= full.len() * 9 {
                fig.static_latency_s = Some((f - placed_frame) as f64 / FPS);
            }
        }
        let margin = 1000.0;
        let elsewhere = (0..grid.cell_count())
            .filter(|&i| p.statics.is_static(i))
            .filter(|&i| {
                let (x, y) = grid.cell_centre(
                    (i % grid.cols as usize) as u32,
                    (i / grid.cols as usize) as u32,
                );
                !(x > placed_box.min[0] - margin
                    && x < placed_box.max[0] + margin
                    && y > placed_box.min[1] - margin
                    && y < placed_box.max[1] + margin)
            })
            .count();
        fig.static_cells_elsewhere = fig.static_cells_elsewhere.max(elsewhere);
        // Tracking of the moving objects.
        if f < 5 {
            continue;
        }
        let mut boxes = rig.scene.boxes(f);
        boxes.push(placed_box);
        for k in 0..moving {
            let b = boxes[k];
            let apart = boxes
                .iter()
                .enumerate()
                .all(|(j, o)| j == k || gap(&b, o) > 2.0 * grid.cell_size);
            if !apart {
                last_id[k] = None;
                continue;
            }
            let c = [(b.min[0] + b.max[0]) / 2.0, (b.min[1] + b.max[1]) / 2.0];
            let radius =
                (b.max[0] - b.min[0]).hypot(b.max[1] - b.min[1]) / 2.0 + 3.0 * grid.cell_size;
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
            fig.track_samples += 1;
            let Some((t, d)) = near else {
                fig.track_misses += 1;
                continue;
            };
            if last_id[k].is_some_and(|id| id != t.id) {
                fig.id_switches += 1;
            }
            last_id[k] = Some(t.id);
            err_sum += d / grid.cell_size;
            err_n += 1;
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
                let truth_h = b.max[2];
                h_err.push((h as f64 - truth_h).abs());
                h_per[k].push(h as f64);
            }
        }
    }
    fig.mean_position_error_cells = err_sum / err_n.max(1) as f64;
    fig.mean_height_error_mm = h_err.iter().sum::<f64>() / h_err.len().max(1) as f64;
    fig.max_height_error_mm = h_err.iter().copied().fold(0.0, f64::max);
    fig.heights = rig
        .scene
        .obstacles
        .iter()
        .zip(&h_per)
        .map(|(o, h)| {
            (
                o.name.clone(),
                o.size[2],
                h.iter().sum::<f64>() / h.len().max(1) as f64,
            )
        })
        .collect();
    // The static layer survives a restart.
    let mut saved = vec![0u8; p.statics.saved_len()];
    p.statics.save(&mut saved)?;
    let mut restored = StaticLayer::new(grid.cols, grid.rows, 1, 1, vec![0u16; grid.cell_count()])?;
    restored.load(&saved)?;
    fig.static_round_trip = (0..grid.cell_count())
        .all(|i| restored.is_static(i) == p.statics.is_static(i))
        && p.statics.static_count() > 0;
    if let Some(out) = &opts.out {
        std::fs::create_dir_all(out)
            .with_context(|| format!("{}: cannot create", out.display()))?;
        write_ros_map(out, "static_map", &grid, &p.statics, &p.active)?;
        std::fs::write(out.join("static_layer.bin"), &saved)?;
        std::fs::write(out.join("tracks.jsonl"), &jsonl)?;
        if let Some(last) = gif.last() {
            last.save(out.join("layers.png"))?;
        }
        picture::write_gif(&out.join("layers.gif"), &gif, 200)?;
    }

    // 2. Lighting ramp: +20% over 10 s, people moving; against fixed light and backgrounds.
    say("lighting ramp ...");
    let ramp_frames = (10.0 * FPS) as u32;
    let no_height = luts.floor_only()?;
    let fixed = PipelineOptions {
        adapt: false,
        ..PipelineOptions::default()
    };
    let mut reference = Pipeline::new(&rig.site, &no_height, &rig.backgrounds, fixed)?;
    let mut adapted = Pipeline::new(
        &rig.site,
        &no_height,
        &rig.backgrounds,
        PipelineOptions::default(),
    )?;
    let mut unadapted = Pipeline::new(&rig.site, &no_height, &rig.backgrounds, fixed)?;
    for f in 0..ramp_frames + 20 {
        let gain = 1.0 + 0.2 * (f as f64 / ramp_frames as f64).min(1.0);
        let live = rig.render(&rig.scene, f, 1.0);
        let lit: Vec<Vec<u8>> = live.iter().map(|l| brighten(l, gain)).collect();
        reference.step(&refs(&live))?;
        adapted.step(&refs(&lit))?;
        unadapted.step(&refs(&lit))?;
        fig.ramp_false_pct = fig
            .ramp_false_pct
            .max(false_pct(&adapted.active, &reference.active));
        fig.ramp_false_pct_fixed = fig
            .ramp_false_pct_fixed
            .max(false_pct(&unadapted.active, &reference.active));
    }

    // 3. Sudden switch: lights down by 40% at 3 s.
    say("light switch ...");
    let switch_at = (3.0 * FPS) as u32;
    let mut reference = Pipeline::new(&rig.site, &no_height, &rig.backgrounds, fixed)?;
    let mut adapted = Pipeline::new(
        &rig.site,
        &no_height,
        &rig.backgrounds,
        PipelineOptions::default(),
    )?;
    for f in 0..switch_at + 3 * fig.relearn_frames {
        let gain = if f >= switch_at { 0.6 } else { 1.0 };
        let live = rig.render(&rig.scene, f, 1.0);
        let lit: Vec<Vec<u8>> = live.iter().map(|l| brighten(l, gain)).collect();
        reference.step(&refs(&live))?;
        adapted.step(&refs(&lit))?;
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

    // 4. Cost on the paper's configuration, measured in this run.
    if opts.cost {
        say("cost on 4 x 640x480 -> 640x480 ...");
        let (c, k) = costs(opts.seed)?;
        fig.cost_pct = Some(c.percent());
        fig.cost = Some(c);
        fig.cost_kernel_cells = Some(k);
    }
    Ok(fig)
}

/// The cost figures as text: the default layers (`c`) against the 20% target, per stage, and
/// the layers at the kernel's cells (`k`) for comparison.
pub fn cost_text(c: &Cost, k: &Cost) -> String {
    let mut s = String::new();
    let p = c.percent();
    let _ = writeln!(
        s,
        "per-frame cost, 4 x 640x480 -> 640x480 map, layers at {} mm: layers {:.3} ms vs kernel {:.3} ms = {p:.1}% (target <= 20%) {}",
        c.layer_cell_mm,
        c.layers * 1e3,
        c.stages.kernel * 1e3,
        if p <= 20.0 { "ok" } else { "MISSED" }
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
pub fn costs(seed: u64) -> Result<(Cost, Cost)> {
    let dir = tempfile::tempdir()?;
    let rig = Rig::new(640, 640, seed, dir.path())?;
    let luts = plane_luts(&rig.site, true)?;
    let frames: Vec<Vec<Vec<u8>>> = (0..40)
        .map(|f| rig.render(&scene_at(&rig.scene, f, true), f, 1.0))
        .collect();
    let c = cost(&rig, &luts, &frames, PipelineOptions::default())?;
    let kernel_cells = PipelineOptions {
        layer_cell: 0.0,
        ..PipelineOptions::default()
    };
    let k = cost(&rig, &luts, &frames, kernel_cells)?;
    Ok((c, k))
}

/// The per-frame cost of the layers on the paper's configuration (issue 7, "Per-frame cost
/// of all of this"): medians over frames, seconds.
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

/// The cost of a pipeline with `opts` on `rig` over `frames`, run three times (the first pass
/// warms up and is not counted): the median and the mean per stage and of the layers' total.
fn cost(
    rig: &Rig,
    luts: &SiteLuts,
    frames: &[Vec<Vec<u8>>],
    opts: PipelineOptions,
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

/// Arguments of `freespace longterm`.
#[derive(Debug, Clone, clap::Args)]
pub struct LongtermArgs {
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
}

/// `freespace longterm`: evaluates, prints every figure, writes the outputs.
pub fn run(args: &LongtermArgs) -> Result<()> {
    if args.cost_only {
        eprintln!("cost on 4 x 640x480 -> 640x480 ...");
        let (c, k) = costs(args.seed)?;
        print!("{}", cost_text(&c, &k));
        return Ok(());
    }
    let fig = evaluate(&EvalOptions {
        width: args.width,
        cols: args.cols,
        frames: args.frames,
        seed: args.seed,
        cost: !args.no_cost,
        out: Some(args.out.clone()),
        progress: true,
    })?;
    print!("{}", fig.to_text());
    let p = args.out.join("figures.json");
    std::fs::write(&p, serde_json::to_string_pretty(&fig)?)
        .with_context(|| format!("{}: cannot write", p.display()))?;
    println!("outputs in {}", args.out.display());
    Ok(())
}

/// The demo's long-term outputs (layers GIF and PNG, JSON lines, ROS map) for `frames` frames
/// of the demo scene with the placed object, on `site`, into `out/longterm`.
pub fn demo_outputs(site: &Site, seed: u64, frames: u32, out: &Path) -> Result<()> {
    let luts = plane_luts(site, true)?;
    let mut scene = Scene::demo();
    scene.seed = seed;
    let views = CameraView::for_site(site, &scene);
    let backgrounds: Vec<Vec<u8>> = views.iter().map(|v| v.background()).collect();
    let opts = PipelineOptions {
        static_frames: (5.0 * FPS) as u16,
        ..PipelineOptions::default()
    };
    let mut p = Pipeline::new(site, &luts, &backgrounds, opts)?;
    let dir = out.join("longterm");
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let mut jsonl = String::new();
    let mut gif = Vec::new();
    let scale = (640 / site.grid.cols).max(2);
    for f in 0..frames {
        let s = scene_at(&scene, f, true);
        let live: Vec<Vec<u8>> = views.par_iter().map(|v| v.render(&s, f).pixels).collect();
        p.step(&refs(&live))?;
        jsonl += &frame_json(&p);
        jsonl.push('\n');
        gif.push(layers_image(&p, scale));
    }
    std::fs::write(dir.join("tracks.jsonl"), jsonl)?;
    if let Some(m) = gif.get(gif.len() / 2) {
        m.save(dir.join("layers.png"))?;
    }
    picture::write_gif(&dir.join("layers.gif"), &gif, 100)?;
    write_ros_map(&dir, "static_map", &site.grid, &p.statics, &p.active)?;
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
        let fig = evaluate(&EvalOptions {
            width,
            cols: 160,
            frames,
            seed: 1,
            cost: false,
            out: None,
            progress: false,
        })
        .unwrap();
        eprintln!("{}", fig.to_text());
        fig
    }

    /// The accuracy targets of issue 7 on the rendered sequence of `freespace longterm`
    /// (640x480 cameras, the demo's 50 mm cells, 300 frames).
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

    /// The layers of a finer kernel map are the coarser site's: 2 x 2 blocks of 25 mm kernel
    /// cells, merged by the paper's rule, equal the 50 mm site's kernel map frame by frame (the
    /// pixels of a block are those of its cells), and so do the active layer, the obstacles
    /// and the tracks' heights. So the accuracy figures of the 50 mm site hold for the layers
    /// of a finer map.
    #[test]
    fn blocks_of_a_finer_map_are_the_coarser_map() {
        let dir = tempfile::tempdir().unwrap();
        let (fd, cd) = (dir.path().join("fine"), dir.path().join("coarse"));
        std::fs::create_dir_all(&fd).unwrap();
        std::fs::create_dir_all(&cd).unwrap();
        let fine = Rig::new(320, 320, 1, &fd).unwrap();
        let coarse = Rig::new(320, 160, 1, &cd).unwrap();
        assert_eq!(fine.backgrounds, coarse.backgrounds);
        let (lf, lc) = (
            plane_luts(&fine.site, true).unwrap(),
            plane_luts(&coarse.site, true).unwrap(),
        );
        let opts = PipelineOptions::default();
        let mut pf = Pipeline::new(&fine.site, &lf, &fine.backgrounds, opts).unwrap();
        let mut pc = Pipeline::new(&coarse.site, &lc, &coarse.backgrounds, opts).unwrap();
        assert_eq!(pf.kernel_grid.cell_size, 25.0);
        assert_eq!(pf.grid, pc.grid);
        let (mut occupied, mut with_height) = (0, 0);
        for f in (0..60).step_by(3) {
            let live = fine.render(&scene_at(&fine.scene, f, true), f, 1.0);
            pf.step(&refs(&live)).unwrap();
            pc.step(&refs(&live)).unwrap();
            assert_eq!(pf.cells, pc.raw, "frame {f}");
            assert_eq!(pf.active, pc.active, "frame {f}");
            assert_eq!(pf.obstacles().len(), pc.obstacles().len(), "frame {f}");
            occupied += pc.raw.count(Cell::Occupied);
            // Heights judge a block's plane cells over the pixels of all of them.
            let heights = |p: &Pipeline<'_>| -> Vec<(u32, Option<f32>)> {
                p.confirmed().map(|t| (t.id, t.height)).collect()
            };
            assert_eq!(heights(&pf), heights(&pc), "frame {f}");
            with_height += heights(&pc).iter().filter(|t| t.1.is_some()).count();
        }
        assert!(occupied > 0, "the frames have obstacles");
        assert!(with_height > 0, "the tracks have heights");
    }

    #[test]
    fn ros_map_parses_back() {
        let dir = tempfile::tempdir().unwrap();
        let grid = Grid {
            origin_x: -1500.0,
            origin_y: 250.0,
            cell_size: 50.0,
            cols: 7,
            rows: 4,
        };
        let n = grid.cell_count();
        let mut statics = StaticLayer::new(7, 4, 1, 1, vec![0u16; n]).unwrap();
        let mut cells = vec![0u8; n + 1];
        cells[n] = 2;
        cells[3] = 1; // row 0, col 3: static
        cells[7 * 3 + 6] = 1; // row 3, col 6: static
        cells[7 + 1] = 2; // row 1, col 1: unknown
        let active = OccupancyMap::from_storage(7, 4, cells).unwrap();
        statics.update(&active).unwrap();
        let yaml = write_ros_map(dir.path(), "m", &grid, &statics, &active).unwrap();
        let meta = parse_ros_yaml(&std::fs::read_to_string(&yaml).unwrap()).unwrap();
        assert_eq!(meta.image, "m.pgm");
        assert_eq!(meta.resolution, 0.05);
        assert_eq!(meta.origin, [-1.5, 0.25, 0.0]);
        assert_eq!((meta.negate, meta.mode.as_str()), (0, "trinary"));
        assert_eq!((meta.occupied_thresh, meta.free_thresh), (0.65, 0.196));
        let bytes = std::fs::read(dir.path().join(&meta.image)).unwrap();
        let (w, h, px) = parse_pgm(&bytes).unwrap();
        assert_eq!((w, h), (7, 4));
        // Image row 0 is map row 3.
        let at = |c: usize, r: usize| px[(3 - r) * 7 + c];
        assert_eq!(at(3, 0), ROS_OCCUPIED);
        assert_eq!(at(6, 3), ROS_OCCUPIED);
        assert_eq!(at(1, 1), ROS_UNKNOWN);
        assert_eq!(at(0, 0), ROS_FREE);
        assert_eq!(px.iter().filter(|&&v| v == ROS_OCCUPIED).count(), 2);
        // map_server's trinary reading: p = (255 - v) / 255 against the thresholds.
        let class = |v: u8| {
            let p = (255.0 - v as f64) / 255.0;
            if p > meta.occupied_thresh {
                100
            } else if p < meta.free_thresh {
                0
            } else {
                -1
            }
        };
        assert_eq!(
            (class(ROS_OCCUPIED), class(ROS_FREE), class(ROS_UNKNOWN)),
            (100, 0, -1)
        );
        // An independent decoder agrees.
        let img = image::open(dir.path().join("m.pgm")).unwrap().to_luma8();
        assert_eq!(img.as_raw(), &px);
        assert!(parse_pgm(b"P2\n1 1\n255\n\x00").is_err());
        assert!(parse_pgm(b"P5\n2 2\n255\n\x00").is_err());
        assert!(parse_ros_yaml("image: a.pgm\n").is_err());
    }

    #[test]
    fn json_lines_and_pictures() {
        let dir = tempfile::tempdir().unwrap();
        let rig = Rig::new(160, 80, 1, dir.path()).unwrap();
        let luts = plane_luts(&rig.site, true).unwrap();
        let mut p = Pipeline::new(
            &rig.site,
            &luts,
            &rig.backgrounds,
            PipelineOptions::default(),
        )
        .unwrap();
        let mut line = String::new();
        for f in 0..8 {
            let live = rig.render(&rig.scene, f, 1.0);
            p.step(&refs(&live)).unwrap();
            line = frame_json(&p);
        }
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["frame"], 7);
        let tracks = v["tracks"].as_array().unwrap();
        assert!(tracks.len() >= 3, "{line}");
        assert!(tracks
            .iter()
            .all(|t| t["id"].as_u64().unwrap() >= 1 && t["height_mm"].is_number()));
        assert!(!v["obstacles"].as_array().unwrap().is_empty());
        let img = layers_image(&p, 4);
        assert_eq!((img.width(), img.height()), (320, 240));
        let id = tracks[0]["id"].as_u64().unwrap() as u32;
        assert!(img.pixels().any(|&px| px == track_colour(id)));
    }
}
