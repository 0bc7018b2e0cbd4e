//! A LUT file of several records: the floor, then planes above it (see "Planes" in the crate
//! documentation).
//!
//! May use [`crate::Lut`] and the header layout.

use crate::{field, u32_at, Lut, LutError, CRC_LEN, HEADER_LEN, MAX_PLANES};

/// A LUT file of the floor record followed by up to [`MAX_PLANES`] plane records (see
/// "Planes" in the crate documentation), each checked by [`Lut::parse`] and checked to share
/// the floor's cameras and grid, with `z` increasing.
#[derive(Debug, Clone, Copy)]
pub struct LutStack<'a> {
    floor: Lut<'a>,
    planes: [Option<Lut<'a>>; MAX_PLANES],
    plane_count: usize,
}

impl<'a> LutStack<'a> {
    /// Checks `bytes` as a floor record followed by plane records, back to back. The first
    /// failing record's error is returned; a file of one floor record is a stack without
    /// planes.
    pub fn parse(bytes: &'a [u8]) -> Result<LutStack<'a>, LutError> {
        let mut rest = bytes;
        let mut floor: Option<Lut<'a>> = None;
        let mut planes = [None; MAX_PLANES];
        let mut plane_count = 0;
        // The `z` of the last record read: each plane must lie above it.
        let mut below = 0;
        let mut index: u16 = 0;
        while !rest.is_empty() || floor.is_none() {
            // A record announces its own length; a short or absurd one is reported by the
            // record's own parse below.
            let announced = if rest.len() >= HEADER_LEN {
                u32_at(rest, field::TOTAL) as usize
            } else {
                rest.len()
            };
            let len = announced.clamp(HEADER_LEN.min(rest.len()), rest.len());
            let (record, tail) = rest.split_at(len);
            let lut = Lut::parse(record)?;
            match floor {
                None => {
                    if lut.plane_z_mm() != 0 {
                        return Err(LutError::FloorNotFirst);
                    }
                    floor = Some(lut);
                }
                Some(f) => {
                    if lut.plane_z_mm() <= below {
                        return Err(LutError::PlaneOrder { index });
                    }
                    let same = lut.cols() == f.cols()
                        && lut.rows() == f.rows()
                        && lut.camera_count() == f.camera_count()
                        && lut.cameras().zip(f.cameras()).all(|(a, b)| a == b);
                    if !same {
                        return Err(LutError::PlaneMismatch { index });
                    }
                    let slot = planes.get_mut(plane_count).ok_or(LutError::TooManyPlanes)?;
                    *slot = Some(lut);
                    plane_count += 1;
                    below = lut.plane_z_mm();
                }
            }
            rest = tail;
            index = index.saturating_add(1);
        }
        match floor {
            Some(floor) => Ok(LutStack {
                floor,
                planes,
                plane_count,
            }),
            None => Err(LutError::Truncated {
                needed: (HEADER_LEN + CRC_LEN) as u64,
                got: 0,
            }),
        }
    }

    /// The floor record (`z = 0`), the paper's LUT.
    pub fn floor(&self) -> Lut<'a> {
        self.floor
    }

    /// The plane records, in increasing `z`.
    pub fn planes(&self) -> impl Iterator<Item = Lut<'a>> + '_ {
        self.planes.iter().take(self.plane_count).flatten().copied()
    }

    /// Number of plane records.
    pub fn plane_count(&self) -> usize {
        self.plane_count
    }
}
