//! The static long-term layer (second paper, section 3.1: the inactive layer `M_inactive`,
//! "further stored for long-term use"; first paper, section 6: objects that "take up permanent
//! residence").
//!
//! A cell of the active layer that stays occupied for `static_frames` frames in a row becomes
//! static (furniture moved in); a static cell that is seen free for `release_frames` frames in a
//! row is released (furniture moved out). Unknown frames neither count nor break a run. A
//! static cell can be pinned ([`StaticLayer::pin_static`]) when its object was absorbed into
//! the background: the floor under it can no longer be seen, so it is never released by
//! free evidence, only by [`StaticLayer::clear`].
//!
//! The layer is saved to and loaded from a small binary record ([`StaticLayer::save`],
//! [`StaticLayer::load`]), so it survives a restart:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `b"FSST"` |
//! | 4 | 2 | version, `1` |
//! | 6 | 2 | reserved, zero |
//! | 8 | 4 | columns |
//! | 12 | 4 | rows |
//! | 16 | ceil(N/8) | static bits, cell `i` in bit `i % 8` of byte `i / 8` |
//! | | ceil(N/8) | pinned bits, likewise |
//! | | 4 | CRC-32 (ISO-HDLC, [`freespace_luts::CRC`]) of every byte before it |

use crate::map::{Cell, OccupancyMap};
use freespace_luts::CRC;

pub(crate) const STATIC: u16 = 1 << 15;
pub(crate) const PINNED: u16 = 1 << 14;
pub(crate) const COUNT: u16 = PINNED - 1;

/// The largest `static_frames` or `release_frames` a layer can count to.
pub const MAX_FRAMES: u16 = COUNT;

/// Magic bytes of a saved static layer.
pub const MAGIC: [u8; 4] = *b"FSST";
/// Version of the saved record.
pub const VERSION: u16 = 1;
const HEADER: usize = 16;

/// Why a static layer cannot be built, saved or loaded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StaticError {
    /// A frame count is zero or above [`MAX_FRAMES`].
    BadParams,
    /// Storage, a map or a record has the wrong number of cells.
    Size {
        /// Cells expected.
        expected: usize,
        /// Cells given.
        got: usize,
    },
    /// The output buffer is too small for the record.
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
    },
    /// The record is not a saved static layer (length, magic, version or reserved field).
    BadRecord,
    /// The record's CRC does not match its content.
    CrcMismatch,
    /// `cols * rows` does not fit a `usize` (on a 32-bit target, from 2^32 cells).
    TooLarge {
        /// Map columns.
        cols: u32,
        /// Map rows.
        rows: u32,
    },
}

/// `cols * rows` when it fits a `usize`.
fn cells_of(cols: u32, rows: u32) -> Result<usize, StaticError> {
    (cols as usize)
        .checked_mul(rows as usize)
        .ok_or(StaticError::TooLarge { cols, rows })
}

impl core::fmt::Display for StaticError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            StaticError::BadParams => {
                write!(f, "static and release frames must be 1..={MAX_FRAMES}")
            }
            StaticError::Size { expected, got } => {
                write!(f, "static layer has {expected} cells, {got} given")
            }
            StaticError::BufferTooSmall { needed } => {
                write!(f, "a saved static layer needs {needed} bytes")
            }
            StaticError::BadRecord => write!(f, "not a saved static layer of this version"),
            StaticError::CrcMismatch => write!(f, "saved static layer is corrupted (CRC)"),
            StaticError::TooLarge { cols, rows } => write!(
                f,
                "a static layer of {cols}x{rows} cells is larger than this target's memory can \
                 address"
            ),
        }
    }
}

impl core::error::Error for StaticError {}

/// What one update changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StaticReport {
    /// Cells that became static this frame.
    pub became_static: u32,
    /// Cells released this frame.
    pub released: u32,
    /// Static cells after the update.
    pub static_cells: u32,
}

/// The static layer over caller storage, one `u16` per cell (a run counter and two flags).
#[derive(Debug, Clone)]
pub struct StaticLayer<S> {
    cols: u32,
    rows: u32,
    static_frames: u16,
    release_frames: u16,
    cells: S,
    /// Bumped by every change of `cells` outside [`super::active::ActiveUpdate`].
    generation: u32,
}

