//! `freespace bench`: the kernel's speed, as ratios measured in one run (paper, section 5.1
//! and figure 14).
//!
//! For each configuration it builds a site (the demo's camera poses, scaled), its LUT, and
//! frames from the synthetic renderer, then measures maps per second of every variant on one
//! core, a plain read of the bytes the kernel touches (the memory limit), and the three
//! parallel decompositions on every core. Machines are noisy: only ratios within one run mean
//! something, never the absolute figures of another day.

use crate::setup::lutgen;
use crate::setup::site::Site;
use crate::sim::scene::{self, CameraView, DemoCamera, Room, Scene};
use anyhow::{Context, Result};
use freespace_core::camera::{Sensor, TsaiParams};
use freespace_core::kernel::{self, compute, FrameSet, Variant};
use freespace_core::map::OccupancyMap;
use freespace_luts::Lut;
use indicatif::ProgressBar;
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

/// One benchmark configuration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Config {
    /// Short name, `a` to `d`, or `noise`.
    pub name: &'static str,
    /// What it stands for.
    pub title: &'static str,
    /// Cameras.
    pub cameras: usize,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Map columns.
    pub cols: u32,
    /// Map rows.
    pub rows: u32,
    /// Live frames drawn from a pool larger than the last-level cache, replaced every map.
    pub pool: bool,
    /// Live frames are uniform noise instead of rendered scenes.
    pub noise: bool,
}

/// The configurations of the issue: the paper's, a small node, a large site, the paper's with
/// a frame pool beyond the caches, and the paper's with noise frames.
pub fn configs() -> Vec<Config> {
    let c = |name, title, cameras, width, height, cols, rows, pool, noise| Config {
        name,
        title,
        cameras,
        width,
        height,
        cols,
        rows,
        pool,
        noise,
    };
    vec![
        c(
            "a",
            "4 cameras 640x480 -> 640x480 map (the paper's)",
            4,
            640,
            480,
            640,
            480,
            false,
            false,
        ),
        c(
            "b",
            "4 cameras 320x240 -> 160x120 map (small node)",
            4,
            320,
            240,
            160,
            120,
            false,
            false,
        ),
        c(
            "c",
            "8 cameras 1920x1080 -> 1000x640 map (large site)",
            8,
            1920,
            1080,
            1000,
            640,
            false,
            false,
        ),
        c(
            "d",
            "(a) with live frames from a pool larger than the LLC",
            4,
            640,
            480,
            640,
            480,
            true,
            false,
        ),
        c(
            "noise",
            "(a) with uniform noise frames",
            4,
            640,
            480,
            640,
            480,
            false,
            true,
        ),
    ]
}

/// Camera poses of a configuration: the demo's four corners, plus four mid-wall cameras for
/// eight, in a room of the map's aspect.
fn poses(cfg: &Config) -> (Room, Vec<DemoCamera>) {
    let corners = scene::DEMO_CAMERAS;
    if cfg.cameras <= 4 {
        let room = Scene::demo().room;
        return (room, corners[..cfg.cameras].to_vec());
    }
    // A 12.5 x 8 m room: corners scaled from the demo, mid-wall cameras looking across.
    let (w, h) = (12500.0, 8000.0);
    let sx = w / 8000.0;
    let sy = h / 6000.0;
    let mut cams: Vec<DemoCamera> = corners
        .iter()
        .map(|c| DemoCamera {
            eye: [c.eye[0] * sx, c.eye[1] * sy, 3000.0],
            target: [c.target[0] * sx, c.target[1] * sy, 0.0],
            ..*c
        })
        .collect();
    let mid = [
        ("cam4", [w / 2.0, 250.0], [w / 2.0, h * 0.55]),
        ("cam5", [w - 250.0, h / 2.0], [w * 0.45, h / 2.0]),
        ("cam6", [w / 2.0, h - 250.0], [w / 2.0, h * 0.45]),
        ("cam7", [250.0, h / 2.0], [w * 0.55, h / 2.0]),
    ];
    for (name, e, t) in mid {
        cams.push(DemoCamera {
            name,
            eye: [e[0], e[1], 3000.0],
            target: [t[0], t[1], 0.0],
            ..corners[0]
        });
    }
    cams.truncate(cfg.cameras);
    (
        Room {
            min: [0.0, 0.0],
            max: [w, h],
            wall_height: 2500.0,
        },
        cams,
    )
}

