//! Evidence bitmaps: what a camera, or a capture node with several cameras, contributes to a
//! map, in a form that fuses by bitwise OR (paper, equation 5 split over cameras).
//!
//! Equation 5 makes a cell free when *any* pixel viewing it sees the floor, and the map
//! distinguishes cells some pixel views (occupied unless free) from cells none views
//! (unknown). Both are disjunctions over pixels, so they can be computed per camera or per
//! node and fused later: `seen = OR seen_i`, `free = OR free_i`, then a cell is free if `free`,
//! occupied if `seen` and not `free`, unknown otherwise. The fusion is order-independent and
//! the fused map equals the map computed from all cameras at once (tested). This is what lets
//! several capture boards, each with its own cameras, build one map.
//!
//! Storage is the caller's: [`Evidence::storage_len`] bytes, the `seen` bits of every cell
//! (bit `i % 8` of byte `i / 8`) followed by the `free` bits.

use crate::luts::Lut;
use crate::map::{Cell, OccupancyMap};

/// Why evidence cannot be built, fused or turned into a map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EvidenceError {
    /// The storage is not [`Evidence::storage_len`] bytes.
    StorageSize {
        /// Bytes required.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// Two evidence sets, or evidence and a map, have different cell counts.
    CellCount {
        /// Cells of this evidence.
        expected: usize,
        /// Cells of the other side.
        got: usize,
    },
    /// The camera index is not one of the LUT's.
    Camera(usize),
    /// A live image or background of this camera does not have the camera's size.
    ImageSize(usize),
}

impl core::fmt::Display for EvidenceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            EvidenceError::StorageSize { expected, got } => write!(
                f,
                "evidence storage holds {got} bytes, {expected} are needed (2 bits per cell)"
            ),
            EvidenceError::CellCount { expected, got } => {
                write!(f, "evidence for {expected} cells cannot take {got} cells")
            }
            EvidenceError::Camera(c) => write!(f, "the LUT has no camera {c}"),
            EvidenceError::ImageSize(c) => {
                write!(f, "camera {c}: image size differs from the LUT's")
            }
        }
    }
}

impl core::error::Error for EvidenceError {}

/// The `seen` and `free` bits of every cell over caller storage.
#[derive(Debug, Clone)]
pub struct Evidence<S> {
    cells: usize,
    bits: S,
}

impl<S: AsRef<[u8]> + AsMut<[u8]>> Evidence<S> {
    /// Bytes of storage for `cells` cells: two bit planes of `ceil(cells / 8)` bytes.
    pub const fn storage_len(cells: usize) -> usize {
        2 * cells.div_ceil(8)
    }

    /// Wraps `storage` as evidence for `cells` cells with no cell seen and none free.
    pub fn new(cells: usize, mut storage: S) -> Result<Self, EvidenceError> {
        let expected = Self::storage_len(cells);
        let got = storage.as_ref().len();
        if got != expected {
            return Err(EvidenceError::StorageSize { expected, got });
        }
        storage.as_mut().fill(0);
        Ok(Evidence {
            cells,
            bits: storage,
        })
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.cells
    }

    /// Clears every bit.
    pub fn clear(&mut self) {
        self.bits.as_mut().fill(0);
    }

    fn plane_len(&self) -> usize {
        self.cells.div_ceil(8)
    }

    fn set(&mut self, plane: usize, cell: usize) {
        let off = plane * self.plane_len() + cell / 8;
        if cell < self.cells {
            if let Some(b) = self.bits.as_mut().get_mut(off) {
                *b |= 1 << (cell % 8);
            }
        }
    }

    fn get(&self, plane: usize, cell: usize) -> bool {
        cell < self.cells
            && self
                .bits
                .as_ref()
                .get(plane * self.plane_len() + cell / 8)
                .is_some_and(|b| b & (1 << (cell % 8)) != 0)
    }

    /// Whether some pixel of the evidence's cameras views `cell`.
    pub fn seen(&self, cell: usize) -> bool {
        self.get(0, cell)
    }

