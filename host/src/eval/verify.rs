//! People from the obstacle map, each verified in the cameras: candidates where the obstacle
//! cells are densest, kept only when the cameras' changed pixels need them.
//!
//! Where the rays of several cameras cross the silhouettes of different people, every plane
//! above the floor is occupied although no one stands there: a phantom. The obstacle map cannot
//! tell it from a person, since each camera's pixels are changed there. The images can: a
//! phantom's silhouette, drawn into each camera, covers pixels the silhouettes of the real
//! people already cover. So the candidates are explained greedily: the one whose silhouettes
//! cover the largest share of changed pixels that no accepted person covers yet is accepted and
//! its silhouettes marked, until no candidate covers at least [`Verify::min_share`] of new
//! changed pixels. It is the greedy form of the generative occupancy models of multi-camera
//! detection (a person is a box in each view; the views' changed pixels are what the boxes of
//! everyone present draw), with the obstacle map proposing where to look.
//!
//! A person's silhouette in a camera is the bounding box of an upright square prism
//! ([`Verify::radius_mm`] each side of the position, [`Verify::height_mm`] tall) projected by the
//! site's camera model. Changed pixels are counted in blocks of [`BLOCK`] x [`BLOCK`] pixels.

use freespace_core::camera::CameraModel;
use freespace_core::map::Grid;
use nalgebra::Point3;

use crate::setup::site::SiteCamera;

/// Pixels per side of a block of changed pixels.
pub const BLOCK: usize = 4;

/// The parameters of the verification; [`Verify::default`] is what `freespace eval` uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verify {
    /// Half-width of the square window the obstacle cells are counted in, mm (a person's
    /// radius at floor level).
    pub window_mm: f64,
    /// Fewest obstacle cells in a candidate's window.
    pub min_cells: u32,
    /// Candidates closer than this are one: the densest wins, mm.
    pub nms_mm: f64,
    /// A person's half-width, mm.
    pub radius_mm: f64,
    /// A person's height, mm.
    pub height_mm: f64,
    /// A candidate is accepted while its silhouettes cover at least this share of changed
    /// pixels not yet covered (the mean over the cameras that see it whole).
    pub min_share: f64,
    /// A camera counts for a candidate when at least this share of its silhouette box lies
    /// inside the image.
    pub min_inside: f64,
}

impl Default for Verify {
    fn default() -> Self {
        Verify {
            window_mm: 200.0,
            min_cells: 8,
            nms_mm: 500.0,
            radius_mm: 250.0,
            height_mm: 1750.0,
            min_share: 0.10,
            min_inside: 0.6,
        }
    }
}

/// Changed pixels of one camera per block: `counts[by * cols + bx]` of the `BLOCK * BLOCK`
/// pixels of block `(bx, by)` differ from the background by more than the camera's threshold.
#[derive(Debug, Clone, Default)]
pub struct ChangeBlocks {
    /// Blocks per row.
    pub cols: usize,
    /// Block rows.
    pub rows: usize,
    /// Changed pixels per block, `0..=BLOCK * BLOCK`.
    pub counts: Vec<u8>,
}

impl ChangeBlocks {
    /// Counts the changed pixels (`|live - bg| > tau`, eq. 4 negated) of a `width x height`
    /// camera per block; a partial block at the right or bottom edge counts its pixels only.
    pub fn count(&mut self, live: &[u8], bg: &[u8], width: usize, height: usize, tau: u8) {
        self.cols = width.div_ceil(BLOCK);
        self.rows = height.div_ceil(BLOCK);
        self.counts.clear();
        self.counts.resize(self.cols * self.rows, 0);
        if width == 0 {
            return;
        }
        let mut row_counts = vec![0u8; self.cols];
        for (y, (l, b)) in live.chunks(width).zip(bg.chunks(width)).enumerate() {
            if y % BLOCK == 0 {
                row_counts.fill(0);
            }
            for ((c, l), b) in row_counts
                .iter_mut()
                .zip(l.chunks(BLOCK))
                .zip(b.chunks(BLOCK))
            {
                *c += l
                    .iter()
                    .zip(b)
                    .filter(|(&l, &b)| l.abs_diff(b) > tau)
                    .count() as u8;
            }
            if y % BLOCK == BLOCK - 1 || y + 1 == height {
                let start = (y / BLOCK) * self.cols;
                if let Some(dst) = self.counts.get_mut(start..start + self.cols) {
                    dst.copy_from_slice(&row_counts);
                }
            }
        }
    }
}

/// A verified person: position in the site's frame (mm), the obstacle cells of its window, and
/// the share of new changed pixels it explained when accepted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Found {
    /// Position, mm.
    pub position: [f64; 2],
    /// Obstacle cells in its window.
    pub cells: u32,
    /// Share of not yet covered changed pixels its silhouettes covered.
    pub share: f64,
}

