//! The occupancy map: a floor grid of tri-state cells (paper, section 3: the `cols x rows`
//! raster `M` in the plane `z = 0`), and the one map type every variant writes into.

/// Geometry of the map grid on the floor plane: cell `(col, row)` covers world
/// `[origin_x + col * cell_size, origin_x + (col + 1) * cell_size)` in x and likewise in y
/// (row 0 at `origin_y`). World units are those of the calibrations (millimetres).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Grid {
    /// World x of the grid's corner (the low-x edge of column 0).
    pub origin_x: f64,
    /// World y of the grid's corner (the low-y edge of row 0).
    pub origin_y: f64,
    /// Side of a square cell, in world units.
    pub cell_size: f64,
    /// Number of columns (cells along x).
    pub cols: u32,
    /// Number of rows (cells along y).
    pub rows: u32,
}

impl Grid {
    /// Number of cells, `cols * rows` (saturating at `usize::MAX` where it does not fit, as
    /// on a 32-bit target from 2^32 cells).
    pub fn cell_count(&self) -> usize {
        (self.cols as usize).saturating_mul(self.rows as usize)
    }

    /// The cell containing the floor point `(x, y)`, as `(col, row)`, or `None` outside the grid
    /// (paper, eq. 3: the mapping is only established inside the map).
    #[inline]
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(u32, u32)> {
        let c = (x - self.origin_x) / self.cell_size;
        let r = (y - self.origin_y) / self.cell_size;
        // For a non-negative value below the (integer) bound, truncation is the floor and
        // both bounds hold for the floor exactly when they hold for the value; NaN fails them.
        if c >= 0.0 && r >= 0.0 && c < self.cols as f64 && r < self.rows as f64 {
            Some((c as u32, r as u32))
        } else {
            None
        }
    }

    /// Linear index `row * cols + col` of the cell containing `(x, y)`, or `None` outside.
    #[inline]
    pub fn index_of(&self, x: f64, y: f64) -> Option<u32> {
        let (c, r) = self.cell_of(x, y)?;
        Some(r * self.cols + c)
    }

    /// World coordinates of the centre of cell `(col, row)`.
    #[inline]
    pub fn cell_centre(&self, col: u32, row: u32) -> (f64, f64) {
        (
            self.origin_x + (col as f64 + 0.5) * self.cell_size,
            self.origin_y + (row as f64 + 0.5) * self.cell_size,
        )
    }

    /// World extent of the grid as `(min_x, min_y, max_x, max_y)`.
    pub fn extent(&self) -> (f64, f64, f64, f64) {
        (
            self.origin_x,
            self.origin_y,
            self.origin_x + self.cols as f64 * self.cell_size,
            self.origin_y + self.rows as f64 * self.cell_size,
        )
    }
}

/// The state of one map cell. The paper's map is binary (free or occupied); `Unknown` is added
/// for cells that no pixel of any camera views, so consumers never mistake "unseen" for either.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum Cell {
    /// At least one pixel viewing the cell sees the empty floor.
    Free = 0,
    /// Every pixel viewing the cell sees something other than the empty floor.
    Occupied = 1,
    /// No pixel of any camera views the cell.
    Unknown = 2,
}

impl Cell {
    /// The cell state stored as byte `b` (0 free, 1 occupied, anything else unknown).
    pub const fn from_byte(b: u8) -> Cell {
        match b {
            0 => Cell::Free,
            1 => Cell::Occupied,
            _ => Cell::Unknown,
        }
    }
}

/// Why storage cannot hold a map of the requested size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MapError {
    /// The storage is not `cols * rows + 1` bytes long (one cell per byte plus the sentinel).
    StorageSize {
        /// Bytes required.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// `cols * rows + 1` does not fit a `usize` (on a 32-bit target, from 2^32 cells).
    TooLarge {
        /// Map columns.
        cols: u32,
        /// Map rows.
        rows: u32,
    },
}

