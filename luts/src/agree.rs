//! The extra mappings' view ([`Extras`]) and the check that the tables of a LUT agree (see
//! "Agreement" in the crate documentation), run by [`Lut::parse`] after every index was found
//! inside its table.
//!
//! May use the crate's table views only; allocates nothing (the check runs on the device).

use crate::{IndexTable, IndexWidth, Lut, LutError};

/// The extra mappings of one camera (or, inside the crate, of all cameras): `(pixel, cell)`
/// pairs sorted by pixel then cell, read from bytes of any alignment. Pixels are offsets in
/// the camera's image (row-major, `y * width + x`). Built by [`Lut::extras`]; no method
/// panics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Extras<'a> {
    bytes: &'a [u8],
    pixel_width: IndexWidth,
    cell_width: IndexWidth,
    first_pixel: u32,
}

impl<'a> Extras<'a> {
    pub(crate) fn new(
        bytes: &'a [u8],
        pixel_width: IndexWidth,
        cell_width: IndexWidth,
        first_pixel: u32,
    ) -> Self {
        Extras {
            bytes,
            pixel_width,
            cell_width,
            first_pixel,
        }
    }

    fn record_len(&self) -> usize {
        self.pixel_width.bytes() + self.cell_width.bytes()
    }

    /// Number of extra mappings.
    pub fn len(&self) -> usize {
        self.bytes.len() / self.record_len()
    }

    /// The raw little-endian records: global pixel id, then cell index.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// The width of a record's pixel field (a global pixel id: [`Extras::first_pixel`] plus
    /// the offset in the camera's image).
    pub fn pixel_width(&self) -> IndexWidth {
        self.pixel_width
    }

    /// The width of a record's cell field.
    pub fn cell_width(&self) -> IndexWidth {
        self.cell_width
    }

    /// The global pixel id of the camera's first pixel, which [`Extras::get`] subtracts from a
    /// record's pixel field.
    pub fn first_pixel(&self) -> u32 {
        self.first_pixel
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Extra mapping `i` as `(pixel offset, cell)`, or `None` past the end.
    #[inline]
    pub fn get(&self, i: usize) -> Option<(u32, u32)> {
        let n = self.record_len();
        let rec = self
            .bytes
            .get(i.checked_mul(n)?..i.checked_mul(n)?.checked_add(n)?)?;
        let (p, c) = rec.split_at(self.pixel_width.bytes());
        let pixel = IndexTable::new(p, self.pixel_width).get(0)?;
        let cell = IndexTable::new(c, self.cell_width).get(0)?;
        Some((pixel.wrapping_sub(self.first_pixel), cell))
    }

    /// Iterates over the `(pixel offset, cell)` pairs in order.
    pub fn iter(&self) -> impl Iterator<Item = (u32, u32)> + 'a {
        let view = *self;
        (0..view.len()).filter_map(move |i| view.get(i))
    }

    /// The first index whose pair is not below `key`.
    fn lower_bound(&self, key: (u32, u32)) -> usize {
        let (mut lo, mut hi) = (0, self.len());
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            match self.get(mid) {
                Some(e) if e < key => lo = mid + 1,
                _ => hi = mid,
            }
        }
        lo
    }

    /// The extra mappings whose pixel offset is in `start..end` (a binary search): for
    /// example the pixels of one image row, `y * width..(y + 1) * width`.
    pub fn pixels(&self, start: u32, end: u32) -> Extras<'a> {
        let a = self.lower_bound((start, 0));
        let b = self.lower_bound((end, 0)).max(a);
        let n = self.record_len();
        Extras {
            bytes: self.bytes.get(a * n..b * n).unwrap_or(&[]),
            ..*self
        }
    }

    /// Whether `(pixel, cell)` is one of the mappings (a binary search).
    pub fn contains(&self, pixel: u32, cell: u32) -> bool {
        self.get(self.lower_bound((pixel, cell))) == Some((pixel, cell))
    }
}

