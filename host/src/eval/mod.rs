//! A detection score on a real multi-camera data set: the floor map, the plane maps and the
//! obstacle map of every annotated instant, obstacles as detections, scored the way multi-view
//! detection papers score (MVDet's evaluation: [`matching`]), and the figure a robot needs: the
//! share of annotated people with no obstacle cell near them, that a planner on this map would
//! drive into.
//!
//! Per instant: the frames are read as luma ([`crate::io::frames`]), the kernel maps the floor
//! and each plane of the LUT stack against the background,
//! [`freespace_core::layers::obstacle_map::obstacle_mask`] combines them, and the obstacle
//! cells' connected components
//! ([`freespace_core::layers::obstacles`]) of at least a minimum area are the detections, at
//! their centroids. The rule reads the floor through the floor record with only the extra
//! mappings of cells no pixel centre falls in ([`crate::setup::lutgen::fallback_record`]), as
//! the plane records are made: a pixel that sees static structure in the background (a pillar)
//! shows no difference and frees the cells behind it, and an extra mapping spreads that over
//! the whole footprint of a coarse pixel. The floor map shown, the one a robot drives on, is the
//! floor record's.
//!
//! The background: files given for it, or the per-pixel median of the evaluated frames
//! themselves when a data set has no frame of the empty floor. The median forgets whoever moved
//! in most frames; someone standing still through most of them is in the background and missed,
//! and everyone leaves a faint trace where they stood in fewer than half the frames.
//!
//! May use `io`, `setup`, `capture` and `calibrate::orientation`; nothing here writes to the
//! terminal.

pub mod annotations;
pub mod fill;
pub mod matching;
pub mod verify;

pub use fill::{Fill, Pixels};

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use freespace_core::difference::ChangeTest;
use freespace_core::kernel::{add_extras, compute, FrameSet, Tally, Variant};
use freespace_core::layers::obstacle_map::{self, ObstacleRule};
use freespace_core::layers::obstacles::ObstacleSet;
use freespace_core::map::{Cell, Grid, OccupancyMap};
use freespace_luts::{Lut, LutStack};

use crate::capture::background;
use crate::io::frames;
use crate::progress::Progress;
use crate::setup::site::Site;
use annotations::{Person, PositionGrid};
use matching::FrameScore;

/// What [`run`] needs besides the site and its LUT stack.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Folder of the frames ([`crate::io::frames`] naming; one folder per camera works).
    pub frames: PathBuf,
    /// Folder of the annotation files.
    pub annotations: PathBuf,
    /// How the annotations' position ids become floor positions.
    pub positions: PositionGrid,
    /// Annotation file number of frame `n`: `n + offset`.
    pub annotation_offset: i64,
    /// Use the backgrounds in the frames folder rather than the median of the frames.
    pub background_files: bool,
    /// Obstacles smaller than this are dropped, m².
    pub min_area_m2: f64,
    /// The floor must be occupied this close to an obstacle cell, mm.
    pub floor_radius_mm: f64,
    /// Obstacle cells need every plane seen by this many cameras.
    pub min_cameras: u8,
    /// Obstacle cells this close are one obstacle, mm.
    pub merge_mm: f64,
    /// A plane counts as occupied at a cell when it is occupied this close, mm.
    pub plane_radius_mm: f64,
    /// Detections match people this close, mm (0.5 m in the literature).
    pub match_radius_mm: f64,
    /// A person with no obstacle cell this close is one a planner would drive into, mm.
    pub safety_radius_mm: f64,
    /// People seen in fewer views are left out of the safety figure.
    pub safety_min_views: usize,
    /// Each camera's changed pixels are dilated by this many pixels before mapping (0: the
    /// paper's per-pixel test alone); see [`Fill::changes`].
    pub fill_px: u32,
    /// The colour test's weight of the chroma difference in 16ths
    /// ([`ChangeTest::Colour`]), or `None` for the paper's luminance test.
    pub chroma_weight: Option<u8>,
    /// How candidates from the obstacle map are verified in the cameras.
    pub verify: verify::Verify,
    /// Map the obstacle rule's floor and planes with the change-driven kernel
    /// ([`freespace_core::kernel::Tally`]) instead of the fast one: the same maps.
    pub change_driven: bool,
}