/// Writes the site of a configuration into `dir` (camera TOML files and `site.toml`) and loads
/// it: cameras keep the demo's field of view at any resolution.
pub fn make_site(cfg: &Config, dir: &Path) -> Result<(Site, Scene)> {
    let (room, cams) = poses(cfg);
    let pixel_mm = 0.0075 * 640.0 / cfg.width as f64;
    let mut site = format!(
        "name = \"bench-{}\"\n[grid]\norigin_x = {:.1}\norigin_y = {:.1}\ncell_size = {}\ncols = {}\nrows = {}\n",
        cfg.name,
        room.min[0],
        room.min[1],
        (room.max[0] - room.min[0]) / cfg.cols as f64,
        cfg.cols,
        cfg.rows
    );
    for c in &cams {
        let params = TsaiParams::look_at(
            Sensor::square(cfg.width as f64, pixel_mm),
            c.f,
            c.kappa1,
            (cfg.width as f64 - 1.0) / 2.0,
            (cfg.height as f64 - 1.0) / 2.0,
            1.0,
            c.eye,
            c.target,
        );
        let file = dir.join(format!("{}.toml", c.name));
        std::fs::write(&file, toml::to_string(&params)?)
            .with_context(|| format!("{}: cannot write", file.display()))?;
        site += &format!(
            "[[camera]]\nname = \"{0}\"\ncalibration = \"{0}.toml\"\nwidth = {1}\nheight = {2}\n",
            c.name, cfg.width, cfg.height
        );
    }
    let path = dir.join("site.toml");
    std::fs::write(&path, site).with_context(|| format!("{}: cannot write", path.display()))?;
    let mut scene = Scene::demo();
    scene.room = room;
    Ok((Site::load(&path)?, scene))
}

/// Times `f` repeatedly for at least `budget`; returns seconds per call (the median of
/// several batches, to shed the noise of a shared machine).
pub fn time_per_call(budget: Duration, mut f: impl FnMut()) -> f64 {
    f();
    let t = Instant::now();
    f();
    let once = t.elapsed().as_secs_f64().max(1e-7);
    let batch = ((budget.as_secs_f64() / 7.0 / once) as usize).max(1);
    let mut samples: Vec<f64> = (0..7)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..batch {
                f();
            }
            t.elapsed().as_secs_f64() / batch as f64
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

/// Times each of `jobs` for about `budget` in all, interleaved: nine rounds, each timing a
/// batch of every job in turn. Returns seconds per call of each job (median over rounds).
pub fn time_interleaved(budget: Duration, jobs: &mut [Box<dyn FnMut() + '_>]) -> Vec<f64> {
    let per = budget.as_secs_f64() / jobs.len().max(1) as f64 / 9.0;
    let batch: Vec<usize> = jobs
        .iter_mut()
        .map(|f| {
            f();
            let t = Instant::now();
            f();
            ((per / t.elapsed().as_secs_f64().max(1e-7)) as usize).max(1)
        })
        .collect();
    let mut samples = vec![Vec::new(); jobs.len()];
    for _ in 0..9 {
        for ((f, &b), s) in jobs.iter_mut().zip(&batch).zip(samples.iter_mut()) {
            let t = Instant::now();
            for _ in 0..b {
                f();
            }
            s.push(t.elapsed().as_secs_f64() / b as f64);
        }
    }
    samples
        .into_iter()
        .map(|mut s| {
            s.sort_by(f64::total_cmp);
            s[s.len() / 2]
        })
        .collect()
}

/// Speedup of decomposition `d` on `threads` workers over the sequential `seq` variant:
/// rounds alternate a batch of the sequential kernel with a batch on a fresh team (whose idle
/// spinning would otherwise slow the sequential run). Returns the parallel seconds per map and
/// the median ratio of the rounds.
fn speedup_of(
    budget: Duration,
    threads: usize,
    frame_sets: &[FrameSet<'_>],
    seq: Variant,
    d: Decomposition,
    map: &mut OccupancyMap<Vec<u8>>,
) -> (f64, f64) {
    let n = frame_sets.len();
    let t = Instant::now();
    compute(&frame_sets[0], seq, map).ok();
    let once = t.elapsed().as_secs_f64().max(1e-7);
    let batch = ((budget.as_secs_f64() / 14.0 / once) as usize).max(1);
    let mut par = Vec::new();
    let mut ratio = Vec::new();
    for round in 0..7 {
        let t = Instant::now();
        for i in 0..batch {
            compute(&frame_sets[(round + i) % n], seq, map).ok();
            black_box(&*map);
        }
        let s = t.elapsed().as_secs_f64() / batch as f64;
        let p = with_team(threads, frame_sets, |team| {
            team.compute(0, d, map).ok();
            let t = Instant::now();
            for i in 0..batch * 2 {
                team.compute((round + i) % n, d, map).ok();
                black_box(&*map);
            }
            t.elapsed().as_secs_f64() / (batch * 2) as f64
        });
        par.push(p);
        ratio.push(s / p);
    }
    par.sort_by(f64::total_cmp);
    ratio.sort_by(f64::total_cmp);
    (par[par.len() / 2], ratio[ratio.len() / 2])
}

/// The memory limit: reads every byte of `slices` once (wide loads, folded so the reads
/// cannot be optimised away).
pub fn read_bytes(slices: &[&[u8]]) -> u64 {
    let mut acc = 0u64;
    for s in slices {
        let mut words = s.chunks_exact(8);
        for w in &mut words {
            acc ^= u64::from_le_bytes([w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]]);
        }
        for &b in words.remainder() {
            acc ^= b as u64;
        }
    }
    acc
}

/// The slices the kernel reads: live, background and `L_I` of every pixel (`spans = false`,
/// the paper's loop) or only of the pixels inside the row spans (`spans = true`, the fast
/// kernel).
fn touched<'a>(lut: &Lut<'a>, live: &[&'a [u8]], bg: &[&'a [u8]], spans: bool) -> Vec<&'a [u8]> {
    let mut out = Vec::new();
    for c in 0..lut.camera_count() {
        let (Some(cam), Some(t)) = (lut.camera(c), lut.image_table(c)) else {
            continue;
        };
        let eb = t.width().bytes();
        if !spans {
            out.extend([live[c], bg[c], t.as_bytes()]);
            continue;
        }
        let w = cam.width as usize;
        for (row, (s, e)) in lut.row_spans(c).enumerate() {
            let (a, b) = (row * w + s as usize, row * w + e as usize);
            out.extend([&live[c][a..b], &bg[c][a..b], &t.as_bytes()[a * eb..b * eb]]);
        }
    }
    out
}

