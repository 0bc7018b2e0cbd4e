//! The occupancy kernel: live images differenced against backgrounds, fused through the LUTs
//! into one [`OccupancyMap`] (paper, equations 4 and 5, algorithms of section 4).
//!
//! A pixel shows "no difference" when `|live - background| <= tau` (eq. 4); a cell is free when
//! at least one pixel that views it shows no difference, occupied when every pixel that views
//! it differs (eq. 5), and unknown when no pixel views it. Three variants compute the same map:
//!
//! - [`Variant::ImageSentinel`]: image-based, walking `L_I` in pixel order; pixels that view no
//!   cell write to the sentinel cell after the map (section 4.1);
//! - [`Variant::ImageMasked`]: image-based with an extra test that skips those pixels instead;
//! - [`Variant::MapBased`]: map-based, walking `L_M` in cell order and stopping at the first
//!   pixel that sees the floor (section 4.2), then the spilled mappings beyond `K`;
//! - [`Variant::Fast`]: the image-based algorithm made fast ([`fast`]): row spans skip pixels
//!   that view no cell, lanes of pixels are compared at once, stores are branch-free.
//!
//! The change-driven kernel ([`changes`], [`Tally`]) computes the same map the other way round
//! (eq. 5: occupied exactly when every mapping differs), so that only pixels that differ cost
//! more than a read; it keeps counts per cell in storage the caller gives.
//!
//! The image-based variants walk a camera's extra mappings after its `L_I` (see "Extra
//! mappings" in [`freespace_luts`]: cells no pixel centre falls in, each given the pixel its
//! centre projects to): an extra whose pixel shows no difference frees its cell. The
//! map-based variant needs nothing more, the extras being in `L_M` like any other mapping.
//!
//! The three parallel decompositions of section 4.3-4.5 are plain functions over ranges
//! ([`image_level`], [`pixel_level`], [`map_level`], and [`merge`]) after [`begin`]; a host
//! runs them on threads.
//!
//! Contract: [`FrameSet::new`] checks the images against the LUT once; [`compute`] checks the
//! map size. After those checks nothing here can panic or allocate: every index was proved in
//! range by [`Lut::parse`] and every access goes through `get`, so a violation could only skip
//! a pixel, never fault. The variants rely on the agreement [`Lut::parse`] proves (`L_I` with
//! the extras and `L_M` with the spill list are one set of mappings, the coverage counts their
//! cameras) for computing the same map.

use crate::luts::{IndexWidth, Lut};
use crate::map::{Cell, OccupancyMap};

pub mod changes;
pub mod fast;
pub use changes::{Tally, TallyError};
pub use fast::{image_level, map_level, merge, pixel_level};

const FREE: u8 = Cell::Free as u8;
const OCCUPIED: u8 = Cell::Occupied as u8;
const UNKNOWN: u8 = Cell::Unknown as u8;
/// A worker map's "no free evidence yet" (see [`begin_worker`]).
const NO_EVIDENCE: u8 = 0xff;

