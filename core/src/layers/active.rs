//! One pass over the cells for the temporal filter, the static layer and the obstacle mask,
//! skipping the cells that cannot change, so that the layers cost at most a fifth of the
//! kernel's time per frame.
//!
//! The map is cut into words of 64 cells of a row (`cols.div_ceil(64)` words a row, the last
//! one short), each of eight groups of eight cells. Per word the update keeps the bit masks
//! of the last frame's free and occupied cells, which of its groups are *quiet*, and the word
//! of the obstacle mask (occupied in the frame and not static, what
//! [`super::obstacles::ObstacleSet::extract_mask`] reads).
//!
//! A cell's next state (log-odds, static word) depends only on its state and on what the frame says
//! about it (free, occupied, unknown). After a group is updated, it is quiet when every cell is at
//! a fixed point: one more frame saying the same leaves it unchanged. A free cell at the free
//! clamp, a furniture cell static at the occupied clamp and a cell no pixel views are fixed points;
//! a person's cells counting towards static are not. Each frame the free and occupied masks of a
//! word are taken from the map (sixteen cells at a time with SSE2, four elsewhere); a quiet group
//! whose masks equal the last frame's is skipped, nothing in it can change, and its active cells
//! and obstacle bits stay as they are (a word with no group to update costs a few operations). This
//! is exact: the layers equal those of [`TemporalFilter::update`] followed by
//! [`StaticLayer::update`] (tested on random sequences).
//!
//! The filter and static layer are each remembered by a change counter: when either was
//! changed by anything else since the last update (its own `update`, `load`, `clear`,
//! `pin_static`), or the frame is not trusted, every word is processed again. Use one
//! [`ActiveUpdate`] with one filter and one static layer.

use super::filter::{FilterParams, TemporalFilter, NEVER_SEEN};
use super::statics::{StaticLayer, StaticReport, COUNT, PINNED, STATIC};
use crate::map::{Cell, OccupancyMap};

/// Why an update cannot run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ActiveError {
    /// A map, the filter, the static layer or the storage has the wrong size.
    Size {
        /// Cells (or, for the storage, words) expected.
        expected: usize,
        /// Cells (or words) given.
        got: usize,
    },
    /// A map has other columns and rows than the update.
    Shape {
        /// `(cols, rows)` of the update.
        expected: (u32, u32),
        /// `(cols, rows)` of the map.
        got: (u32, u32),
    },
}

impl core::fmt::Display for ActiveError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            ActiveError::Size { expected, got } => {
                write!(
                    f,
                    "layer update expects {expected} cells or words, {got} given"
                )
            }
            ActiveError::Shape { expected, got } => write!(
                f,
                "layer update is for a {}x{} map, {}x{} given",
                expected.0, expected.1, got.0, got.1
            ),
        }
    }
}

impl core::error::Error for ActiveError {}

/// What one update did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ActiveReport {
    /// The static layer's changes (zero when the frame was not trusted).
    pub statics: StaticReport,
    /// Words of 64 cells in the map.
    pub words: u32,
    /// Of those, words skipped as quiet (every group).
    pub skipped: u32,
}

/// The words of the four per-word arrays.
const ARRAYS: usize = 4;

/// The combined update of the active and static layers over caller storage (`u64` words,
/// [`ActiveUpdate::storage_len`] of them); see the module documentation.
#[derive(Debug, Clone)]
pub struct ActiveUpdate<W> {
    cols: u32,
    rows: u32,
    wpr: usize,
    words: W,
    /// Change counters of the filter and the static layer after the last update.
    seen: Option<(u32, u32)>,
    static_cells: u32,
}

/// Bit `g` set when byte `g` of `x` is not zero.
#[inline(always)]
fn any_per_byte(x: u64) -> u8 {
    const L: u64 = 0x0101_0101_0101_0101;
    const PACK: u64 = 0x0102_0408_1020_4080;
    let mut t = x;
    t |= t >> 4;
    t |= t >> 2;
    t |= t >> 1;
    ((t & L).wrapping_mul(PACK) >> 56) as u8
}

