//! The long-term map of one site over host storage: the site's LUT file with its planes
//! ([`plane_luts`]), the settings ([`PipelineOptions`]) and the [`Pipeline`] that runs one
//! frame through every layer of [`freespace_core::layers`], times each stage and counts what
//! did not fit the obstacle capacities ([`SlotOverflow`]).
//!
//! Uses the core's layers, [`crate::setup`] for the LUTs and [`super::cost`] for the times.

use super::cost::StepTime;
use super::{
    FPS, MAX_CAMERAS, MAX_HEIGHTS, MAX_OBSTACLES, MAX_PLANES, MAX_RUNS, MAX_TRACKS, PLANES,
};
use crate::setup::lutgen;
use crate::setup::site::Site;
use anyhow::{bail, Context, Result};
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::layers::active::ActiveUpdate;
use freespace_core::layers::background::{
    self, AdaptiveBackground, BackgroundEvent, BackgroundParams,
};
use freespace_core::layers::blocks::{BlockRule, Blocks, Square};
use freespace_core::layers::filter::{FilterParams, TemporalFilter};
use freespace_core::layers::height::{self, Images, Plane};
use freespace_core::layers::obstacles::{ExtractReport, Obstacle, ObstacleSet};
use freespace_core::layers::statics::StaticLayer;
use freespace_core::layers::tracking::{Track, TrackParams, Tracker};
use freespace_core::map::{Grid, OccupancyMap};
use freespace_luts::{Lut, LutStack};
use std::time::Instant;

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

/// A camera's adaptive background over host storage.
type Background = AdaptiveBackground<Vec<u16>, Vec<u8>>;