/// Why a set of frames or a map does not fit a LUT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FrameError {
    /// The number of live images or backgrounds differs from the LUT's camera count.
    CameraCount {
        /// Cameras in the LUT.
        expected: usize,
        /// Images given.
        got: usize,
    },
    /// A live image has the wrong number of pixels.
    LiveSize {
        /// Camera index.
        camera: usize,
        /// Pixels the LUT expects (`width * height`).
        expected: usize,
        /// Pixels given.
        got: usize,
    },
    /// A background image has the wrong number of pixels.
    BackgroundSize {
        /// Camera index.
        camera: usize,
        /// Pixels the LUT expects (`width * height`).
        expected: usize,
        /// Pixels given.
        got: usize,
    },
    /// The number of thresholds differs from the camera count.
    ThresholdCount {
        /// Cameras in the LUT.
        expected: usize,
        /// Thresholds given.
        got: usize,
    },
    /// The map-based variant was asked of a LUT without `L_M` (a device's LUT).
    NoMapTable,
    /// The map's columns and rows differ from the LUT's.
    MapSize {
        /// `(cols, rows)` of the LUT.
        expected: (u32, u32),
        /// `(cols, rows)` of the map.
        got: (u32, u32),
    },
    /// A [`Tally`] was given frames of a LUT other than the one it was counted for.
    OtherLut,
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            FrameError::CameraCount { expected, got } => {
                write!(f, "{got} images given, the LUT has {expected} cameras")
            }
            FrameError::LiveSize {
                camera,
                expected,
                got,
            } => write!(
                f,
                "camera {camera}: live image has {got} pixels, the LUT expects {expected}"
            ),
            FrameError::BackgroundSize {
                camera,
                expected,
                got,
            } => write!(
                f,
                "camera {camera}: background has {got} pixels, the LUT expects {expected}"
            ),
            FrameError::ThresholdCount { expected, got } => {
                write!(f, "{got} thresholds given, the LUT has {expected} cameras")
            }
            FrameError::NoMapTable => write!(
                f,
                "the LUT holds no map-based table L_M (a device LUT): use an image-based variant"
            ),
            FrameError::MapSize { expected, got } => write!(
                f,
                "map is {}x{} cells, the LUT is for {}x{}",
                got.0, got.1, expected.0, expected.1
            ),
            FrameError::OtherLut => write!(
                f,
                "the tally was counted for another LUT: make it again for this one"
            ),
        }
    }
}

impl core::error::Error for FrameError {}

/// The algorithm variant; all give identical maps (tested).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Variant {
    /// Image-based with sentinel addressing (section 4.1).
    ImageSentinel,
    /// Image-based with a mask test per pixel (section 4.1, the alternative).
    ImageMasked,
    /// Map-based over `L_M` (section 4.2).
    MapBased,
    /// The optimised image-based kernel ([`fast`]).
    Fast,
}

impl Variant {
    /// Every variant, in a fixed order.
    pub const ALL: [Variant; 4] = [
        Variant::ImageSentinel,
        Variant::ImageMasked,
        Variant::MapBased,
        Variant::Fast,
    ];

    /// A short name, as the CLI spells it.
    pub const fn name(self) -> &'static str {
        match self {
            Variant::ImageSentinel => "image-sentinel",
            Variant::ImageMasked => "image-masked",
            Variant::MapBased => "map-based",
            Variant::Fast => "fast",
        }
    }
}

/// One map frame's input: a live image and a background per camera, checked against a LUT.
#[derive(Debug, Clone, Copy)]
pub struct FrameSet<'a> {
    lut: &'a Lut<'a>,
    live: &'a [&'a [u8]],
    background: &'a [&'a [u8]],
    thresholds: Option<&'a [u8]>,
}

impl<'a> FrameSet<'a> {
    /// Checks that there is one live image and one background per LUT camera, each of the
    /// camera's size. Thresholds are the LUT's (the site file's `tau`).
    pub fn new(
        lut: &'a Lut<'a>,
        live: &'a [&'a [u8]],
        background: &'a [&'a [u8]],
    ) -> Result<Self, FrameError> {
        let expected = lut.camera_count();
        for got in [live.len(), background.len()] {
            if got != expected {
                return Err(FrameError::CameraCount { expected, got });
            }
        }
        for (camera, cam) in lut.cameras().enumerate() {
            let expected = cam.pixel_count();
            let got = live.get(camera).map_or(0, |l| l.len());
            if got != expected {
                return Err(FrameError::LiveSize {
                    camera,
                    expected,
                    got,
                });
            }
            let got = background.get(camera).map_or(0, |b| b.len());
            if got != expected {
                return Err(FrameError::BackgroundSize {
                    camera,
                    expected,
                    got,
                });
            }
        }
        Ok(FrameSet {
            lut,
            live,
            background,
            thresholds: None,
        })
    }

    /// Replaces the LUT's thresholds with one `tau` per camera.
    pub fn with_thresholds(mut self, thresholds: &'a [u8]) -> Result<Self, FrameError> {
        let expected = self.lut.camera_count();
        if thresholds.len() != expected {
            return Err(FrameError::ThresholdCount {
                expected,
                got: thresholds.len(),
            });
        }
        self.thresholds = Some(thresholds);
        Ok(self)
    }

    /// The LUT the frames were checked against.
    pub fn lut(&self) -> &'a Lut<'a> {
        self.lut
    }

    /// The difference threshold `tau` of camera `c`.
    pub fn threshold(&self, c: usize) -> u8 {
        match self.thresholds {
            Some(t) => t.get(c).copied().unwrap_or(0),
            None => self.lut.camera(c).map_or(0, |cam| cam.threshold),
        }
    }

    /// Whether the global pixel `pixel` shows no difference against its background (eq. 4);
    /// `false` for the sentinel.
    #[inline]
    fn pixel_sees_floor(&self, pixel: u32) -> bool {
        let mut off = pixel as usize;
        for (c, (l, b)) in self.live.iter().zip(self.background.iter()).enumerate() {
            if off < l.len() {
                return match (l.get(off), b.get(off)) {
                    (Some(&lv), Some(&bv)) => lv.abs_diff(bv) <= self.threshold(c),
                    _ => false,
                };
            }
            off -= l.len();
        }
        false
    }
}