/// Figures of one configuration.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ConfigResult {
    /// The configuration.
    pub config: Config,
    /// LUT size in bytes and its `L_I` index width.
    pub lut_bytes: usize,
    /// Bytes per `L_I` entry.
    pub index_bytes: usize,
    /// Maps per second, one core, per variant name.
    pub maps_per_second: Vec<(String, f64)>,
    /// Bytes the paper's loop reads per map (live + background + `L_I`, every pixel).
    pub bytes_full: usize,
    /// Bytes the fast kernel reads per map (the same, inside the row spans only).
    pub bytes_fast: usize,
    /// Seconds for a plain read of `bytes_full`.
    pub read_full_s: f64,
    /// Seconds for a plain read of `bytes_fast`.
    pub read_fast_s: f64,
    /// Fast kernel time over the literal loop's (speedup of the fast kernel).
    pub fast_vs_literal: f64,
    /// Fast kernel time over the plain read of the bytes it touches (target <= 1.6).
    pub fast_vs_read: f64,
    /// Literal loop time over the plain read of the bytes it touches.
    pub literal_vs_read: f64,
    /// Worker threads of the parallel runs.
    pub threads: usize,
    /// Maps per second of each decomposition on all cores.
    pub parallel_maps_per_second: Vec<(String, f64)>,
    /// Speedup of each decomposition over its sequential kernel (fast for image- and
    /// pixel-level, map-based for map-level).
    pub parallel_speedup: Vec<(String, f64)>,
    /// Frames in the live pool, and its size in bytes.
    pub pool_frames: usize,
    /// Bytes of the live pool.
    pub pool_bytes: usize,
}

/// The decompositions of section 4.3-4.5.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decomposition {
    /// Cameras split over workers.
    ImageLevel,
    /// Image rows split over workers.
    PixelLevel,
    /// Map rows split over workers (map-based tables).
    MapLevel,
}

impl Decomposition {
    /// All three.
    pub const ALL: [Decomposition; 3] = [
        Decomposition::ImageLevel,
        Decomposition::PixelLevel,
        Decomposition::MapLevel,
    ];

    /// Name as printed.
    pub fn name(self) -> &'static str {
        match self {
            Decomposition::ImageLevel => "image-level",
            Decomposition::PixelLevel => "pixel-level",
            Decomposition::MapLevel => "map-level",
        }
    }
}

fn split(n: u32, parts: usize) -> Vec<std::ops::Range<u32>> {
    let parts = parts.max(1) as u32;
    (0..parts)
        .map(|i| (n * i / parts)..(n * (i + 1) / parts))
        .collect()
}

/// Image rows split into `n` ranges holding about the same number of pixels inside the row
/// spans of all cameras (the pixels the fast kernel reads): plain equal row ranges would give
/// one worker the rows that look at the walls and the other the floor.
pub fn balanced_rows(lut: &Lut<'_>, n: usize) -> Vec<std::ops::Range<u32>> {
    let h = lut.cameras().map(|c| c.height).max().unwrap_or(0) as usize;
    let mut weight = vec![0u64; h];
    for c in 0..lut.camera_count() {
        for (row, (s, e)) in lut.row_spans(c).enumerate() {
            weight[row] += (e - s) as u64;
        }
    }
    let total: u64 = weight.iter().sum();
    let n = n.max(1);
    let mut cuts = vec![0u32];
    let mut acc = 0u64;
    for (row, w) in weight.iter().enumerate() {
        acc += w;
        while cuts.len() < n && acc * n as u64 >= total * cuts.len() as u64 {
            cuts.push(row as u32 + 1);
        }
    }
    while cuts.len() < n {
        cuts.push(h as u32);
    }
    cuts.push(h as u32);
    cuts.windows(2).map(|w| w[0]..w[1].max(w[0])).collect()
}

