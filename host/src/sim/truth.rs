//! Ground truth of a frame: how much of every map cell lies under the obstacles' footprints,
//! computed exactly from the scene's boxes ([`super::scene`]), for scoring maps
//! ([`super::score`]).
//!
//! May use [`super::scene`] and the core crate.

use super::scene::Scene;
use freespace_core::map::Grid;

/// How much of a map cell lies under obstacle footprints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Coverage {
    /// No part of the cell (of positive area) is under a footprint.
    Empty,
    /// Some but not all of the cell is under footprints.
    Partial,
    /// All of the cell is under footprints (possibly of several obstacles together).
    Full,
}

/// The true occupancy of the floor grid at one frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GroundTruth {
    /// Number of columns of the grid.
    pub cols: u32,
    /// Number of rows of the grid.
    pub rows: u32,
    /// Per cell, row-major (`row * cols + col`): the share under obstacle footprints.
    pub coverage: Vec<Coverage>,
}

impl GroundTruth {
    /// The coverage of cell `(col, row)`, or `None` outside the grid.
    pub fn get(&self, col: u32, row: u32) -> Option<Coverage> {
        if col >= self.cols || row >= self.rows {
            return None;
        }
        self.coverage
            .get(row as usize * self.cols as usize + col as usize)
            .copied()
    }

    /// Number of cells with coverage `c`.
    pub fn count(&self, c: Coverage) -> usize {
        self.coverage.iter().filter(|&&x| x == c).count()
    }
}

/// Exact coverage of every cell of `grid` by the footprints of `scene`'s obstacles at `frame`:
/// rectangle intersection of the cell with each footprint, and for several footprints meeting
/// in one cell an exact union test (no area arithmetic, so no rounding decides `Full`).
/// Footprints that only touch a cell's edge do not cover it.
pub fn ground_truth(grid: &Grid, scene: &Scene, frame: u32) -> GroundTruth {
    let (cols, rows) = (grid.cols as usize, grid.rows as usize);
    let mut pieces: Vec<Vec<[f64; 4]>> = vec![Vec::new(); cols * rows];
    let cell_rect = |c: usize, r: usize| {
        let x0 = grid.origin_x + c as f64 * grid.cell_size;
        let y0 = grid.origin_y + r as f64 * grid.cell_size;
        [x0, y0, x0 + grid.cell_size, y0 + grid.cell_size]
    };
    for b in scene.boxes(frame) {
        if !(b.max[0] > b.min[0] && b.max[1] > b.min[1]) {
            continue;
        }
        let span = |lo: f64, hi: f64, origin: f64, n: usize| {
            let a = ((lo - origin) / grid.cell_size).floor().max(0.0);
            let z = ((hi - origin) / grid.cell_size).ceil().min(n as f64);
            (a as usize, z.max(a) as usize)
        };
        let (c0, c1) = span(b.min[0], b.max[0], grid.origin_x, cols);
        let (r0, r1) = span(b.min[1], b.max[1], grid.origin_y, rows);
        for r in r0..r1 {
            for c in c0..c1 {
                let [x0, y0, x1, y1] = cell_rect(c, r);
                let piece = [
                    b.min[0].max(x0),
                    b.min[1].max(y0),
                    b.max[0].min(x1),
                    b.max[1].min(y1),
                ];
                if piece[2] > piece[0] && piece[3] > piece[1] {
                    pieces[r * cols + c].push(piece);
                }
            }
        }
    }
    let coverage = pieces
        .iter()
        .enumerate()
        .map(|(k, p)| {
            if p.is_empty() {
                Coverage::Empty
            } else if union_covers(cell_rect(k % cols, k / cols), p) {
                Coverage::Full
            } else {
                Coverage::Partial
            }
        })
        .collect();
    GroundTruth {
        cols: grid.cols,
        rows: grid.rows,
        coverage,
    }
}

