//! The obstacle map of one instant from the floor map and the maps of horizontal planes above
//! it (the 2.5-D extension the source paper names as future work, section 6).
//!
//! The floor map (the paper's map, section 3: a cell is free when at least one pixel viewing it
//! sees the empty floor, equation 5) is the free space a robot drives on, and it stays what it
//! is. As an obstacle map it fails on real scenes: a shadow is changed floor in every camera, so
//! the cells under it are occupied; a standing person's legs are thin at floor level, so cells
//! between them are seen free. The plane maps (the same kernel on the LUT records of planes at
//! heights `z`) tell them apart: a plane cell is occupied only when every pixel whose ray
//! crosses the plane there sees a change, and the rays through a cell above a shadow reach the
//! floor beside it, where they see the floor. The rule ([`obstacle_mask`]):
//!
//! **a cell is an obstacle when every plane above it is occupied within
//! [`ObstacleRule::plane_radius_cells`] of it (or unseen there, and at least one is occupied),
//! every plane is seen there by at least [`ObstacleRule::min_cameras`] cameras, and the floor
//! is occupied within [`ObstacleRule::floor_radius_cells`] of it.**
//!
//! Shadows and flat things drop out (their planes are free); a person is occupied on every
//! plane up to their height; the floor radius bridges the gap between legs and keeps plane
//! cells that float over free floor (the rays of two cameras crossing above the floor, between
//! two people) from counting.
//!
//! Which mappings the maps are made with matters. An unchanged pixel frees every cell it is
//! mapped to, which is right only when the pixel sees the floor; one that sees static structure
//! in the background (a pillar) shows no difference while the floor behind it is hidden. Mapped
//! by its centre alone, such a pixel frees one cell and the other cameras decide the cells
//! between; mapped to every cell of its footprint (the LUT's extra mappings, which far from a
//! camera span many cells), it frees the whole region hidden behind the structure, and an
//! obstacle standing there vanishes from every plane. So the floor and plane maps this rule
//! reads are best made from records whose extra mappings fill only the cells no pixel centre
//! of any camera falls in.
//!
//! Everything works in place on caller buffers of one byte per cell (row-major, `0` clear,
//! anything else set): no allocation, no panic; sizes that do not agree are an
//! [`ObstacleMapError`]. The dilations ([`dilate`]) are separable and take `O(log r)` passes
//! of whole-row `OR`s per axis, which the compiler turns into vector instructions.

use crate::map::{Cell, OccupancyMap};

/// Parameters of [`obstacle_mask`], in cells of the map grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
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

/// Why [`obstacle_mask`] or [`dilate`] did not run: the sizes given do not agree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ObstacleMapError {
    /// No plane map was given: the rule needs at least one.
    NoPlanes,
    /// A plane map has another number of columns or rows than the floor map.
    PlaneSize {
        /// Index of the plane.
        plane: usize,
    },
    /// The number of coverage slices is not the number of plane maps.
    CoverageCount {
        /// Plane maps given.
        planes: usize,
        /// Coverage slices given.
        coverage: usize,
    },
    /// A plane's coverage (cameras per cell) does not hold one byte per cell.
    CoverageSize {
        /// Index of the plane.
        plane: usize,
        /// Cells of the map.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// A mask buffer does not hold one byte per cell (`cols * rows`).
    BufferSize {
        /// Cells of the map (`usize::MAX` when `cols * rows` overflows).
        expected: usize,
        /// Bytes given.
        got: usize,
    },
}

impl core::fmt::Display for ObstacleMapError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            ObstacleMapError::NoPlanes => write!(f, "the obstacle rule needs at least one plane"),
            ObstacleMapError::PlaneSize { plane } => {
                write!(f, "plane {plane}: map size differs from the floor map's")
            }
            ObstacleMapError::CoverageCount { planes, coverage } => {
                write!(f, "{coverage} coverage slices for {planes} planes")
            }
            ObstacleMapError::CoverageSize {
                plane,
                expected,
                got,
            } => write!(
                f,
                "plane {plane}: coverage holds {got} bytes, the map has {expected} cells"
            ),
            ObstacleMapError::BufferSize { expected, got } => {
                write!(
                    f,
                    "mask buffer holds {got} bytes, the map has {expected} cells"
                )
            }
        }
    }
}

impl core::error::Error for ObstacleMapError {}