/// The walk over one cell's pixels in `L_M` order: ascending, each one of `L_I` or the
/// extras, counting distinct cameras.
///
/// A `precise` walk looks every pixel that is not the cell's by `L_I` up in the extras (a
/// binary search) and names the first stray one; the other walk only counts them in `others`,
/// and [`check`] proves them the extras by counting (see there).
struct CellWalk<'t, 'a> {
    lut: &'t Lut<'a>,
    cell: u32,
    image: IndexTable<'a>,
    extras: Extras<'a>,
    /// Per camera, one past its last global pixel id.
    ends: &'t [u32],
    prev: Option<u32>,
    cameras: u16,
    last_camera: usize,
    mappings: u64,
    precise: bool,
    others: u64,
}

impl CellWalk<'_, '_> {
    /// The `L_I` cell of a global pixel id: the plain table's entry, or the compact one's.
    fn image_cell(&self, pixel: u32) -> Option<u32> {
        if self.lut.tables().image {
            return self.image.get(pixel as usize);
        }
        let camera = self.ends.partition_point(|&e| e <= pixel);
        let first = self.lut.camera(camera)?.first_pixel;
        self.lut
            .image_cell(camera, pixel.wrapping_sub(first) as usize)
    }

    fn visit(&mut self, pixel: u32) -> Result<(), LutError> {
        let cell = self.cell;
        if self.prev.is_some_and(|q| pixel <= q) {
            return Err(LutError::MappingOrder { cell });
        }
        self.prev = Some(pixel);
        // Counted without a branch on the table's bytes: about half the pixels of a cell
        // may be extras, in no order a predictor could follow.
        let other = self.image_cell(pixel) != Some(cell);
        if !self.precise {
            self.others += u64::from(other);
        } else if other && !self.extras.contains(pixel, cell) {
            return Err(LutError::StrayMapping { cell, pixel });
        }
        let camera = self.ends.partition_point(|&e| e <= pixel);
        self.cameras = self
            .cameras
            .saturating_add(u16::from(camera != self.last_camera));
        self.last_camera = camera;
        self.mappings += 1;
        Ok(())
    }
}

/// Checks each camera's extra list (sorted, inside the camera and the map, never the pixel's
/// `L_I` cell) and fills `ends` with one past each camera's last global pixel id.
fn check_extras(lut: &Lut<'_>, ends: &mut [u32; 256]) -> Result<(), LutError> {
    let cell_sentinel = lut.cell_sentinel();
    let mut last: Option<(u32, u32)> = None;
    for (c, end) in ends.iter_mut().enumerate().take(lut.camera_count()) {
        let bad = LutError::BadExtra { camera: c as u16 };
        let (Some(cam), Some(extras)) = (lut.camera(c), lut.extras(c)) else {
            return Err(bad);
        };
        // Bounded by the checked total pixel count.
        *end = cam.first_pixel.wrapping_add(cam.pixel_count() as u32);
        // The pixels' `L_I` cells in step with the extras, which are sorted by pixel: one
        // pass over the table (the compact one is read row by row, not looked up per pixel).
        let mut image = lut.image_cells(c).ok_or(bad)?.enumerate();
        let mut at: Option<(usize, u32)> = None;
        for (offset, cell) in extras.iter() {
            let pixel = offset.wrapping_add(cam.first_pixel);
            if offset as usize >= cam.pixel_count()
                || cell >= cell_sentinel
                || last.is_some_and(|l| (pixel, cell) <= l)
            {
                return Err(bad);
            }
            while at.is_none_or(|(i, _)| i < offset as usize) {
                at = Some(image.next().ok_or(bad)?);
            }
            if at == Some((offset as usize, cell)) {
                return Err(bad);
            }
            last = Some((pixel, cell));
        }
    }
    Ok(())
}

