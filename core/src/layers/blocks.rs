//! Layer cells from kernel cells: the long-term layers keep the map at a coarser grid than the
//! kernel's, one layer cell per square block of `factor x factor` kernel cells.
//!
//! The paper's configuration maps an 8 x 6 m floor at 640 x 480 cells (section 5), 12.5 mm a
//! cell, about one camera pixel each: finer than anything the layers are for. The second paper
//! keeps its long-term map at 0.2 m (its table 1), and robot planners commonly use 0.05 m. At
//! one pixel per cell the kernel's map also carries the speckle of single pixels (one camera's
//! noise decides a cell only that camera sees), and every speckle is a cell the filter, the
//! static layer and the obstacle search must handle in every frame. A block merges those
//! cells by a share rule:
//!
//! - **occupied** when at least one kernel cell of the block is occupied and the occupied
//!   ones are at least `occupied_percent` % of the block's viewed cells (free or occupied);
//! - **free** otherwise, when at least one kernel cell of the block is free;
//! - **unknown** when no kernel cell of the block is viewed.
//!
//! At 100 % ([`BlockRule::for_cell_size`]) this is the paper's rule (eq. 5) for the block as one
//! cell: free when a pixel viewing any part of it sees the floor, occupied only when every viewed
//! cell is; a speckle among free cells leaves its block free. Lower shares call a block occupied
//! when part of it is. With `factor` 1 the layer map is the kernel's map. Blocks at the right and
//! bottom edges may be short; they count the cells they have. [`Blocks::reduce`] is exact for any
//! factor (tested against a cell-by-cell reference); factor 4 on x86-64 takes 16 cells a row at a
//! time.

use crate::map::{Cell, Grid, OccupancyMap};

/// Why a block rule or a reduction cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BlockError {
    /// `factor` is not in `1..=MAX_FACTOR` or `occupied_percent` not in `1..=100`.
    BadRule,
    /// A map has other columns and rows than the reduction.
    Shape {
        /// `(cols, rows)` expected.
        expected: (u32, u32),
        /// `(cols, rows)` given.
        got: (u32, u32),
    },
}

impl core::fmt::Display for BlockError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            BlockError::BadRule => write!(
                f,
                "block rule out of range (factor 1..={MAX_FACTOR}, occupied_percent 1..=100)"
            ),
            BlockError::Shape { expected, got } => write!(
                f,
                "block reduction expects a {}x{} map, {}x{} given",
                expected.0, expected.1, got.0, got.1
            ),
        }
    }
}

impl core::error::Error for BlockError {}

/// The largest block side: block counts stay below 256.
pub const MAX_FACTOR: u8 = 15;

/// How kernel cells merge into layer cells; see the module documentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BlockRule {
    /// Kernel cells along each side of a block.
    pub factor: u8,
    /// Share of a block's viewed cells that must be occupied for the block to be occupied, %.
    pub occupied_percent: u8,
}

impl BlockRule {
    /// The layer map is the kernel's map.
    pub const IDENTITY: BlockRule = BlockRule {
        factor: 1,
        occupied_percent: 100,
    };

    /// The block side that makes layer cells about `layer_cell` world units wide over kernel
    /// cells of `cell`, at least 1 and at most [`MAX_FACTOR`], with the paper's rule for the
    /// block (`occupied_percent` 100): free when one of its cells is free, that is when one
    /// pixel viewing the block sees the floor (eq. 5), occupied only when all its viewed cells
    /// are.
    pub fn for_cell_size(cell: f64, layer_cell: f64) -> BlockRule {
        let f = if cell > 0.0 && layer_cell > cell {
            libm::round(layer_cell / cell)
        } else {
            1.0
        };
        BlockRule {
            factor: f.clamp(1.0, MAX_FACTOR as f64) as u8,
            occupied_percent: 100,
        }
    }

    fn check(&self) -> Result<(), BlockError> {
        if (1..=MAX_FACTOR).contains(&self.factor) && (1..=100).contains(&self.occupied_percent) {
            Ok(())
        } else {
            Err(BlockError::BadRule)
        }
    }

    /// Layer columns and rows over a kernel map of `cols x rows` (short blocks at the edges
    /// count).
    pub fn shape(&self, cols: u32, rows: u32) -> (u32, u32) {
        let f = self.factor.max(1) as u32;
        (cols.div_ceil(f), rows.div_ceil(f))
    }

    /// The layer grid over the kernel grid `g`: same corner, cells `factor` times as wide.
    pub fn grid(&self, g: &Grid) -> Grid {
        let (cols, rows) = self.shape(g.cols, g.rows);
        Grid {
            origin_x: g.origin_x,
            origin_y: g.origin_y,
            cell_size: g.cell_size * self.factor.max(1) as f64,
            cols,
            rows,
        }
    }