/// Free and occupied masks of up to 64 cell bytes.
#[inline]
fn masks(seg: &[u8]) -> (u64, u64) {
    #[cfg(target_arch = "x86_64")]
    if let Ok(full) = <&[u8; 64]>::try_from(seg) {
        return masks64_sse2(full);
    }
    masks_portable(seg)
}

/// [`masks`] four bytes at a time in 32-bit words, for any target and length (a 32-bit core
/// has no 64-bit arithmetic to spare).
#[inline]
fn masks_portable(seg: &[u8]) -> (u64, u64) {
    let (lo, hi) = seg.split_at(seg.len().min(32));
    let (f0, o0) = masks32(lo);
    let (f1, o1) = masks32(hi);
    (f0 as u64 | (f1 as u64) << 32, o0 as u64 | (o1 as u64) << 32)
}

/// Free and occupied masks of up to 32 cell bytes (bit `k` for byte `k`).
#[inline]
fn masks32(seg: &[u8]) -> (u32, u32) {
    let (mut free, mut occ) = (0u32, 0u32);
    let mut quads = seg.chunks_exact(4);
    let mut shift = 0;
    for q in &mut quads {
        let (f, o) = masks4(u32::from_le_bytes([q[0], q[1], q[2], q[3]]));
        free |= f << shift;
        occ |= o << shift;
        shift += 4;
    }
    for &b in quads.remainder() {
        free |= ((b == Cell::Free as u8) as u32) << shift;
        occ |= ((b == Cell::Occupied as u8) as u32) << shift;
        shift += 1;
    }
    (free, occ)
}

/// Free and occupied bits (bits 0 to 3) of four cell bytes in a little-endian word.
#[inline(always)]
fn masks4(v: u32) -> (u32, u32) {
    const L: u32 = 0x0101_0101;
    if v & 0xFCFC_FCFC == 0 {
        // Every byte is 0..=3: free is 0 (neither low bit), occupied is 1.
        (pack4(!(v | (v >> 1)) & L), pack4(v & !(v >> 1) & L))
    } else {
        let (mut f, mut o) = (0, 0);
        for (k, x) in v.to_le_bytes().into_iter().enumerate() {
            f |= ((x == Cell::Free as u8) as u32) << k;
            o |= ((x == Cell::Occupied as u8) as u32) << k;
        }
        (f, o)
    }
}

/// Bytes of 0 or 1 in a little-endian word packed into bits 0 to 3: the multiply puts byte
/// `k` at bit `24 + k`, and no two partial products meet there.
#[inline(always)]
fn pack4(x: u32) -> u32 {
    (x.wrapping_mul(0x0102_0408) >> 24) & 0xF
}

/// [`masks`] of 64 bytes, 16 compared per instruction (SSE2, part of every x86-64 CPU).
#[cfg(target_arch = "x86_64")]
#[inline]
fn masks64_sse2(seg: &[u8; 64]) -> (u64, u64) {
    use core::arch::x86_64::{
        _mm_cmpeq_epi8, _mm_movemask_epi8, _mm_set1_epi8, _mm_set_epi64x, _mm_setzero_si128,
    };
    let (mut free, mut occ) = (0u64, 0u64);
    for (k, w) in seg.chunks_exact(16).enumerate() {
        let half = |o: usize| {
            let mut b = [0u8; 8];
            for (d, s) in b.iter_mut().zip(w.iter().skip(o)) {
                *d = *s;
            }
            i64::from_le_bytes(b)
        };
        let (lo, hi) = (half(0), half(8));
        // SAFETY: these intrinsics only need SSE2, which every x86-64 CPU has and the
        // x86_64 targets enable; they read no memory (the bytes come in as values). Tested
        // equal to the portable path in `masks_of_cell_bytes`.
        #[allow(unsafe_code)]
        let (f, o) = unsafe {
            let v = _mm_set_epi64x(hi, lo);
            let f = _mm_movemask_epi8(_mm_cmpeq_epi8(v, _mm_setzero_si128()));
            let o = _mm_movemask_epi8(_mm_cmpeq_epi8(v, _mm_set1_epi8(Cell::Occupied as i8)));
            (f as u16 as u64, o as u16 as u64)
        };
        free |= f << (16 * k);
        occ |= o << (16 * k);
    }
    (free, occ)
}