/// The adaptive backgrounds of `site`'s cameras, starting from `images` (one per camera).
fn adaptive_backgrounds(
    site: &Site,
    images: &[Vec<u8>],
    params: BackgroundParams,
) -> Result<Vec<Background>> {
    let backgrounds = site
        .cameras
        .iter()
        .zip(images)
        .map(|(c, b)| {
            let n = b.len();
            // At rate 1 the background needs no 8.8 accumulator.
            let acc = if params.rate_shift == 0 {
                Vec::new()
            } else {
                vec![0; n]
            };
            AdaptiveBackground::new(c.width, c.height, params, b, acc, vec![0; n])
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(backgrounds)
}

/// Seconds since the last lap.
struct Clock(Instant);

impl Clock {
    fn start() -> Clock {
        Clock(Instant::now())
    }

    /// Seconds since the start or the previous lap.
    fn lap(&mut self) -> f64 {
        let now = Instant::now();
        let t = (now - self.0).as_secs_f64();
        self.0 = now;
        t
    }
}

/// What did not fit the obstacle capacities ([`MAX_RUNS`] runs, [`MAX_OBSTACLES`] obstacles)
/// over the frames so far: [`ExtractReport`]'s drops, summed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SlotOverflow {
    /// Frames in which a capacity overflowed.
    pub frames: u32,
    /// Runs of obstacle cells dropped (their cells were left out of every obstacle).
    pub runs_dropped: u64,
    /// Components dropped for want of an obstacle slot (the smallest of their frame).
    pub obstacles_dropped: u64,
}

impl SlotOverflow {
    /// Adds one frame's report.
    pub fn add(&mut self, r: &ExtractReport) {
        if r.overflowed() {
            self.frames += 1;
        }
        self.runs_dropped += u64::from(r.runs_dropped);
        self.obstacles_dropped += u64::from(r.obstacles_dropped);
    }
}

/// The long-term map of one site, over host storage ([`freespace_core::layers`]).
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
    backgrounds: Vec<Background>,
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
    /// The last obstacle extraction's report (default while no frame was trusted).
    pub extract: ExtractReport,
    /// What did not fit the obstacle capacities over every frame so far.
    pub slot_overflow: SlotOverflow,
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
        let backgrounds = adaptive_backgrounds(site, backgrounds, opts.background)?;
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
            extract: ExtractReport::default(),
            slot_overflow: SlotOverflow::default(),
        })
    }

    /// A pipeline fed with kernel maps made elsewhere ([`Pipeline::step_map`]), such as the
    /// fuser's fused maps: no camera images, so no backgrounds and no heights (`luts` needs
    /// only its floor record).
    pub fn for_maps(
        site: &Site,
        luts: &'a SiteLuts,
        opts: PipelineOptions,
    ) -> Result<Pipeline<'a>> {
        let mut p = Pipeline::new(site, luts, &[], opts)?;
        p.planes.clear();
        Ok(p)
    }

    /// Runs one kernel map of the site's grid (a fused map, say) through the layers after the
    /// kernel: blocks, the temporal filter and static layer, obstacles and tracking, every
    /// camera counted as trusted; no background adaptation and no heights (they need images).
    /// Returns the time of each stage (the kernel's and the backgrounds' are zero).
    pub fn step_map<S: AsRef<[u8]> + AsMut<[u8]>>(
        &mut self,
        map: &OccupancyMap<S>,
    ) -> Result<StepTime> {
        if (map.cols(), map.rows()) != (self.kernel_grid.cols, self.kernel_grid.rows) {
            bail!(
                "a {} x {} map does not fit the site's {} x {} grid",
                map.cols(),
                map.rows(),
                self.kernel_grid.cols,
                self.kernel_grid.rows
            );
        }
        let mut time = StepTime::default();
        let mut clock = Clock::start();
        let n = self.raw.cell_count();
        self.raw.cells_mut()[..n].copy_from_slice(&map.as_bytes()[..n]);
        self.layers(true, &[], &mut time, &mut clock, false)?;
        self.trusted = true;
        self.frame += 1;
        Ok(time)
    }

    /// The floor LUT.
    pub fn lut(&self) -> &Lut<'a> {
        &self.lut
    }

    /// The obstacles of the last frame.
    pub fn obstacles(&self) -> &[Obstacle] {
        self.obstacles.obstacles()
    }

    /// The cells of obstacle `k` of the last frame, as linear indices on [`Pipeline::grid`].
    pub fn obstacle_cells(&self, k: usize) -> impl Iterator<Item = usize> + '_ {
        self.obstacles.cells_of(k, self.grid.cols)
    }

    /// The background images.
    pub fn background_images(&self) -> Vec<&[u8]> {
        self.backgrounds.iter().map(|b| b.image()).collect()
    }

    /// Each camera's background for the kernel: its image, or [`background::fill_distrusted`]'s
    /// while it re-learns.
    fn background_refs<'s>(
        backgrounds: &'s [Background],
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
        let mut clock = Clock::start();
        // Cameras still re-learning give the kernel no free evidence.
        let mut trusted = self.fill_distrusted(live);
        self.map_frame(live)?;
        time.kernel = clock.lap();
        // Adapt after the kernel, which has just read these images: the rows blended are in
        // the cache. A camera whose light switched in this frame cannot be trusted in it
        // either, so the map is made again without its free evidence (rare: once a switch).
        if self.opts.adapt && self.adapt(live)? {
            trusted = false;
            self.map_frame(live)?;
        }
        time.background = clock.lap();
        self.layers(trusted, live, &mut time, &mut clock, true)?;
        self.trusted = trusted;
        self.frame += 1;
        Ok(time)
    }

    /// The layers after the kernel's map in [`Pipeline::raw`]: blocks, the active layer, then
    /// obstacles and tracking (heights from `live` when `heights`), or only coasting the
    /// tracks when a camera is not `trusted`.
    fn layers(
        &mut self,
        trusted: bool,
        live: &[&[u8]],
        time: &mut StepTime,
        clock: &mut Clock,
        heights: bool,
    ) -> Result<()> {
        self.blocks.reduce(&self.raw, &mut self.cells)?;
        time.blocks = clock.lap();
        self.update.update(
            &self.cells,
            &mut self.filter,
            &mut self.statics,
            &mut self.active,
            trusted,
        )?;
        time.active = clock.lap();
        if trusted {
            self.objects(live, time, clock, heights);
        } else {
            self.tracker.coast();
            time.tracking = clock.lap();
        }
        Ok(())
    }

    /// Fills the kernel's background of every camera that re-learns; whether all are trusted.
    fn fill_distrusted(&mut self, live: &[&[u8]]) -> bool {
        let mut trusted = true;
        for (c, (bg, l)) in self.backgrounds.iter().zip(live).enumerate() {
            if !bg.trusted() {
                background::fill_distrusted(l, &mut self.distrusted[c]);
                trusted = false;
            }
        }
        trusted
    }

    /// Adapts every camera's background to `live`; whether a camera's light switched (it
    /// re-learns from now on).
    fn adapt(&mut self, live: &[&[u8]]) -> Result<bool> {
        let mut switched = false;
        for (c, (bg, l)) in self.backgrounds.iter_mut().zip(live).enumerate() {
            let was = bg.trusted();
            self.events[c] = bg.update(l, self.tau[c])?;
            if was && !bg.trusted() {
                background::fill_distrusted(l, &mut self.distrusted[c]);
                switched = true;
            }
        }
        Ok(switched)
    }

    /// Obstacles, tracking and heights of a frame whose cameras are all trusted.
    fn objects(&mut self, live: &[&[u8]], time: &mut StepTime, clock: &mut Clock, heights: bool) {
        self.extract = self.obstacles.extract_mask(
            self.update.obstacle_mask(),
            self.grid.cols,
            &self.grid,
            self.min_cells,
        );
        self.slot_overflow.add(&self.extract);
        time.obstacles = clock.lap();
        self.tracker.update(self.obstacles.obstacles());
        time.tracking = clock.lap();
        if heights && !self.planes.is_empty() {
            self.track_heights(live);
        }
        time.heights = clock.lap();
    }

    /// Estimates the heights the tracker wants, and shows every obstacle its track's latest.
    fn track_heights(&mut self, live: &[&[u8]]) {
        let bg_refs = Self::background_refs(&self.backgrounds, &self.distrusted);
        let bg_refs = &bg_refs[..self.backgrounds.len()];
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

    /// Absorbs the static objects into the backgrounds (only on request): every pixel with a
    /// static floor cell (its `L_I` cell or a cell of its extra mappings) takes its live value,
    /// and the static cells are pinned. Returns the pixels changed.
    pub fn absorb_static(&mut self, live: &[&[u8]]) -> u32 {
        let mut changed = 0;
        for (c, (bg, l)) in self.backgrounds.iter_mut().zip(live).enumerate() {
            let (Some(table), Some(extras)) = (self.lut.image_cells(c), self.lut.extras(c)) else {
                continue;
            };
            let table: Vec<u32> = table.collect();
            let (statics, blocks) = (&self.statics, &self.blocks);
            let is_static = |cell: u32| {
                blocks
                    .block_of(cell as usize)
                    .is_some_and(|b| statics.is_static(b))
            };
            changed += bg.absorb(l, |i| {
                table.get(i).copied().is_some_and(is_static)
                    || extras
                        .pixels(i as u32, i as u32 + 1)
                        .iter()
                        .any(|(_, cell)| is_static(cell))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::longterm::scenario::{refs, scene_at, Rig};
    use freespace_core::map::Cell;

    /// Overflow sums the drops of every frame and counts the frames that had any.
    #[test]
    fn slot_overflow_sums_what_did_not_fit() {
        let mut o = SlotOverflow::default();
        o.add(&ExtractReport::default());
        o.add(&ExtractReport {
            runs_dropped: 3,
            ..ExtractReport::default()
        });
        o.add(&ExtractReport {
            obstacles_dropped: 2,
            too_small: 9,
            ..ExtractReport::default()
        });
        assert_eq!(
            o,
            SlotOverflow {
                frames: 2,
                runs_dropped: 3,
                obstacles_dropped: 2
            }
        );
    }

    /// The layers fed with the kernel's maps ([`Pipeline::step_map`], as the fuser runs
    /// them) give the records of the layers fed with the images, when the images' pipeline
    /// neither adapts its backgrounds nor estimates heights.
    #[test]
    fn layers_of_given_maps_are_the_layers_of_the_images() {
        let dir = tempfile::tempdir().unwrap();
        let rig = Rig::new(320, 160, 1, dir.path()).unwrap();
        let luts = plane_luts(&rig.site, false).unwrap();
        let opts = PipelineOptions {
            adapt: false,
            ..PipelineOptions::default()
        };
        let mut images = Pipeline::new(&rig.site, &luts, &rig.backgrounds, opts).unwrap();
        let mut maps = Pipeline::for_maps(&rig.site, &luts, opts).unwrap();
        let mut tracked = 0;
        for f in 0..30 {
            let live = rig.render(&scene_at(&rig.scene, f, true), f, 1.0);
            images.step(&refs(&live)).unwrap();
            maps.step_map(&images.raw).unwrap();
            let (a, b) = (
                crate::longterm::frame_value(&images),
                crate::longterm::frame_value(&maps),
            );
            assert_eq!(a, b, "frame {f}");
            tracked += maps.confirmed().count();
        }
        assert!(tracked > 0, "the frames have tracks");
        let small = OccupancyMap::new(4, 4, vec![0; 17]).unwrap();
        let e = maps.step_map(&small).unwrap_err().to_string();
        assert!(e.contains("does not fit the site's"), "{e}");
    }

    /// The site's LUT file with each pixel on the cell under its centre only (no extra
    /// mappings): the floor, then the planes of [`PLANES`], each plane with `K` its largest
    /// pixel count of a cell as [`lutgen::plane_record`] has it.
    fn centre_only_luts(site: &Site) -> SiteLuts {
        let record = |z_mm: i32| {
            let tables: Vec<freespace_luts::CameraTable> = site
                .cameras
                .iter()
                .map(|c| {
                    let none = <dyn crate::Progress>::none();
                    let mut t = lutgen::camera_table(c, &site.grid, z_mm as f64, none).0;
                    t.extra.clear();
                    t
                })
                .collect();
            let mut per_cell = vec![0u32; site.grid.cell_count()];
            for &c in tables.iter().flat_map(|t| &t.cells) {
                if let Some(n) = per_cell.get_mut(c as usize) {
                    *n += 1;
                }
            }
            let k = per_cell.iter().copied().max().unwrap_or(1).clamp(1, 65535) as u16;
            let k = (z_mm > 0).then_some(k);
            let mut e = freespace_luts::encode(site.grid.cols, site.grid.rows, &tables, k).unwrap();
            e.set_plane_z(z_mm);
            e.bytes
        };
        let mut bytes = record(0);
        for &z in PLANES.iter() {
            bytes.extend(record(z as i32));
        }
        SiteLuts { bytes }
    }

    /// The layers of a finer kernel map are the coarser site's: 2 x 2 blocks of 25 mm kernel
    /// cells, merged by the paper's rule, equal the 50 mm site's kernel map frame by frame (the
    /// pixels of a block are those of its cells, which holds for LUTs that map each pixel to
    /// the cell under its centre: the extra mappings of the cells no pixel centre falls in
    /// differ between the grids), and so do the active layer, the obstacles and the tracks'
    /// heights. So the accuracy figures of the 50 mm site hold for the layers of a finer map.
    #[test]
    fn blocks_of_a_finer_map_are_the_coarser_map() {
        let dir = tempfile::tempdir().unwrap();
        let (fd, cd) = (dir.path().join("fine"), dir.path().join("coarse"));
        std::fs::create_dir_all(&fd).unwrap();
        std::fs::create_dir_all(&cd).unwrap();
        let fine = Rig::new(320, 320, 1, &fd).unwrap();
        let coarse = Rig::new(320, 160, 1, &cd).unwrap();
        assert_eq!(fine.backgrounds, coarse.backgrounds);
        let (lf, lc) = (centre_only_luts(&fine.site), centre_only_luts(&coarse.site));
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
}