    /// Whether some pixel of the evidence's cameras views `cell` and sees the floor.
    pub fn free(&self, cell: usize) -> bool {
        self.get(1, cell)
    }

    /// Marks `cell` seen, and free when `free` (bits already set stay set).
    pub fn mark(&mut self, cell: usize, free: bool) {
        self.set(0, cell);
        if free {
            self.set(1, cell);
        }
    }

    /// The raw bit planes (`seen`, then `free`), as sent between nodes.
    pub fn as_bytes(&self) -> &[u8] {
        self.bits.as_ref()
    }

    /// Adds the evidence of camera `camera` of `lut` from its live image and background
    /// (equations 4 and 5 for that camera's pixels alone, walking its `L_I` and then its extra
    /// mappings, with the LUT's threshold).
    pub fn add_camera(
        &mut self,
        lut: &Lut<'_>,
        camera: usize,
        live: &[u8],
        background: &[u8],
    ) -> Result<(), EvidenceError> {
        self.check_cells(lut.cell_count())?;
        let (Some(table), Some(info)) = (lut.image_cells(camera), lut.camera(camera)) else {
            return Err(EvidenceError::Camera(camera));
        };
        if live.len() != info.pixel_count() || background.len() != info.pixel_count() {
            return Err(EvidenceError::ImageSize(camera));
        }
        let tau = info.threshold;
        for (cell, (&l, &b)) in table.zip(live.iter().zip(background)) {
            // The sentinel (cell count) is past the last cell: `mark` ignores it.
            self.mark(cell as usize, l.abs_diff(b) <= tau);
        }
        for (p, cell) in lut.extras(camera).into_iter().flat_map(|x| x.iter()) {
            if let (Some(&l), Some(&b)) = (live.get(p as usize), background.get(p as usize)) {
                self.mark(cell as usize, l.abs_diff(b) <= tau);
            }
        }
        Ok(())
    }

    /// Adds the evidence a finished map carries: every cell not unknown is seen, every free
    /// cell free. A node's streaming kernel fed only its own cameras gives its evidence so.
    pub fn add_map<T: AsRef<[u8]> + AsMut<[u8]>>(
        &mut self,
        map: &OccupancyMap<T>,
    ) -> Result<(), EvidenceError> {
        self.check_cells(map.cell_count())?;
        for (i, c) in map.cells().enumerate() {
            match c {
                Cell::Free => self.mark(i, true),
                Cell::Occupied => self.mark(i, false),
                Cell::Unknown => {}
            }
        }
        Ok(())
    }

    /// Fuses `other` into `self`: bitwise OR of both planes (order-independent).
    pub fn merge<T: AsRef<[u8]> + AsMut<[u8]>>(
        &mut self,
        other: &Evidence<T>,
    ) -> Result<(), EvidenceError> {
        self.check_cells(other.cells)?;
        for (a, b) in self.bits.as_mut().iter_mut().zip(other.bits.as_ref()) {
            *a |= b;
        }
        Ok(())
    }

    /// Writes the map the evidence implies: free if `free`, occupied if `seen`, else unknown.
    pub fn write_map<T: AsRef<[u8]> + AsMut<[u8]>>(
        &self,
        map: &mut OccupancyMap<T>,
    ) -> Result<(), EvidenceError> {
        self.check_cells(map.cell_count())?;
        let cells = self.cells;
        let store = map.storage_mut();
        for (i, m) in store.iter_mut().enumerate().take(cells) {
            *m = if self.free(i) {
                Cell::Free as u8
            } else if self.seen(i) {
                Cell::Occupied as u8
            } else {
                Cell::Unknown as u8
            };
        }
        Ok(())
    }

    fn check_cells(&self, got: usize) -> Result<(), EvidenceError> {
        if got != self.cells {
            return Err(EvidenceError::CellCount {
                expected: self.cells,
                got,
            });
        }
        Ok(())
    }
}

/// The evidence storage length for a LUT's map, as [`Evidence::storage_len`].
pub fn storage_len_for(lut: &Lut<'_>) -> usize {
    2 * lut.cell_count().div_ceil(8)
}

#[cfg(test)]
mod tests;
