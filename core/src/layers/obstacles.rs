//! Obstacles: connected components of occupied cells (8-connected), each summarised as a
//! record with its centroid, axis-aligned and oriented boxes, area and cell count (the
//! footprints of the temporary cuboids `M_temp` of the second paper, section 3.1).
//!
//! Labelling works on runs: each row's maximal runs of occupied cells are found (eight bytes at a
//! time over free space in a map, or by bit scanning in a cell mask,
//! [`ObstacleSet::extract_mask`]), runs touching a run of the row before are united (union-find
//! with path halving, the previous row's runs visited with a moving window, so the cost is linear
//! in the runs), and the moments of each component are summed from its runs in closed form. The
//! oriented box takes its axes from the second moments (principal axes) and its extent from the
//! corners of the runs projected on them. Capacities are in the type: `R` runs, `N` obstacles; what
//! does not fit is counted in [`ExtractReport`], never a panic.

use crate::map::{Cell, Grid, OccupancyMap};
use heapless::Vec;

/// One maximal run of occupied cells in a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    /// Map row.
    pub row: u32,
    /// First column.
    pub start: u32,
    /// One past the last column.
    pub end: u32,
    /// Index of the obstacle it belongs to after [`ObstacleSet::extract`] (`u16::MAX`: none,
    /// the component was too small or did not fit).
    pub obstacle: u16,
}

/// A box of any orientation: centre, half extents along its axes, angle of its first axis to
/// world x (radians).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct OrientedBox {
    /// Centre, world units.
    pub centre: [f32; 2],
    /// Half extents along the box's first and second axes, world units.
    pub half: [f32; 2],
    /// Angle of the first axis to world x, radians, in `(-pi/2, pi/2]`.
    pub angle: f32,
}

/// One obstacle: a connected component of occupied cells.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Obstacle {
    /// Number of cells.
    pub cells: u32,
    /// Area, world units squared.
    pub area: f32,
    /// Centroid of its cells, world units.
    pub centroid: [f32; 2],
    /// Axis-aligned box in world units: `[min_x, min_y, max_x, max_y]`.
    pub aabb: [f32; 4],
    /// Lowest `(col, row)` of its cells.
    pub min_cell: [u32; 2],
    /// Highest `(col, row)` of its cells.
    pub max_cell: [u32; 2],
    /// Oriented box from the principal axes.
    pub obb: OrientedBox,
    /// Height estimate, world units ([`super::height::estimate`]); `None` until estimated.
    pub height: Option<f32>,
}

/// What an extraction found and what did not fit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ExtractReport {
    /// Occupied cells considered (not excluded).
    pub occupied_cells: u32,
    /// Components found, of any size.
    pub components: u32,
    /// Components smaller than the minimum size, dropped.
    pub too_small: u32,
    /// Runs that did not fit the run capacity (their cells are ignored).
    pub runs_dropped: u32,
    /// Components that did not fit the obstacle capacity (the smallest are dropped).
    pub obstacles_dropped: u32,
}