/// Dilates `mask` (`cols x rows` bytes, row-major) in place by a square of half-width `r`:
/// afterwards each byte is the bitwise `OR` of the bytes within `r` columns and `r` rows of it
/// (so a 0/1 mask stays 0/1: 1 where any 1 lies in the window; the window is clipped at the
/// borders). The morphological dilation the obstacle rule uses for its radii, and the filling
/// of changed pixels before mapping.
///
/// Each axis takes `O(log r)` passes: after passes covering `c` cells, a step of `s <= c + 1`
/// `OR`s in the value `s` cells on, which covers `c + s`; once forward, once backward.
pub fn dilate(mask: &mut [u8], cols: usize, rows: usize, r: usize) -> Result<(), ObstacleMapError> {
    let expected = cols.saturating_mul(rows);
    if mask.len() != expected {
        return Err(ObstacleMapError::BufferSize {
            expected,
            got: mask.len(),
        });
    }
    if r == 0 || expected == 0 {
        return Ok(());
    }
    for row in mask.chunks_exact_mut(cols) {
        for s in Steps::new(r.min(cols - 1)) {
            or_ahead(row, s);
        }
        for s in Steps::new(r.min(cols - 1)) {
            or_behind(row, s);
        }
    }
    let r = r.min(rows - 1);
    for s in Steps::new(r) {
        // Row y takes row y + s, in increasing y: row y + s is still unchanged by this step.
        for y in 0..rows - s {
            let (head, tail) = mask.split_at_mut((y + 1) * cols);
            let dst = &mut head[y * cols..];
            let src = &tail[(s - 1) * cols..s * cols];
            for (d, &v) in dst.iter_mut().zip(src) {
                *d |= v;
            }
        }
    }
    for s in Steps::new(r) {
        // Row y takes row y - s, in decreasing y.
        for y in (s..rows).rev() {
            let (head, tail) = mask.split_at_mut(y * cols);
            let src = &head[(y - s) * cols..(y - s + 1) * cols];
            for (d, &v) in tail[..cols].iter_mut().zip(src) {
                *d |= v;
            }
        }
    }
    Ok(())
}

/// The step sizes that grow a covered span from 0 to `r`: each at most one more than what is
/// covered already (so no cell is skipped), the last one ending exactly at `r`.
struct Steps {
    covered: usize,
    r: usize,
}

impl Steps {
    fn new(r: usize) -> Self {
        Steps { covered: 0, r }
    }
}

impl Iterator for Steps {
    type Item = usize;
    fn next(&mut self) -> Option<usize> {
        if self.covered >= self.r {
            return None;
        }
        let s = (self.covered + 1).min(self.r - self.covered);
        self.covered += s;
        Some(s)
    }
}

/// Block of a row read before it is written, so that each block reads the values of before the
/// pass (and vectorises).
const BLOCK: usize = 64;

/// `row[x] |= row[x + s]` for every `x` with the values of before the pass (`0 < s < len`).
fn or_ahead(row: &mut [u8], s: usize) {
    let n = row.len().saturating_sub(s);
    let mut x = 0;
    while x < n {
        let len = BLOCK.min(n - x);
        let mut tmp = [0u8; BLOCK];
        // Reads x + s .. x + s + len: not yet written by this pass (writes so far end at x).
        tmp[..len].copy_from_slice(&row[x + s..x + s + len]);
        for (d, &v) in row[x..x + len].iter_mut().zip(&tmp[..len]) {
            *d |= v;
        }
        x += len;
    }
}

/// `row[x] |= row[x - s]` for every `x` with the values of before the pass (`0 < s < len`).
fn or_behind(row: &mut [u8], s: usize) {
    let mut end = row.len();
    while end > s {
        let len = BLOCK.min(end - s);
        let start = end - len;
        let mut tmp = [0u8; BLOCK];
        // Reads start - s .. end - s: not yet written by this pass (writes so far begin at end).
        tmp[..len].copy_from_slice(&row[start - s..end - s]);
        for (d, &v) in row[start..end].iter_mut().zip(&tmp[..len]) {
            *d |= v;
        }
        end = start;
    }
}

/// Bit of a cell's byte in `raw` while [`obstacle_mask`] works: every condition holds so far.
const ALL: u8 = 1;
/// Bit of a cell's byte in `raw` while [`obstacle_mask`] works: some plane is occupied near.
const ANY: u8 = 2;