/// Buffers of [`Candidates::find`], kept from one instant to the next.
#[derive(Debug, Default)]
pub struct Candidates {
    across: Vec<u32>,
    density: Vec<u32>,
    run: Vec<u32>,
}

impl Candidates {
    /// Candidates of `raw` (1 per obstacle cell, `grid`'s cells row-major): cells whose window
    /// of half-width `v.window_mm` holds the most obstacle cells around them (a local maximum,
    /// at least `v.min_cells`), the densest first, none within `v.nms_mm` of a denser one; each
    /// at the centroid of its window's obstacle cells, with its count.
    pub fn find(&mut self, raw: &[u8], grid: &Grid, v: &Verify) -> Vec<([f64; 2], u32)> {
        let (cols, rows) = (grid.cols as usize, grid.rows as usize);
        if raw.len() < cols * rows || cols == 0 || rows == 0 {
            return Vec::new();
        }
        let half = (v.window_mm / grid.cell_size).round().max(0.0) as usize;
        let window = |x: usize, y: usize| {
            let (x0, y0) = (x.saturating_sub(half), y.saturating_sub(half));
            let (x1, y1) = ((x + half + 1).min(cols), (y + half + 1).min(rows));
            (x0, y0, x1, y1)
        };
        // The window counts, separably: a running sum along each row, then one down the columns.
        let across = &mut self.across;
        across.clear();
        across.resize(cols * rows, 0);
        for (src, dst) in raw.chunks_exact(cols).zip(across.chunks_exact_mut(cols)) {
            let mut run = 0u32;
            for x in 0..cols + half {
                if let Some(&v) = src.get(x) {
                    run += u32::from(v != 0);
                }
                if x > 2 * half {
                    run -= u32::from(src[x - 2 * half - 1] != 0);
                }
                if x >= half {
                    dst[x - half] = run;
                }
            }
        }
        let density = &mut self.density;
        density.clear();
        density.resize(cols * rows, 0);
        let run = &mut self.run;
        run.clear();
        run.resize(cols, 0);
        for y in 0..rows + half {
            if let Some(add) = across.get(y * cols..(y + 1) * cols) {
                for (r, &a) in run.iter_mut().zip(add) {
                    *r += a;
                }
            }
            if y > 2 * half {
                let out = y - 2 * half - 1;
                for (r, &a) in run.iter_mut().zip(&across[out * cols..(out + 1) * cols]) {
                    *r -= a;
                }
            }
            if y >= half {
                let row = y - half;
                density[row * cols..(row + 1) * cols].copy_from_slice(run);
            }
        }
        let mut peaks: Vec<(u32, usize)> = Vec::new();
        for (i, &d) in density.iter().enumerate() {
            if d < v.min_cells.max(1) {
                continue;
            }
            let (x, y) = (i % cols, i / cols);
            let is_max = (y.saturating_sub(1)..(y + 2).min(rows)).all(|yy| {
                (x.saturating_sub(1)..(x + 2).min(cols)).all(|xx| density[yy * cols + xx] <= d)
            });
            if is_max {
                peaks.push((d, i));
            }
        }
        // Densest first; equal counts in cell order, so the result does not depend on sorting.
        peaks.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        let r2 = (v.nms_mm / grid.cell_size).powi(2);
        let mut kept: Vec<(usize, usize, u32)> = Vec::new();
        for (d, i) in peaks {
            let (x, y) = (i % cols, i / cols);
            let far = kept.iter().all(|&(kx, ky, _)| {
                let (dx, dy) = (kx as f64 - x as f64, ky as f64 - y as f64);
                dx * dx + dy * dy > r2
            });
            if far {
                kept.push((x, y, d));
            }
        }
        kept.into_iter()
            .map(|(x, y, d)| {
                let (x0, y0, x1, y1) = window(x, y);
                let (mut sx, mut sy, mut n) = (0.0f64, 0.0f64, 0.0f64);
                for yy in y0..y1 {
                    for xx in x0..x1 {
                        if raw[yy * cols + xx] != 0 {
                            sx += xx as f64;
                            sy += yy as f64;
                            n += 1.0;
                        }
                    }
                }
                let (cx, cy) = (sx / n.max(1.0), sy / n.max(1.0));
                let pos = [
                    grid.origin_x + (cx + 0.5) * grid.cell_size,
                    grid.origin_y + (cy + 0.5) * grid.cell_size,
                ];
                (pos, d)
            })
            .collect()
    }
}

/// Blocks `x0..x1` by `y0..y1` of a camera's [`ChangeBlocks`], as `(x0, y0, x1, y1)`.
type BlockBox = (usize, usize, usize, usize);

