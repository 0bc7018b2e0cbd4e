//! The soak run: the streaming kernel and the long-term layers (blocks, the combined filter
//! and static layer, obstacles, tracking) on a replay of rendered demo frames for many
//! frames, with everything allocated before the loop, so that the loop's allocations (none),
//! the peak memory and the per-frame time's median and maximum can be read off.
//!
//! Not a timed test: the figures are printed, never compared with a bound. The caller counts
//! allocations (a counting global allocator in the binary) and hands in how to read the count.
//!
//! May use [`crate::setup`] (the site, its LUT) and [`crate::sim`] (the rendered frames).

use crate::progress::Progress;
use crate::setup::lutgen;
use crate::setup::site::Site;
use crate::sim::render::CameraView;
use crate::sim::scene::Scene;
use anyhow::{Context, Result};
use freespace_core::layers::active::ActiveUpdate;
use freespace_core::layers::blocks::{BlockRule, Blocks};
use freespace_core::layers::filter::{FilterParams, TemporalFilter};
use freespace_core::layers::obstacles::ObstacleSet;
use freespace_core::layers::statics::StaticLayer;
use freespace_core::layers::tracking::{TrackParams, Tracker};
use freespace_core::map::{Cell, Grid, OccupancyMap};
use freespace_core::stream::StreamKernel;
use std::time::Instant;

/// Cameras the soak's kernel holds at most.
pub const MAX_CAMERAS: usize = 16;

/// Layer cells of the soak, mm (the long-term map's).
pub const LAYER_CELL_MM: f64 = 50.0;

/// What a soak run does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SoakOptions {
    /// Map frames to run.
    pub frames: u64,
    /// Distinct rendered frames, replayed in turn.
    pub distinct: u32,
}

/// What a soak run measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SoakReport {
    /// Map frames run.
    pub frames: u64,
    /// Allocations during the loop (counted by the caller's allocator).
    pub allocations: u64,
    /// Peak resident memory of the process, KiB (`VmHWM` of `/proc/self/status`).
    pub peak_kib: Option<u64>,
    /// Median time of one frame (kernel and layers), µs.
    pub median_us: f64,
    /// Longest time of one frame, µs.
    pub max_us: f64,
    /// Occupied cells summed over all frames (so the work cannot be optimised away).
    pub occupied: u64,
    /// Tracks alive at the end.
    pub tracks: usize,
}

/// `VmHWM` of `/proc/self/status` in KiB, where the system tells it.
pub fn peak_memory_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Runs the soak on `site` (see the module documentation); `allocations` reads the caller's
/// allocation count, before and after the loop. The loop itself reports no progress, since a
/// progress display would allocate.
pub fn run(site: &Site, opts: SoakOptions, allocations: &dyn Fn() -> u64) -> Result<SoakReport> {
    let bytes = lutgen::generate(site, None, <dyn Progress>::none())
        .context("the soak's LUT")?
        .0
        .bytes;
    let lut = freespace_luts::Lut::parse(&bytes).context("the soak's LUT")?;
    let scene = Scene::demo();
    let views = CameraView::for_site(site, &scene);
    let backgrounds: Vec<Vec<u8>> = views.iter().map(|v| v.background()).collect();
    let frames: Vec<Vec<Vec<u8>>> = (0..opts.distinct.max(1))
        .map(|f| views.iter().map(|v| v.render(&scene, f).pixels).collect())
        .collect();
    let bg: Vec<&[u8]> = backgrounds.iter().map(|b| b.as_slice()).collect();
    let cells = lut.cell_count();
    let mut kernel: StreamKernel<'_, Vec<u8>, MAX_CAMERAS> =
        StreamKernel::new(&lut, &bg, vec![0; cells + 1], vec![0; cells + 1])
            .context("the soak's kernel")?;
    let (cols, rows) = (site.grid.cols, site.grid.rows);
    let blocks = Blocks::new(
        BlockRule::for_cell_size(site.grid.cell_size, LAYER_CELL_MM),
        cols,
        rows,
    )
    .map_err(|e| anyhow::anyhow!("the soak's blocks: {e:?}"))?;
    let (lc, lr) = blocks.shape();
    let n = lc as usize * lr as usize;
    let mut layer = OccupancyMap::new(lc, lr, vec![0u8; n + 1])?;
    let mut active = layer.clone();
    let mut filter = TemporalFilter::new(n, FilterParams::default(), vec![0i8; n])
        .map_err(|e| anyhow::anyhow!("the soak's filter: {e}"))?;
    let mut statics = StaticLayer::new(lc, lr, 50, 25, vec![0u16; n])?;
    let words = ActiveUpdate::<Vec<u64>>::storage_len(lc, lr);
    let mut update = ActiveUpdate::new(lc, lr, vec![0u64; words])
        .map_err(|e| anyhow::anyhow!("the soak's layer update: {e:?}"))?;
    let grid = Grid {
        cell_size: site.grid.cell_size * (site.grid.cols as f64 / lc as f64),
        cols: lc,
        rows: lr,
        ..site.grid
    };
    let mut obstacles: Box<ObstacleSet<8192, 128>> = Box::new(ObstacleSet::new());
    let mut tracker: Tracker<64> = Tracker::new(TrackParams::for_cell_size(grid.cell_size as f32));
    let mut times = Vec::with_capacity(usize::try_from(opts.frames).unwrap_or(usize::MAX));
    let widths: Vec<usize> = site.cameras.iter().map(|c| c.width as usize).collect();
    let mut occupied = 0u64;

    let before = allocations();
    for f in 0..opts.frames {
        let t = Instant::now();
        let group = &frames[(f % frames.len() as u64) as usize];
        kernel.begin_frame();
        for (c, (px, &w)) in group.iter().zip(&widths).enumerate() {
            for (row, line) in px.chunks_exact(w.max(1)).enumerate() {
                let _ = kernel.push_line(c, row, line);
            }
        }
        kernel.finish_frame();
        blocks.reduce(kernel.map(), &mut layer)?;
        update
            .update(&layer, &mut filter, &mut statics, &mut active, true)
            .map_err(|e| anyhow::anyhow!("the soak's layer update: {e:?}"))?;
        obstacles.extract_mask(update.obstacle_mask(), lc, &grid, 1);
        tracker.update(obstacles.obstacles());
        occupied += kernel.map().count(Cell::Occupied) as u64;
        if times.len() < times.capacity() {
            times.push(t.elapsed().as_nanos().min(u32::MAX as u128) as u32);
        }
    }
    let allocations = allocations() - before;
    times.sort_unstable();
    let us = |ns: u32| ns as f64 / 1000.0;
    Ok(SoakReport {
        frames: opts.frames,
        allocations,
        peak_kib: peak_memory_kib(),
        median_us: times.get(times.len() / 2).map_or(0.0, |&t| us(t)),
        max_us: times.last().map_or(0.0, |&t| us(t)),
        occupied,
        tracks: tracker.tracks().len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_soak_of_the_demo_site_runs_the_layers() {
        let site = Site::load(&crate::sim::demo::default_site()).unwrap();
        let r = run(
            &site,
            SoakOptions {
                frames: 30,
                distinct: 3,
            },
            &|| 0,
        )
        .unwrap();
        assert_eq!(r.frames, 30);
        assert!(r.occupied > 0);
        assert!(r.max_us >= r.median_us && r.median_us > 0.0);
        assert!(peak_memory_kib().is_some_and(|k| k > 0));
    }
}