/// Computes the occupancy map of `frames` with `variant` into `map`.
///
/// Fails when the map's size differs from the LUT's, or for [`Variant::MapBased`] on a LUT
/// without `L_M` (a device's).
pub fn compute<S: AsRef<[u8]> + AsMut<[u8]>>(
    frames: &FrameSet<'_>,
    variant: Variant,
    map: &mut OccupancyMap<S>,
) -> Result<(), FrameError> {
    if variant == Variant::MapBased && !frames.lut.tables().map {
        return Err(FrameError::NoMapTable);
    }
    begin(frames.lut, map)?;
    let store = map.storage_mut();
    match variant {
        Variant::ImageSentinel => image_sentinel(frames, store),
        Variant::ImageMasked => image_masked(frames, store),
        Variant::MapBased => map_based(frames, store),
        Variant::Fast => fast::image_fast(frames, store),
    }
    Ok(())
}

/// Marks free, on a map computed before, the cells of the extra mappings of `frames`' LUT whose
/// pixel shows no difference (eq. 4 and 5 for those mappings alone).
///
/// For two records of one site whose mappings differ only in extras: the map of the record
/// with more of them equals the other's map with this applied, when both cover the same cells
/// (free is only ever added, and a second store of it changes nothing). Fails when the map's
/// size differs from the LUT's.
pub fn add_extras<S: AsRef<[u8]> + AsMut<[u8]>>(
    frames: &FrameSet<'_>,
    map: &mut OccupancyMap<S>,
) -> Result<(), FrameError> {
    check_map(frames.lut, map)?;
    fast::extras_fast(frames, map.storage_mut());
    Ok(())
}

/// Checks that `map` has the LUT's columns and rows.
fn check_map<S: AsRef<[u8]> + AsMut<[u8]>>(
    lut: &Lut<'_>,
    map: &OccupancyMap<S>,
) -> Result<(), FrameError> {
    if (map.cols(), map.rows()) == (lut.cols(), lut.rows()) {
        Ok(())
    } else {
        Err(FrameError::MapSize {
            expected: (lut.cols(), lut.rows()),
            got: (map.cols(), map.rows()),
        })
    }
}

/// Starts a worker's map of the image-level or pixel-level decomposition: checks its size and
/// marks every cell "no evidence yet" (`0xff`, read as unknown). It then holds only the free
/// evidence of its worker, and [`merge`] folds it into a map started with [`begin`]: `0xff`
/// never wins the minimum, so this is cheaper than [`begin`] (a fill, no table to read) and
/// gives the same merged map.
pub fn begin_worker<S: AsRef<[u8]> + AsMut<[u8]>>(
    lut: &Lut<'_>,
    map: &mut OccupancyMap<S>,
) -> Result<(), FrameError> {
    check_map(lut, map)?;
    map.storage_mut().fill(NO_EVIDENCE);
    Ok(())
}

