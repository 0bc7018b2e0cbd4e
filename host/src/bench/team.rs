//! The parallel decompositions of the paper's sections 4.3-4.5 (cameras, image rows or map rows
//! split over workers), the team of spinning worker threads that runs them, and their speedup
//! over the sequential kernel.
//!
//! May use the core kernel only.

use anyhow::{Context, Result};
use freespace_core::kernel::{self, compute, FrameSet, Variant};
use freespace_core::map::OccupancyMap;
use freespace_luts::Lut;
use std::hint::black_box;
use std::time::{Duration, Instant};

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

/// `0..n` cut into `parts` ranges of about equal length.
fn split(n: u32, parts: usize) -> Vec<std::ops::Range<u32>> {
    let parts = parts.max(1) as u32;
    (0..parts)
        .map(|i| (n * i / parts)..(n * (i + 1) / parts))
        .collect()
}

/// What one extra mapping costs the fast kernel, in pixels inside the spans: its 8 bytes and
/// a store to a cell nowhere near the last (`freespace bench` on (a): about 1.5 ns an extra
/// against 0.6 ns a pixel).
const EXTRA_WEIGHT: u64 = 2;

/// The fast kernel's work per image row of camera `c`: the pixels inside the row's span and
/// [`EXTRA_WEIGHT`] for each extra mapping of a pixel in the row.
fn row_work(lut: &Lut<'_>, c: usize) -> Vec<u64> {
    let mut work: Vec<u64> = lut.row_spans(c).map(|(s, e)| (e - s) as u64).collect();
    let width = lut.camera(c).map_or(1, |cam| cam.width.max(1));
    for (p, _) in lut.extras(c).iter().flat_map(|x| x.iter()) {
        if let Some(w) = work.get_mut((p / width) as usize) {
            *w += EXTRA_WEIGHT;
        }
    }
    work
}

/// `weights` cut into `n` consecutive ranges of about equal sums: range `k` ends where the
/// running sum comes nearest to `k / n` of the total.
fn balanced(weights: &[u64], n: usize) -> Vec<std::ops::Range<u32>> {
    let total: u64 = weights.iter().sum();
    let n = n.max(1) as u64;
    let mut prefix = vec![0u64];
    for w in weights {
        prefix.push(prefix.last().copied().unwrap_or(0) + w);
    }
    let mut cuts = vec![0usize];
    for k in 1..n {
        let goal = total * k / n;
        let from = cuts.last().copied().unwrap_or(0);
        let best = (from..prefix.len())
            .min_by_key(|&i| prefix[i].abs_diff(goal))
            .unwrap_or(from);
        cuts.push(best);
    }
    cuts.push(weights.len());
    cuts.windows(2)
        .map(|w| w[0] as u32..w[1].max(w[0]) as u32)
        .collect()
}

/// Image rows split into `n` ranges holding about the same work of the fast kernel over all
/// cameras (the pixels inside the row spans, and the extra mappings, each counted as two
/// pixels: it reads 8 bytes and stores to a cell nowhere near the last): plain
/// equal row ranges would give one worker the rows that look at the walls and the other the
/// floor, and the far rows hold most extras.
pub fn balanced_rows(lut: &Lut<'_>, n: usize) -> Vec<std::ops::Range<u32>> {
    let h = lut.cameras().map(|c| c.height).max().unwrap_or(0) as usize;
    let mut weight = vec![0u64; h];
    for c in 0..lut.camera_count() {
        for (row, w) in row_work(lut, c).into_iter().enumerate() {
            weight[row] += w;
        }
    }
    balanced(&weight, n)
}

/// The cameras split into `n` consecutive ranges of about the same work of the fast kernel
/// (counted as for [`balanced_rows`]): cameras of one size can differ severalfold in it.
pub fn balanced_cameras(lut: &Lut<'_>, n: usize) -> Vec<std::ops::Range<u32>> {
    let work: Vec<u64> = (0..lut.camera_count())
        .map(|c| row_work(lut, c).iter().sum())
        .collect();
    balanced(&work, n)
}

/// How a team of `n` workers splits the work, computed once for the team's LUT: worker `k`
/// takes `cameras[k]` (image-level) or `rows[k]` (pixel-level).
struct Plan {
    cameras: Vec<std::ops::Range<u32>>,
    rows: Vec<std::ops::Range<u32>>,
}