/// One detection.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Frame number.
    pub frame: u64,
    /// Centroid, mm, in the site's frame.
    pub x_mm: f64,
    /// Centroid, mm.
    pub y_mm: f64,
    /// Obstacle cells within the candidate window around it, as m².
    pub area_m2: f64,
    /// Share of the changed pixels not yet explained that its silhouettes covered.
    pub explained: f64,
    /// The annotated person it matched, if any.
    pub person: Option<i64>,
}

/// Milliseconds each stage of one instant took.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Image decoding to luma (the camera delivers luma: not part of a device's work).
    pub decode_ms: f64,
    /// Filling the changed pixels and counting them per block ([`Fill::changes`]).
    pub fill_ms: f64,
    /// The floor map.
    pub floor_ms: f64,
    /// The floor map the obstacle rule reads (the floor record with fallback extras only, see
    /// [`crate::setup::lutgen::fallback_record`]).
    pub rule_floor_ms: f64,
    /// Every plane map.
    pub planes_ms: f64,
    /// The obstacle rule.
    pub obstacle_ms: f64,
    /// Connected components to obstacles.
    pub components_ms: f64,
    /// Candidates from the obstacle map, verified in the cameras ([`verify`]).
    pub verify_ms: f64,
}

impl StageTimes {
    /// Every stage but decoding: the per-frame work of a node fed by cameras.
    pub fn mapping_ms(&self) -> f64 {
        self.fill_ms
            + self.floor_ms
            + self.rule_floor_ms
            + self.planes_ms
            + self.obstacle_ms
            + self.components_ms
            + self.verify_ms
    }
}

/// The outcome of one instant.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FrameOutcome {
    /// Frame number.
    pub frame: u64,
    /// The matching.
    pub score: FrameScore,
    /// People seen in enough views for the safety figure.
    pub safety_people: u32,
    /// Of those, people with no obstacle cell within the safety radius.
    pub unsafe_people: u32,
    /// Their ids in the data set.
    pub unsafe_ids: Vec<i64>,
    /// The matching of the obstacle map's components as detections, without the
    /// verification: what the obstacle map alone scores.
    pub components_score: FrameScore,
    /// Obstacle components dropped for their size.
    pub too_small: u32,
    /// Components that did not fit the obstacle slots.
    pub dropped: u32,
    /// Stage times.
    pub times: StageTimes,
}

/// Every figure of an evaluation.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EvalReport {
    /// Instants evaluated.
    pub frames: usize,
    /// All instants together.
    pub total: FrameScore,
    /// `1 - (FP + FN) / GT`.
    pub moda: f64,
    /// Mean `1 - d / radius` over matches.
    pub modp: f64,
    /// All instants together, with the obstacle map's components as detections.
    pub components_total: FrameScore,
    /// `TP / (TP + FP)`.
    pub precision: f64,
    /// `TP / GT`.
    pub recall: f64,
    /// People counted for the safety figure.
    pub safety_people: u32,
    /// People with no obstacle cell within the safety radius.
    pub unsafe_people: u32,
    /// `unsafe_people / safety_people`.
    pub unsafe_share: f64,
    /// Median stage times over the instants.
    pub median: StageTimes,
    /// Plane heights used, mm.
    pub planes_mm: Vec<i32>,
    /// Where the background came from.
    pub background: String,
    /// Per instant.
    pub per_frame: Vec<FrameOutcome>,
    /// Every detection.
    pub detections: Vec<Detection>,
}

/// What the caller may do with each instant's maps (write a picture).
pub struct InstantView<'a> {
    /// Frame number.
    pub frame: u64,
    /// The floor map.
    pub floor: &'a OccupancyMap<Vec<u8>>,
    /// The obstacle cells, one byte per cell (non-zero: obstacle).
    pub obstacles: &'a [u8],
    /// The detections, mm.
    pub detections: &'a [[f64; 2]],
    /// The annotated people.
    pub people: &'a [Person],
    /// Each camera's live luma.
    pub live: &'a [Vec<u8>],
    /// Each camera's background luma.
    pub background: &'a [&'a [u8]],
}

/// Obstacle slots: more than any real instant needs, so that overflow is a finding.
const SLOTS: usize = 512;
/// Runs of obstacle cells an instant may hold.
const RUNS: usize = 16_384;