    /// The state of a block with `occupied` occupied and `free` free kernel cells.
    #[inline(always)]
    pub fn decide(&self, occupied: u32, free: u32) -> Cell {
        if occupied > 0 && occupied * 100 >= self.occupied_percent as u32 * (occupied + free) {
            Cell::Occupied
        } else if free > 0 {
            Cell::Free
        } else {
            Cell::Unknown
        }
    }
}

impl Default for BlockRule {
    fn default() -> Self {
        BlockRule::IDENTITY
    }
}

/// A square of `side x side` kernel cells from cell `(col, row)`: the cells of one layer cell
/// ([`Blocks::square_of`]), judged as one cell by [`super::height::plane_square_occupied`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Square {
    /// Column of its first cell.
    pub col: u32,
    /// Row of its first cell.
    pub row: u32,
    /// Cells along each side.
    pub side: u32,
}

/// A reduction from kernel maps of one size to layer maps by one [`BlockRule`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Blocks {
    rule: BlockRule,
    cols: u32,
    rows: u32,
    /// For factor 4: the state of every sum `occupied + 32 * free` of a block.
    table4: [u8; TABLE4],
}

/// Entries of [`Blocks`]' table: sums up to `16 + 32 * 16`.
const TABLE4: usize = 32 * 16 + 17;

impl Blocks {
    /// A reduction of `cols x rows` kernel maps by `rule`.
    pub fn new(rule: BlockRule, cols: u32, rows: u32) -> Result<Blocks, BlockError> {
        rule.check()?;
        let mut table4 = [Cell::Unknown as u8; TABLE4];
        for (s, t) in table4.iter_mut().enumerate() {
            *t = rule.decide(s as u32 & 31, s as u32 >> 5) as u8;
        }
        Ok(Blocks {
            rule,
            cols,
            rows,
            table4,
        })
    }

    /// The rule.
    pub fn rule(&self) -> BlockRule {
        self.rule
    }

    /// Layer columns and rows.
    pub fn shape(&self) -> (u32, u32) {
        self.rule.shape(self.cols, self.rows)
    }

    /// Index of the layer cell that holds kernel cell `index` (row-major); `None` outside.
    pub fn block_of(&self, index: usize) -> Option<usize> {
        let cols = self.cols as usize;
        if cols == 0 || index >= cols * self.rows as usize {
            return None;
        }
        let f = self.rule.factor as usize;
        let (lc, _) = self.shape();
        Some((index / cols / f) * lc as usize + (index % cols) / f)
    }

    /// The kernel cells of layer cell `block`, as a square (clipped at the map's edges by
    /// its users); `None` outside.
    pub fn square_of(&self, block: usize) -> Option<Square> {
        let (lc, lr) = self.shape();
        if lc == 0 || block >= lc as usize * lr as usize {
            return None;
        }
        let f = self.rule.factor as u32;
        Some(Square {
            col: (block % lc as usize) as u32 * f,
            row: (block / lc as usize) as u32 * f,
            side: f,
        })
    }

    fn check_maps<A: AsRef<[u8]> + AsMut<[u8]>, B: AsRef<[u8]> + AsMut<[u8]>>(
        &self,
        fine: &OccupancyMap<A>,
        out: &OccupancyMap<B>,
    ) -> Result<(), BlockError> {
        if (fine.cols(), fine.rows()) != (self.cols, self.rows) {
            return Err(BlockError::Shape {
                expected: (self.cols, self.rows),
                got: (fine.cols(), fine.rows()),
            });
        }
        let shape = self.shape();
        if (out.cols(), out.rows()) != shape {
            return Err(BlockError::Shape {
                expected: shape,
                got: (out.cols(), out.rows()),
            });
        }
        Ok(())
    }

    /// Writes the layer map of the kernel map `fine` into `out` (see the module
    /// documentation).
    pub fn reduce<A, B>(
        &self,
        fine: &OccupancyMap<A>,
        out: &mut OccupancyMap<B>,
    ) -> Result<(), BlockError>
    where
        A: AsRef<[u8]> + AsMut<[u8]>,
        B: AsRef<[u8]> + AsMut<[u8]>,
    {
        self.check_maps(fine, out)?;
        let cols = self.cols as usize;
        let rows = self.rows as usize;
        let cells = &fine.as_bytes()[..cols * rows];
        let (lc, lr) = self.shape();
        let dst = out.cells_mut();
        if self.rule.factor == 1 {
            copy_cells(cells, dst);
            return Ok(());
        }
        let f = self.rule.factor as usize;
        for br in 0..lr as usize {
            let band = cells
                .get(br * f * cols..((br + 1) * f).min(rows) * cols)
                .unwrap_or(&[]);
            let line = dst
                .get_mut(br * lc as usize..(br + 1) * lc as usize)
                .unwrap_or(&mut []);
            self.reduce_band(band, line);
        }
        Ok(())
    }

