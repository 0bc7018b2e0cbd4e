//! The memory limit: a plain read of the bytes the kernel touches, the figure the kernel's
//! time is compared with.
//!
//! May use the LUT format only.

use freespace_luts::Lut;

/// The memory limit: reads every byte of `slices` once (wide loads, folded so the reads
/// cannot be optimised away).
pub fn read_bytes(slices: &[&[u8]]) -> u64 {
    let mut acc = 0u64;
    for s in slices {
        let mut words = s.chunks_exact(8);
        for w in &mut words {
            acc ^= u64::from_le_bytes([w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]]);
        }
        for &b in words.remainder() {
            acc ^= b as u64;
        }
    }
    acc
}

/// The store floor's cells: the cell of every mapping of `lut` in the order an image-based
/// kernel stores them (per camera, each mapped pixel's `L_I` cell in pixel order, then the
/// camera's extra mappings).
pub fn mapped_cells(lut: &Lut<'_>) -> Vec<u32> {
    let sentinel = lut.cell_sentinel();
    let mut out = Vec::new();
    for c in 0..lut.camera_count() {
        if let Some(cells) = lut.image_cells(c) {
            out.extend(cells.filter(|&v| v != sentinel));
        }
        if let Some(x) = lut.extras(c) {
            out.extend(x.iter().map(|(_, cell)| cell));
        }
    }
    out
}

/// Runs of one cell in `lut`'s `L_I`: maximal sequences of neighbouring pixels of one image
/// row that view the same cell. A kernel that stores once per run instead of once per pixel
/// would save the difference to the mapped pixels.
pub fn cell_runs(lut: &Lut<'_>) -> usize {
    let sentinel = lut.cell_sentinel();
    let mut runs = 0;
    for c in 0..lut.camera_count() {
        let (Some(cam), Some(cells)) = (lut.camera(c), lut.image_cells(c)) else {
            continue;
        };
        let mut prev = sentinel;
        for (i, cell) in cells.enumerate() {
            if i % cam.width as usize == 0 {
                prev = sentinel;
            }
            if cell != sentinel && cell != prev {
                runs += 1;
            }
            prev = cell;
        }
    }
    runs
}

/// The store floor: marks each of `cells` free in `map` once, reading nothing else. No
/// kernel that stores once per mapping (every image-based one) can be faster; cells past the
/// map are skipped.
///
/// The cells are read eight at a time before any of them is stored to, as the fast kernel
/// reads its lanes: on a core that holds a load back until older stores' addresses are known,
/// one read per store would measure that wait instead of the stores.
pub fn store_each(cells: &[u32], map: &mut [u8]) {
    let mut groups = cells.chunks_exact(8);
    for g in &mut groups {
        let mut v = [0u32; 8];
        v.copy_from_slice(g);
        std::sync::atomic::compiler_fence(std::sync::atomic::Ordering::SeqCst);
        for c in v {
            if let Some(m) = map.get_mut(c as usize) {
                *m = 0;
            }
        }
    }
    for &c in groups.remainder() {
        if let Some(m) = map.get_mut(c as usize) {
            *m = 0;
        }
    }
}

/// Which bytes of every pixel a kernel reads, for [`touched`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Reads {
    /// Live, background and `L_I` of every pixel: the paper's loop.
    Every,
    /// The same inside the row spans only: the fast kernel.
    InSpans,
    /// Live and background inside the row spans, no `L_I`: the change-driven kernel, which
    /// reads the `L_I` entries of the pixels that differ only (not counted, nor its counts).
    ImagesInSpans,
}

/// The slices a kernel reads (see [`Reads`]), and the extra mappings of every camera (the
/// pixels they name are read again, a few bytes not counted here).
pub(super) fn touched<'a>(
    lut: &Lut<'a>,
    live: &[&'a [u8]],
    bg: &[&'a [u8]],
    reads: Reads,
) -> Vec<&'a [u8]> {
    let mut out = Vec::new();
    for c in 0..lut.camera_count() {
        if reads == Reads::InSpans && !lut.tables().image {
            compact_touched(lut, c, live, bg, &mut out);
            continue;
        }
        let Some(cam) = lut.camera(c) else {
            continue;
        };
        let table = lut.image_table(c);
        if table.is_none() && reads != Reads::ImagesInSpans {
            continue;
        }
        if let Some(x) = lut.extras(c) {
            out.push(x.as_bytes());
        }
        if let (Reads::Every, Some(t)) = (reads, table) {
            out.extend([live[c], bg[c], t.as_bytes()]);
            continue;
        }
        let w = cam.width as usize;
        for (row, (s, e)) in lut.row_spans(c).enumerate() {
            let (a, b) = (row * w + s as usize, row * w + e as usize);
            out.extend([&live[c][a..b], &bg[c][a..b]]);
            if let (Reads::InSpans, Some(t)) = (reads, table) {
                let eb = t.width().bytes();
                out.push(&t.as_bytes()[a * eb..b * eb]);
            }
        }
    }
    out
}

/// The bytes the fast kernel reads of camera `c` over the compact `L_I`: the live and
/// background pixels of each row's span and the row's blocks, then the extra mappings.
fn compact_touched<'a>(
    lut: &Lut<'a>,
    c: usize,
    live: &[&'a [u8]],
    bg: &[&'a [u8]],
    out: &mut Vec<&'a [u8]>,
) {
    let Some(cam) = lut.camera(c) else {
        return;
    };
    if let Some(x) = lut.extras(c) {
        out.push(x.as_bytes());
    }
    let w = cam.width as usize;
    for y in 0..cam.height {
        let Some(row) = lut.compact_row(c, y) else {
            continue;
        };
        let (a, b) = (
            y as usize * w + row.start as usize,
            y as usize * w + row.end as usize,
        );
        out.extend([&live[c][a..b], &bg[c][a..b], row.as_bytes()]);
    }
}

/// The live frames alone: what every kernel must read at the least.
pub(super) fn live_only<'a>(live: &[&'a [u8]]) -> Vec<&'a [u8]> {
    live.to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn store_each_marks_every_cell_and_only_those() {
        let mut map = vec![1u8; 6];
        store_each(&[4, 1, 4, 9], &mut map);
        assert_eq!(map, [1, 0, 1, 1, 0, 1]);
    }

    #[test]
    fn cell_runs_count_changes_of_cell_along_rows() {
        use freespace_luts::{encode, CameraTable, NO_CELL};
        // Two rows of 4: [0 0 1 -] and [1 1 1 2]: runs 0, 1 | 1, 2.
        let t = CameraTable {
            width: 4,
            height: 2,
            threshold: 10,
            cells: vec![0, 0, 1, NO_CELL, 1, 1, 1, 2],
            extra: Vec::new(),
        };
        let bytes = encode(3, 1, &[t], None).unwrap().bytes;
        assert_eq!(cell_runs(&Lut::parse(&bytes).unwrap()), 4);
    }

    #[test]
    fn read_bytes_reads_everything() {
        let a = [1u8, 2, 3, 4, 5, 6, 7, 8, 9];
        let b = [0x10u8; 3];
        let want = u64::from_le_bytes([1, 2, 3, 4, 5, 6, 7, 8]) ^ 9 ^ 0x10;
        assert_eq!(read_bytes(&[&a, &b]), want);
    }
}