/// The blocks `(x0, y0, x1, y1)` (end exclusive) of the silhouette of a person at `pos` in
/// camera `cam` whose change blocks are `blocks`, or `None` when part of the person is behind
/// the camera or less than `v.min_inside` of the box lies in the image.
fn silhouette(
    cam: &SiteCamera,
    blocks: &ChangeBlocks,
    pos: [f64; 2],
    v: &Verify,
) -> Option<BlockBox> {
    let r = v.radius_mm;
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for (dx, dy, z) in [
        (-r, -r, 0.0),
        (r, -r, 0.0),
        (-r, r, 0.0),
        (r, r, 0.0),
        (-r, -r, v.height_mm),
        (r, -r, v.height_mm),
        (-r, r, v.height_mm),
        (r, r, v.height_mm),
    ] {
        let p = cam
            .camera
            .project(Point3::new(pos[0] + dx, pos[1] + dy, z))?;
        x0 = x0.min(p.x);
        y0 = y0.min(p.y);
        x1 = x1.max(p.x);
        y1 = y1.max(p.y);
    }
    let full = (x1 - x0) * (y1 - y0);
    let (w, h) = (f64::from(cam.width), f64::from(cam.height));
    let (cx0, cy0, cx1, cy1) = (x0.max(0.0), y0.max(0.0), x1.min(w), y1.min(h));
    if cx1 <= cx0 || cy1 <= cy0 || (cx1 - cx0) * (cy1 - cy0) < v.min_inside * full {
        return None;
    }
    let b = BLOCK as f64;
    let bx0 = (cx0 / b).floor() as usize;
    let by0 = (cy0 / b).floor() as usize;
    let bx1 = ((cx1 / b).ceil() as usize).min(blocks.cols);
    let by1 = ((cy1 / b).ceil() as usize).min(blocks.rows);
    (bx1 > bx0 && by1 > by0).then_some((bx0, by0, bx1, by1))
}