    /// One band of kernel rows (`factor` of them, fewer at the bottom) into one layer row.
    fn reduce_band(&self, band: &[u8], line: &mut [u8]) {
        let cols = self.cols as usize;
        let f = self.rule.factor as usize;
        #[cfg(target_arch = "x86_64")]
        let done = if f == 4 && band.len() == 4 * cols {
            self.reduce_band4_sse2(band, line)
        } else {
            0
        };
        #[cfg(not(target_arch = "x86_64"))]
        let done = 0;
        for (bc, d) in line.iter_mut().enumerate().skip(done) {
            let (c0, c1) = (bc * f, ((bc + 1) * f).min(cols));
            let (mut occ, mut free) = (0u32, 0u32);
            for row in band.chunks(cols) {
                for &v in row.get(c0..c1).unwrap_or(&[]) {
                    occ += (v == Cell::Occupied as u8) as u32;
                    free += (v == Cell::Free as u8) as u32;
                }
            }
            *d = self.rule.decide(occ, free) as u8;
        }
    }

    /// Factor 4, 16 kernel columns (four blocks) at a time with SSE2 (part of every x86-64
    /// CPU); returns the layer cells written, a multiple of four.
    #[cfg(target_arch = "x86_64")]
    fn reduce_band4_sse2(&self, band: &[u8], line: &mut [u8]) -> usize {
        use core::arch::x86_64::{
            __m128i, _mm_and_si128, _mm_cmpeq_epi8, _mm_cvtsi128_si32, _mm_extract_epi16,
            _mm_loadu_si128, _mm_or_si128, _mm_sad_epu8, _mm_set1_epi8, _mm_set_epi32,
            _mm_setzero_si128, _mm_slli_epi16, _mm_sub_epi8,
        };
        let cols = self.cols as usize;
        let (r0, rest) = band.split_at(cols.min(band.len()));
        let (r1, rest) = rest.split_at(cols.min(rest.len()));
        let (r2, r3) = rest.split_at(cols.min(rest.len()));
        let table = &self.table4;
        let mut written = 0;
        for ((((out, a), b), c), d) in line
            .chunks_exact_mut(4)
            .zip(r0.chunks_exact(16))
            .zip(r1.chunks_exact(16))
            .zip(r2.chunks_exact(16))
            .zip(r3.chunks_exact(16))
        {
            // SAFETY: these intrinsics only need SSE2, which every x86-64 CPU has and the
            // x86_64 targets enable; each load reads one 16-byte chunk from `chunks_exact(16)`
            // through its own pointer (unaligned loads). Tested equal to the cell-by-cell
            // rule in `sse2_equals_reference`.
            #[allow(unsafe_code)]
            let sums = unsafe {
                let zero = _mm_setzero_si128();
                let one = _mm_set1_epi8(Cell::Occupied as i8);
                let (mut occ, mut free) = (zero, zero);
                for row in [a, b, c, d] {
                    let v = _mm_loadu_si128(row.as_ptr() as *const __m128i);
                    // cmpeq gives -1 per matching byte: subtracting counts it.
                    occ = _mm_sub_epi8(occ, _mm_cmpeq_epi8(v, one));
                    free = _mm_sub_epi8(free, _mm_cmpeq_epi8(v, zero));
                }
                // Per column byte: occupied (<= 4, bits 0..2) + 32 * free (<= 128, bits 5..7);
                // the 16-bit shift moves no bit across a byte.
                let code = _mm_or_si128(occ, _mm_slli_epi16(free, 5));
                let even = _mm_set_epi32(0, -1, 0, -1);
                let odd = _mm_set_epi32(-1, 0, -1, 0);
                // Sums of bytes 0..4 and 8..12 (blocks 0 and 2), of 4..8 and 12..16 (1 and 3).
                let x = _mm_sad_epu8(_mm_and_si128(code, even), zero);
                let y = _mm_sad_epu8(_mm_and_si128(code, odd), zero);
                [
                    _mm_cvtsi128_si32(x) as usize & 0xFFFF,
                    _mm_cvtsi128_si32(y) as usize & 0xFFFF,
                    _mm_extract_epi16(x, 4) as usize,
                    _mm_extract_epi16(y, 4) as usize,
                ]
            };
            for (o, s) in out.iter_mut().zip(sums) {
                *o = table.get(s).copied().unwrap_or(Cell::Unknown as u8);
            }
            written += 4;
        }
        written
    }
}