/// Starts a map frame for `lut`: checks the map's size, then marks every cell some pixel views
/// occupied and every other cell unknown. The partitioned kernels run after it.
pub fn begin<S: AsRef<[u8]> + AsMut<[u8]>>(
    lut: &Lut<'_>,
    map: &mut OccupancyMap<S>,
) -> Result<(), FrameError> {
    check_map(lut, map)?;
    reset(lut, map.storage_mut());
    Ok(())
}

/// Starts a map frame: every cell some pixel views is occupied until proved free, every other
/// cell unknown (the paper starts from a model of occupied space and fills in freespace).
fn reset(lut: &Lut<'_>, store: &mut [u8]) {
    for (m, &cov) in store.iter_mut().zip(lut.coverage()) {
        *m = if cov > 0 { OCCUPIED } else { UNKNOWN };
    }
}

/// The cells of camera `c`'s extra mappings whose pixel (an offset in `start..end` of the
/// camera's image) shows no difference (eq. 4): the cells those pixels free (eq. 5). Every
/// cell is below the sentinel ([`Lut::parse`] proved it).
pub(crate) fn extras_seeing_floor<'f>(
    frames: &FrameSet<'f>,
    c: usize,
    start: u32,
    end: u32,
) -> impl Iterator<Item = u32> + 'f {
    let extras = frames.lut.extras(c).map(|x| x.pixels(start, end));
    let live = frames.live.get(c).copied().unwrap_or(&[]);
    let bg = frames.background.get(c).copied().unwrap_or(&[]);
    let tau = frames.threshold(c);
    extras
        .into_iter()
        .flat_map(|x| x.iter())
        .filter_map(
            move |(p, cell)| match (live.get(p as usize), bg.get(p as usize)) {
                (Some(&l), Some(&b)) if l.abs_diff(b) <= tau => Some(cell),
                _ => None,
            },
        )
}

/// Marks free the cells of camera `c`'s extra mappings whose pixel shows no difference.
fn free_extras(frames: &FrameSet<'_>, c: usize, store: &mut [u8]) {
    for cell in extras_seeing_floor(frames, c, 0, u32::MAX) {
        if let Some(m) = store.get_mut(cell as usize) {
            *m = FREE;
        }
    }
}

/// Image-based algorithm with sentinel addressing (paper, section 4.1): for every pixel that
/// shows no difference, mark the cell of `L_I` free; unused entries point at the sentinel cell
/// one past the map, so no test of the mask is needed. Then the camera's extra mappings.
fn image_sentinel(frames: &FrameSet<'_>, store: &mut [u8]) {
    let lut = frames.lut;
    for c in 0..lut.camera_count() {
        let (Some(live), Some(bg)) = (frames.live.get(c), frames.background.get(c)) else {
            continue;
        };
        let Some(table) = lut.image_table(c) else {
            compact_literal(frames, c, store);
            continue;
        };
        let tau = frames.threshold(c);
        match table.width() {
            IndexWidth::U16 => sentinel_loop::<U16>(table.as_bytes(), live, bg, tau, store),
            IndexWidth::U32 => sentinel_loop::<U32>(table.as_bytes(), live, bg, tau, store),
        }
        free_extras(frames, c, store);
    }
}

/// The paper's image-based loop over one camera, translated literally: a branch per pixel on
/// the difference, then a store to the `L_I` cell (the sentinel for pixels that view none).
fn sentinel_loop<E: Entry>(entries: &[u8], live: &[u8], bg: &[u8], tau: u8, store: &mut [u8]) {
    for (e, (&l, &b)) in entries.chunks_exact(E::BYTES).zip(live.iter().zip(bg)) {
        if l.abs_diff(b) <= tau {
            if let Some(m) = store.get_mut(E::read(e, 0, u32::MAX) as usize) {
                *m = FREE;
            }
        }
    }
}