/// Whether rectangles `pieces` (each inside `cell`, `[x0, y0, x1, y1]`) cover all of `cell`:
/// every elementary rectangle of the arrangement of their edges must lie inside one of them.
fn union_covers(cell: [f64; 4], pieces: &[[f64; 4]]) -> bool {
    if pieces.contains(&cell) {
        return true;
    }
    let edges = |a: usize, b: usize| {
        let mut v: Vec<f64> = pieces.iter().flat_map(|p| [p[a], p[b]]).collect();
        v.extend([cell[a], cell[b]]);
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let (xs, ys) = (edges(0, 2), edges(1, 3));
    xs.windows(2).all(|wx| {
        ys.windows(2).all(|wy| {
            let (mx, my) = ((wx[0] + wx[1]) / 2.0, (wy[0] + wy[1]) / 2.0);
            pieces
                .iter()
                .any(|p| mx > p[0] && mx < p[2] && my > p[1] && my < p[3])
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::{Obstacle, Room};

    #[test]
    fn ground_truth_hand_made() {
        let grid = Grid {
            origin_x: 0.0,
            origin_y: 0.0,
            cell_size: 100.0,
            cols: 6,
            rows: 5,
        };
        let still = |name: &str, centre: [f64; 2], size: [f64; 2]| Obstacle {
            name: name.into(),
            size: [size[0], size[1], 1000.0],
            shade: 30,
            path: vec![centre],
            speed: 0.0,
            start: 0.0,
        };
        let mut scene = Scene {
            room: Room {
                min: [0.0, 0.0],
                max: [600.0, 500.0],
                wall_height: 2500.0,
            },
            // x 50..350, y 75..325: cells (1..=2, 1..=2) fully, the ring around them partly.
            obstacles: vec![still("a", [200.0, 200.0], [300.0, 250.0])],
            noise_sigma: 0.0,
            seed: 0,
        };
        let gt = ground_truth(&grid, &scene, 0);
        use Coverage::*;
        let expect = |rows: [[Coverage; 6]; 5]| rows.iter().flatten().copied().collect::<Vec<_>>();
        assert_eq!(
            gt.coverage,
            expect([
                [Partial, Partial, Partial, Partial, Empty, Empty],
                [Partial, Full, Full, Partial, Empty, Empty],
                [Partial, Full, Full, Partial, Empty, Empty],
                [Partial, Partial, Partial, Partial, Empty, Empty],
                [Empty; 6],
            ])
        );
        // Exactly 2 x 2 cells, edges on cell borders: neighbours only touch, stay empty.
        scene.obstacles = vec![still("b", [300.0, 200.0], [200.0, 200.0])];
        let gt = ground_truth(&grid, &scene, 0);
        assert_eq!(gt.count(Full), 4);
        assert_eq!(gt.count(Partial), 0);
        assert_eq!(gt.get(2, 1), Some(Full));
        assert_eq!(gt.get(3, 2), Some(Full));
        assert_eq!(gt.get(4, 2), Some(Empty));
        // 2 x 2 full plus partial neighbours.
        scene.obstacles = vec![still("c", [300.0, 200.0], [260.0, 200.0])];
        let gt = ground_truth(&grid, &scene, 0);
        assert_eq!(gt.count(Full), 4);
        assert_eq!(gt.count(Partial), 4);
        assert_eq!(gt.get(1, 1), Some(Partial));
        assert_eq!(gt.get(4, 2), Some(Partial));
        // Two boxes that only together cover cell (0, 4), and one partly outside the grid.
        scene.obstacles = vec![
            still("left", [25.0, 450.0], [50.0, 100.0]),
            still("right", [75.0, 450.0], [50.0, 100.0]),
            still("out", [600.0, 0.0], [100.0, 100.0]),
        ];
        let gt = ground_truth(&grid, &scene, 0);
        assert_eq!(gt.get(0, 4), Some(Full));
        assert_eq!(gt.get(5, 0), Some(Partial));
        assert_eq!(gt.count(Full), 1);
        assert_eq!(gt.count(Partial), 1);
    }
}