impl ExtractReport {
    /// Whether any capacity overflowed.
    pub fn overflowed(&self) -> bool {
        self.runs_dropped > 0 || self.obstacles_dropped > 0
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    n: u64,
    sc: u64,
    sr: u64,
    scc: u64,
    srr: u64,
    scr: u64,
    min: [u32; 2],
    max: [u32; 2],
}

/// Sum of `0 + 1 + ... + (k - 1)` and of the squares, for `k >= 0`.
fn s1(k: u64) -> u64 {
    k * k.saturating_sub(1) / 2
}
fn s2(k: u64) -> u64 {
    if k == 0 {
        0
    } else {
        (k - 1) * k * (2 * k - 1) / 6
    }
}

/// Obstacles of one map, with room for `R` runs and `N` obstacles.
#[derive(Debug, Clone)]
pub struct ObstacleSet<const R: usize, const N: usize> {
    runs: Vec<Run, R>,
    parent: Vec<u16, R>,
    /// Per run: cells of its component (at its root), then the component's slot.
    aux: Vec<u32, R>,
    obstacles: Vec<Obstacle, N>,
    report: ExtractReport,
    /// Runs of the previous row still able to touch a later run of the current row.
    prev: core::ops::Range<usize>,
    /// First run of the current row, and the row.
    row_first: usize,
    row: u32,
}

impl<const R: usize, const N: usize> Default for ObstacleSet<R, N> {
    fn default() -> Self {
        Self::new()
    }
}

const NO_SLOT: u32 = u32::MAX;

impl<const R: usize, const N: usize> ObstacleSet<R, N> {
    /// An empty set (`const`, so it can live in a `static`). `R` must be below 65535.
    pub const fn new() -> Self {
        ObstacleSet {
            runs: Vec::new(),
            parent: Vec::new(),
            aux: Vec::new(),
            obstacles: Vec::new(),
            report: ExtractReport {
                occupied_cells: 0,
                components: 0,
                too_small: 0,
                runs_dropped: 0,
                obstacles_dropped: 0,
            },
            prev: 0..0,
            row_first: 0,
            row: 0,
        }
    }

    /// The obstacles of the last extraction, largest first.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Mutable access to the obstacles (to set heights).
    pub fn obstacles_mut(&mut self) -> &mut [Obstacle] {
        &mut self.obstacles
    }

    /// The report of the last extraction.
    pub fn report(&self) -> ExtractReport {
        self.report
    }

    /// The runs of the last extraction, in row order.
    pub fn runs(&self) -> &[Run] {
        &self.runs
    }

    /// The linear cell indices of obstacle `k` (empty past the last obstacle).
    pub fn cells_of(&self, k: usize, cols: u32) -> impl Iterator<Item = usize> + Clone + '_ {
        let k = k as u16;
        self.runs
            .iter()
            .filter(move |r| r.obstacle == k)
            .flat_map(move |r| {
                let base = r.row as usize * cols as usize;
                (base + r.start as usize)..(base + r.end as usize)
            })
    }