/// `cols * rows + 1`, the storage bytes of a map, when it fits a `usize`.
fn storage_len(cols: u32, rows: u32) -> Result<usize, MapError> {
    (cols as usize)
        .checked_mul(rows as usize)
        .and_then(|n| n.checked_add(1))
        .ok_or(MapError::TooLarge { cols, rows })
}

impl core::fmt::Display for MapError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MapError::TooLarge { cols, rows } => write!(
                f,
                "a map of {cols}x{rows} cells is larger than this target's memory can address"
            ),
            MapError::StorageSize { expected, got } => write!(
                f,
                "map storage holds {got} bytes, a map of this size needs {expected} (cells + 1 sentinel)"
            ),
        }
    }
}

impl core::error::Error for MapError {}

/// An occupancy map over caller-owned storage: one byte per cell in row-major order, plus one
/// extra byte after the last cell, the sentinel cell that image-based kernels write to for
/// pixels that view no cell (paper, section 4.1).
///
/// The storage is never allocated here: a host passes a `Vec<u8>`, a device a static array.
///
/// Two maps are equal when they have the same size and the same cell states; the sentinel
/// byte is scratch space and does not take part.
#[derive(Debug, Clone)]
pub struct OccupancyMap<S> {
    cols: u32,
    rows: u32,
    storage: S,
}

impl<S: AsRef<[u8]> + AsMut<[u8]>> OccupancyMap<S> {
    /// Wraps `storage` (exactly `cols * rows + 1` bytes) as a map with every cell unknown.
    pub fn new(cols: u32, rows: u32, mut storage: S) -> Result<Self, MapError> {
        let expected = storage_len(cols, rows)?;
        let got = storage.as_ref().len();
        if got != expected {
            return Err(MapError::StorageSize { expected, got });
        }
        storage.as_mut().fill(Cell::Unknown as u8);
        Ok(OccupancyMap {
            cols,
            rows,
            storage,
        })
    }

    /// Wraps `storage` (exactly `cols * rows + 1` bytes) keeping its content: byte `i` is the
    /// state of cell `i` as [`Cell::from_byte`] reads it, the last byte is the sentinel.
    pub fn from_storage(cols: u32, rows: u32, storage: S) -> Result<Self, MapError> {
        let expected = storage_len(cols, rows)?;
        let got = storage.as_ref().len();
        if got != expected {
            return Err(MapError::StorageSize { expected, got });
        }
        Ok(OccupancyMap {
            cols,
            rows,
            storage,
        })
    }

    /// Number of columns.
    pub fn cols(&self) -> u32 {
        self.cols
    }

    /// Number of rows.
    pub fn rows(&self) -> u32 {
        self.rows
    }

    /// Number of cells, `cols * rows`.
    pub fn cell_count(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    /// The state of cell `(col, row)`, or `None` outside the map.
    pub fn get(&self, col: u32, row: u32) -> Option<Cell> {
        if col >= self.cols || row >= self.rows {
            return None;
        }
        self.cell(row as usize * self.cols as usize + col as usize)
    }

    /// The state of the cell with linear index `index`, or `None` outside the map.
    pub fn cell(&self, index: usize) -> Option<Cell> {
        self.as_bytes().get(index).map(|&b| Cell::from_byte(b))
    }

    /// The cell states as bytes (values of [`Cell`] as `u8`), row-major, without the sentinel.
    pub fn as_bytes(&self) -> &[u8] {
        let s = self.storage.as_ref();
        &s[..s.len() - 1]
    }

    /// Iterates over the cell states in row-major order.
    pub fn cells(&self) -> impl Iterator<Item = Cell> + '_ {
        self.as_bytes().iter().map(|&b| Cell::from_byte(b))
    }

    /// Number of cells in state `state`.
    pub fn count(&self, state: Cell) -> usize {
        self.cells().filter(|&c| c == state).count()
    }

    /// The cell bytes, row-major, without the sentinel: what the map-level decomposition splits
    /// into disjoint row ranges. A byte other than a [`Cell`] value reads as unknown.
    pub fn cells_mut(&mut self) -> &mut [u8] {
        let s = self.storage.as_mut();
        let n = s.len().saturating_sub(1);
        s.get_mut(..n).unwrap_or(&mut [])
    }