/// The work of one worker in one map frame: its part of decomposition `d` into `map` (its own
/// map for image- and pixel-level, its rows of its own map for map-level).
fn part(
    frames: &FrameSet<'_>,
    d: Decomposition,
    k: usize,
    n: usize,
    map: &mut OccupancyMap<Vec<u8>>,
) -> Result<(), kernel::FrameError> {
    let lut = frames.lut();
    // Worker 0 writes the output map; the others only collect free evidence to merge.
    match (d, k) {
        (Decomposition::MapLevel, _) | (_, 0) => kernel::begin(lut, map)?,
        _ => kernel::begin_worker(lut, map)?,
    }
    match d {
        Decomposition::ImageLevel => {
            let r = &split(lut.camera_count() as u32, n)[k];
            kernel::image_level(frames, r.start as usize..r.end as usize, map)
        }
        Decomposition::PixelLevel => {
            kernel::pixel_level(frames, balanced_rows(lut, n)[k].clone(), map)
        }
        Decomposition::MapLevel => {
            let r = split(lut.rows(), n)[k].clone();
            let cols = lut.cols() as usize;
            let cells = &mut map.cells_mut()[r.start as usize * cols..r.end as usize * cols];
            kernel::map_level(frames, r, cells);
            Ok(())
        }
    }
}

/// Folds worker `k`'s map into the output: free wins (image- and pixel-level), or its rows are
/// copied (map-level, whose workers write disjoint rows).
fn fold(
    lut: &Lut<'_>,
    d: Decomposition,
    k: usize,
    n: usize,
    out: &mut OccupancyMap<Vec<u8>>,
    from: &OccupancyMap<Vec<u8>>,
) {
    match d {
        Decomposition::MapLevel => {
            let r = split(lut.rows(), n)[k].clone();
            let cols = lut.cols() as usize;
            let span = r.start as usize * cols..r.end as usize * cols;
            out.cells_mut()[span.clone()].copy_from_slice(&from.as_bytes()[span]);
        }
        _ => kernel::merge(out.cells_mut(), from.as_bytes()),
    }
}

/// A team of worker threads for the parallel decompositions, alive for the duration of
/// [`with_team`]. Between frames the workers spin instead of sleeping: waking a sleeping
/// thread costs tens of microseconds here, a sizeable share of a map frame that takes a few
/// hundred, and a capture board would pin its workers the same way.
pub struct Team<'s, 'f> {
    frames: &'s [FrameSet<'f>],
    threads: usize,
    generation: &'s std::sync::atomic::AtomicUsize,
    job: &'s std::sync::atomic::AtomicUsize,
    done: &'s std::sync::atomic::AtomicUsize,
    scratch: &'s [std::sync::Mutex<OccupancyMap<Vec<u8>>>],
}

const STOP: usize = usize::MAX;

fn encode_job(frame: usize, d: Decomposition) -> usize {
    frame * 4
        + match d {
            Decomposition::ImageLevel => 0,
            Decomposition::PixelLevel => 1,
            Decomposition::MapLevel => 2,
        }
}

fn decode_job(job: usize) -> (usize, Decomposition) {
    let d = match job % 4 {
        0 => Decomposition::ImageLevel,
        1 => Decomposition::PixelLevel,
        _ => Decomposition::MapLevel,
    };
    (job / 4, d)
}

/// Runs `body` with a [`Team`] of `threads` workers (the calling thread is worker 0) over
/// `frames`; the team stops when `body` returns.
pub fn with_team<'f, R>(
    threads: usize,
    frames: &[FrameSet<'f>],
    body: impl FnOnce(&Team<'_, 'f>) -> R,
) -> R {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let threads = threads.max(1);
    let lut = frames.first().map(|f| f.lut());
    let new_map = || {
        let (cols, rows, cells) = lut.map_or((1, 1, 1), |l| (l.cols(), l.rows(), l.cell_count()));
        std::sync::Mutex::new(
            OccupancyMap::new(cols, rows, vec![0u8; cells + 1])
                .unwrap_or_else(|_| unreachable!("size from the LUT")),
        )
    };
    let scratch: Vec<_> = (1..threads).map(|_| new_map()).collect();
    let (generation, job, done) = (
        AtomicUsize::new(0),
        AtomicUsize::new(0),
        AtomicUsize::new(0),
    );
    std::thread::scope(|s| {
        for k in 1..threads {
            let (generation, job, done, scratch) = (&generation, &job, &done, &scratch);
            s.spawn(move || {
                let mut seen = 0;
                loop {
                    let g = loop {
                        let g = generation.load(Ordering::Acquire);
                        if g != seen {
                            break g;
                        }
                        std::hint::spin_loop();
                    };
                    seen = g;
                    let j = job.load(Ordering::Acquire);
                    if j == STOP {
                        break;
                    }
                    let (f, d) = decode_job(j);
                    if let (Some(frames), Ok(mut m)) = (frames.get(f), scratch[k - 1].lock()) {
                        part(frames, d, k, threads, &mut m).ok();
                    }
                    done.fetch_add(1, Ordering::AcqRel);
                }
            });
        }
        let team = Team {
            frames,
            threads,
            generation: &generation,
            job: &job,
            done: &done,
            scratch: &scratch,
        };
        let r = body(&team);
        job.store(STOP, Ordering::Release);
        generation.fetch_add(1, Ordering::AcqRel);
        r
    })
}