impl Plan {
    fn new(lut: Option<Lut<'_>>, n: usize) -> Plan {
        match lut {
            Some(l) => Plan {
                cameras: balanced_cameras(&l, n),
                rows: balanced_rows(&l, n),
            },
            None => Plan {
                cameras: Vec::new(),
                rows: Vec::new(),
            },
        }
    }
}

/// The work of one worker in one map frame: its part of decomposition `d` into `map` (its own
/// map for image- and pixel-level, its rows of its own map for map-level).
fn part(
    frames: &FrameSet<'_>,
    plan: &Plan,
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
            let r = plan.cameras.get(k).cloned().unwrap_or(0..0);
            kernel::image_level(frames, r.start as usize..r.end as usize, map)
        }
        Decomposition::PixelLevel => {
            let r = plan.rows.get(k).cloned().unwrap_or(0..0);
            kernel::pixel_level(frames, r, map)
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
    plan: &'s Plan,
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
    // The team's frame sets share one LUT.
    let plan = Plan::new(lut.copied(), threads);
    let (generation, job, done) = (
        AtomicUsize::new(0),
        AtomicUsize::new(0),
        AtomicUsize::new(0),
    );
    std::thread::scope(|s| {
        for k in 1..threads {
            let (generation, job, done, scratch, plan) =
                (&generation, &job, &done, &scratch, &plan);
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
                        part(frames, plan, d, k, threads, &mut m).ok();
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
            plan: &plan,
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
        let mine = part(frames, self.plan, d, 0, n, map);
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

/// Seconds of [`kernel::merge`] of one worker's map of `cells` cells into another, the
/// worker's map written by another thread just before, as a team's is: the median of 201.
pub(super) fn merge_s(cells: usize) -> f64 {
    let mut into = vec![0u8; cells];
    let mut from = vec![0u8; cells];
    let mut secs: Vec<f64> = (0..201u8)
        .map(|i| {
            std::thread::scope(|s| {
                s.spawn(|| from.fill(i % 3));
            });
            into.fill(2);
            let t = Instant::now();
            kernel::merge(&mut into, &from);
            black_box(&into);
            t.elapsed().as_secs_f64()
        })
        .collect();
    secs.sort_by(f64::total_cmp);
    secs[secs.len() / 2]
}

/// Speedup of decomposition `d` on `threads` workers over the sequential `seq` variant:
/// rounds alternate a batch of the sequential kernel with a batch on a fresh team (whose idle
/// spinning would otherwise slow the sequential run). Returns the parallel seconds per map and
/// the median ratio of the rounds.
pub(super) fn speedup_of(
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::config::{configs, generate_lut, make_site};
    use crate::bench::frames::{frame_sets, make_frames, views};

    #[test]
    fn work_is_cut_where_the_running_sum_is_nearest_its_share() {
        let r = |v: &[(u32, u32)]| v.iter().map(|&(a, b)| a..b).collect::<Vec<_>>();
        assert_eq!(balanced(&[1, 1, 1, 1], 2), r(&[(0, 2), (2, 4)]));
        // One heavy camera first: it is a worker's alone.
        assert_eq!(balanced(&[5, 1, 1, 1, 1, 1], 2), r(&[(0, 1), (1, 6)]));
        assert_eq!(balanced(&[1, 1, 1, 1, 10], 2), r(&[(0, 4), (4, 5)]));
        // More workers than weights: some get nothing; the ranges still cover everything.
        let three = balanced(&[4, 4], 3);
        assert_eq!(three.len(), 3);
        assert_eq!((three[0].start, three[2].end), (0, 2));
        assert!(three.windows(2).all(|w| w[0].end == w[1].start));
        assert_eq!(balanced(&[], 2), r(&[(0, 0), (0, 0)]));
    }

    #[test]
    fn team_decompositions_equal_the_sequential_map() {
        let cfg = configs().into_iter().find(|c| c.name == "b").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let (site, scene) = make_site(&cfg, dir.path()).unwrap();
        let (enc, _) = generate_lut(&site).unwrap();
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
}