    /// The storage including the sentinel byte, for kernels in this crate.
    pub(crate) fn storage_mut(&mut self) -> &mut [u8] {
        self.storage.as_mut()
    }

    /// Gives the storage back.
    pub fn into_storage(self) -> S {
        self.storage
    }
}

impl<S: AsRef<[u8]>, T: AsRef<[u8]>> PartialEq<OccupancyMap<T>> for OccupancyMap<S> {
    fn eq(&self, other: &OccupancyMap<T>) -> bool {
        fn cells(m: &[u8]) -> Option<&[u8]> {
            m.split_last().map(|(_, cells)| cells)
        }
        (self.cols, self.rows) == (other.cols, other.rows)
            && cells(self.storage.as_ref()) == cells(other.storage.as_ref())
    }
}

impl<S: AsRef<[u8]>> Eq for OccupancyMap<S> {}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// `cell_of` is eq. 3 as written: the floor of the offset over the cell size, inside
        /// the grid; also at and around cell borders, far outside, and for NaN.
        #[test]
        fn cell_of_is_the_floor(
            cols in 1u32..50,
            rows in 1u32..50,
            size in prop_oneof![Just(1.0), Just(25.0), Just(0.3), 0.01f64..100.0],
            cx in -3.0f64..60.0,
            cy in -3.0f64..60.0,
            snap in any::<bool>(),
        ) {
            let g = Grid { origin_x: -7.5, origin_y: 3.25, cell_size: size, cols, rows };
            // On a border exactly, when `snap`.
            let (cx, cy) = if snap { (cx.round(), cy.round()) } else { (cx, cy) };
            let (x, y) = (g.origin_x + cx * size, g.origin_y + cy * size);
            let c = ((x - g.origin_x) / size).floor();
            let r = ((y - g.origin_y) / size).floor();
            let want = (c >= 0.0 && r >= 0.0 && c < cols as f64 && r < rows as f64)
                .then_some((c as u32, r as u32));
            prop_assert_eq!(g.cell_of(x, y), want);
            prop_assert_eq!(g.cell_of(f64::NAN, y), None);
            prop_assert_eq!(g.cell_of(x, f64::INFINITY), None);
        }
    }

    #[test]
    fn grid_cells() {
        let g = Grid {
            origin_x: -100.0,
            origin_y: 50.0,
            cell_size: 10.0,
            cols: 4,
            rows: 3,
        };
        assert_eq!(g.cell_of(-100.0, 50.0), Some((0, 0)));
        assert_eq!(g.cell_of(-60.001, 79.999), Some((3, 2)));
        assert_eq!(g.cell_of(-60.0, 60.0), None);
        assert_eq!(g.cell_of(-100.001, 60.0), None);
        assert_eq!(g.index_of(-85.0, 65.0), Some(5));
        assert_eq!(g.cell_centre(1, 1), (-85.0, 65.0));
    }

    #[test]
    fn map_storage_checked() {
        assert_eq!(
            OccupancyMap::new(4, 3, [0u8; 12]).unwrap_err(),
            MapError::StorageSize {
                expected: 13,
                got: 12
            }
        );
        let m = OccupancyMap::new(4, 3, [0u8; 13]).unwrap();
        assert_eq!(m.count(Cell::Unknown), 12);
        assert_eq!(m.get(4, 0), None);
        assert_eq!(m.get(3, 2), Some(Cell::Unknown));
    }

    #[test]
    fn equality_ignores_the_sentinel() {
        let a = OccupancyMap::from_storage(2, 1, [0u8, 1, 0]).unwrap();
        let b = OccupancyMap::from_storage(2, 1, [0u8, 1, 2]).unwrap();
        let c = OccupancyMap::from_storage(2, 1, [0u8, 2, 0]).unwrap();
        let d = OccupancyMap::from_storage(1, 2, [0u8, 1, 0]).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}