impl Team<'_, '_> {
    /// Number of workers, the calling thread included.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Map frame `frame` (an index into the team's frames) with decomposition `d` into `map`;
    /// the result equals [`compute`]'s.
    pub fn compute(
        &self,
        frame: usize,
        d: Decomposition,
        map: &mut OccupancyMap<Vec<u8>>,
    ) -> Result<()> {
        use std::sync::atomic::Ordering;
        let frames = self.frames.get(frame).context("no such frame")?;
        let n = self.threads;
        self.done.store(0, Ordering::Release);
        self.job.store(encode_job(frame, d), Ordering::Release);
        self.generation.fetch_add(1, Ordering::AcqRel);
        let mine = part(frames, d, 0, n, map);
        while self.done.load(Ordering::Acquire) < n - 1 {
            std::hint::spin_loop();
        }
        mine?;
        for (k, m) in self.scratch.iter().enumerate() {
            let m = m.lock().map_err(|_| anyhow::anyhow!("a worker panicked"))?;
            fold(frames.lut(), d, k + 1, n, map, &m);
        }
        Ok(())
    }
}

/// Frame sets over borrowed images: one live image per camera of each set, one background
/// per camera, checked against `lut`.
fn frame_sets<'a>(
    lut: &'a Lut<'a>,
    sets: &'a [Vec<&'a [u8]>],
    bg: &'a [&'a [u8]],
) -> Result<Vec<FrameSet<'a>>, kernel::FrameError> {
    sets.iter().map(|l| FrameSet::new(lut, l, bg)).collect()
}

/// Borrowed views of frames: backgrounds, and live images per set.
fn views(fr: &Frames) -> (Vec<&[u8]>, Vec<Vec<&[u8]>>) {
    let bg = fr.background.iter().map(|b| b.as_slice()).collect();
    let sets = fr
        .live
        .iter()
        .map(|s| s.iter().map(|x| x.as_slice()).collect())
        .collect();
    (bg, sets)
}

/// Live frames of a configuration: rendered frames (or noise), repeated with fresh noise into
/// a pool when asked.
struct Frames {
    background: Vec<Vec<u8>>,
    live: Vec<Vec<Vec<u8>>>,
}

fn llc_bytes() -> usize {
    let read = |p: &str| std::fs::read_to_string(p).ok();
    for idx in (0..8).rev() {
        let base = format!("/sys/devices/system/cpu/cpu0/cache/index{idx}");
        if let (Some(size), Some(level)) = (
            read(&format!("{base}/size")),
            read(&format!("{base}/level")),
        ) {
            if level.trim() == "3" || level.trim() == "2" {
                let s = size.trim();
                let (num, mult) = match s.strip_suffix('K') {
                    Some(n) => (n, 1024),
                    None => match s.strip_suffix('M') {
                        Some(n) => (n, 1024 * 1024),
                        None => (s, 1),
                    },
                };
                if let Ok(n) = num.parse::<usize>() {
                    return n * mult;
                }
            }
        }
    }
    32 << 20
}

fn make_frames(cfg: &Config, site: &Site, scene: &Scene, distinct: u32) -> Frames {
    use rayon::prelude::*;
    let views = CameraView::for_site(site, scene);
    let background: Vec<Vec<u8>> = views.iter().map(|v| v.background()).collect();
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut live: Vec<Vec<Vec<u8>>> = if cfg.noise {
        (0..distinct)
            .map(|_| {
                background
                    .iter()
                    .map(|b| (0..b.len()).map(|_| next() as u8).collect())
                    .collect()
            })
            .collect()
    } else {
        (0..distinct)
            .map(|i| {
                views
                    .par_iter()
                    .map(|v| v.render(scene, i * 37).pixels)
                    .collect()
            })
            .collect()
    };
    if cfg.pool {
        let set: usize = background.iter().map(|b| b.len()).sum();
        let want = (llc_bytes() * 3 / 2).min(2 << 30);
        let n = want.div_ceil(set).max(live.len());
        let base = live.clone();
        while live.len() < n {
            let src = &base[live.len() % base.len()];
            let k = live.len() as u64;
            // A copy with its noise redrawn, so no two pool frames share cache lines by value.
            live.push(
                src.iter()
                    .map(|img| {
                        img.iter()
                            .enumerate()
                            .map(|(i, &p)| {
                                let h = (i as u64 ^ k.wrapping_mul(0x9e37_79b9))
                                    .wrapping_mul(0x2545_f491_4f6c_dd1d);
                                p.saturating_add(((h >> 60) & 1) as u8)
                            })
                            .collect()
                    })
                    .collect(),
            );
        }
    }
    Frames { background, live }
}