/// One cell's word after one frame of the active layer saying `c` (a [`Cell`] byte), with
/// `sf` static and `rf` release frames: the new word, and whether it became static or was
/// released.
#[inline(always)]
pub(crate) fn step_static(s: u16, c: u8, sf: u16, rf: u16) -> (u16, bool, bool) {
    let occupied = c == Cell::Occupied as u8;
    let free = c == Cell::Free as u8;
    let n = s & COUNT;
    if s & STATIC == 0 {
        let n = if occupied {
            n + 1
        } else if free {
            0
        } else {
            n
        };
        if n >= sf {
            (STATIC, true, false)
        } else {
            (n, false, false)
        }
    } else if s & PINNED == 0 {
        let n = if free {
            n + 1
        } else if occupied {
            0
        } else {
            n
        };
        if n >= rf {
            (0, false, true)
        } else {
            (STATIC | n, false, false)
        }
    } else {
        (s, false, false)
    }
}

/// Whether a static-layer word is static.
#[inline(always)]
pub(crate) fn word_is_static(s: u16) -> bool {
    s & STATIC != 0
}

impl<S: AsRef<[u16]> + AsMut<[u16]>> StaticLayer<S> {
    /// An empty layer for a `cols x rows` map: cells become static after `static_frames`
    /// occupied frames in a row and are released after `release_frames` free frames in a row.
    pub fn new(
        cols: u32,
        rows: u32,
        static_frames: u16,
        release_frames: u16,
        mut storage: S,
    ) -> Result<Self, StaticError> {
        let ok = |f: u16| (1..=MAX_FRAMES).contains(&f);
        if !ok(static_frames) || !ok(release_frames) {
            return Err(StaticError::BadParams);
        }
        let expected = cells_of(cols, rows)?;
        let got = storage.as_ref().len();
        if got != expected {
            return Err(StaticError::Size { expected, got });
        }
        storage.as_mut().fill(0);
        Ok(StaticLayer {
            cols,
            rows,
            static_frames,
            release_frames,
            cells: storage,
            generation: 0,
        })
    }

    pub(crate) fn generation(&self) -> u32 {
        self.generation
    }

    /// Static and release frames.
    pub(crate) fn frames(&self) -> (u16, u16) {
        (self.static_frames, self.release_frames)
    }

    /// The words for [`super::active::ActiveUpdate`], without bumping the generation.
    pub(crate) fn words_quiet(&mut self) -> &mut [u16] {
        self.cells.as_mut()
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.cells.as_ref().len()
    }

    /// Whether cell `i` is static (`false` outside the map).
    pub fn is_static(&self, i: usize) -> bool {
        self.cells.as_ref().get(i).is_some_and(|&c| c & STATIC != 0)
    }

    /// Whether cell `i` is pinned (static and absorbed into the background).
    pub fn is_pinned(&self, i: usize) -> bool {
        self.cells.as_ref().get(i).is_some_and(|&c| c & PINNED != 0)
    }

    /// Number of static cells.
    pub fn static_count(&self) -> usize {
        self.cells
            .as_ref()
            .iter()
            .filter(|&&c| c & STATIC != 0)
            .count()
    }

    /// Counts one frame of the active layer `active` (the filtered map).
    pub fn update<M: AsRef<[u8]> + AsMut<[u8]>>(
        &mut self,
        active: &OccupancyMap<M>,
    ) -> Result<StaticReport, StaticError> {
        let expected = self.cell_count();
        if active.cell_count() != expected {
            return Err(StaticError::Size {
                expected,
                got: active.cell_count(),
            });
        }
        self.generation = self.generation.wrapping_add(1);
        let (sf, rf) = (self.static_frames, self.release_frames);
        let mut r = StaticReport::default();
        for (s, &c) in self.cells.as_mut().iter_mut().zip(active.as_bytes()) {
            let (next, became, released) = step_static(*s, c, sf, rf);
            *s = next;
            r.became_static += became as u32;
            r.released += released as u32;
            r.static_cells += word_is_static(next) as u32;
        }
        Ok(r)
    }

    /// Pins every static cell: its object was absorbed into the background (see
    /// [`super::background::AdaptiveBackground::absorb`]), so free evidence no longer releases it.
    pub fn pin_static(&mut self) {
        self.generation = self.generation.wrapping_add(1);
        for s in self.cells.as_mut() {
            if *s & STATIC != 0 {
                *s = STATIC | PINNED;
            }
        }
    }

    /// Releases every cell.
    pub fn clear(&mut self) {
        self.generation = self.generation.wrapping_add(1);
        self.cells.as_mut().fill(0);
    }

    /// Bytes of the saved record of this layer.
    pub fn saved_len(&self) -> usize {
        HEADER + 2 * self.cell_count().div_ceil(8) + 4
    }