/// The parameters of one update, flat.
struct Consts {
    miss: i8,
    hit: i8,
    clamp_min: i8,
    clamp_max: i8,
    threshold: i8,
    sf: u16,
    rf: u16,
}

impl Consts {
    /// The filter's parameters `p` with the static layer's frames `sf` (to become static)
    /// and `rf` (to be released).
    fn new(p: &FilterParams, sf: u16, rf: u16) -> Consts {
        Consts {
            miss: p.miss,
            hit: p.hit,
            clamp_min: p.clamp_min,
            clamp_max: p.clamp_max,
            threshold: p.threshold,
            sf,
            rf,
        }
    }
}

/// One cell after one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct CellUpdate {
    log_odds: i8,
    active: u8,
    word: u16,
    /// One more frame saying the same would change nothing.
    fixed: bool,
    /// Occupied in the frame and not static.
    obstacle: bool,
    became: bool,
    released: bool,
    is_static: bool,
}

/// Sums over the cells of a word.
#[derive(Default)]
struct Tally {
    unfixed: u8,
    became: u8,
    released: u8,
    statics: u8,
}

/// The filter ([`super::filter`]) and static ([`super::statics`]) update of one cell: the
/// same results as the two separate updates (tested). A cell is fixed when its log-odds sit
/// at the clamp the frame pushes towards (or the frame says unknown) and its static run
/// counter would neither count nor reset to a new value.
#[inline(always)]
fn cell(l: i8, s: u16, c: u8, k: &Consts) -> CellUpdate {
    // On a 32-bit core, without vector units, the selects cost some seventy instructions a
    // cell; most cells of a group that must be updated are resting, and take a few.
    #[cfg(target_pointer_width = "32")]
    if let Some(r) = resting(l, s, c, k) {
        return r;
    }
    cell_selects(l, s, c, k)
}

/// The common cell of a group that must be updated: said free, at the free clamp, never
/// counted towards static. It stays as it is and is fixed: what [`cell_selects`] gives for it
/// under checked parameters (miss < 0, clamp_min above NEVER_SEEN and below the threshold,
/// static frames >= 1; tested on every such cell). `None` for any other cell.
#[inline(always)]
// Unused on 64-bit cores, which vectorise the selects (measured on x86-64).
#[cfg_attr(not(target_pointer_width = "32"), allow(dead_code))]
fn resting(l: i8, s: u16, c: u8, k: &Consts) -> Option<CellUpdate> {
    (c == Cell::Free as u8 && l == k.clamp_min && s == 0).then_some(CellUpdate {
        log_odds: l,
        active: Cell::Free as u8,
        word: 0,
        fixed: true,
        obstacle: false,
        became: false,
        released: false,
        is_static: false,
    })
}

/// [`cell`] as selects only, so that a word's loop is vectorised on 64-bit cores (measured
/// on x86-64).
#[inline(always)]
fn cell_selects(l: i8, s: u16, c: u8, k: &Consts) -> CellUpdate {
    let is_free = c == Cell::Free as u8;
    let is_occ = c == Cell::Occupied as u8;
    let d = if is_free {
        k.miss
    } else if is_occ {
        k.hit
    } else {
        0
    };
    let base = if l == NEVER_SEEN { 0 } else { l };
    let v = base.saturating_add(d).max(k.clamp_min).min(k.clamp_max);
    let l1 = if d == 0 { l } else { v };
    let a1 = if l1 == NEVER_SEEN {
        Cell::Unknown as u8
    } else if l1 > k.threshold {
        Cell::Occupied as u8
    } else {
        Cell::Free as u8
    };
    let (af, ao) = (a1 == Cell::Free as u8, a1 == Cell::Occupied as u8);
    let st = s & STATIC != 0;
    let pinned = s & PINNED != 0;
    let n = s & COUNT;
    let inc = if st { af } else { ao };
    let reset = if st { ao } else { af };
    let n1 = if inc {
        n + 1
    } else if reset {
        0
    } else {
        n
    };
    let hit_limit = n1 >= if st { k.rf } else { k.sf };
    let moved = if st {
        if hit_limit {
            0
        } else {
            STATIC | n1
        }
    } else if hit_limit {
        STATIC
    } else {
        n1
    };
    let s1 = if pinned { s } else { moved };
    let st1 = s1 & STATIC != 0;
    let filter_fixed = d == 0 || (is_free && l1 == k.clamp_min) || (is_occ && l1 == k.clamp_max);
    let inc1 = if st1 { af } else { ao };
    let reset1 = if st1 { ao } else { af };
    let static_fixed = s1 & PINNED != 0 || (!inc1 && (!reset1 || s1 & COUNT == 0));
    CellUpdate {
        log_odds: l1,
        active: a1,
        word: s1,
        fixed: filter_fixed && static_fixed,
        obstacle: is_occ && !st1,
        became: !pinned && !st && hit_limit,
        released: !pinned && st && hit_limit,
        is_static: st1,
    }
}

