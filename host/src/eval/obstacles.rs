//! The obstacle map of one instant from the floor map and maps of horizontal planes above it.
//!
//! The floor map is the free-space map a robot drives on, and it stays what it is. As an
//! obstacle map it fails on real scenes: a shadow is changed floor in every camera, so the
//! cells under it are occupied; a standing person's legs are thin at floor level, so cells
//! between them are seen free. The plane maps (the same kernel on the LUT records of planes at
//! heights `z`, paper section 6's 2.5-D extension) tell them apart: a plane cell is occupied only
//! when every pixel whose ray crosses the plane there sees a change, and the rays through a cell
//! above a shadow reach the floor beside it, where they see the floor. The rule:
//!
//! **a cell is an obstacle when every plane above it is occupied within `plane_radius` of it
//! (or unseen there, and at least one is occupied), every plane is seen there by at least two
//! cameras, and the floor is occupied within `floor_radius` of it.**
//!
//! Shadows and flat things drop out (their planes are free); a person is occupied on every
//! plane up to their height; the floor radius bridges the gap between legs and keeps plane
//! cells that float over free floor (the rays of two cameras crossing above the floor, between
//! two people) from counting.

use freespace_core::map::{Cell, OccupancyMap};

/// Parameters of [`obstacle_mask`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleRule {
    /// The floor must be occupied within this many cells (Chebyshev distance).
    pub floor_radius_cells: u32,
    /// Every plane must be seen there by at least this many cameras: a cell one camera alone
    /// sees is occupied behind every person in its view (the occlusion shadow), so one camera
    /// cannot tell an obstacle there.
    pub min_cameras: u8,
    /// A plane counts as occupied at a cell when it is occupied within this many cells.
    pub plane_radius_cells: u32,
    /// Obstacle cells this many cells apart are joined (the mask is dilated by it), so that a
    /// person whose silhouettes left gaps is one obstacle, not speckle.
    pub merge_cells: u32,
}

/// Per cell: whether it is an obstacle by the rule of the module documentation, then joined by
/// [`ObstacleRule::merge_cells`]. `planes` are maps of the same grid as `floor`, `coverage`
/// their LUT records' cameras per cell.
/// Returns the joined mask and the cells that met the rule before joining.
pub fn obstacle_mask<S: AsRef<[u8]> + AsMut<[u8]>>(
    floor: &OccupancyMap<S>,
    planes: &[OccupancyMap<S>],
    coverage: &[&[u8]],
    rule: ObstacleRule,
) -> (Vec<bool>, Vec<bool>) {
    let (cols, rows) = (floor.cols() as usize, floor.rows() as usize);
    let occupied: Vec<bool> = floor.cells().map(|c| c == Cell::Occupied).collect();
    let near = dilate(&occupied, cols, rows, rule.floor_radius_cells as usize);
    // Per plane: occupied within the plane radius (a plane cell freed by one stray pixel
    // between occupied ones does not split a person).
    let plane_near: Vec<Vec<bool>> = planes
        .iter()
        .map(|p| {
            let occ: Vec<bool> = p.cells().map(|c| c == Cell::Occupied).collect();
            dilate(&occ, cols, rows, rule.plane_radius_cells as usize)
        })
        .collect();
    let mask: Vec<bool> = (0..cols * rows)
        .map(|i| {
            near[i]
                && coverage
                    .iter()
                    .all(|c| c.get(i).is_some_and(|&n| n >= rule.min_cameras))
                && planes
                    .iter()
                    .zip(&plane_near)
                    .all(|(p, n)| n[i] || p.cell(i) == Some(Cell::Unknown))
                && plane_near.iter().any(|n| n[i])
        })
        .collect();
    let joined = if rule.merge_cells == 0 {
        mask.clone()
    } else {
        dilate(&mask, cols, rows, rule.merge_cells as usize)
    };
    (joined, mask)
}

/// `mask` dilated by a square of half-width `r`.
pub fn dilate(mask: &[bool], cols: usize, rows: usize, r: usize) -> Vec<bool> {
    let bytes: Vec<u8> = mask.iter().map(|&m| u8::from(m)).collect();
    dilate_bytes(&bytes, cols, rows, r)
        .into_iter()
        .map(|v| v != 0)
        .collect()
}