/// The obstacle cells of one instant by the rule of the module documentation (section 6's
/// 2.5-D extension over the maps of section 3). `planes` are maps of the floor's grid, each
/// with `coverage[k]` its LUT record's cameras per cell
/// ([`freespace_luts::Lut::coverage`]).
///
/// Writes `raw` (1 where a cell meets the rule, else 0) and `joined` (`raw` dilated by
/// [`ObstacleRule::merge_cells`]), one byte per cell each, and returns the number of cells of
/// `raw`. `joined` is also the scratch space of the plane dilations.
pub fn obstacle_mask<S: AsRef<[u8]> + AsMut<[u8]>>(
    floor: &OccupancyMap<S>,
    planes: &[OccupancyMap<S>],
    coverage: &[&[u8]],
    rule: ObstacleRule,
    raw: &mut [u8],
    joined: &mut [u8],
) -> Result<usize, ObstacleMapError> {
    let (cols, rows) = (floor.cols() as usize, floor.rows() as usize);
    let n = floor.cell_count();
    if planes.is_empty() {
        return Err(ObstacleMapError::NoPlanes);
    }
    if coverage.len() != planes.len() {
        return Err(ObstacleMapError::CoverageCount {
            planes: planes.len(),
            coverage: coverage.len(),
        });
    }
    for (plane, (p, c)) in planes.iter().zip(coverage).enumerate() {
        if (p.cols(), p.rows()) != (floor.cols(), floor.rows()) {
            return Err(ObstacleMapError::PlaneSize { plane });
        }
        if c.len() != n {
            return Err(ObstacleMapError::CoverageSize {
                plane,
                expected: n,
                got: c.len(),
            });
        }
    }
    for buf in [&*raw, &*joined] {
        if buf.len() != n {
            return Err(ObstacleMapError::BufferSize {
                expected: n,
                got: buf.len(),
            });
        }
    }
    const OCCUPIED: u8 = Cell::Occupied as u8;
    for (r, &f) in raw.iter_mut().zip(floor.as_bytes()) {
        *r = u8::from(f == OCCUPIED);
    }
    dilate(raw, cols, rows, rule.floor_radius_cells as usize)?;
    for (p, c) in planes.iter().zip(coverage) {
        for (j, &v) in joined.iter_mut().zip(p.as_bytes()) {
            *j = u8::from(v == OCCUPIED);
        }
        dilate(joined, cols, rows, rule.plane_radius_cells as usize)?;
        for (((r, &near), &v), &seen) in raw.iter_mut().zip(&*joined).zip(p.as_bytes()).zip(*c) {
            let near = near != 0;
            // `as_bytes` values other than free and occupied read as unknown.
            let unseen = v != OCCUPIED && v != Cell::Free as u8;
            let keep = (near || unseen) && seen >= rule.min_cameras;
            *r = (*r & if keep { ALL } else { 0 }) | (*r & ANY) | if near { ANY } else { 0 };
        }
    }
    let mut count = 0;
    for r in raw.iter_mut() {
        *r = u8::from(*r == ALL | ANY);
        count += usize::from(*r);
    }
    joined.copy_from_slice(raw);
    dilate(joined, cols, rows, rule.merge_cells as usize)?;
    Ok(count)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::vec;
    use std::vec::Vec;

    fn map(cols: u32, rows: u32, cells: &[u8]) -> OccupancyMap<Vec<u8>> {
        let mut m = OccupancyMap::new(cols, rows, vec![0; cells.len() + 1]).unwrap();
        m.cells_mut().copy_from_slice(cells);
        m
    }

    /// The dilation written out: a cell is the `OR` of every byte of its clipped window.
    fn plain_dilate(mask: &[u8], cols: usize, rows: usize, r: usize) -> Vec<u8> {
        let mut out = vec![0u8; mask.len()];
        for y in 0..rows {
            for x in 0..cols {
                for yy in y.saturating_sub(r)..=(y + r).min(rows - 1) {
                    for xx in x.saturating_sub(r)..=(x + r).min(cols - 1) {
                        out[y * cols + x] |= mask[yy * cols + xx];
                    }
                }
            }
        }
        out
    }

    /// The rule of the module documentation written out cell by cell, on `Cell` values.
    fn plain_rule(
        floor: &OccupancyMap<Vec<u8>>,
        planes: &[OccupancyMap<Vec<u8>>],
        coverage: &[&[u8]],
        rule: ObstacleRule,
    ) -> (Vec<u8>, Vec<u8>) {
        let (cols, rows) = (floor.cols() as i64, floor.rows() as i64);
        let within = |m: &OccupancyMap<Vec<u8>>, x: i64, y: i64, r: u32| {
            let r = i64::from(r);
            (y - r..=y + r).any(|yy| {
                (x - r..=x + r).any(|xx| {
                    xx >= 0
                        && yy >= 0
                        && xx < cols
                        && yy < rows
                        && m.get(xx as u32, yy as u32) == Some(Cell::Occupied)
                })
            })
        };
        let mut raw = Vec::new();
        for y in 0..rows {
            for x in 0..cols {
                let i = (y * cols + x) as usize;
                let floor_near = within(floor, x, y, rule.floor_radius_cells);
                let seen = coverage.iter().all(|c| c[i] >= rule.min_cameras);
                let each = planes.iter().all(|p| {
                    within(p, x, y, rule.plane_radius_cells) || p.cell(i) == Some(Cell::Unknown)
                });
                let any = planes
                    .iter()
                    .any(|p| within(p, x, y, rule.plane_radius_cells));
                raw.push(u8::from(floor_near && seen && each && any));
            }
        }
        let joined = plain_dilate(
            &raw,
            cols as usize,
            rows as usize,
            rule.merge_cells as usize,
        );
        (raw, joined)
    }

    fn run(
        floor: &OccupancyMap<Vec<u8>>,
        planes: &[OccupancyMap<Vec<u8>>],
        coverage: &[&[u8]],
        rule: ObstacleRule,
    ) -> (Vec<u8>, Vec<u8>) {
        let n = floor.cell_count();
        let (mut raw, mut joined) = (vec![7u8; n], vec![9u8; n]);
        let count = obstacle_mask(floor, planes, coverage, rule, &mut raw, &mut joined).unwrap();
        assert_eq!(count, raw.iter().filter(|&&v| v == 1).count());
        (raw, joined)
    }

    const RULE: ObstacleRule = ObstacleRule {
        floor_radius_cells: 1,
        min_cameras: 2,
        merge_cells: 0,
        plane_radius_cells: 0,
    };

    #[test]
    fn shadows_drop_out_and_legs_are_bridged() {
        // Row of 6 cells: a shadow at 0 (floor occupied, plane free), a person at 3..5 whose
        // floor is occupied only at 3 and 5 (legs), plane occupied over 3..=5; cell 1 is free.
        let floor = map(6, 1, &[1, 0, 0, 1, 0, 1]);
        let plane = map(6, 1, &[0, 0, 0, 1, 1, 1]);
        let seen = [2u8; 6];
        let (m, _) = run(&floor, core::slice::from_ref(&plane), &[&seen], RULE);
        assert_eq!(m, [0, 0, 0, 1, 1, 1]);
        // Where one camera alone sees the plane, nothing is an obstacle.
        let (m, _) = run(&floor, &[plane], &[&[2, 2, 2, 1, 2, 2]], RULE);
        assert_eq!(m, [0, 0, 0, 0, 1, 1]);
        // A plane cell occupied over free floor far from any occupied floor is not an obstacle.
        let floor = map(6, 1, &[0, 0, 0, 0, 0, 1]);
        let plane = map(6, 1, &[1, 0, 0, 0, 0, 1]);
        let (m, _) = run(&floor, &[plane], &[&seen], RULE);
        assert_eq!(m, [0, 0, 0, 0, 0, 1]);
        // Joined: cells two apart become one run; the raw cells stay what met the rule.
        let floor = map(6, 1, &[1, 1, 1, 1, 1, 1]);
        let plane = map(6, 1, &[1, 0, 1, 0, 0, 0]);
        let rule = ObstacleRule {
            merge_cells: 1,
            ..RULE
        };
        let (raw, joined) = run(&floor, &[plane], &[&seen], rule);
        assert_eq!(raw, [1, 0, 1, 0, 0, 0]);
        assert_eq!(joined, [1, 1, 1, 1, 0, 0]);
    }

    #[test]
    fn an_unseen_plane_does_not_veto_but_one_plane_must_be_occupied() {
        let floor = map(4, 1, &[1, 1, 1, 1]);
        // Plane 0 occupied at 0 and 1, unknown at 2 and 3; plane 1 occupied at 0, unknown at 1.
        let p0 = map(4, 1, &[1, 1, 2, 2]);
        let p1 = map(4, 1, &[1, 2, 0, 2]);
        let seen = [2u8; 4];
        let (m, _) = run(&floor, &[p0, p1], &[&seen, &seen], RULE);
        assert_eq!(m, [1, 1, 0, 0]);
    }

    #[test]
    fn sizes_that_disagree_are_errors() {
        let floor = map(3, 2, &[1; 6]);
        let plane = map(3, 2, &[1; 6]);
        let other = map(2, 3, &[1; 6]);
        let seen = [2u8; 6];
        let (mut a, mut b) = ([0u8; 6], [0u8; 6]);
        let planes = core::slice::from_ref(&plane);
        assert_eq!(
            obstacle_mask(&floor, &[], &[], RULE, &mut a, &mut b),
            Err(ObstacleMapError::NoPlanes)
        );
        assert_eq!(
            obstacle_mask(&floor, planes, &[], RULE, &mut a, &mut b),
            Err(ObstacleMapError::CoverageCount {
                planes: 1,
                coverage: 0
            })
        );
        assert_eq!(
            obstacle_mask(&floor, &[other], &[&seen], RULE, &mut a, &mut b),
            Err(ObstacleMapError::PlaneSize { plane: 0 })
        );
        assert_eq!(
            obstacle_mask(&floor, planes, &[&seen[..5]], RULE, &mut a, &mut b),
            Err(ObstacleMapError::CoverageSize {
                plane: 0,
                expected: 6,
                got: 5
            })
        );
        assert_eq!(
            obstacle_mask(&floor, planes, &[&seen], RULE, &mut a[..5], &mut b),
            Err(ObstacleMapError::BufferSize {
                expected: 6,
                got: 5
            })
        );
        assert_eq!(
            obstacle_mask(&floor, planes, &[&seen], RULE, &mut a, &mut [0u8; 7]),
            Err(ObstacleMapError::BufferSize {
                expected: 6,
                got: 7
            })
        );
        assert_eq!(
            dilate(&mut [0u8; 5], 3, 2, 1),
            Err(ObstacleMapError::BufferSize {
                expected: 6,
                got: 5
            })
        );
        assert_eq!(
            dilate(&mut [], usize::MAX, 2, 1),
            Err(ObstacleMapError::BufferSize {
                expected: usize::MAX,
                got: 0
            })
        );
        // Empty maps are fine.
        assert_eq!(dilate(&mut [], 0, 5, 3), Ok(()));
    }

    /// Random cells: free, occupied, unknown, and now and then a byte that reads as unknown.
    fn cells(n: usize) -> impl Strategy<Value = Vec<u8>> {
        proptest::collection::vec(
            prop_oneof![4 => Just(0u8), 3 => Just(1u8), 1 => Just(2u8), 1 => any::<u8>()],
            n,
        )
    }

    proptest! {
        #[test]
        fn dilation_equals_the_plain_window(
            (cols, rows, mask) in (1usize..40, 1usize..30).prop_flat_map(|(c, r)| {
                (Just(c), Just(r), proptest::collection::vec(prop_oneof![6 => Just(0u8), 1 => any::<u8>()], c * r))
            }),
            r in 0usize..45,
        ) {
            let mut fast = mask.clone();
            dilate(&mut fast, cols, rows, r).unwrap();
            prop_assert_eq!(fast, plain_dilate(&mask, cols, rows, r));
        }

        #[test]
        fn the_rule_equals_the_plain_rule(
            (cols, rows, floor, planes, coverage) in (1u32..30, 1u32..20, 1usize..4).prop_flat_map(|(c, r, k)| {
                let n = (c * r) as usize;
                (
                    Just(c),
                    Just(r),
                    cells(n),
                    proptest::collection::vec(cells(n), k),
                    proptest::collection::vec(proptest::collection::vec(0u8..4, n), k),
                )
            }),
            floor_radius in 0u32..4,
            plane_radius in 0u32..3,
            merge in 0u32..3,
            min_cameras in 0u8..4,
        ) {
            let floor = map(cols, rows, &floor);
            let planes: Vec<_> = planes.iter().map(|p| map(cols, rows, p)).collect();
            let coverage: Vec<&[u8]> = coverage.iter().map(Vec::as_slice).collect();
            let rule = ObstacleRule {
                floor_radius_cells: floor_radius,
                min_cameras,
                plane_radius_cells: plane_radius,
                merge_cells: merge,
            };
            prop_assert_eq!(
                run(&floor, &planes, &coverage, rule),
                plain_rule(&floor, &planes, &coverage, rule)
            );
        }
    }
}
