//! Encoding LUT files on the host (feature `std`).

use crate::{IndexWidth, CAMERA_LEN, CRC, HEADER_LEN, MAGIC, SPAN_LEN, VERSION};
use std::fmt;

/// Marks a pixel that views no map cell in [`CameraTable::cells`].
pub const NO_CELL: u32 = u32::MAX;

/// The image-to-map mapping of one camera, as LUT generation computes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CameraTable {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Difference threshold `tau` recorded for the camera.
    pub threshold: u8,
    /// Per pixel, row-major: the linear index of the cell it views, or [`NO_CELL`].
    pub cells: Vec<u32>,
    /// Extra mappings `(pixel offset, cell)` (see "Extra mappings" in the crate
    /// documentation): cells this camera views that no pixel's entry of `cells` names, each
    /// with the pixel its centre projects to. Any order; no pair twice, and never the
    /// pixel's own entry of `cells`.
    pub extra: Vec<(u32, u32)>,
}

/// An encoded LUT with the figures of its map table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Encoded {
    /// The file.
    pub bytes: Vec<u8>,
    /// `K`, the pixel slots per cell of `L_M`.
    pub k: u16,
    /// All pixel-to-cell mappings, the extra mappings included.
    pub mappings: u64,
    /// The extra mappings of all cameras.
    pub extras: u64,
    /// Mappings held in the `K` slots; the rest are in the spill list.
    pub in_slots: u64,
}

impl Encoded {
    /// Marks the record as the LUT of the plane `z_mm` above the floor (header offset 28, see
    /// "Planes" in the crate documentation) and recomputes the CRC.
    pub fn set_plane_z(&mut self, z_mm: i32) {
        let n = self.bytes.len();
        if n < crate::HEADER_LEN + crate::CRC_LEN {
            return;
        }
        self.bytes[28..32].copy_from_slice(&z_mm.to_le_bytes());
        let crc = crate::CRC.checksum(&self.bytes[..n - crate::CRC_LEN]);
        self.bytes[n - crate::CRC_LEN..].copy_from_slice(&crc.to_le_bytes());
    }

    /// Share of all mappings that fit in the `K` slots (1.0 when there are none).
    pub fn slot_coverage(&self) -> f64 {
        if self.mappings == 0 {
            1.0
        } else {
            self.in_slots as f64 / self.mappings as f64
        }
    }
}

/// Why tables cannot be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// Zero or more than 255 cameras.
    CameraCount(usize),
    /// A map of zero cells, or of so many that indices overflow.
    MapSize,
    /// Camera `camera`'s cell list is not `width * height` long, or its size is zero.
    TableSize {
        /// Camera index.
        camera: usize,
    },
    /// Camera `camera`'s pixel `pixel` names a cell outside the map.
    CellOutOfRange {
        /// Camera index.
        camera: usize,
        /// Pixel offset in the image.
        pixel: usize,
    },
    /// Camera `camera`'s extra mapping `index` names a pixel outside the image or a cell
    /// outside the map, repeats another, or repeats the pixel's own cell.
    BadExtra {
        /// Camera index.
        camera: usize,
        /// Index in [`CameraTable::extra`].
        index: usize,
    },
    /// The file would exceed 4 GiB or the pixel ids 32 bits.
    TooLarge,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            EncodeError::CameraCount(n) => write!(f, "{n} cameras: a LUT holds 1 to 255"),
            EncodeError::MapSize => write!(f, "map size is zero or too large for 32-bit indices"),
            EncodeError::TableSize { camera } => {
                write!(
                    f,
                    "camera {camera}: cell table size does not match width x height"
                )
            }
            EncodeError::CellOutOfRange { camera, pixel } => {
                write!(
                    f,
                    "camera {camera}: pixel {pixel} names a cell outside the map"
                )
            }
            EncodeError::BadExtra { camera, index } => write!(
                f,
                "camera {camera}: extra mapping {index} is out of range, repeated, or the \
                 pixel's own cell"
            ),
            EncodeError::TooLarge => write!(f, "LUT would be larger than the format allows"),
        }
    }
}

impl std::error::Error for EncodeError {}