/// A 0/1 mask (`cols x rows` bytes) dilated by a square of half-width `r`: 1 where any 1 lies
/// within `r` columns and `r` rows. Two passes of running counts, rows then columns, each
/// reading the bytes in order.
pub fn dilate_bytes(mask: &[u8], cols: usize, rows: usize, r: usize) -> Vec<u8> {
    let n = cols * rows;
    let mut across = vec![0u8; n];
    if cols == 0 {
        return across;
    }
    for (out, line) in across.chunks_exact_mut(cols).zip(mask.chunks_exact(cols)) {
        let mut count: u32 = line[..r.min(cols)].iter().map(|&v| u32::from(v)).sum();
        for (x, o) in out.iter_mut().enumerate() {
            if let Some(&v) = line.get(x + r) {
                count += u32::from(v);
            }
            if x > r {
                count -= u32::from(line[x - r - 1]);
            }
            *o = u8::from(count > 0);
        }
    }
    let mut out = vec![0u8; n];
    let mut count = vec![0u32; cols];
    for line in across.chunks_exact(cols).take(r.min(rows)) {
        for (c, &v) in count.iter_mut().zip(line) {
            *c += u32::from(v);
        }
    }
    for y in 0..rows {
        if let Some(add) = across.get((y + r) * cols..(y + r + 1) * cols) {
            for (c, &v) in count.iter_mut().zip(add) {
                *c += u32::from(v);
            }
        }
        if y > r {
            let sub = &across[(y - r - 1) * cols..(y - r) * cols];
            for (c, &v) in count.iter_mut().zip(sub) {
                *c -= u32::from(v);
            }
        }
        for (o, &c) in out[y * cols..(y + 1) * cols].iter_mut().zip(&count) {
            *o = u8::from(c > 0);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(cols: u32, rows: u32, cells: &[u8]) -> OccupancyMap<Vec<u8>> {
        let mut m = OccupancyMap::new(cols, rows, vec![0; cells.len() + 1]).unwrap();
        m.cells_mut().copy_from_slice(cells);
        m
    }

    #[test]
    fn dilation_matches_a_plain_window() {
        let (cols, rows) = (9, 7);
        let mask: Vec<bool> = (0..cols * rows).map(|i| i % 11 == 0 || i == 40).collect();
        for r in 0..4 {
            let fast = dilate(&mask, cols, rows, r);
            for y in 0..rows {
                for x in 0..cols {
                    let plain = (y.saturating_sub(r)..=(y + r).min(rows - 1)).any(|yy| {
                        (x.saturating_sub(r)..=(x + r).min(cols - 1)).any(|xx| mask[yy * cols + xx])
                    });
                    assert_eq!(fast[y * cols + x], plain, "r {r} at {x},{y}");
                }
            }
        }
    }

    #[test]
    fn shadows_drop_out_and_legs_are_bridged() {
        // Row of 6 cells: a shadow at 0 (floor occupied, plane free), a person at 3..5 whose
        // floor is occupied only at 3 and 5 (legs), plane occupied over 3..=5; cell 1 is free.
        let floor = map(6, 1, &[1, 0, 0, 1, 0, 1]);
        let plane = map(6, 1, &[0, 0, 0, 1, 1, 1]);
        let rule = ObstacleRule {
            floor_radius_cells: 1,
            min_cameras: 2,
            merge_cells: 0,
            plane_radius_cells: 0,
        };
        let seen = [2u8; 6];
        let (m, _) = obstacle_mask(&floor, &[plane], &[&seen], rule);
        assert_eq!(m, [false, false, false, true, true, true]);
        // Where one camera alone sees the plane, nothing is an obstacle.
        let plane = map(6, 1, &[0, 0, 0, 1, 1, 1]);
        let (m, _) = obstacle_mask(&floor, &[plane], &[&[2, 2, 2, 1, 2, 2]], rule);
        assert_eq!(m, [false, false, false, false, true, true]);
        // A plane cell occupied over free floor far from any occupied floor is not an obstacle.
        let floor = map(6, 1, &[0, 0, 0, 0, 0, 1]);
        let plane = map(6, 1, &[1, 0, 0, 0, 0, 1]);
        let (m, _) = obstacle_mask(&floor, &[plane], &[&seen], rule);
        assert_eq!(m, [false, false, false, false, false, true]);
        // Joined: cells two apart become one run.
        let floor = map(6, 1, &[1, 1, 1, 1, 1, 1]);
        let plane = map(6, 1, &[1, 0, 1, 0, 0, 0]);
        let (m, _) = obstacle_mask(
            &floor,
            &[plane],
            &[&seen],
            ObstacleRule {
                merge_cells: 1,
                ..rule
            },
        );
        assert_eq!(m, [true, true, true, true, false, false]);
    }
}