    /// Finds the obstacles of `map` on `grid`: components of occupied cells for which
    /// `exclude(cell)` is false, with at least `min_cells` cells. Obstacles are sorted by
    /// size, largest first. Smaller components never take a slot; when more than `N`
    /// components are large enough, those met last in row order are dropped (and counted in
    /// the report).
    pub fn extract<S: AsRef<[u8]> + AsMut<[u8]>>(
        &mut self,
        map: &OccupancyMap<S>,
        grid: &Grid,
        min_cells: u32,
        exclude: impl Fn(usize) -> bool,
    ) -> ExtractReport {
        self.begin();
        let cols = map.cols() as usize;
        let bytes = map.as_bytes();
        let occ = Cell::Occupied as u8;
        for (row, line) in bytes.chunks_exact(cols.max(1)).enumerate() {
            let base = row * cols;
            let mut c = 0;
            while c < cols {
                // Skip eight cells at a time when none is occupied (bit 0 marks occupied).
                if c % 8 == 0 {
                    if let Some(w) = line.get(c..c + 8) {
                        let v =
                            u64::from_le_bytes([w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]]);
                        if v & 0x0101_0101_0101_0101 == 0 {
                            c += 8;
                            continue;
                        }
                    }
                }
                if line.get(c) != Some(&occ) || exclude(base + c) {
                    c += 1;
                    continue;
                }
                let start = c;
                while c < cols && line.get(c) == Some(&occ) && !exclude(base + c) {
                    c += 1;
                }
                self.push_run(row as u32, start as u32, c as u32);
            }
        }
        self.finish(grid, min_cells)
    }

    /// Like [`ObstacleSet::extract`], from a bit mask of the cells to consider (occupied and
    /// not excluded): row after row, `cols.div_ceil(64)` words a row, cell `64 w + b` of a row
    /// in bit `b` of its word `w`; bits past `cols` are ignored, rows past the grid's or a
    /// short last row are not read. Runs are found by bit scanning, 64 cells a step.
    pub fn extract_mask(
        &mut self,
        mask: &[u64],
        cols: u32,
        grid: &Grid,
        min_cells: u32,
    ) -> ExtractReport {
        self.begin();
        let wpr = (cols as usize).div_ceil(64).max(1);
        for (row, words) in mask.chunks_exact(wpr).take(grid.rows as usize).enumerate() {
            let row = row as u32;
            let mut open: Option<u32> = None;
            for (w, &word) in words.iter().enumerate() {
                let base = 64 * w as u32;
                let valid = cols.saturating_sub(base).min(64);
                let mut m = if valid == 64 {
                    word
                } else {
                    word & ((1u64 << valid) - 1)
                };
                if let Some(start) = open {
                    let ones = (!m).trailing_zeros();
                    if ones == 64 {
                        continue;
                    }
                    self.push_run(row, start, base + ones);
                    open = None;
                    m &= !((1u64 << ones) - 1);
                }
                while m != 0 {
                    let s = m.trailing_zeros();
                    let ones = (!(m >> s)).trailing_zeros();
                    if s + ones >= 64 {
                        open = Some(base + s);
                        break;
                    }
                    self.push_run(row, base + s, base + s + ones);
                    m &= !(((1u64 << ones) - 1) << s);
                }
            }
            if let Some(start) = open {
                self.push_run(row, start, cols);
            }
        }
        self.finish(grid, min_cells)
    }

    fn begin(&mut self) {
        self.runs.clear();
        self.parent.clear();
        self.aux.clear();
        self.obstacles.clear();
        self.report = ExtractReport::default();
        self.prev = 0..0;
        self.row_first = 0;
        self.row = 0;
    }

    /// Adds one run; runs come in row order, left to right within a row.
    fn push_run(&mut self, row: u32, start: u32, end: u32) {
        self.report.occupied_cells += end - start;
        if row != self.row || self.runs.is_empty() {
            let len = self.runs.len();
            self.prev = if self.row_first < len && row == self.row + 1 {
                self.row_first..len
            } else {
                len..len
            };
            self.row_first = len;
            self.row = row;
        }
        let idx = self.runs.len();
        let run = Run {
            row,
            start,
            end,
            obstacle: u16::MAX,
        };
        if idx >= R.min(u16::MAX as usize) || self.runs.push(run).is_err() {
            self.report.runs_dropped += 1;
            return;
        }
        let _ = self.parent.push(idx as u16);
        let _ = self.aux.push(0);
        // Unite with the 8-connected runs of the previous row. A previous run ending before
        // this one starts cannot touch any later run of this row either.
        while let Some(q) = self.runs.get(self.prev.start) {
            if self.prev.start < self.prev.end && q.end < start {
                self.prev.start += 1;
            } else {
                break;
            }
        }
        for p in self.prev.clone() {
            let Some(&q) = self.runs.get(p) else { break };
            if q.start > end {
                break;
            }
            self.union(p as u16, idx as u16);
        }
    }

    /// Components to obstacles: sizes, slots for the large enough, moments, records.
    fn finish(&mut self, grid: &Grid, min_cells: u32) -> ExtractReport {
        let mut rep = self.report;
        let n = self.runs.len();
        // Every run straight to its root: a parent comes before its run, so in index order
        // the parent already points at the root. Then sizes at the roots (a root is the
        // first run of its component in row order).
        let parent = self.parent.as_mut_slice();
        let aux = self.aux.as_mut_slice();
        for (i, r) in self.runs.iter().enumerate() {
            let p = parent.get(i).copied().unwrap_or(0) as usize;
            let root = parent.get(p).copied().unwrap_or(0);
            if let Some(x) = parent.get_mut(i) {
                *x = root;
            }
            if let Some(a) = aux.get_mut(root as usize) {
                *a += r.end - r.start;
            }
        }
        // Slots, in row order of the components' first runs; every run takes its root's.
        let mut comps: Vec<Moments, N> = Vec::new();
        for i in 0..n {
            let root = self.parent.get(i).copied().unwrap_or(0) as usize;
            let slot = if root == i {
                rep.components += 1;
                let size = self.aux.get(i).copied().unwrap_or(0);
                if size < min_cells {
                    rep.too_small += 1;
                    NO_SLOT
                } else if comps.push(Moments::default()).is_ok() {
                    (comps.len() - 1) as u32
                } else {
                    rep.obstacles_dropped += 1;
                    NO_SLOT
                }
            } else {
                self.aux.get(root).copied().unwrap_or(NO_SLOT)
            };
            if let Some(a) = self.aux.get_mut(i) {
                *a = slot;
            }
            if let (Some(m), Some(r)) = (comps.get_mut(slot as usize), self.runs.get(i)) {
                add_run(m, r);
            }
        }
        // Largest first (stable insertion sort of slot numbers, N is small).
        let mut order: Vec<u16, N> = Vec::new();
        for s in 0..comps.len() {
            let _ = order.push(s as u16);
        }
        let cells = |s: u16| comps.get(s as usize).map_or(0, |m| m.n);
        let os = order.as_mut_slice();
        for i in 1..os.len() {
            let mut j = i;
            while j > 0 && cells(os[j - 1]) < cells(os[j]) {
                os.swap(j - 1, j);
                j -= 1;
            }
        }
        let mut rank = [u16::MAX; N];
        for (k, &s) in order.iter().enumerate() {
            if let Some(r) = rank.get_mut(s as usize) {
                *r = k as u16;
            }
            if let Some(m) = comps.get(s as usize) {
                let _ = self.obstacles.push(obstacle_of(m, grid));
            }
        }
        self.label_and_orient(&rank, grid);
        self.report = rep;
        rep
    }

    fn find(&mut self, mut i: u16) -> u16 {
        let p = self.parent.as_mut_slice();
        while let Some(&pi) = p.get(i as usize) {
            if pi == i {
                break;
            }
            let gp = p.get(pi as usize).copied().unwrap_or(pi);
            if let Some(x) = p.get_mut(i as usize) {
                *x = gp;
            }
            i = gp;
        }
        i
    }

    fn union(&mut self, a: u16, b: u16) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            if let Some(x) = self.parent.get_mut(hi as usize) {
                *x = lo;
            }
        }
    }

    /// Gives every run its obstacle (`rank` of its slot) and projects the cell corners of
    /// the labelled runs on their obstacle's principal axes: one pass over the runs.
    fn label_and_orient(&mut self, rank: &[u16; N], grid: &Grid) {
        // Per obstacle: extents on its axes so far, and the axes' sine and cosine.
        let mut ext: Vec<([f32; 4], f32, f32), N> = Vec::new();
        for o in self.obstacles.iter() {
            let (s, c) = libm::sincosf(o.obb.angle);
            let _ = ext.push((
                [
                    f32::INFINITY,
                    f32::INFINITY,
                    f32::NEG_INFINITY,
                    f32::NEG_INFINITY,
                ],
                s,
                c,
            ));
        }
        let cs = grid.cell_size as f32;
        for (r, &slot) in self.runs.iter_mut().zip(self.aux.iter()) {
            r.obstacle = rank.get(slot as usize).copied().unwrap_or(u16::MAX);
            let (Some(o), Some((e, s, c))) = (
                self.obstacles.get(r.obstacle as usize),
                ext.get_mut(r.obstacle as usize),
            ) else {
                continue;
            };
            let (s, c) = (*s, *c);
            let x0 = grid.origin_x as f32 + r.start as f32 * cs - o.centroid[0];
            let x1 = grid.origin_x as f32 + r.end as f32 * cs - o.centroid[0];
            let y0 = grid.origin_y as f32 + r.row as f32 * cs - o.centroid[1];
            let y1 = y0 + cs;
            for (x, y) in [(x0, y0), (x1, y0), (x0, y1), (x1, y1)] {
                let u = x * c + y * s;
                let v = -x * s + y * c;
                *e = [e[0].min(u), e[1].min(v), e[2].max(u), e[3].max(v)];
            }
        }
        for (o, (e, _, _)) in self.obstacles.iter_mut().zip(ext.iter()) {
            if !e[0].is_finite() {
                continue;
            }
            let (s, c) = libm::sincosf(o.obb.angle);
            let (mu, mv) = ((e[0] + e[2]) / 2.0, (e[1] + e[3]) / 2.0);
            o.obb.centre = [
                o.centroid[0] + mu * c - mv * s,
                o.centroid[1] + mu * s + mv * c,
            ];
            o.obb.half = [(e[2] - e[0]) / 2.0, (e[3] - e[1]) / 2.0];
        }
    }
}