/// `dst[i] = Cell::from_byte(src[i])` over the shorter of the two.
fn copy_cells(src: &[u8], dst: &mut [u8]) {
    // 64-bit cores vectorise the plain loop, 16 bytes an instruction; a 32-bit core without
    // vector units goes faster four bytes at a time.
    #[cfg(not(target_pointer_width = "32"))]
    copy_cells_each(src, dst);
    #[cfg(target_pointer_width = "32")]
    copy_cells_words(src, dst);
}

/// [`copy_cells`] byte by byte: `from_byte` is `min(b, 2)`.
#[cfg_attr(target_pointer_width = "32", allow(dead_code))]
fn copy_cells_each(src: &[u8], dst: &mut [u8]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = s.min(Cell::Unknown as u8);
    }
}

/// [`copy_cells`] four bytes at a time where all four are cells already (0, 1 or 2, as every
/// kernel map's are), byte by byte elsewhere.
#[cfg_attr(not(target_pointer_width = "32"), allow(dead_code))]
fn copy_cells_words(src: &[u8], dst: &mut [u8]) {
    const HIGH: u32 = 0xFCFC_FCFC;
    const LOW: u32 = 0x0101_0101;
    let n = src.len().min(dst.len());
    let (src, dst) = (&src[..n], &mut dst[..n]);
    let mut d4 = dst.chunks_exact_mut(4);
    let mut s4 = src.chunks_exact(4);
    for (d, s) in (&mut d4).zip(&mut s4) {
        let w = u32::from_le_bytes([s[0], s[1], s[2], s[3]]);
        // A byte is a cell unless a bit above the two low ones is set, or both are (3).
        if w & HIGH == 0 && w & (w >> 1) & LOW == 0 {
            d.copy_from_slice(s);
        } else {
            copy_cells_each(s, d);
        }
    }
    copy_cells_each(s4.remainder(), d4.into_remainder());
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both copies of factor 1 are `Cell::from_byte` on every byte: every byte value, in
    /// every position of every length.
    #[test]
    fn copy_cells_is_from_byte() {
        for v in 0..=255u8 {
            let src: [u8; 23] =
                core::array::from_fn(|i| if i % 7 == 3 { v } else { (i % 3) as u8 });
            for n in 0..=src.len() {
                for copy in [copy_cells, copy_cells_each, copy_cells_words] {
                    let mut dst = [0xAAu8; 23];
                    copy(&src[..n], &mut dst);
                    for i in 0..23 {
                        let want = if i < n {
                            Cell::from_byte(src[i]) as u8
                        } else {
                            0xAA
                        };
                        assert_eq!(dst[i], want, "{v} {n} {i}");
                    }
                }
            }
        }
    }
    extern crate std;
    use std::vec;
    use std::vec::Vec;

    /// The rule cell by cell, from the definition.
    fn reference(fine: &[u8], cols: usize, rows: usize, rule: BlockRule) -> Vec<u8> {
        let f = rule.factor as usize;
        let (lc, lr) = (cols.div_ceil(f), rows.div_ceil(f));
        let mut out = vec![0u8; lc * lr];
        for br in 0..lr {
            for bc in 0..lc {
                let (mut o, mut fr) = (0, 0);
                for r in br * f..((br + 1) * f).min(rows) {
                    for c in bc * f..((bc + 1) * f).min(cols) {
                        match Cell::from_byte(fine[r * cols + c]) {
                            Cell::Occupied => o += 1,
                            Cell::Free => fr += 1,
                            Cell::Unknown => {}
                        }
                    }
                }
                out[br * lc + bc] = rule.decide(o, fr) as u8;
            }
        }
        out
    }

    fn random_map(cols: u32, rows: u32, seed: u64) -> OccupancyMap<Vec<u8>> {
        let mut rnd = crate::layers::xorshift(seed | 1);
        let bytes: Vec<u8> = (0..cols * rows + 1)
            .map(|_| {
                let s = rnd();
                // Mostly cell values, some stray bytes (unknown).
                match s % 16 {
                    0..=6 => 0,
                    7..=12 => 1,
                    13 | 14 => 2,
                    _ => (s >> 8) as u8,
                }
            })
            .collect();
        OccupancyMap::from_storage(cols, rows, bytes).unwrap()
    }

    fn reduce(fine: &OccupancyMap<Vec<u8>>, rule: BlockRule) -> Vec<u8> {
        let b = Blocks::new(rule, fine.cols(), fine.rows()).unwrap();
        let (lc, lr) = b.shape();
        let mut out = OccupancyMap::new(lc, lr, vec![0; (lc * lr + 1) as usize]).unwrap();
        b.reduce(fine, &mut out).unwrap();
        out.as_bytes()[..(lc * lr) as usize].to_vec()
    }

    #[test]
    fn sse2_equals_reference() {
        // Factor 4 on whole 16-column chunks (the SSE2 path), with a short tail of columns
        // and rows (the scalar path), at several shares.
        for (cols, rows) in [(64, 32), (70, 30), (16, 4), (3, 5)] {
            for pct in [1, 25, 50, 100] {
                let rule = BlockRule {
                    factor: 4,
                    occupied_percent: pct,
                };
                let m = random_map(cols, rows, cols as u64 * 31 + pct as u64);
                assert_eq!(
                    reduce(&m, rule),
                    reference(m.as_bytes(), cols as usize, rows as usize, rule),
                    "{cols}x{rows} at {pct}%"
                );
            }
        }
    }

    #[test]
    fn every_factor_equals_reference() {
        for factor in 1..=MAX_FACTOR {
            let rule = BlockRule {
                factor,
                occupied_percent: 50,
            };
            let m = random_map(37, 23, factor as u64);
            assert_eq!(
                reduce(&m, rule),
                reference(m.as_bytes(), 37, 23, rule),
                "factor {factor}"
            );
        }
    }

    #[test]
    fn the_share_rule() {
        let r = BlockRule {
            factor: 4,
            occupied_percent: 50,
        };
        assert_eq!(r.decide(0, 0), Cell::Unknown);
        assert_eq!(r.decide(0, 16), Cell::Free);
        assert_eq!(r.decide(7, 9), Cell::Free);
        assert_eq!(r.decide(8, 8), Cell::Occupied);
        // Of the viewed cells: one occupied cell among unknown ones is occupied.
        assert_eq!(r.decide(1, 0), Cell::Occupied);
        // A lone speckle in an empty block is gone.
        let mut m = OccupancyMap::new(8, 8, vec![0; 65]).unwrap();
        m.cells_mut().fill(Cell::Free as u8);
        m.cells_mut()[9] = Cell::Occupied as u8;
        for i in [36, 37, 44, 45, 46, 52, 53, 54] {
            m.cells_mut()[i] = Cell::Occupied as u8;
        }
        assert_eq!(reduce(&m, r), vec![0, 0, 0, 1]);
    }

    #[test]
    fn indices_grid_and_errors() {
        let b = Blocks::new(BlockRule::for_cell_size(12.5, 50.0), 10, 6).unwrap();
        assert_eq!(b.rule().factor, 4);
        assert_eq!(b.shape(), (3, 2));
        assert_eq!(b.block_of(0), Some(0));
        assert_eq!(b.block_of(9), Some(2));
        assert_eq!(b.block_of(4 * 10 + 5), Some(4));
        assert_eq!(b.block_of(60), None);
        let sq = |col, row| Some(Square { col, row, side: 4 });
        assert_eq!(b.square_of(0), sq(0, 0));
        assert_eq!(b.square_of(5), sq(8, 4));
        assert_eq!(b.square_of(6), None);
        let g = Grid {
            origin_x: -1.0,
            origin_y: 2.0,
            cell_size: 12.5,
            cols: 10,
            rows: 6,
        };
        let lg = b.rule().grid(&g);
        assert_eq!((lg.cols, lg.rows, lg.cell_size), (3, 2, 50.0));
        assert_eq!((lg.origin_x, lg.origin_y), (-1.0, 2.0));
        assert_eq!(BlockRule::for_cell_size(50.0, 50.0).factor, 1);
        assert_eq!(BlockRule::for_cell_size(1.0, 1000.0).factor, MAX_FACTOR);
        for bad in [(0, 50), (16, 50), (4, 0), (4, 101)] {
            let rule = BlockRule {
                factor: bad.0,
                occupied_percent: bad.1,
            };
            assert_eq!(Blocks::new(rule, 8, 8), Err(BlockError::BadRule));
        }
        let fine = OccupancyMap::new(8, 8, vec![0; 65]).unwrap();
        let mut out = OccupancyMap::new(3, 2, vec![0; 7]).unwrap();
        assert_eq!(
            b.reduce(&fine, &mut out),
            Err(BlockError::Shape {
                expected: (10, 6),
                got: (8, 8)
            })
        );
        assert!(!std::format!("{}", BlockError::BadRule).is_empty());
    }
}