    /// Writes the layer (static and pinned cells; run counters are not kept) into `out`;
    /// returns the bytes used.
    pub fn save(&self, out: &mut [u8]) -> Result<usize, StaticError> {
        let needed = self.saved_len();
        let Some(out) = out.get_mut(..needed) else {
            return Err(StaticError::BufferTooSmall { needed });
        };
        out.fill(0);
        out[0..4].copy_from_slice(&MAGIC);
        out[4..6].copy_from_slice(&VERSION.to_le_bytes());
        out[8..12].copy_from_slice(&self.cols.to_le_bytes());
        out[12..16].copy_from_slice(&self.rows.to_le_bytes());
        let bits = self.cell_count().div_ceil(8);
        let (head, rest) = out.split_at_mut(HEADER);
        let (stat, rest) = rest.split_at_mut(bits);
        let (pin, crc) = rest.split_at_mut(bits);
        for (i, &c) in self.cells.as_ref().iter().enumerate() {
            if c & STATIC != 0 {
                stat[i / 8] |= 1 << (i % 8);
            }
            if c & PINNED != 0 {
                pin[i / 8] |= 1 << (i % 8);
            }
        }
        let mut d = CRC.digest();
        d.update(head);
        d.update(stat);
        d.update(pin);
        crc.copy_from_slice(&d.finalize().to_le_bytes());
        Ok(needed)
    }