/// Runs the evaluation (module documentation). `lut` is a LUT stack whose floor record is the
/// site's and which holds at least one plane; `each` sees every instant's maps.
pub fn run(
    site: &Site,
    lut: &[u8],
    opts: &EvalOptions,
    progress: &dyn Progress,
    each: &mut dyn FnMut(&InstantView<'_>) -> Result<()>,
) -> Result<EvalReport> {
    let stack = LutStack::parse(lut).context("the LUT stack")?;
    let floor_lut = stack.floor();
    let rule_floor_bytes = crate::setup::lutgen::fallback_record(&floor_lut)
        .context("the floor record for the obstacle rule")?
        .bytes;
    let rule_floor_lut =
        Lut::parse(&rule_floor_bytes).context("the floor record for the obstacle rule")?;
    let planes: Vec<Lut<'_>> = stack.planes().collect();
    if planes.is_empty() {
        bail!(
            "the LUT has no plane records: the obstacle map needs at least one (lutgen --planes)"
        );
    }
    let names: Vec<&str> = site.cameras.iter().map(|c| c.name.as_str()).collect();
    let frame_files = frames::find_frames(&opts.frames, &names)?;
    let people = annotations::read_dir(&opts.annotations, &opts.positions)?;
    // Each camera's image as luma, or with the colour test as planar Y, U, V (the Y plane
    // first: what the luma of the pictures reads).
    let load = |paths: &[PathBuf]| -> Result<Vec<Vec<u8>>> {
        paths
            .iter()
            .zip(&site.cameras)
            .map(|(p, c)| match opts.chroma_weight {
                None => frames::load_gray(p, c.width, c.height).map(|g| g.pixels),
                Some(_) => frames::load_yuv_planar(p, c.width, c.height),
            })
            .collect()
    };
    let (backgrounds, background_note) = backgrounds(site, opts, &frame_files, &load, progress)?;
    let bg: Vec<&[u8]> = backgrounds.iter().map(Vec::as_slice).collect();

    let grid = site.grid;
    let cells = grid.cell_count();
    let new_map = || OccupancyMap::new(grid.cols, grid.rows, vec![0u8; cells + 1]);
    let mut floor = new_map()?;
    let rule = rule_in_cells(
        &grid,
        opts.floor_radius_mm,
        opts.min_cameras,
        opts.plane_radius_mm,
        opts.merge_mm,
    );
    let mut obstacle_maps = ObstacleMaps::new(&grid, planes.len(), rule)?;
    if opts.change_driven {
        obstacle_maps.use_change_driven(&rule_floor_lut, &planes)?;
    }
    let min_cells = (opts.min_area_m2 * 1e6 / (grid.cell_size * grid.cell_size)).ceil() as u32;
    let mut set: Box<ObstacleSet<RUNS, SLOTS>> = Box::default();
    let mut mask_map = new_map()?;
    let mut per_frame = Vec::new();
    let mut all_detections = Vec::new();
    // The filled change images and the zero background they are mapped against, kept from
    // one instant to the next.
    let mut fill = Fill::default();
    let mut filled: Vec<Vec<u8>> = vec![Vec::new(); site.cameras.len()];
    let mut peaks = verify::Candidates::default();
    // Whether the floor record and the rule's floor record cover the same cells (they do
    // when the latter is the former's fallback record): then the floor map is derived.
    let same_cover = floor_lut
        .coverage()
        .iter()
        .zip(rule_floor_lut.coverage())
        .all(|(&a, &b)| (a > 0) == (b > 0));
    let mut change_blocks = vec![verify::ChangeBlocks::default(); site.cameras.len()];
    let zeros: Vec<Vec<u8>> = site
        .cameras
        .iter()
        .map(|c| vec![0u8; c.width as usize * c.height as usize])
        .collect();
    progress.set_length(frame_files.len() as u64);
    for (n, paths) in &frame_files {
        let key = *n as i64 + opts.annotation_offset;
        let Some(people) = u64::try_from(key).ok().and_then(|k| people.get(&k)) else {
            progress.advance(1);
            continue;
        };
        let mut times = StageTimes::default();
        let t = Instant::now();
        let live = load(paths)?;
        times.decode_ms = ms(t);
        let t = Instant::now();
        // With a fill of 0 the filled image against the zero background is the paper's
        // per-pixel test: 255 > tau wherever |live - bg| > tau (and nothing differs at 255).
        for (((c, out), blocks), (l, b)) in site
            .cameras
            .iter()
            .zip(&mut filled)
            .zip(&mut change_blocks)
            .zip(live.iter().zip(&bg))
        {
            let n = c.width as usize * c.height as usize;
            let pixels = match opts.chroma_weight {
                None => Pixels::Luma {
                    live: l,
                    bg: b,
                    tau: c.threshold,
                },
                Some(chroma_weight) => Pixels::Yuv {
                    live: frames::yuv_planes(l, n),
                    bg: frames::yuv_planes(b, n),
                    test: ChangeTest::Colour {
                        tau: c.threshold,
                        chroma_weight,
                    },
                },
            };
            fill.changes(
                pixels,
                c.width as usize,
                c.height as usize,
                opts.fill_px,
                out,
                blocks,
            );
        }
        let l: Vec<&[u8]> = filled.iter().map(Vec::as_slice).collect();
        let b: Vec<&[u8]> = zeros.iter().map(Vec::as_slice).collect();
        times.fill_ms = ms(t);
        let bg_used = &b;
        obstacle_maps.compute(&rule_floor_lut, &planes, &l, bg_used, &mut times)?;
        let t = Instant::now();
        let floor_frames = FrameSet::new(&floor_lut, &l, bg_used)?;
        if same_cover {
            // The floor record's mappings are the rule's floor's and more extras, over the
            // same cells: its map is the rule's floor map with those extras added.
            floor.clone_from(obstacle_maps.rule_floor());
            add_extras(&floor_frames, &mut floor)?;
        } else {
            compute(&floor_frames, Variant::Fast, &mut floor)?;
        }
        times.floor_ms = ms(t);
        let (raw, mask) = (obstacle_maps.raw(), obstacle_maps.joined());
        let t = Instant::now();
        for (dst, &o) in mask_map.cells_mut().iter_mut().zip(mask) {
            *dst = if o != 0 {
                Cell::Occupied as u8
            } else {
                Cell::Free as u8
            };
        }
        let mut report = set.extract(&mask_map, &grid, 1, |_| false);
        // The size that counts is that of the cells that met the rule, not of the joined blob.
        let cell_m2 = grid.cell_size * grid.cell_size / 1e6;
        let found: Vec<([f64; 2], f64)> = set
            .obstacles()
            .iter()
            .filter_map(|o| {
                let own = raw_cells_in(raw, grid.cols as usize, o.min_cell, o.max_cell);
                if own < min_cells {
                    report.too_small += 1;
                    return None;
                }
                Some((
                    [f64::from(o.centroid[0]), f64::from(o.centroid[1])],
                    f64::from(own) * cell_m2,
                ))
            })
            .collect();
        times.components_ms = ms(t);
        let t = Instant::now();
        let candidates = peaks.find(raw, &grid, &opts.verify);
        let people_found =
            verify::explain(&candidates, &site.cameras, &change_blocks, &opts.verify);
        times.verify_ms = ms(t);
        let positions: Vec<[f64; 2]> = people.iter().map(|p| p.position).collect();
        let component_dets: Vec<[f64; 2]> = found.iter().map(|d| d.0).collect();
        let (components_score, _) =
            matching::match_frame(&component_dets, &positions, opts.match_radius_mm);
        let dets: Vec<[f64; 2]> = people_found.iter().map(|f| f.position).collect();
        let (score, matched) = matching::match_frame(&dets, &positions, opts.match_radius_mm);
        let (safety_people, unsafe_ids) = safety(&grid, mask, people, opts);
        let unsafe_people = unsafe_ids.len() as u32;
        for (f, m) in people_found.iter().zip(&matched) {
            all_detections.push(Detection {
                frame: *n,
                x_mm: f.position[0],
                y_mm: f.position[1],
                area_m2: f64::from(f.cells) * cell_m2,
                explained: f.share,
                person: m.map(|i| people[i].id),
            });
        }
        each(&InstantView {
            frame: *n,
            floor: &floor,
            obstacles: mask,
            detections: &dets,
            people,
            live: &live,
            background: &bg,
        })?;
        per_frame.push(FrameOutcome {
            frame: *n,
            score,
            components_score,
            safety_people,
            unsafe_people,
            unsafe_ids,
            too_small: report.too_small,
            dropped: report.obstacles_dropped + report.runs_dropped,
            times,
        });
        progress.advance(1);
    }
    if per_frame.is_empty() {
        bail!(
            "{}: no frame has an annotation file (frame n pairs with annotation n + {}; see \
             --annotation-offset)",
            opts.frames.display(),
            opts.annotation_offset
        );
    }
    Ok(summarise(
        per_frame,
        all_detections,
        planes.iter().map(Lut::plane_z_mm).collect(),
        background_note,
    ))
}

/// Default of [`EvalOptions::floor_radius_mm`], mm.
pub const FLOOR_RADIUS_MM: f64 = 150.0;
/// Default of [`EvalOptions::min_cameras`].
pub const MIN_CAMERAS: u8 = 2;
/// Default of [`EvalOptions::plane_radius_mm`], mm.
pub const PLANE_RADIUS_MM: f64 = 0.0;
/// Default of [`EvalOptions::merge_mm`], mm.
pub const MERGE_MM: f64 = 100.0;

/// The obstacle rule with its distances in millimetres, in cells of `grid` (rounded).
pub fn rule_in_cells(
    grid: &Grid,
    floor_radius_mm: f64,
    min_cameras: u8,
    plane_radius_mm: f64,
    merge_mm: f64,
) -> ObstacleRule {
    let cells = |mm: f64| (mm / grid.cell_size).round().max(0.0) as u32;
    ObstacleRule {
        floor_radius_cells: cells(floor_radius_mm),
        min_cameras,
        plane_radius_cells: cells(plane_radius_mm),
        merge_cells: cells(merge_mm),
    }
}

/// The obstacle map of one instant from a LUT stack with plane records: the floor as the rule
/// reads it (through [`crate::setup::lutgen::fallback_record`] of the floor record), each
/// plane, and [`obstacle_map::obstacle_mask`]; the maps and masks are kept from one instant to
/// the next.
pub struct ObstacleMaps {
    rule: ObstacleRule,
    floor: OccupancyMap<Vec<u8>>,
    planes: Vec<OccupancyMap<Vec<u8>>>,
    raw: Vec<u8>,
    joined: Vec<u8>,
    /// The change-driven kernel's counts for the rule's floor, then each plane; empty when the
    /// fast kernel maps them.
    tallies: Vec<Tally<Vec<u8>>>,
}

impl ObstacleMaps {
    /// Storage for the maps of `grid` and `planes` planes.
    pub fn new(grid: &Grid, planes: usize, rule: ObstacleRule) -> Result<Self> {
        let cells = grid.cell_count();
        let new_map = || OccupancyMap::new(grid.cols, grid.rows, vec![0u8; cells + 1]);
        Ok(ObstacleMaps {
            rule,
            floor: new_map()?,
            planes: (0..planes).map(|_| new_map()).collect::<Result<_, _>>()?,
            raw: vec![0u8; cells],
            joined: vec![0u8; cells],
            tallies: Vec::new(),
        })
    }

    /// Maps the rule's floor `rule_floor` and the planes `planes` (the records [`Self::compute`]
    /// will be given) with the change-driven kernel from now on: the same maps as the fast
    /// kernel's, their time following the share of pixels that changed.
    pub fn use_change_driven(&mut self, rule_floor: &Lut<'_>, planes: &[Lut<'_>]) -> Result<()> {
        self.tallies = std::iter::once(rule_floor)
            .chain(planes)
            .map(|l| Tally::new(l, vec![0u8; Tally::<Vec<u8>>::storage_len(l)]))
            .collect::<Result<_, _>>()?;
        Ok(())
    }

    /// Maps `rule_floor` (the floor record through
    /// [`crate::setup::lutgen::fallback_record`]) and `planes` (the stack's plane records, as
    /// many as [`ObstacleMaps::new`] was given) on one instant's images, then applies the rule.
    /// Adds the stages' times to `times`.
    pub fn compute(
        &mut self,
        rule_floor: &Lut<'_>,
        planes: &[Lut<'_>],
        live: &[&[u8]],
        background: &[&[u8]],
        times: &mut StageTimes,
    ) -> Result<()> {
        if planes.len() != self.planes.len() {
            bail!(
                "{} plane records for {} plane maps",
                planes.len(),
                self.planes.len()
            );
        }
        let t = Instant::now();
        let mut tallies = self.tallies.iter_mut();
        let frames = FrameSet::new(rule_floor, live, background)?;
        match tallies.next() {
            Some(tally) => tally.compute(&frames, &mut self.floor)?,
            None => compute(&frames, Variant::Fast, &mut self.floor)?,
        }
        times.rule_floor_ms += ms(t);
        let t = Instant::now();
        for (p, m) in planes.iter().zip(self.planes.iter_mut()) {
            let frames = FrameSet::new(p, live, background)?;
            match tallies.next() {
                Some(tally) => tally.compute(&frames, m)?,
                None => compute(&frames, Variant::Fast, m)?,
            }
        }
        times.planes_ms += ms(t);
        let t = Instant::now();
        let coverage: Vec<&[u8]> = planes.iter().map(|p| p.coverage()).collect();
        obstacle_map::obstacle_mask(
            &self.floor,
            &self.planes,
            &coverage,
            self.rule,
            &mut self.raw,
            &mut self.joined,
        )?;
        times.obstacle_ms += ms(t);
        Ok(())
    }

    /// The floor map the rule read at the last instant.
    pub fn rule_floor(&self) -> &OccupancyMap<Vec<u8>> {
        &self.floor
    }

    /// Per cell, 1 where the last instant met the rule, else 0.
    pub fn raw(&self) -> &[u8] {
        &self.raw
    }

    /// Per cell, 1 where the last instant's obstacle cells lie within the merge distance.
    pub fn joined(&self) -> &[u8] {
        &self.joined
    }
}

/// Cells of `raw` inside the box `min..=max` (column, row): a joined obstacle's own cells, as
/// joined obstacles are at least the join distance apart.
fn raw_cells_in(raw: &[u8], cols: usize, min: [u32; 2], max: [u32; 2]) -> u32 {
    let mut n = 0;
    for row in min[1] as usize..=max[1] as usize {
        let line = &raw[row * cols..(row + 1) * cols];
        n += line[min[0] as usize..=max[0] as usize]
            .iter()
            .filter(|&&c| c != 0)
            .count() as u32;
    }
    n
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

type Loader<'a> = dyn Fn(&[PathBuf]) -> Result<Vec<Vec<u8>>> + 'a;

/// The background of every camera and a note saying where it came from.
fn backgrounds(
    site: &Site,
    opts: &EvalOptions,
    frame_files: &[(u64, Vec<PathBuf>)],
    load: &Loader<'_>,
    progress: &dyn Progress,
) -> Result<(Vec<Vec<u8>>, String)> {
    if opts.background_files {
        let names: Vec<&str> = site.cameras.iter().map(|c| c.name.as_str()).collect();
        let files = frames::find(&opts.frames, &names)?;
        return Ok((load(&files.backgrounds)?, "background files".into()));
    }
    progress.set_length(frame_files.len() as u64);
    let mut per_camera: Vec<Vec<Vec<u8>>> = vec![Vec::new(); site.cameras.len()];
    for (_, paths) in frame_files {
        for (c, img) in load(paths)?.into_iter().enumerate() {
            per_camera[c].push(img);
        }
        progress.advance(1);
    }
    let mut out = Vec::new();
    for (cam, frames) in site.cameras.iter().zip(&per_camera) {
        let refs: Vec<&[u8]> = frames.iter().map(Vec::as_slice).collect();
        let acquired = background::median(&refs, cam.threshold)
            .with_context(|| format!("camera {}: background", cam.name))?;
        out.push(acquired.pixels);
    }
    Ok((
        out,
        format!(
            "per-pixel median of the {} evaluated frames (no empty frame)",
            frame_files.len()
        ),
    ))
}

/// People seen in enough views, and those of them with no obstacle cell within the safety
/// radius.
fn safety(grid: &Grid, mask: &[u8], people: &[Person], opts: &EvalOptions) -> (u32, Vec<i64>) {
    let r = opts.safety_radius_mm;
    let reach = (r / grid.cell_size).ceil() as i64;
    let (mut counted, mut bad) = (0, Vec::new());
    for p in people.iter().filter(|p| p.views >= opts.safety_min_views) {
        counted += 1;
        let Some((c0, r0)) = grid.cell_of(p.position[0], p.position[1]) else {
            bad.push(p.id);
            continue;
        };
        let near = (-reach..=reach).any(|dy| {
            (-reach..=reach).any(|dx| {
                let (c, rr) = (i64::from(c0) + dx, i64::from(r0) + dy);
                if c < 0 || rr < 0 || c >= i64::from(grid.cols) || rr >= i64::from(grid.rows) {
                    return false;
                }
                let (x, y) = grid.cell_centre(c as u32, rr as u32);
                let d = ((x - p.position[0]).powi(2) + (y - p.position[1]).powi(2)).sqrt();
                d <= r + grid.cell_size * 0.5
                    && mask[rr as usize * grid.cols as usize + c as usize] != 0
            })
        });
        if !near {
            bad.push(p.id);
        }
    }
    (counted, bad)
}

fn median_of(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn summarise(
    per_frame: Vec<FrameOutcome>,
    detections: Vec<Detection>,
    planes_mm: Vec<i32>,
    background: String,
) -> EvalReport {
    let scores: Vec<FrameScore> = per_frame.iter().map(|f| f.score).collect();
    let total = FrameScore::sum(&scores);
    let safety_people = per_frame.iter().map(|f| f.safety_people).sum::<u32>();
    let unsafe_people = per_frame.iter().map(|f| f.unsafe_people).sum::<u32>();
    let med =
        |f: fn(&StageTimes) -> f64| median_of(per_frame.iter().map(|o| f(&o.times)).collect());
    let median = StageTimes {
        decode_ms: med(|t| t.decode_ms),
        fill_ms: med(|t| t.fill_ms),
        floor_ms: med(|t| t.floor_ms),
        rule_floor_ms: med(|t| t.rule_floor_ms),
        planes_ms: med(|t| t.planes_ms),
        obstacle_ms: med(|t| t.obstacle_ms),
        components_ms: med(|t| t.components_ms),
        verify_ms: med(|t| t.verify_ms),
    };
    let components: Vec<FrameScore> = per_frame.iter().map(|f| f.components_score).collect();
    EvalReport {
        frames: per_frame.len(),
        total,
        moda: total.moda(),
        modp: total.modp(),
        components_total: FrameScore::sum(&components),
        precision: total.precision(),
        recall: total.recall(),
        safety_people,
        unsafe_people,
        unsafe_share: if safety_people == 0 {
            0.0
        } else {
            f64::from(unsafe_people) / f64::from(safety_people)
        },
        median,
        planes_mm,
        background,
        per_frame,
        detections,
    }
}

impl EvalReport {
    /// The figures as text, one instant per line, then the totals.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        for f in &self.per_frame {
            let _ = writeln!(
                s,
                "frame {}: {} people, {} detections, TP {} FP {} FN {}, MODA {:.1}%; {} of {} people \
                 with no obstacle within reach{}; {} small components dropped, {} over the slots",
                f.frame,
                f.score.gt,
                f.score.detections,
                f.score.tp,
                f.score.fp,
                f.score.fn_,
                100.0 * f.score.moda(),
                f.unsafe_people,
                f.safety_people,
                if f.unsafe_ids.is_empty() {
                    String::new()
                } else {
                    format!(" (person {:?})", f.unsafe_ids)
                },
                f.too_small,
                f.dropped
            );
        }
        let c = &self.components_total;
        let _ = writeln!(
            s,
            "the obstacle map's components as detections, unverified: MODA {:.1}%, precision \
             {:.1}%, recall {:.1}% (TP {}, FP {}, FN {})",
            100.0 * c.moda(),
            100.0 * c.precision(),
            100.0 * c.recall(),
            c.tp,
            c.fp,
            c.fn_
        );
        let t = &self.total;
        let _ = writeln!(
            s,
            "detection over {} frames (candidates of the obstacle map verified in the cameras): \
             MODA {:.1}%, MODP {:.1}%, precision {:.1}%, recall {:.1}% (GT {}, TP {}, FP {}, FN {})",
            self.frames,
            100.0 * self.moda,
            100.0 * self.modp,
            100.0 * self.precision,
            100.0 * self.recall,
            t.gt,
            t.tp,
            t.fp,
            t.fn_
        );
        let _ = writeln!(
            s,
            "safety: {} of {} people seen by at least two cameras ({:.1}%) have no obstacle cell \
             near them",
            self.unsafe_people,
            self.safety_people,
            100.0 * self.unsafe_share
        );
        let m = &self.median;
        let _ = writeln!(
            s,
            "per frame (median, one core): fill {:.1} ms, floor {:.1} ms, the obstacle rule's floor {:.1} ms, \
             planes {:?} mm {:.1} ms, obstacle rule {:.1} ms, components {:.1} ms, verification \
             {:.1} ms = {:.1} ms of mapping ({:.1} frames/s); image decoding {:.1} ms more",
            m.fill_ms,
            m.floor_ms,
            m.rule_floor_ms,
            self.planes_mm,
            m.planes_ms,
            m.obstacle_ms,
            m.components_ms,
            m.verify_ms,
            m.mapping_ms(),
            1e3 / m.mapping_ms().max(1e-9),
            m.decode_ms
        );
        let _ = writeln!(s, "background: {}", self.background);
        s
    }
}

/// The picture of one instant: the floor map (free white, occupied grey, unknown blue-grey),
/// obstacle cells orange, annotated people as green rings of the match radius, detections as
/// red squares.
pub fn instant_picture(
    view: &InstantView<'_>,
    grid: &Grid,
    match_radius_mm: f64,
) -> image::RgbImage {
    let mut img = obstacle_picture(view.floor, view.obstacles, 1);
    let (w, h) = img.dimensions();
    let to_px = |p: [f64; 2]| {
        (
            (p[0] - grid.origin_x) / grid.cell_size,
            (p[1] - grid.origin_y) / grid.cell_size,
        )
    };
    let mut put = |x: f64, y: f64, c: [u8; 3]| {
        if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
            img.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    };
    let ring = match_radius_mm / grid.cell_size;
    for p in view.people {
        let (cx, cy) = to_px(p.position);
        for k in 0..360 {
            let a = f64::from(k).to_radians();
            put(cx + ring * a.cos(), cy + ring * a.sin(), [0, 170, 0]);
        }
    }
    for d in view.detections {
        let (cx, cy) = to_px(*d);
        for dy in -3..=3 {
            for dx in -3..=3 {
                put(cx + f64::from(dx), cy + f64::from(dy), [220, 0, 0]);
            }
        }
    }
    img
}

/// The floor map (free white, occupied grey, unknown blue-grey) with the obstacle cells
/// (`obstacles`, one byte per cell, non-zero: obstacle) orange, `scale` pixels per cell.
pub fn obstacle_picture(
    floor: &OccupancyMap<Vec<u8>>,
    obstacles: &[u8],
    scale: u32,
) -> image::RgbImage {
    let mut img = crate::io::picture::map_image(floor, scale);
    let cols = floor.cols() as usize;
    for (i, _) in obstacles.iter().enumerate().filter(|(_, &o)| o != 0) {
        let (x, y) = ((i % cols) as u32, (i / cols) as u32);
        for dy in 0..scale {
            for dx in 0..scale {
                if let Some(p) = img.get_pixel_mut_checked(x * scale + dx, y * scale + dy) {
                    *p = image::Rgb([255, 140, 0]);
                }
            }
        }
    }
    img
}

/// Camera `c`'s changed pixels of one instant (white where `|live - background| > tau`), for
/// looking at what the kernel was given.
pub fn change_picture(view: &InstantView<'_>, site: &Site, c: usize) -> Option<image::GrayImage> {
    let cam = site.cameras.get(c)?;
    let (live, bg) = (view.live.get(c)?, view.background.get(c)?);
    // With the colour test the images are planar Y, U, V: the picture shows the luma's test.
    let n = cam.width as usize * cam.height as usize;
    let [live, ..] = frames::yuv_planes(live, n);
    let [bg, ..] = frames::yuv_planes(bg, n);
    let px = live
        .iter()
        .zip(bg.iter())
        .map(|(&l, &b)| {
            if l.abs_diff(b) > cam.threshold {
                255
            } else {
                0
            }
        })
        .collect();
    image::GrayImage::from_raw(cam.width, cam.height, px)
}

/// Writes the detections as JSON lines, one object per detection.
pub fn write_detections(path: &Path, detections: &[Detection]) -> Result<()> {
    let mut s = String::new();
    for d in detections {
        s.push_str(&serde_json::to_string(d)?);
        s.push('\n');
    }
    std::fs::write(path, s).with_context(|| format!("{}: cannot write", path.display()))
}