/// The image-based loops over a LUT that holds only the compact `L_I`: per row, the span's
/// cells as [`crate::luts::CompactRow::cells`] decodes them one by one, a branch per pixel on
/// the difference, a store to the cell (none for the sentinel). Then the extra mappings.
fn compact_literal(frames: &FrameSet<'_>, c: usize, store: &mut [u8]) {
    let lut = frames.lut;
    let (Some(cam), Some(live), Some(bg)) =
        (lut.camera(c), frames.live.get(c), frames.background.get(c))
    else {
        return;
    };
    let tau = frames.threshold(c);
    for y in 0..cam.height {
        let Some(row) = lut.compact_row(c, y) else {
            continue;
        };
        let first = y as usize * cam.width as usize + row.start as usize;
        for (i, cell) in row.cells().enumerate() {
            if let (Some(&l), Some(&b)) = (live.get(first + i), bg.get(first + i)) {
                if l.abs_diff(b) <= tau {
                    if let Some(m) = store.get_mut(cell as usize) {
                        *m = FREE;
                    }
                }
            }
        }
    }
    free_extras(frames, c, store);
}

/// The width of `L_I` entries as a type: reads entry `k` of a little-endian index table chunk,
/// or `or` past its end. Shared by the literal and the fast image-based loops.
pub(crate) trait Entry {
    const BYTES: usize;
    fn read(bytes: &[u8], k: usize, or: u32) -> u32;
}

pub(crate) struct U16;
pub(crate) struct U32;

impl Entry for U16 {
    const BYTES: usize = 2;
    #[inline(always)]
    fn read(b: &[u8], k: usize, or: u32) -> u32 {
        match b.get(2 * k..2 * k + 2) {
            Some(&[x, y]) => u16::from_le_bytes([x, y]) as u32,
            _ => or,
        }
    }
}

impl Entry for U32 {
    const BYTES: usize = 4;
    #[inline(always)]
    fn read(b: &[u8], k: usize, or: u32) -> u32 {
        match b.get(4 * k..4 * k + 4) {
            Some(&[x, y, z, w]) => u32::from_le_bytes([x, y, z, w]),
            _ => or,
        }
    }
}

/// Image-based algorithm with the mask test (paper, section 4.1, the alternative): pixels whose
/// `L_I` entry is the sentinel are skipped by a second conditional. Then the camera's extra
/// mappings.
fn image_masked(frames: &FrameSet<'_>, store: &mut [u8]) {
    let lut = frames.lut;
    let sentinel = lut.cell_sentinel();
    for c in 0..lut.camera_count() {
        let (Some(live), Some(bg)) = (frames.live.get(c), frames.background.get(c)) else {
            continue;
        };
        let Some(table) = lut.image_table(c) else {
            compact_literal(frames, c, store);
            continue;
        };
        let tau = frames.threshold(c);
        for (cell, (&l, &b)) in table.iter().zip(live.iter().zip(bg.iter())) {
            if cell != sentinel && l.abs_diff(b) <= tau {
                if let Some(m) = store.get_mut(cell as usize) {
                    *m = FREE;
                }
            }
        }
        free_extras(frames, c, store);
    }
}

/// Map-based algorithm (paper, section 4.2): for every cell, test the pixels of its `L_M` set
/// until one shows no difference; the mappings beyond `K` come from the spill list.
fn map_based(frames: &FrameSet<'_>, store: &mut [u8]) {
    let lut = frames.lut;
    let sentinel = lut.pixel_sentinel();
    for cell in 0..lut.cell_count() {
        let Some(slots) = lut.map_slots(cell) else {
            continue;
        };
        let free = slots
            .iter()
            .take_while(|&p| p != sentinel)
            .any(|p| frames.pixel_sees_floor(p));
        if free {
            if let Some(m) = store.get_mut(cell) {
                *m = FREE;
            }
        }
    }
    for (cell, pixel) in lut.spill_entries() {
        if let Some(m) = store.get_mut(cell as usize) {
            if *m != FREE && frames.pixel_sees_floor(pixel) {
                *m = FREE;
            }
        }
    }
}

#[cfg(test)]
mod tests;