    /// Replaces the layer by a saved record of the same map size (checked: length, magic,
    /// version, size, CRC). Run counters restart from zero.
    pub fn load(&mut self, bytes: &[u8]) -> Result<(), StaticError> {
        let needed = self.saved_len();
        if bytes.len() < HEADER + 4 || bytes[0..4] != MAGIC {
            return Err(StaticError::BadRecord);
        }
        let u32_at =
            |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
        if bytes[4..6] != VERSION.to_le_bytes() || bytes[6..8] != [0, 0] {
            return Err(StaticError::BadRecord);
        }
        let (cols, rows) = (u32_at(8), u32_at(12));
        if (cols, rows) != (self.cols, self.rows) {
            return Err(StaticError::Size {
                expected: self.cell_count(),
                got: cells_of(cols, rows)?,
            });
        }
        if bytes.len() != needed {
            return Err(StaticError::BadRecord);
        }
        let (body, crc) = bytes.split_at(needed - 4);
        if CRC.checksum(body).to_le_bytes() != crc {
            return Err(StaticError::CrcMismatch);
        }
        self.generation = self.generation.wrapping_add(1);
        let bits = self.cell_count().div_ceil(8);
        let (stat, pin) = body[HEADER..].split_at(bits);
        for (i, c) in self.cells.as_mut().iter_mut().enumerate() {
            let bit = |b: &[u8]| b.get(i / 8).is_some_and(|&x| x & (1 << (i % 8)) != 0);
            *c = match (bit(stat), bit(pin)) {
                (true, true) => STATIC | PINNED,
                (true, false) => STATIC,
                _ => 0,
            };
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::vec;

    use crate::testcase::row_map as map;

    #[test]
    fn becomes_static_and_is_released() {
        let mut l = StaticLayer::new(3, 1, 5, 3, vec![0u16; 3]).unwrap();
        let occ = map(&[1, 1, 0]);
        for k in 0..4 {
            assert_eq!(l.update(&occ).unwrap().static_cells, 0, "frame {k}");
        }
        // An interruption by one free frame restarts cell 1's run; unknown does not.
        l.update(&map(&[2, 0, 0])).unwrap();
        let r = l.update(&occ).unwrap();
        assert_eq!(r.became_static, 1);
        assert!(l.is_static(0) && !l.is_static(1));
        for _ in 0..2 {
            l.update(&map(&[0, 1, 0])).unwrap();
        }
        assert!(l.is_static(0));
        let r = l.update(&map(&[0, 1, 0])).unwrap();
        assert_eq!(r.released, 1);
        assert!(!l.is_static(0));
    }

    #[test]
    fn pinned_cells_stay() {
        let mut l = StaticLayer::new(2, 1, 1, 1, vec![0u16; 2]).unwrap();
        l.update(&map(&[1, 0])).unwrap();
        l.pin_static();
        l.update(&map(&[0, 0])).unwrap();
        assert!(l.is_static(0) && l.is_pinned(0));
    }

    /// A saved record of a `cols x rows` layer with no static cell (valid CRC, any length).
    fn record(cols: u32, rows: u32, body_bytes: usize) -> std::vec::Vec<u8> {
        let mut r = MAGIC.to_vec();
        r.extend_from_slice(&VERSION.to_le_bytes());
        r.extend_from_slice(&[0, 0]);
        r.extend_from_slice(&cols.to_le_bytes());
        r.extend_from_slice(&rows.to_le_bytes());
        r.resize(r.len() + body_bytes, 0);
        let crc = CRC.checksum(&r);
        r.extend_from_slice(&crc.to_le_bytes());
        r
    }

    #[test]
    fn sizes_whose_product_overflows_32_bits_are_typed_errors() {
        // 65536 x 65537 cells is 2^32 + 65536: on a 32-bit target the product wraps to 65536,
        // which must not pass for storage of 65536 words or a layer of 65536 cells.
        let (c, r) = (65_536u32, 65_537u32);
        let e = StaticLayer::new(c, r, 5, 5, vec![0u16; 65_536]).unwrap_err();
        if usize::BITS == 32 {
            assert_eq!(e, StaticError::TooLarge { cols: c, rows: r });
        } else {
            assert_eq!(
                e,
                StaticError::Size {
                    expected: 65_536 * 65_537,
                    got: 65_536
                }
            );
        }
        let e = OccupancyMap::new(c, r, vec![0u8; 65_537]).unwrap_err();
        if usize::BITS == 32 {
            assert_eq!(e, crate::map::MapError::TooLarge { cols: c, rows: r });
        } else {
            assert!(
                matches!(e, crate::map::MapError::StorageSize { .. }),
                "{e:?}"
            );
        }
        // A record claiming the overflowing size against a 256 x 256 layer.
        let mut l = StaticLayer::new(256, 256, 5, 5, vec![0u16; 65_536]).unwrap();
        let bytes = record(c, r, 2 * 65_536 / 8);
        let e = l.load(&bytes).unwrap_err();
        assert!(
            matches!(
                e,
                StaticError::Size {
                    expected: 65_536,
                    ..
                } | StaticError::TooLarge { .. }
            ),
            "{e:?}"
        );
        // The largest sizes a record can claim.
        let e = l.load(&record(u32::MAX, u32::MAX, 16)).unwrap_err();
        assert!(
            matches!(e, StaticError::Size { .. } | StaticError::TooLarge { .. }),
            "{e:?}"
        );
        // The record of the layer's own size still loads.
        assert_eq!(l.load(&record(256, 256, 2 * 65_536 / 8)), Ok(()));
    }

    #[test]
    fn save_and_load_round_trip() {
        let mut l = StaticLayer::new(5, 3, 1, 1, vec![0u16; 15]).unwrap();
        let mut cells = [0u8; 15];
        cells[3] = 1;
        cells[14] = 1;
        l.update(&OccupancyMap::from_storage(5, 3, [cells.as_slice(), &[2]].concat()).unwrap())
            .unwrap();
        l.pin_static();
        cells[7] = 1;
        l.update(&OccupancyMap::from_storage(5, 3, [cells.as_slice(), &[2]].concat()).unwrap())
            .unwrap();
        let mut buf = vec![0u8; l.saved_len()];
        assert_eq!(l.save(&mut buf).unwrap(), buf.len());
        let mut m = StaticLayer::new(5, 3, 10, 10, vec![0u16; 15]).unwrap();
        m.load(&buf).unwrap();
        for i in 0..15 {
            assert_eq!(m.is_static(i), l.is_static(i), "cell {i}");
            assert_eq!(m.is_pinned(i), l.is_pinned(i), "cell {i}");
        }
        assert_eq!(m.static_count(), 3);
        // Corruption and size mismatch are errors, never panics.
        buf[17] ^= 1;
        assert_eq!(m.load(&buf), Err(StaticError::CrcMismatch));
        assert_eq!(m.load(&buf[..10]), Err(StaticError::BadRecord));
        let mut other = StaticLayer::new(3, 5, 1, 1, vec![0u16; 15]).unwrap();
        buf[17] ^= 1;
        assert!(matches!(other.load(&buf), Err(StaticError::Size { .. })));
        assert_eq!(
            l.save(&mut [0u8; 4]),
            Err(StaticError::BufferTooSmall {
                needed: l.saved_len()
            })
        );
        assert_eq!(
            StaticLayer::new(1, 1, 0, 1, vec![0u16; 1]).unwrap_err(),
            StaticError::BadParams
        );
    }
}