/// Measures one configuration.
pub fn run_config(
    cfg: &Config,
    budget: Duration,
    threads: usize,
    progress: &ProgressBar,
) -> Result<ConfigResult> {
    let dir = tempfile::tempdir()?;
    let (site, scene) = make_site(cfg, dir.path())?;
    progress.set_message(format!("({}) LUTs", cfg.name));
    let (enc, _) = lutgen::generate(&site, None, <dyn crate::Progress>::none())?;
    let lut = Lut::parse(&enc.bytes)?;
    progress.set_message(format!("({}) frames", cfg.name));
    let distinct = if cfg.cameras > 4 { 2 } else { 4 };
    let fr = make_frames(cfg, &site, &scene, distinct);
    let (bg, sets) = views(&fr);
    let frame_sets = frame_sets(&lut, &sets, &bg)?;
    let mut map = OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1])?;

    // Everything compared in a ratio is measured interleaved, round after round, so that a
    // change in the machine's load hits both sides alike.
    progress.set_message(format!("({}) variants and memory limit", cfg.name));
    let full: Vec<Vec<&[u8]>> = sets.iter().map(|l| touched(&lut, l, &bg, false)).collect();
    let fast: Vec<Vec<&[u8]>> = sets.iter().map(|l| touched(&lut, l, &bg, true)).collect();
    let bytes = |t: &Vec<&[u8]>| t.iter().map(|s| s.len()).sum::<usize>();
    let n_sets = frame_sets.len();
    let mut maps: Vec<OccupancyMap<Vec<u8>>> = Variant::ALL.iter().map(|_| map.clone()).collect();
    let mut jobs: Vec<Box<dyn FnMut() + '_>> = Vec::new();
    for (v, m) in Variant::ALL.into_iter().zip(maps.iter_mut()) {
        let frame_sets = &frame_sets;
        let mut i = 0usize;
        jobs.push(Box::new(move || {
            compute(&frame_sets[i % n_sets], v, m).ok();
            i += 1;
            black_box(&*m);
        }));
    }
    for slices in [&full, &fast] {
        let mut i = 0usize;
        jobs.push(Box::new(move || {
            black_box(read_bytes(&slices[i % slices.len()]));
            i += 1;
        }));
    }
    let t = time_interleaved(budget * 3, &mut jobs);
    drop(jobs);
    let mut secs = std::collections::HashMap::new();
    let mut mps = Vec::new();
    for (v, &ti) in Variant::ALL.iter().zip(&t) {
        secs.insert(*v, ti);
        mps.push((v.name().to_string(), 1.0 / ti));
    }
    let (read_full_s, read_fast_s) = (t[4], t[5]);

    let mut pmps = Vec::new();
    let mut speedup = Vec::new();
    for d in Decomposition::ALL {
        progress.set_message(format!("({}) {}", cfg.name, d.name()));
        let seq_variant = match d {
            Decomposition::MapLevel => Variant::MapBased,
            _ => Variant::Fast,
        };
        let (par_s, ratio) = speedup_of(budget, threads, &frame_sets, seq_variant, d, &mut map);
        pmps.push((d.name().to_string(), 1.0 / par_s));
        speedup.push((d.name().to_string(), ratio));
    }
    let fast_s = secs[&Variant::Fast];
    let literal_s = secs[&Variant::ImageSentinel];
    Ok(ConfigResult {
        config: cfg.clone(),
        lut_bytes: enc.bytes.len(),
        index_bytes: lut.cell_index_width().bytes(),
        maps_per_second: mps,
        bytes_full: bytes(&full[0]),
        bytes_fast: bytes(&fast[0]),
        read_full_s,
        read_fast_s,
        fast_vs_literal: literal_s / fast_s,
        fast_vs_read: fast_s / read_fast_s,
        literal_vs_read: literal_s / read_full_s,
        threads,
        parallel_maps_per_second: pmps,
        parallel_speedup: speedup,
        pool_frames: fr.live.len(),
        pool_bytes: fr.live.iter().flatten().map(|x| x.len()).sum(),
    })
}

