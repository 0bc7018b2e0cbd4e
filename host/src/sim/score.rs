//! Accuracy of a map against ground truth, as the demo and the end-to-end tests report it.
//!
//! Definitions (cells of the map grid):
//! - *obstacle cell*: a cell whose whole area lies under an obstacle footprint ([`Truth::Full`]);
//! - *touched cell*: a cell partly under a footprint ([`Truth::Partial`]); its free part may be
//!   seen, so the paper's rule may mark it either way and it counts for neither recall nor
//!   false occupancy;
//! - *occluded cell*: a cell some camera views but whose floor no camera sees in this frame
//!   (every viewing pixel's ray is blocked), so the map cannot know it is free.
//!
//! **Recall** is the share of obstacle cells marked occupied (unknown counts as a miss).
//! **Precision** is the share of occupied cells that are obstacle, touched or occluded;
//! **plain precision** the share that are obstacle or touched.

use freespace_core::map::{Cell, OccupancyMap};
use freespace_luts::Lut;

/// Ground truth of one cell: how much of it lies under an obstacle footprint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Truth {
    /// No part of the cell is under an obstacle.
    Empty,
    /// Part of the cell is under an obstacle.
    Partial,
    /// The whole cell is under an obstacle.
    Full,
}

/// Accuracy figures of one map frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FrameScore {
    /// Obstacle cells ([`Truth::Full`]).
    pub obstacle_cells: usize,
    /// Obstacle cells marked occupied.
    pub obstacle_hits: usize,
    /// Occupied cells.
    pub occupied: usize,
    /// Occupied cells that are obstacle or touched.
    pub occupied_on_obstacle: usize,
    /// Occupied cells that are neither, but occluded from every camera.
    pub occupied_occluded: usize,
    /// Cells seen by no camera.
    pub unknown: usize,
}

impl FrameScore {
    /// Share of obstacle cells marked occupied (1 when there are none).
    pub fn recall(&self) -> f64 {
        ratio(self.obstacle_hits, self.obstacle_cells)
    }

    /// Share of occupied cells that are obstacle, touched or occluded (1 when none occupied).
    pub fn precision(&self) -> f64 {
        ratio(
            self.occupied_on_obstacle + self.occupied_occluded,
            self.occupied,
        )
    }

    /// Share of occupied cells that are obstacle or touched (1 when none occupied).
    pub fn precision_plain(&self) -> f64 {
        ratio(self.occupied_on_obstacle, self.occupied)
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        1.0
    } else {
        a as f64 / b as f64
    }
}

/// Which cells have their floor seen by at least one camera in this frame: a pixel whose ray
/// reaches the floor unobstructed (`sees_floor[camera][pixel]`) sees the floor of its `L_I`
/// cell and of the cells of its extra mappings.
pub fn floor_seen(lut: &Lut<'_>, sees_floor: &[&[bool]]) -> Vec<bool> {
    let mut seen = vec![false; lut.cell_count()];
    for (c, floor) in sees_floor.iter().enumerate() {
        let Some(table) = lut.image_cells(c) else {
            continue;
        };
        let extras = lut.extras(c).into_iter().flat_map(|x| x.iter());
        let extras = extras.map(|(p, cell)| (cell, floor.get(p as usize).copied()));
        let pixels = table.zip(floor.iter().copied().map(Some));
        for (cell, f) in pixels.chain(extras) {
            if f == Some(true) {
                if let Some(s) = seen.get_mut(cell as usize) {
                    *s = true;
                }
            }
        }
    }
    seen
}

/// Scores `map` against the truth of its frame; `floor_seen` as from [`floor_seen`].
pub fn score<S: AsRef<[u8]> + AsMut<[u8]>>(
    map: &OccupancyMap<S>,
    truth: &[Truth],
    floor_seen: &[bool],
) -> FrameScore {
    let mut s = FrameScore {
        obstacle_cells: 0,
        obstacle_hits: 0,
        occupied: 0,
        occupied_on_obstacle: 0,
        occupied_occluded: 0,
        unknown: 0,
    };
    for (i, cell) in map.cells().enumerate() {
        let t = truth.get(i).copied().unwrap_or(Truth::Empty);
        let seen = floor_seen.get(i).copied().unwrap_or(false);
        if t == Truth::Full {
            s.obstacle_cells += 1;
            if cell == Cell::Occupied {
                s.obstacle_hits += 1;
            }
        }
        match cell {
            Cell::Occupied => {
                s.occupied += 1;
                if t != Truth::Empty {
                    s.occupied_on_obstacle += 1;
                } else if !seen {
                    s.occupied_occluded += 1;
                }
            }
            Cell::Unknown => s.unknown += 1,
            Cell::Free => {}
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_hand_made_map() {
        // Cells: free, occupied, occupied, occupied, unknown, free (+ sentinel byte).
        let map = OccupancyMap::from_storage(3, 2, vec![0u8, 1, 1, 1, 2, 0, 0]).unwrap();
        let truth = [
            Truth::Empty,
            Truth::Full,
            Truth::Partial,
            Truth::Empty,
            Truth::Full,
            Truth::Full,
        ];
        let seen = [true, false, false, false, false, true];
        let s = score(&map, &truth, &seen);
        // Obstacle cells 1, 4, 5: only 1 is occupied (4 unknown, 5 free).
        assert_eq!((s.obstacle_cells, s.obstacle_hits), (3, 1));
        assert!((s.recall() - 1.0 / 3.0).abs() < 1e-12);
        // Occupied 1, 2, 3: 1 and 2 on obstacles, 3 occluded (its floor is not seen).
        assert_eq!(
            (s.occupied, s.occupied_on_obstacle, s.occupied_occluded),
            (3, 2, 1)
        );
        assert_eq!(s.precision(), 1.0);
        assert!((s.precision_plain() - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.unknown, 1);
        // If cell 3's floor were seen, it would be a false occupancy.
        let seen = [true, false, false, true, false, true];
        assert!((score(&map, &truth, &seen).precision() - 2.0 / 3.0).abs() < 1e-12);
    }
}