fn add_run(m: &mut Moments, r: &Run) {
    let (a, b) = (r.start as u64, r.end as u64);
    let n = b - a;
    let row = r.row as u64;
    if m.n == 0 {
        m.min = [r.start, r.row];
        m.max = [r.end - 1, r.row];
    } else {
        m.min = [m.min[0].min(r.start), m.min[1].min(r.row)];
        m.max = [m.max[0].max(r.end - 1), m.max[1].max(r.row)];
    }
    let sc = s1(b) - s1(a);
    m.n += n;
    m.sc += sc;
    m.sr += n * row;
    m.scc += s2(b) - s2(a);
    m.srr += n * row * row;
    m.scr += sc * row;
}

fn obstacle_of(m: &Moments, grid: &Grid) -> Obstacle {
    let n = m.n.max(1) as f64;
    let (mc, mr) = (m.sc as f64 / n, m.sr as f64 / n);
    // Central moments in cells, plus the spread of a unit cell (1/12) on each axis.
    let mu20 = m.scc as f64 / n - mc * mc + 1.0 / 12.0;
    let mu02 = m.srr as f64 / n - mr * mr + 1.0 / 12.0;
    let mu11 = m.scr as f64 / n - mc * mr;
    let angle = 0.5 * libm::atan2(2.0 * mu11, mu20 - mu02);
    let cs = grid.cell_size;
    let (cx, cy) = (
        grid.origin_x + (mc + 0.5) * cs,
        grid.origin_y + (mr + 0.5) * cs,
    );
    Obstacle {
        cells: m.n as u32,
        area: (m.n as f64 * cs * cs) as f32,
        centroid: [cx as f32, cy as f32],
        aabb: [
            (grid.origin_x + m.min[0] as f64 * cs) as f32,
            (grid.origin_y + m.min[1] as f64 * cs) as f32,
            (grid.origin_x + (m.max[0] + 1) as f64 * cs) as f32,
            (grid.origin_y + (m.max[1] + 1) as f64 * cs) as f32,
        ],
        min_cell: m.min,
        max_cell: m.max,
        obb: OrientedBox {
            centre: [cx as f32, cy as f32],
            half: [0.0, 0.0],
            angle: angle as f32,
        },
        height: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::vec::Vec as StdVec;

    fn grid(cols: u32, rows: u32) -> Grid {
        Grid {
            origin_x: 1000.0,
            origin_y: -500.0,
            cell_size: 50.0,
            cols,
            rows,
        }
    }

    fn map_from(rows: &[&str]) -> OccupancyMap<StdVec<u8>> {
        // Text rows, row 0 first: '#' occupied, '.' free, '?' unknown.
        let cols = rows[0].len() as u32;
        let mut v: StdVec<u8> = rows
            .iter()
            .flat_map(|r| {
                r.bytes().map(|b| match b {
                    b'#' => 1,
                    b'?' => 2,
                    _ => 0,
                })
            })
            .collect();
        v.push(2);
        OccupancyMap::from_storage(cols, rows.len() as u32, v).unwrap()
    }

    #[test]
    fn components_and_records() {
        let m = map_from(&[
            "##........#",
            "##.......#.",
            "......?..#.",
            ".###.....#.",
            ".#.#.......",
            ".###......#",
        ]);
        let g = grid(11, 6);
        let mut set = ObstacleSet::<64, 8>::new();
        let r = set.extract(&m, &g, 2, |_| false);
        assert_eq!(r.components, 4);
        assert_eq!(r.too_small, 1, "the single cell in the corner");
        assert!(!r.overflowed());
        let obs = set.obstacles();
        assert_eq!(obs.len(), 3);
        // The ring (8 cells) first, its centroid at the hole's centre (col 2, row 4).
        assert_eq!(obs[0].cells, 8);
        assert_eq!(obs[0].centroid, [1000.0 + 2.5 * 50.0, -500.0 + 4.5 * 50.0]);
        assert_eq!(obs[0].aabb, [1050.0, -350.0, 1200.0, -200.0]);
        // The diagonal line (4 cells, 8-connected) and the 2x2 square.
        assert_eq!(obs[1].cells, 4);
        assert_eq!(obs[2].cells, 4);
        let square = obs.iter().find(|o| o.min_cell == [0, 0]).unwrap();
        assert_eq!(square.area, 4.0 * 2500.0);
        assert!(
            (square.obb.half[0] - 50.0).abs() < 1e-3 && (square.obb.half[1] - 50.0).abs() < 1e-3
        );
        // Cells of each obstacle come back.
        let line = obs.iter().position(|o| o.min_cell == [9, 0]).unwrap();
        let mut cells: StdVec<usize> = set.cells_of(line, 11).collect();
        cells.sort();
        assert_eq!(cells, [10, 20, 31, 42]);
    }

    #[test]
    fn oriented_box_of_a_diagonal_bar() {
        // A bar along the diagonal, 2 cells thick.
        let rows: StdVec<std::string::String> = (0..12)
            .map(|r| {
                (0..12)
                    .map(|c| if c == r || c == r + 1 { '#' } else { '.' })
                    .collect()
            })
            .collect();
        let refs: StdVec<&str> = rows.iter().map(|s| s.as_str()).collect();
        let m = map_from(&refs);
        let mut set = ObstacleSet::<64, 4>::new();
        set.extract(&m, &grid(12, 12), 1, |_| false);
        let o = set.obstacles()[0];
        assert!(
            (o.obb.angle - core::f32::consts::FRAC_PI_4).abs() < 0.05,
            "{}",
            o.obb.angle
        );
        // Long axis about 12 * sqrt(2) cells, short about 1.5.
        assert!(
            o.obb.half[0] > 5.5 * 50.0 * 1.41 && o.obb.half[1] < 1.6 * 50.0,
            "{:?}",
            o.obb
        );
    }

    #[test]
    fn exclusion_and_overflow_reported() {
        let m = map_from(&["#.#.#.#.#", "#.#.#.#.#"]);
        let mut set = ObstacleSet::<64, 2>::new();
        let r = set.extract(&m, &grid(9, 2), 1, |i| i == 0 || i == 9);
        assert_eq!(r.components, 4);
        assert_eq!(r.obstacles_dropped, 2);
        assert_eq!(set.obstacles().len(), 2);
        let mut small = ObstacleSet::<3, 8>::new();
        let r = small.extract(&m, &grid(9, 2), 1, |_| false);
        assert_eq!(r.runs_dropped, 7);
        assert!(r.overflowed());
    }

    /// The mask of `map`'s occupied cells for which `exclude` is false.
    fn mask_of(m: &OccupancyMap<StdVec<u8>>, exclude: impl Fn(usize) -> bool) -> StdVec<u64> {
        let (cols, rows) = (m.cols() as usize, m.rows() as usize);
        let wpr = cols.div_ceil(64);
        let mut mask = std::vec![0u64; wpr * rows];
        for (i, &b) in m.as_bytes().iter().enumerate() {
            if b == 1 && !exclude(i) {
                let (r, c) = (i / cols, i % cols);
                mask[r * wpr + c / 64] |= 1 << (c % 64);
            }
        }
        mask
    }

    #[test]
    fn mask_extraction_equals_map_extraction() {
        // Random maps of widths around the 64-cell word, runs across word boundaries, rows
        // full of occupied cells; bits past the row's end are set and must be ignored.
        let mut rnd = crate::layers::xorshift(0x2545_f491_4f6c_dd1d);
        for (cols, rows) in [(1u32, 5u32), (63, 7), (64, 9), (65, 4), (130, 11), (200, 3)] {
            for density in [2u64, 5, 8, 10] {
                let n = (cols * rows) as usize;
                let mut v: StdVec<u8> = (0..n)
                    .map(|_| {
                        if rnd() % 10 < density {
                            1
                        } else {
                            (rnd() % 2 * 2) as u8
                        }
                    })
                    .collect();
                v.push(2);
                let m = OccupancyMap::from_storage(cols, rows, v).unwrap();
                let exclude = |i: usize| i % 13 == 5;
                let mut mask = mask_of(&m, exclude);
                let wpr = (cols as usize).div_ceil(64);
                for r in 0..rows as usize {
                    if cols % 64 != 0 {
                        mask[r * wpr + wpr - 1] |= !0u64 << (cols % 64);
                    }
                }
                let g = grid(cols, rows);
                let mut a = ObstacleSet::<4096, 16>::new();
                let mut b = ObstacleSet::<4096, 16>::new();
                let ra = a.extract(&m, &g, 3, exclude);
                let rb = b.extract_mask(&mask, cols, &g, 3);
                assert_eq!(ra, rb, "{cols}x{rows} density {density}");
                assert_eq!(a.runs(), b.runs());
                assert_eq!(a.obstacles(), b.obstacles());
                // Every run's cells are occupied and not excluded; labels are consistent.
                for r in a.runs() {
                    for c in r.start..r.end {
                        let i = (r.row * cols + c) as usize;
                        assert!(m.as_bytes()[i] == 1 && !exclude(i));
                    }
                }
                let total: u32 = a.obstacles().iter().map(|o| o.cells).sum();
                let labelled: u32 = a
                    .runs()
                    .iter()
                    .filter(|r| r.obstacle != u16::MAX)
                    .map(|r| r.end - r.start)
                    .sum();
                assert_eq!(total, labelled);
                assert!(a.obstacles().windows(2).all(|w| w[0].cells >= w[1].cells));
            }
        }
    }

    #[test]
    fn small_components_take_no_slot() {
        // Many single cells before one large component: the large one is kept.
        let mut rows: StdVec<std::string::String> = (0..4)
            .map(|r| {
                if r % 2 == 0 {
                    "#.".repeat(20)
                } else {
                    ".".repeat(40)
                }
            })
            .collect();
        rows.push(".".repeat(40));
        rows.push("#".repeat(10) + &".".repeat(30));
        let refs: StdVec<&str> = rows.iter().map(|s| s.as_str()).collect();
        let m = map_from(&refs);
        let mut set = ObstacleSet::<256, 2>::new();
        let r = set.extract(&m, &grid(40, 6), 5, |_| false);
        assert_eq!(set.obstacles().len(), 1);
        assert_eq!(set.obstacles()[0].cells, 10);
        assert_eq!(r.too_small, 40);
        assert_eq!(r.components, 41);
        assert_eq!(r.obstacles_dropped, 0);
    }
}