impl ConfigResult {
    /// The figures as text.
    pub fn to_text(&self) -> String {
        let c = &self.config;
        let mut s = format!("({}) {}\n", c.name, c.title);
        s += &format!(
            "    LUT {:.1} MB, L_I entries {} bytes; live pool {} frame sets ({:.0} MB)\n",
            self.lut_bytes as f64 / 1e6,
            self.index_bytes,
            self.pool_frames,
            self.pool_bytes as f64 / 1e6
        );
        for (v, m) in &self.maps_per_second {
            s += &format!("    {v:<15} {m:>9.0} maps/s (one core)\n");
        }
        s += &format!(
            "    memory limit: plain read of {:.2} MB (every pixel) {:.0}/s, of {:.2} MB (inside spans, what fast reads) {:.0}/s\n",
            self.bytes_full as f64 / 1e6,
            1.0 / self.read_full_s,
            self.bytes_fast as f64 / 1e6,
            1.0 / self.read_fast_s
        );
        s += &format!(
            "    ratios: fast is {:.2}x the literal loop; fast takes {:.2}x the read of its bytes (target <= 1.6); literal takes {:.2}x the read of its bytes\n",
            self.fast_vs_literal, self.fast_vs_read, self.literal_vs_read
        );
        for ((d, m), (_, sp)) in self
            .parallel_maps_per_second
            .iter()
            .zip(&self.parallel_speedup)
        {
            s += &format!(
                "    {d:<15} {m:>9.0} maps/s on {} threads, speedup {sp:.2}x\n",
                self.threads
            );
        }
        if let Some((d, sp)) = self
            .parallel_speedup
            .iter()
            .zip(&self.parallel_maps_per_second)
            .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
            .map(|(s, _)| s)
        {
            s += &format!("    fastest decomposition: {d} (speedup {sp:.2}x)\n");
        }
        s
    }
}

/// Maps per second against the threshold (paper, figure 14) for configuration (a).
#[derive(Debug, Clone, serde::Serialize)]
pub struct TauSweep {
    /// Thresholds.
    pub tau: Vec<u8>,
    /// Per series name, maps per second at each threshold.
    pub series: Vec<(String, Vec<f64>)>,
}

/// Runs the sweep of figure 14 on configuration `cfg`.
pub fn tau_sweep(
    cfg: &Config,
    budget: Duration,
    threads: usize,
    progress: &ProgressBar,
) -> Result<TauSweep> {
    let dir = tempfile::tempdir()?;
    let (site, scene) = make_site(cfg, dir.path())?;
    let (enc, _) = lutgen::generate(&site, None, <dyn crate::Progress>::none())?;
    let lut = Lut::parse(&enc.bytes)?;
    let fr = make_frames(cfg, &site, &scene, 2);
    let (bg, sets) = views(&fr);
    let mut map = OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1])?;
    let taus: Vec<u8> = (1..=10).map(|i| i * 5).collect();
    let mut series: Vec<(String, Vec<f64>)> = Variant::ALL
        .iter()
        .map(|v| (v.name().to_string(), vec![]))
        .chain(
            Decomposition::ALL
                .iter()
                .map(|d| (format!("{} x{threads}", d.name()), vec![])),
        )
        .collect();
    for &tau in &taus {
        progress.set_message(format!("tau {tau}"));
        let thr = vec![tau; lut.camera_count()];
        let frame_sets: Vec<FrameSet<'_>> = sets
            .iter()
            .map(|l| FrameSet::new(&lut, l, &bg).and_then(|f| f.with_thresholds(&thr)))
            .collect::<Result<_, _>>()?;
        for (k, v) in Variant::ALL.into_iter().enumerate() {
            let mut i = 0;
            let t = time_per_call(budget, || {
                compute(&frame_sets[i % 2], v, &mut map).ok();
                i += 1;
            });
            series[k].1.push(1.0 / t);
        }
        for (k, d) in Decomposition::ALL.into_iter().enumerate() {
            let t = with_team(threads, &frame_sets, |team| {
                let mut i = 0;
                time_per_call(budget, || {
                    team.compute(i % 2, d, &mut map).ok();
                    i += 1;
                })
            });
            series[Variant::ALL.len() + k].1.push(1.0 / t);
        }
        progress.inc(1);
    }
    Ok(TauSweep { tau: taus, series })
}