impl<W: AsRef<[u64]> + AsMut<[u64]>> ActiveUpdate<W> {
    /// Words of storage a `cols x rows` map needs.
    pub const fn storage_len(cols: u32, rows: u32) -> usize {
        ARRAYS * rows as usize * (cols as usize).div_ceil(64)
    }

    /// An update for a `cols x rows` map over `storage` ([`Self::storage_len`] words).
    pub fn new(cols: u32, rows: u32, mut storage: W) -> Result<Self, ActiveError> {
        let expected = Self::storage_len(cols, rows);
        let got = storage.as_ref().len();
        if got != expected {
            return Err(ActiveError::Size { expected, got });
        }
        storage.as_mut().fill(0);
        Ok(ActiveUpdate {
            cols,
            rows,
            wpr: (cols as usize).div_ceil(64),
            words: storage,
            seen: None,
            static_cells: 0,
        })
    }

    /// Words per row of [`ActiveUpdate::obstacle_mask`].
    pub fn words_per_row(&self) -> usize {
        self.wpr
    }

    /// The cells occupied in the last trusted frame and not static, one bit per cell, rows of
    /// [`ActiveUpdate::words_per_row`] words: the input of
    /// [`super::obstacles::ObstacleSet::extract_mask`].
    pub fn obstacle_mask(&self) -> &[u64] {
        let n = self.rows as usize * self.wpr;
        self.words.as_ref().get(2 * n..3 * n).unwrap_or(&[])
    }

