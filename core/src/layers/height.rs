//! Height from several horizontal planes: the 2.5-D extension the source paper names as future
//! work (section 6), giving each obstacle the height of a cuboid (second paper, section 3.1:
//! every object has a width and a height `h`).
//!
//! A plane LUT maps every pixel whose ray reaches the floor to the cell where that ray crosses
//! the horizontal plane `z = h`. A pixel that sees the floor unchanged proves its whole ray
//! free, so it frees every plane cell it crosses: the freespace rule of equation 5 holds per
//! plane. A cell of plane `h` inside an obstacle's footprint stays occupied when every ray
//! through it differs, which is so when the obstacle reaches above `h` (the point is inside
//! the box) and, for planes above the box, only where all cameras' rays happen to hit its top.
//!
//! [`estimate`] judges only the footprint cells of one obstacle, through each plane's `L_M`
//! (section 4.2, stopping at the first pixel that sees the floor), so its cost is that of the
//! footprint, not of a whole map per plane; a plane's judging stops as soon as the cells left
//! cannot change its verdict. The height is the top of the highest plane of an
//! unbroken stack, counted from the floor, on which at least half of the footprint's viewed
//! cells are occupied, plus half a plane spacing (the box ends somewhere between that plane
//! and the next).

use super::blocks::Square;
use crate::luts::Lut;

/// One horizontal plane: its height and its LUT (same cameras and map grid as the floor's).
#[derive(Debug, Clone, Copy)]
pub struct Plane<'a> {
    /// Height of the plane above the floor, world units.
    pub z: f32,
    /// The plane's LUT.
    pub lut: &'a Lut<'a>,
}

/// Why heights cannot be estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum HeightError {
    /// The planes are not sorted by strictly increasing height above zero.
    PlaneOrder,
    /// A plane's LUT has other cameras, image sizes or map size than the images given.
    Mismatch {
        /// Index of the plane.
        plane: usize,
    },
}

impl core::fmt::Display for HeightError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            HeightError::PlaneOrder => write!(f, "planes must rise strictly above the floor"),
            HeightError::Mismatch { plane } => {
                write!(
                    f,
                    "plane {plane}: LUT does not match the cameras or the map"
                )
            }
        }
    }
}

impl core::error::Error for HeightError {}

/// The images of one frame: live and background per camera, and each camera's threshold.
#[derive(Debug, Clone, Copy)]
pub struct Images<'a> {
    /// Live image per camera.
    pub live: &'a [&'a [u8]],
    /// Background per camera.
    pub background: &'a [&'a [u8]],
    /// Threshold `tau` per camera.
    pub tau: &'a [u8],
}