/// The smallest `K` such that at least `share` of all mappings fit in `K` slots per cell
/// (paper, section 4.2: "at least 95% of the mappings").
pub fn choose_k(per_cell: &[u32], share: f64) -> u16 {
    let total: u64 = per_cell.iter().map(|&n| n as u64).sum();
    if total == 0 {
        return 0;
    }
    let max = per_cell
        .iter()
        .copied()
        .max()
        .unwrap_or(0)
        .min(u16::MAX as u32);
    // hist[n] = number of cells with exactly n mappings (capped).
    let mut hist = vec![0u64; max as usize + 1];
    for &n in per_cell {
        hist[(n.min(max)) as usize] += 1;
    }
    // fit(K) = sum min(n, K); fit(K) - fit(K-1) = cells with n >= K.
    let mut at_least: u64 = per_cell.len() as u64 - hist[0];
    let mut fit = 0u64;
    for k in 1..=max {
        fit += at_least;
        if fit as f64 >= share * total as f64 {
            return k as u16;
        }
        at_least -= hist[k as usize];
    }
    max as u16
}

/// Encodes the tables of a site as a LUT file. `k = None` chooses `K` by [`choose_k`] at 95%.
pub fn encode(
    cols: u32,
    rows: u32,
    cameras: &[CameraTable],
    k: Option<u16>,
) -> Result<Encoded, EncodeError> {
    if cameras.is_empty() || cameras.len() > 255 {
        return Err(EncodeError::CameraCount(cameras.len()));
    }
    let cells = cols as u64 * rows as u64;
    if cells == 0 || cells >= u32::MAX as u64 {
        return Err(EncodeError::MapSize);
    }
    let cells = cells as usize;
    let mut total_pixels: u64 = 0;
    for (c, cam) in cameras.iter().enumerate() {
        let n = cam.width as u64 * cam.height as u64;
        if n == 0 || cam.cells.len() as u64 != n {
            return Err(EncodeError::TableSize { camera: c });
        }
        if let Some(p) = cam
            .cells
            .iter()
            .position(|&x| x != NO_CELL && x as usize >= cells)
        {
            return Err(EncodeError::CellOutOfRange {
                camera: c,
                pixel: p,
            });
        }
        total_pixels += n;
    }
    let extras = sorted_extras(cameras, cells)?;
    if total_pixels >= u32::MAX as u64 {
        return Err(EncodeError::TooLarge);
    }
    let cw = IndexWidth::for_max(cells as u64).ok_or(EncodeError::MapSize)?;
    let pw = IndexWidth::for_max(total_pixels).ok_or(EncodeError::TooLarge)?;

    let mut per_cell = vec![0u32; cells];
    let mut coverage = vec![0u8; cells];
    for (cam, extra) in cameras.iter().zip(&extras) {
        let mut seen = vec![false; cells];
        let extra_cells = extra.iter().map(|&(_, x)| x);
        for x in cam
            .cells
            .iter()
            .copied()
            .filter(|&x| x != NO_CELL)
            .chain(extra_cells)
        {
            per_cell[x as usize] += 1;
            if !seen[x as usize] {
                seen[x as usize] = true;
                coverage[x as usize] += 1;
            }
        }
    }
    let k = k.unwrap_or_else(|| choose_k(&per_cell, 0.95));
    let ku = k as usize;
    let sentinel = total_pixels as u32;
    let mut slots = vec![sentinel; cells * ku];
    let mut used = vec![0u32; cells];
    let mut spill: Vec<(u32, u32)> = Vec::new();
    let mut first = 0u32;
    let mut mappings = 0u64;
    // Pixels in ascending global order, each with its `L_I` cell and then its extra cells, so
    // that every cell's slots and spill entries come out ascending.
    for (cam, extra) in cameras.iter().zip(&extras) {
        let mut extra = extra.iter().peekable();
        for (offset, &x) in cam.cells.iter().enumerate() {
            let pixel = first + offset as u32;
            let here = core::iter::from_fn(|| extra.next_if(|e| e.0 as usize == offset));
            for x in core::iter::once(x)
                .filter(|&x| x != NO_CELL)
                .chain(here.map(|e| e.1))
            {
                mappings += 1;
                let u = &mut used[x as usize];
                if (*u as usize) < ku {
                    slots[x as usize * ku + *u as usize] = pixel;
                    *u += 1;
                } else {
                    spill.push((x, pixel));
                }
            }
        }
        first += cam.cells.len() as u32;
    }
    let extra_count: u64 = extras.iter().map(|e| e.len() as u64).sum();
    spill.sort_unstable();
    let in_slots = mappings - spill.len() as u64;

    let total_rows: u64 = cameras.iter().map(|c| c.height as u64).sum();
    let total = HEADER_LEN as u64
        + (cameras.len() * CAMERA_LEN) as u64
        + total_pixels * cw.bytes() as u64
        + total_rows * SPAN_LEN as u64
        + cells as u64
        + (cells * ku * pw.bytes()) as u64
        + spill.len() as u64 * (cw.bytes() + pw.bytes()) as u64
        + extra_count * (cw.bytes() + pw.bytes()) as u64
        + 4;
    if total > u32::MAX as u64 {
        return Err(EncodeError::TooLarge);
    }
    let mut out = Vec::with_capacity(total as usize);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.push(cw.bytes() as u8);
    out.push(pw.bytes() as u8);
    out.extend_from_slice(&(cameras.len() as u16).to_le_bytes());
    out.extend_from_slice(&k.to_le_bytes());
    out.extend_from_slice(&cols.to_le_bytes());
    out.extend_from_slice(&rows.to_le_bytes());
    out.extend_from_slice(&(spill.len() as u32).to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    for (cam, extra) in cameras.iter().zip(&extras) {
        out.extend_from_slice(&cam.width.to_le_bytes());
        out.extend_from_slice(&cam.height.to_le_bytes());
        out.push(cam.threshold);
        out.extend_from_slice(&[0u8; 3]);
        out.extend_from_slice(&(extra.len() as u32).to_le_bytes());
    }
    let put = |out: &mut Vec<u8>, w: IndexWidth, v: u32| match w {
        IndexWidth::U16 => out.extend_from_slice(&(v as u16).to_le_bytes()),
        IndexWidth::U32 => out.extend_from_slice(&v.to_le_bytes()),
    };
    let cell_sentinel = cells as u32;
    for cam in cameras {
        for &x in &cam.cells {
            put(&mut out, cw, if x == NO_CELL { cell_sentinel } else { x });
        }
    }
    for cam in cameras {
        for row in cam.cells.chunks_exact(cam.width as usize) {
            let first = row.iter().position(|&x| x != NO_CELL);
            let last = row.iter().rposition(|&x| x != NO_CELL);
            let (start, end) = match (first, last) {
                (Some(a), Some(b)) => (a as u32, b as u32 + 1),
                _ => (0, 0),
            };
            out.extend_from_slice(&start.to_le_bytes());
            out.extend_from_slice(&end.to_le_bytes());
        }
    }
    out.extend_from_slice(&coverage);
    for &p in &slots {
        put(&mut out, pw, p);
    }
    for &(c, p) in &spill {
        put(&mut out, cw, c);
        put(&mut out, pw, p);
    }
    let mut first = 0u32;
    for (cam, extra) in cameras.iter().zip(&extras) {
        for &(p, c) in extra {
            put(&mut out, pw, first + p);
            put(&mut out, cw, c);
        }
        first += cam.cells.len() as u32;
    }
    let crc = CRC.checksum(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    debug_assert_eq!(out.len() as u64, total);
    Ok(Encoded {
        bytes: out,
        k,
        mappings,
        extras: extra_count,
        in_slots,
    })
}

/// Every camera's extra mappings checked (pixel inside the image, cell inside the map, not
/// the pixel's own cell, no pair twice) and sorted by pixel then cell.
fn sorted_extras(
    cameras: &[CameraTable],
    cells: usize,
) -> Result<Vec<Vec<(u32, u32)>>, EncodeError> {
    let mut out = Vec::with_capacity(cameras.len());
    for (camera, cam) in cameras.iter().enumerate() {
        let bad = |index| EncodeError::BadExtra { camera, index };
        for (index, &(p, c)) in cam.extra.iter().enumerate() {
            let own = cam.cells.get(p as usize);
            if own.is_none() || c as usize >= cells || own == Some(&c) {
                return Err(bad(index));
            }
        }
        let mut order: Vec<usize> = (0..cam.extra.len()).collect();
        order.sort_unstable_by_key(|&i| cam.extra[i]);
        if let Some(w) = order
            .windows(2)
            .find(|w| cam.extra[w[0]] == cam.extra[w[1]])
        {
            return Err(bad(w[1].max(w[0])));
        }
        out.push(order.into_iter().map(|i| cam.extra[i]).collect());
    }
    Ok(out)
}