/// The candidates that the cameras' changed pixels need, in the order they were accepted (see
/// the module's documentation): `cameras[k]` and `changes[k]` are camera `k` and its change
/// blocks of the instant.
pub fn explain(
    candidates: &[([f64; 2], u32)],
    cameras: &[SiteCamera],
    changes: &[ChangeBlocks],
    v: &Verify,
) -> Vec<Found> {
    // Each candidate's silhouette blocks per camera, computed once.
    let boxes: Vec<Vec<Option<BlockBox>>> = candidates
        .iter()
        .map(|(pos, _)| {
            cameras
                .iter()
                .zip(changes)
                .map(|(cam, blocks)| silhouette(cam, blocks, *pos, v))
                .collect()
        })
        .collect();
    let mut covered: Vec<Vec<bool>> = changes
        .iter()
        .map(|c| vec![false; c.counts.len()])
        .collect();
    let share = |i: usize, covered: &[Vec<bool>]| -> f64 {
        let (mut sum, mut n) = (0.0, 0usize);
        for ((b, blocks), cov) in boxes[i].iter().zip(changes).zip(covered) {
            let Some((x0, y0, x1, y1)) = *b else { continue };
            let mut new = 0u32;
            for y in y0..y1 {
                for x in x0..x1 {
                    let k = y * blocks.cols + x;
                    if !cov[k] {
                        new += u32::from(blocks.counts[k]);
                    }
                }
            }
            let pixels = ((x1 - x0) * (y1 - y0) * BLOCK * BLOCK) as f64;
            sum += f64::from(new) / pixels;
            n += 1;
        }
        if n == 0 {
            0.0
        } else {
            sum / n as f64
        }
    };
    // Lazy greedy: a candidate's share can only fall as more blocks are covered, so a
    // recomputed share that still beats every other (possibly stale, hence too high) share is
    // the true maximum.
    let mut stale: Vec<Option<f64>> = (0..candidates.len())
        .map(|i| Some(share(i, &covered)))
        .collect();
    let mut found = Vec::new();
    while let Some((i, _)) = stale
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.map(|s| (i, s)))
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
    {
        let now = share(i, &covered);
        let beaten = stale
            .iter()
            .enumerate()
            .any(|(j, s)| j != i && s.is_some_and(|s| s > now));
        if beaten {
            stale[i] = Some(now);
            continue;
        }
        if now < v.min_share {
            break;
        }
        stale[i] = None;
        found.push(Found {
            position: candidates[i].0,
            cells: candidates[i].1,
            share: now,
        });
        for ((b, blocks), cov) in boxes[i].iter().zip(changes).zip(covered.iter_mut()) {
            let Some((x0, y0, x1, y1)) = *b else { continue };
            for y in y0..y1 {
                cov[y * blocks.cols + x0..y * blocks.cols + x1].fill(true);
            }
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::site::Site;
    use proptest::prelude::*;

    /// The plain rule of [`Candidates::find`]: every cell's window count by brute force, local
    /// maxima of at least `min_cells`, densest first (cell order on ties), suppression by
    /// distance; each peak's count and cell.
    fn plain_peaks(
        raw: &[u8],
        cols: usize,
        rows: usize,
        half: usize,
        v: &Verify,
        cell: f64,
    ) -> Vec<(u32, usize)> {
        let count = |x: usize, y: usize| {
            let mut n = 0u32;
            for yy in y.saturating_sub(half)..(y + half + 1).min(rows) {
                for xx in x.saturating_sub(half)..(x + half + 1).min(cols) {
                    n += u32::from(raw[yy * cols + xx] != 0);
                }
            }
            n
        };
        let d: Vec<u32> = (0..cols * rows)
            .map(|i| count(i % cols, i / cols))
            .collect();
        let mut peaks: Vec<(u32, usize)> = (0..cols * rows)
            .filter(|&i| {
                let (x, y) = (i % cols, i / cols);
                d[i] >= v.min_cells.max(1)
                    && (y.saturating_sub(1)..(y + 2).min(rows)).all(|yy| {
                        (x.saturating_sub(1)..(x + 2).min(cols)).all(|xx| d[yy * cols + xx] <= d[i])
                    })
            })
            .map(|i| (d[i], i))
            .collect();
        peaks.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        let r2 = (v.nms_mm / cell).powi(2);
        let mut kept: Vec<(u32, usize)> = Vec::new();
        for (n, i) in peaks {
            let far = kept.iter().all(|&(_, k)| {
                let (dx, dy) = (
                    (k % cols) as f64 - (i % cols) as f64,
                    (k / cols) as f64 - (i / cols) as f64,
                );
                dx * dx + dy * dy > r2
            });
            if far {
                kept.push((n, i));
            }
        }
        kept
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// The separable window counts find the plain rule's candidates, with their counts.
        #[test]
        fn candidates_equal_the_plain_rule(
            cols in 1usize..40,
            rows in 1usize..30,
            cells in proptest::collection::vec(any::<u16>(), 0..120),
            half in 0usize..5,
        ) {
            let grid = Grid { origin_x: 0.0, origin_y: 0.0, cell_size: 25.0, cols: cols as u32, rows: rows as u32 };
            let mut raw = vec![0u8; cols * rows];
            for c in cells {
                raw[c as usize % (cols * rows)] = 1;
            }
            let v = Verify { window_mm: half as f64 * 25.0, min_cells: 3, nms_mm: 100.0, ..Verify::default() };
            let got: Vec<u32> = Candidates::default().find(&raw, &grid, &v).iter().map(|c| c.1).collect();
            let want: Vec<u32> = plain_peaks(&raw, cols, rows, half, &v, 25.0).iter().map(|p| p.0).collect();
            prop_assert_eq!(got, want);
        }
    }

    /// On the demo site: a person whose silhouettes are changed in every camera is accepted; a
    /// candidate 10 cm beside them (their silhouettes already explained) and one where nothing
    /// changed are not.
    #[test]
    fn explains_away_what_is_covered() {
        let site = Site::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../luts/demo/site.toml"
        )))
        .unwrap();
        let v = Verify::default();
        let person = [
            site.grid.origin_x + 0.5 * site.grid.cols as f64 * site.grid.cell_size,
            site.grid.origin_y + 0.5 * site.grid.rows as f64 * site.grid.cell_size,
        ];
        let mut changes: Vec<ChangeBlocks> = site
            .cameras
            .iter()
            .map(|c| ChangeBlocks {
                cols: (c.width as usize).div_ceil(BLOCK),
                rows: (c.height as usize).div_ceil(BLOCK),
                counts: vec![
                    0;
                    (c.width as usize).div_ceil(BLOCK)
                        * (c.height as usize).div_ceil(BLOCK)
                ],
            })
            .collect();
        let mut seen = 0;
        for (cam, blocks) in site.cameras.iter().zip(&mut changes) {
            if let Some((x0, y0, x1, y1)) = silhouette(cam, blocks, person, &v) {
                seen += 1;
                for y in y0..y1 {
                    blocks.counts[y * blocks.cols + x0..y * blocks.cols + x1].fill(16);
                }
            }
        }
        assert!(seen >= 2, "the demo's cameras see the room's centre");
        let beside = [person[0] + 100.0, person[1]];
        let empty = [site.grid.origin_x + 300.0, site.grid.origin_y + 300.0];
        let cands = [(beside, 10), (person, 9), (empty, 8)];
        let found = explain(&cands, &site.cameras, &changes, &v);
        assert_eq!(found.len(), 1, "{found:?}");
        assert!(found[0].position == person || found[0].position == beside);
        assert!(found[0].share > 0.5, "{found:?}");
    }
}