/// The agreement of `L_I`, the extras, `L_M`, the spill list and the coverage (see
/// "Agreement" in the crate documentation). Runs after `check_tables` proved every index in
/// range and the spill list sorted by cell.
///
/// The check proper is one walk that counts the `L_M` pixels that are not their cell's by
/// `L_I` (`others`), then a look-up of every extra mapping in its cell's `L_M` slots or spill
/// entries. With each cell's pixels strictly ascending and the extras distinct and never
/// their pixel's `L_I` cell (`check_extras`), the extras are then among the others, as many
/// as they, hence all of them; and with as many `L_M` mappings as `L_I` and the extras hold,
/// the `L_I` mappings in `L_M` are all of `L_I`'s. When any of it fails, a precise walk names
/// the first offending cell, as the error says.
pub(crate) fn check(lut: &Lut<'_>) -> Result<(), LutError> {
    let mut ends = [0u32; 256];
    check_extras(lut, &mut ends)?;
    if !lut.tables().map {
        return Ok(());
    }
    let ends = ends.get(..lut.camera_count()).unwrap_or(&[]);
    let extras = lut.extras_all();
    match walk(lut, ends, false) {
        Ok(others) if others == extras.len() as u64 && extras_in_map(lut, extras) => Ok(()),
        _ => walk(lut, ends, true).and(Err(LutError::MappingCount {
            map: 0,
            image: extras.len() as u64,
        })),
    }
}

/// Whether every extra mapping is in its cell's `L_M` slots or spill entries.
fn extras_in_map(lut: &Lut<'_>, extras: Extras<'_>) -> bool {
    let pixel_sentinel = lut.pixel_sentinel();
    // The spill list is a list of pairs of the same shape as the extras, `(cell, pixel)`
    // sorted by cell then pixel, so the same view searches it.
    let spill = Extras::new(
        lut.section(lut.spill_start, lut.extra_start),
        lut.cell_width,
        lut.pixel_width,
        0,
    );
    extras.iter().all(|(pixel, cell)| {
        lut.map_slots(cell as usize).is_some_and(|slots| {
            slots
                .iter()
                .take_while(|&p| p != pixel_sentinel)
                .any(|p| p == pixel)
        }) || spill.contains(cell, pixel)
    })
}

/// Walks every cell's `L_M` pixels (slots, then spill entries), checking their order and the
/// coverage, and the total against `L_I` and the extras. Returns the count of pixels that are
/// not their cell's by `L_I`; a `precise` walk also proves each of them an extra mapping.
fn walk(lut: &Lut<'_>, ends: &[u32], precise: bool) -> Result<u64, LutError> {
    let image = lut.image_tables_all();
    let extras = lut.extras_all();
    let pixel_sentinel = lut.pixel_sentinel();
    let coverage = lut.coverage();
    let mut spill = lut.spill_entries().peekable();
    let mut map_mappings = 0u64;
    let mut others = 0u64;
    for cell in 0..lut.cell_count() {
        let mut walk = CellWalk {
            lut,
            cell: cell as u32,
            image,
            extras,
            ends,
            prev: None,
            cameras: 0,
            last_camera: usize::MAX,
            mappings: 0,
            precise,
            others: 0,
        };
        if let Some(slots) = lut.map_slots(cell) {
            for pixel in slots.iter().take_while(|&p| p != pixel_sentinel) {
                walk.visit(pixel)?;
            }
        }
        while let Some(&(c, pixel)) = spill.peek() {
            if c as usize != cell {
                break;
            }
            spill.next();
            walk.visit(pixel)?;
        }
        let stored = coverage.get(cell).copied().unwrap_or(0);
        if u16::from(stored) != walk.cameras {
            return Err(LutError::Coverage {
                cell: cell as u32,
                stored,
                cameras: walk.cameras,
            });
        }
        map_mappings += walk.mappings;
        others += walk.others;
    }
    let cell_sentinel = lut.cell_sentinel();
    let image_cells = (0..lut.camera_count()).map(|c| image_mappings(lut, c, cell_sentinel));
    let image_mappings = image_cells.sum::<u64>() + extras.len() as u64;
    if map_mappings != image_mappings {
        return Err(LutError::MappingCount {
            map: map_mappings,
            image: image_mappings,
        });
    }
    Ok(others)
}

/// The pixels of camera `c` whose `L_I` entry is a cell (plain or compact table).
fn image_mappings(lut: &Lut<'_>, c: usize, cell_sentinel: u32) -> u64 {
    if let Some(t) = lut.image_table(c) {
        return t.iter().filter(|&x| x != cell_sentinel).count() as u64;
    }
    let height = lut.camera(c).map_or(0, |cam| cam.height);
    (0..height)
        .filter_map(|y| lut.compact_row(c, y))
        .map(|r| r.cells().filter(|&x| x != cell_sentinel).count() as u64)
        .sum()
}