    /// One frame: the map `map` into `filter` (the active layer written to `active`) and, if
    /// `trusted`, into `statics` and the obstacle mask. An untrusted frame (a camera
    /// re-learning its background) is [`TemporalFilter::update_free_only`], leaving the
    /// static layer and the mask as they are.
    pub fn update<M, A, F, S>(
        &mut self,
        map: &OccupancyMap<M>,
        filter: &mut TemporalFilter<F>,
        statics: &mut StaticLayer<S>,
        active: &mut OccupancyMap<A>,
        trusted: bool,
    ) -> Result<ActiveReport, ActiveError>
    where
        M: AsRef<[u8]> + AsMut<[u8]>,
        A: AsRef<[u8]> + AsMut<[u8]>,
        F: AsRef<[i8]> + AsMut<[i8]>,
        S: AsRef<[u16]> + AsMut<[u16]>,
    {
        let cols = self.cols as usize;
        let cells = cols * self.rows as usize;
        for m in [(map.cols(), map.rows()), (active.cols(), active.rows())] {
            if m != (self.cols, self.rows) {
                return Err(ActiveError::Shape {
                    expected: (self.cols, self.rows),
                    got: m,
                });
            }
        }
        for got in [
            map.cell_count(),
            active.cell_count(),
            filter.log_odds().len(),
            statics.cell_count(),
        ] {
            if got != cells {
                return Err(ActiveError::Size {
                    expected: cells,
                    got,
                });
            }
        }
        let n = self.rows as usize * self.wpr;
        let mut report = ActiveReport {
            words: n as u32,
            ..ActiveReport::default()
        };
        if !trusted {
            filter
                .update_free_only(map, active)
                .map_err(|_| ActiveError::Size {
                    expected: cells,
                    got: map.cell_count(),
                })?;
            self.seen = None;
            return Ok(report);
        }
        let valid = self.seen == Some((filter.generation(), statics.generation()));
        let p = filter.params();
        let (sf, rf) = statics.frames();
        let k = Consts::new(&p, sf, rf);
        let words = self.words.as_mut();
        let (prev_free, rest) = words.split_at_mut(n);
        let (prev_occ, rest) = rest.split_at_mut(n);
        let (obstacle, quiet) = rest.split_at_mut(n);
        let lo = filter.log_odds_quiet();
        let st = statics.words_quiet();
        let out = active.cells_mut();
        let bytes = map.as_bytes();
        let mut static_cells = 0u32;
        let mut idx = 0usize;
        for (row, line) in bytes.chunks_exact(cols.max(1)).enumerate() {
            let base = row * cols;
            for (w, seg) in line.chunks(64).enumerate() {
                let (free, occ) = masks(seg);
                let (Some(pf), Some(po), Some(ob), Some(q)) = (
                    prev_free.get_mut(idx),
                    prev_occ.get_mut(idx),
                    obstacle.get_mut(idx),
                    quiet.get_mut(idx),
                ) else {
                    break;
                };
                idx += 1;
                // Groups of eight cells to update: those whose cells the frame says
                // differently from the last, and those not at a fixed point.
                let groups = (seg.len().div_ceil(8) as u32).min(8);
                let all = ((1u32 << groups) - 1) as u8;
                let changed = any_per_byte((free ^ *pf) | (occ ^ *po));
                let mut need = if valid {
                    (changed | !(*q as u8)) & all
                } else {
                    all
                };
                *pf = free;
                *po = occ;
                if need == 0 {
                    report.skipped += 1;
                    continue;
                }
                let mut quiet_bits = if valid { *q as u8 } else { 0 };
                let mut obst = *ob;
                let word_start = base + 64 * w;
                while need != 0 {
                    let g = need.trailing_zeros() as usize;
                    need &= need - 1;
                    let a = word_start + 8 * g;
                    let b = (a + 8).min(word_start + seg.len());
                    let (Some(l), Some(s), Some(o), Some(c8)) = (
                        lo.get_mut(a..b),
                        st.get_mut(a..b),
                        out.get_mut(a..b),
                        seg.get(8 * g..8 * g + (b - a)),
                    ) else {
                        break;
                    };
                    let mut tally = Tally::default();
                    let mut bits = [0u8; 8];
                    for ((((l, s), o), &c), bit) in l
                        .iter_mut()
                        .zip(s.iter_mut())
                        .zip(o.iter_mut())
                        .zip(c8)
                        .zip(bits.iter_mut())
                    {
                        let r = cell(*l, *s, c, &k);
                        *l = r.log_odds;
                        *o = r.active;
                        *s = r.word;
                        *bit = r.obstacle as u8;
                        tally.unfixed |= !r.fixed as u8;
                        tally.became += r.became as u8;
                        tally.released += r.released as u8;
                        tally.statics += r.is_static as u8;
                    }
                    report.statics.became_static += tally.became as u32;
                    report.statics.released += tally.released as u32;
                    static_cells += tally.statics as u32;
                    let ob8 = (pack4(u32::from_le_bytes([bits[0], bits[1], bits[2], bits[3]]))
                        | pack4(u32::from_le_bytes([bits[4], bits[5], bits[6], bits[7]])) << 4)
                        as u64;
                    obst = (obst & !(0xFFu64 << (8 * g))) | (ob8 << (8 * g));
                    let bit = 1u8 << g;
                    quiet_bits = if tally.unfixed == 0 {
                        quiet_bits | bit
                    } else {
                        quiet_bits & !bit
                    };
                }
                *ob = obst;
                *q = quiet_bits as u64;
            }
        }
        self.static_cells = if valid {
            (self.static_cells + report.statics.became_static)
                .saturating_sub(report.statics.released)
        } else {
            static_cells
        };
        report.statics.static_cells = self.static_cells;
        self.seen = Some((filter.generation(), statics.generation()));
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layers::filter::FilterParams;
    extern crate std;
    use std::vec;
    use std::vec::Vec;

    #[test]
    fn masks_of_cell_bytes() {
        let seg: Vec<u8> = (0..64u32).map(|i| (i % 3) as u8).collect();
        let (f, o) = masks(&seg);
        for i in 0..64 {
            assert_eq!(f >> i & 1 == 1, i % 3 == 0, "free {i}");
            assert_eq!(o >> i & 1 == 1, i % 3 == 1, "occupied {i}");
        }
        // Other byte values are unknown; a short segment has no bits past its end.
        let (f, o) = masks(&[0, 1, 7, 0xFF, 1, 0, 3, 2, 1, 0]);
        assert_eq!((f, o), (0b10_0010_0001, 0b01_0001_0010));
        assert_eq!(any_per_byte(0x8000_0000_0100_0000), 0b1000_1000);
        assert_eq!(any_per_byte(0), 0);
        // Every byte value in every position: the vector and portable paths agree.
        for v in 0..=255u8 {
            let mut seg = [0u8; 64];
            for (i, b) in seg.iter_mut().enumerate() {
                *b = if i % 5 == 0 { v } else { (i % 4) as u8 };
            }
            let want = masks_portable(&seg);
            for (i, &b) in seg.iter().enumerate() {
                assert_eq!(want.0 >> i & 1 == 1, b == 0);
                assert_eq!(want.1 >> i & 1 == 1, b == 1);
            }
            assert_eq!(masks(&seg), want, "{v}");
            // Every length, so every split into quads and a tail.
            for n in 0..=64 {
                let (f, o) = masks_portable(&seg[..n]);
                for (i, &b) in seg.iter().enumerate() {
                    assert_eq!(f >> i & 1 == 1, i < n && b == 0, "{v} {n} {i}");
                    assert_eq!(o >> i & 1 == 1, i < n && b == 1, "{v} {n} {i}");
                }
            }
        }
        // pack4 puts byte k's low bit at bit k.
        for x in 0..16u32 {
            let spread = (0..4).fold(0u32, |a, k| a | ((x >> k) & 1) << (8 * k));
            assert_eq!(pack4(spread), x);
        }
    }

    /// The short cut of `cell` for resting cells gives what the selects give, for every
    /// cell it takes, under several parameter sets; and it takes the resting cells.
    #[test]
    fn resting_cells_are_what_the_selects_give() {
        let params = [
            FilterParams::FREESPACE,
            FilterParams::OCTOMAP,
            FilterParams::from_probabilities(0.75, 0.35, 0.15, 0.9, 0.6).unwrap(),
        ];
        let mut taken = 0;
        for p in params {
            for (sf, rf) in [(1u16, 1u16), (6, 4), (100, 50)] {
                let k = Consts::new(&p, sf, rf);
                let words = [
                    0,
                    1,
                    sf.saturating_sub(1),
                    sf,
                    STATIC,
                    STATIC | 1,
                    PINNED,
                    PINNED | STATIC,
                    PINNED | 3,
                    COUNT,
                ];
                for l in i8::MIN..=i8::MAX {
                    for c in 0..=3u8 {
                        for &w in &words {
                            match resting(l, w, c, &k) {
                                Some(r) => {
                                    assert_eq!(r, cell_selects(l, w, c, &k), "{l} {w} {c}");
                                    taken += 1;
                                }
                                None => {
                                    assert!(!(c == 0 && l == p.clamp_min && w == 0), "{l} {w} {c}")
                                }
                            }
                        }
                    }
                }
            }
        }
        assert!(taken > 0);
    }

    type Layers = (
        TemporalFilter<Vec<i8>>,
        StaticLayer<Vec<u16>>,
        OccupancyMap<Vec<u8>>,
    );

    fn layers(cols: u32, rows: u32) -> Layers {
        let n = (cols * rows) as usize;
        (
            TemporalFilter::new(n, FilterParams::FREESPACE, vec![0; n]).unwrap(),
            StaticLayer::new(cols, rows, 6, 4, vec![0; n]).unwrap(),
            OccupancyMap::new(cols, rows, vec![0; n + 1]).unwrap(),
        )
    }

    /// Random sequences: a fixed background (mostly free, unknown holes, static furniture)
    /// with moving blobs and flicker; the combined update equals the two separate ones,
    /// and most words are skipped once the scene settles.
    #[test]
    fn equals_separate_updates() {
        let mut rnd = crate::layers::xorshift(0x9e37_79b9_7f4a_7c15);
        for (cols, rows) in [(200u32, 30u32), (64, 8), (37, 5)] {
            let n = (cols * rows) as usize;
            let base: Vec<u8> = (0..n)
                .map(|i| match rnd() % 50 {
                    0..=4 => 2,
                    5 if i % 7 == 0 => 1,
                    _ => 0,
                })
                .collect();
            let (mut fa, mut sa, mut aa) = layers(cols, rows);
            let (mut fb, mut sb, mut ab) = layers(cols, rows);
            let mut up = ActiveUpdate::new(
                cols,
                rows,
                vec![0; ActiveUpdate::<Vec<u64>>::storage_len(cols, rows)],
            )
            .unwrap();
            let mut skipped = 0;
            for frame in 0..60u32 {
                let mut cells = base.clone();
                // A blob moving along the first row band, flicker in the first 30 frames.
                let x = (frame as usize * 3) % cols as usize;
                for r in 0..rows.min(4) as usize {
                    for c in x..(x + 5).min(cols as usize) {
                        cells[r * cols as usize + c] = 1;
                    }
                }
                if frame < 30 {
                    for _ in 0..5 {
                        let i = rnd() as usize % n;
                        cells[i] = (rnd() % 3) as u8;
                    }
                }
                let trusted = !(20..23).contains(&frame);
                if frame == 40 {
                    // Outside changes are noticed.
                    sa.pin_static();
                    sb.pin_static();
                }
                let map =
                    OccupancyMap::from_storage(cols, rows, [cells, vec![2]].concat()).unwrap();
                let r = up.update(&map, &mut fb, &mut sb, &mut ab, trusted).unwrap();
                if trusted {
                    fa.update(&map, &mut aa).unwrap();
                    let ra = sa.update(&aa).unwrap();
                    assert_eq!(ra, r.statics, "{cols}x{rows} frame {frame}");
                    // The obstacle mask: occupied in the frame and not static.
                    let wpr = up.words_per_row();
                    for i in 0..n {
                        let (row, col) = (i / cols as usize, i % cols as usize);
                        let bit = up.obstacle_mask()[row * wpr + col / 64] >> (col % 64) & 1;
                        let want = map.as_bytes()[i] == 1 && !sa.is_static(i);
                        assert_eq!(bit == 1, want, "{cols}x{rows} frame {frame} cell {i}");
                    }
                } else {
                    fa.update_free_only(&map, &mut aa).unwrap();
                }
                assert_eq!(fa.log_odds(), fb.log_odds(), "{cols}x{rows} frame {frame}");
                assert_eq!(aa.as_bytes(), ab.as_bytes(), "{cols}x{rows} frame {frame}");
                for i in 0..n {
                    assert_eq!(sa.is_static(i), sb.is_static(i), "frame {frame} cell {i}");
                    assert_eq!(sa.is_pinned(i), sb.is_pinned(i), "frame {frame} cell {i}");
                }
                if frame >= 50 {
                    skipped += r.skipped;
                }
            }
            assert!(sa.static_count() > 0, "the furniture became static");
            // Once settled, every word below the blob's rows is skipped.
            let quiet = 10 * (rows as usize - 4) * (cols as usize).div_ceil(64);
            assert!(skipped as usize >= quiet, "{skipped} of {quiet} skipped");
        }
    }

    #[test]
    fn sizes_checked() {
        assert_eq!(
            ActiveUpdate::new(65, 2, vec![0u64; 3]).unwrap_err(),
            ActiveError::Size {
                expected: 16,
                got: 3
            }
        );
        let mut up = ActiveUpdate::new(4, 1, vec![0u64; 4]).unwrap();
        let (mut f, mut s, mut a) = layers(4, 1);
        let wrong = OccupancyMap::new(2, 2, vec![0u8; 5]).unwrap();
        assert_eq!(
            up.update(&wrong, &mut f, &mut s, &mut a, true),
            Err(ActiveError::Shape {
                expected: (4, 1),
                got: (2, 2)
            })
        );
        let (mut f3, _, _) = layers(3, 1);
        let map = OccupancyMap::new(4, 1, vec![0u8; 5]).unwrap();
        assert!(up.update(&map, &mut f3, &mut s, &mut a, true).is_err());
        assert!(up.update(&map, &mut f, &mut s, &mut a, true).is_ok());
    }
}