/// Checks the planes against the images and the floor map size (`cols x rows`).
pub fn check(
    planes: &[Plane<'_>],
    images: &Images<'_>,
    cols: u32,
    rows: u32,
) -> Result<(), HeightError> {
    let mut last = 0.0f32;
    for (i, p) in planes.iter().enumerate() {
        if p.z.partial_cmp(&last) != Some(core::cmp::Ordering::Greater) {
            return Err(HeightError::PlaneOrder);
        }
        last = p.z;
        let lut = p.lut;
        let n = lut.camera_count();
        let sizes_ok = lut.cols() == cols
            && lut.rows() == rows
            && n == images.live.len()
            && n == images.background.len()
            && n == images.tau.len()
            && lut.cameras().enumerate().all(|(c, cam)| {
                images.live.get(c).map(|l| l.len()) == Some(cam.pixel_count())
                    && images.background.get(c).map(|l| l.len()) == Some(cam.pixel_count())
            });
        if !sizes_ok {
            return Err(HeightError::Mismatch { plane: i });
        }
    }
    Ok(())
}

/// The state of plane cell `cell`: `None` when fewer than two cameras cross it, `Some(true)` when
/// every pixel crossing it differs from its background (occupied), `Some(false)` when one sees the
/// floor. Mappings spilled beyond `K` are not consulted: build plane LUTs with `K` at least the
/// largest pixel count of a cell (the host does) to make this exact.
pub fn plane_cell_occupied(lut: &Lut<'_>, images: &Images<'_>, cell: usize) -> Option<bool> {
    // One camera's "every pixel differs" is no evidence of height: its rays through a high
    // plane run far before they meet the floor, past whatever stands there.
    if lut.coverage().get(cell).is_none_or(|&n| n < 2) {
        return None;
    }
    let slots = lut.map_slots(cell)?;
    let sentinel = lut.pixel_sentinel();
    let mut any = false;
    for p in slots.iter().take_while(|&p| p != sentinel) {
        any = true;
        if let Some((_, true)) = sees_floor(lut, images, p) {
            return Some(false);
        }
    }
    any.then_some(true)
}

/// Pixel `p` of `lut` (a global pixel id): its camera and whether it sees the background,
/// `|live - background| <= tau` (eq. 4); `None` when it is outside the LUT or the images.
fn sees_floor(lut: &Lut<'_>, images: &Images<'_>, p: u32) -> Option<(usize, bool)> {
    let (c, off) = lut.locate_pixel(p)?;
    let l = images.live.get(c)?.get(off)?;
    let b = images.background.get(c)?.get(off)?;
    Some((c, l.abs_diff(*b) <= images.tau.get(c).copied().unwrap_or(0)))
}

/// [`plane_cell_occupied`] for a square of cells as one cell, by the same rule over the
/// pixels of all of them: `None` when fewer than two cameras have a pixel on it, `Some(false)`
/// when one of those pixels sees the floor, `Some(true)` when all differ. A side of 1 is
/// [`plane_cell_occupied`].
pub fn plane_square_occupied(lut: &Lut<'_>, images: &Images<'_>, sq: Square) -> Option<bool> {
    let cols = lut.cols() as usize;
    if sq.side <= 1 {
        return plane_cell_occupied(lut, images, sq.row as usize * cols + sq.col as usize);
    }
    let sentinel = lut.pixel_sentinel();
    let coverage = lut.coverage();
    let mut cameras = 0u64;
    let rows = sq.row..(sq.row.saturating_add(sq.side)).min(lut.rows());
    let cs = sq.col as usize..(sq.col.saturating_add(sq.side)).min(lut.cols()) as usize;
    for r in rows {
        for cell in cs.clone().map(|c| r as usize * cols + c) {
            if coverage.get(cell).is_none_or(|&n| n == 0) {
                continue;
            }
            let Some(slots) = lut.map_slots(cell) else {
                continue;
            };
            for p in slots.iter().take_while(|&p| p != sentinel) {
                match sees_floor(lut, images, p) {
                    Some((_, true)) => return Some(false),
                    Some((c, false)) => cameras |= 1u64.checked_shl(c as u32).unwrap_or(0),
                    None => {}
                }
            }
        }
    }
    (cameras.count_ones() >= 2).then_some(true)
}

/// The height of an obstacle whose footprint is `cells` (squares of kernel cells, one per layer
/// cell, [`super::blocks::Blocks::square_of`]; side 1 for single cells), from `planes` (checked
/// with [`check`]): see the module documentation. `None` when the footprint is empty.
pub fn estimate(
    planes: &[Plane<'_>],
    images: &Images<'_>,
    cells: impl Iterator<Item = Square> + Clone,
) -> Option<f32> {
    cells.clone().next()?;
    let total = cells.clone().count() as i64;
    let mut below = 0.0f32; // the highest occupied plane so far (the floor: 0)
    let mut next = planes.first().map_or(0.0, |p| p.z);
    for (i, p) in planes.iter().enumerate() {
        let (mut seen, mut occ) = (0i64, 0i64);
        let mut left = total;
        for c in cells.clone() {
            left -= 1;
            if let Some(o) = plane_square_occupied(p.lut, images, c) {
                seen += 1;
                occ += o as i64;
            }
            // Stop once the cells left cannot change the verdict (2 occ >= seen, seen > 0):
            // even all of them occupied, or all of them free.
            if 2 * occ - seen + left < 0 || (seen > 0 && 2 * occ - seen - left >= 0) {
                break;
            }
        }
        if seen == 0 || 2 * occ < seen {
            next = p.z;
            break;
        }
        below = p.z;
        // Above the top plane, assume one more spacing.
        next = planes.get(i + 1).map_or(
            p.z + (p.z - if i == 0 { 0.0 } else { planes[i - 1].z }),
            |q| q.z,
        );
    }
    Some((below + next) / 2.0)
}