/// Draws the sweep as a PNG (the paper's figure 14: frames per second against threshold).
pub fn plot_sweep(sweep: &TauSweep, path: &Path) -> Result<()> {
    use plotters::prelude::*;
    let font = [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/TTF/DejaVuSans.ttf",
    ]
    .iter()
    .find_map(|p| std::fs::read(p).ok());
    let labels = match font {
        Some(bytes) => {
            let leaked: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, leaked).is_ok()
        }
        None => false,
    };
    if !labels {
        eprintln!(
            "warning: no DejaVuSans.ttf found: {} is drawn without labels",
            path.display()
        );
    }
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let ymax = sweep
        .series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .fold(0.0, f64::max)
        * 1.1;
    let mut b = ChartBuilder::on(&root);
    b.margin(15);
    if labels {
        b.caption(
            "maps per second against threshold tau (config a)",
            ("sans-serif", 20),
        )
        .x_label_area_size(40)
        .y_label_area_size(70);
    }
    let mut chart = b.build_cartesian_2d(0f64..55f64, 0f64..ymax)?;
    if labels {
        chart
            .configure_mesh()
            .x_desc("threshold tau")
            .y_desc("maps per second")
            .draw()?;
    } else {
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .draw()?;
    }
    for (i, (name, ys)) in sweep.series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let pts: Vec<(f64, f64)> = sweep
            .tau
            .iter()
            .map(|&t| t as f64)
            .zip(ys.iter().copied())
            .collect();
        let s = chart.draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?;
        if labels {
            s.label(name.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        }
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
    }
    if labels {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// LUT generation for configuration `cfg` on one core: seconds.
pub fn lutgen_seconds(cfg: &Config) -> Result<f64> {
    let dir = tempfile::tempdir()?;
    let (site, _) = make_site(cfg, dir.path())?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        let r = pool.install(|| lutgen::generate(&site, None, <dyn crate::Progress>::none()));
        r?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// What `freespace bench` is asked to do.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Output folder for `bench.json` and `tau.png`.
    pub out: std::path::PathBuf,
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

fn cpu_model() -> String {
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

/// Runs the benchmark, prints every figure, writes `bench.json` and `tau.png`.
pub fn run(opts: &BenchOptions) -> Result<BenchReport> {
    if cfg!(debug_assertions) {
        eprintln!("warning: this is a debug build; run `cargo run --release -p freespace-host -- bench` for real figures");
    }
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
    println!(
        "cpu: {}; {} worker threads for the parallel runs",
        cpu_model(),
        opts.threads
    );
    let pb = ProgressBar::new_spinner();
    pb.enable_steady_tick(Duration::from_millis(120));
    let mut results = Vec::new();
    for cfg in chosen {
        let r = run_config(cfg, opts.budget, opts.threads, &pb)?;
        pb.suspend(|| print!("{}", r.to_text()));
        results.push(r);
    }
    pb.set_message("LUT generation");
    let lutgen_a = lutgen_seconds(&all[0])?;
    pb.suspend(|| {
        println!(
            "LUT generation for (a) on one core: {:.0} ms (target < 200 ms)",
            lutgen_a * 1e3
        )
    });
    let sweep = if opts.no_sweep {
        None
    } else {
        let s = tau_sweep(&all[0], opts.budget / 2, opts.threads, &pb)?;
        let png = opts.out.join("tau.png");
        plot_sweep(&s, &png)?;
        pb.suspend(|| {
            println!(
                "maps per second against tau (config a), plotted in {}:",
                png.display()
            );
            println!(
                "    {:<20} {}",
                "tau",
                s.tau.iter().map(|t| format!("{t:>7}")).collect::<String>()
            );
            for (name, ys) in &s.series {
                println!(
                    "    {name:<20} {}",
                    ys.iter().map(|y| format!("{y:>7.0}")).collect::<String>()
                );
            }
        });
        Some(s)
    };
    pb.finish_and_clear();
    let report = BenchReport {
        cpu: cpu_model(),
        configs: results,
        lutgen_a_one_core_s: lutgen_a,
        tau_sweep: sweep,
    };
    let json = opts.out.join("bench.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("{}: cannot write", json.display()))?;
    println!("wrote {}", json.display());
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn team_decompositions_equal_the_sequential_map() {
        let cfg = configs().into_iter().find(|c| c.name == "b").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let (site, scene) = make_site(&cfg, dir.path()).unwrap();
        let (enc, _) = lutgen::generate(&site, None, <dyn crate::Progress>::none()).unwrap();
        let lut = Lut::parse(&enc.bytes).unwrap();
        let fr = make_frames(&cfg, &site, &scene, 2);
        let (bg, sets) = views(&fr);
        let frame_sets = frame_sets(&lut, &sets, &bg).unwrap();
        let new_map =
            || OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1]).unwrap();
        for threads in [1, 2, 3] {
            let rows = balanced_rows(&lut, threads);
            assert_eq!(rows.len(), threads);
            assert_eq!(rows.first().unwrap().start, 0);
            assert_eq!(rows.last().unwrap().end, cfg.height);
            with_team(threads, &frame_sets, |team| {
                for (f, frames) in frame_sets.iter().enumerate() {
                    let mut want = new_map();
                    compute(frames, Variant::ImageSentinel, &mut want).unwrap();
                    assert!(want.count(freespace_core::map::Cell::Occupied) > 0);
                    for d in Decomposition::ALL {
                        let mut got = new_map();
                        team.compute(f, d, &mut got).unwrap();
                        assert!(got == want, "{} on {threads} threads, frame {f}", d.name());
                    }
                }
            });
        }
    }

    #[test]
    fn read_bytes_reads_everything() {
        let a = [1u8, 2, 3, 4, 5, 6, 7, 8, 9];
        let b = [0x10u8; 3];
        let want = u64::from_le_bytes([1, 2, 3, 4, 5, 6, 7, 8]) ^ 9 ^ 0x10;
        assert_eq!(read_bytes(&[&a, &b]), want);
    }
}
