//! Random sites for the tests of the kernels, streaming kernel, evidence and wire format: LUTs
//! with cameras of random sizes, masked pixels, extra mappings, backgrounds and live images.

use crate::kernel::{compute, FrameSet, Variant};
use crate::luts::{encode_tables, CameraTable, Lut, Tables, NO_CELL};
use crate::map::{Cell, OccupancyMap};
use proptest::prelude::*;
use std::vec::Vec;

/// A one-row map of the given cell bytes (plus the sentinel).
pub fn row_map(cells: &[u8]) -> OccupancyMap<Vec<u8>> {
    let mut v = cells.to_vec();
    v.push(Cell::Unknown as u8);
    OccupancyMap::from_storage(cells.len() as u32, 1, v).unwrap()
}

/// Valid extra mappings of a camera from random `(pixel, cell)` pairs: those naming the
/// pixel's own cell dropped, sorted, no pair twice.
pub fn extras_of(cells: &[u32], raw: Vec<(u32, u32)>) -> Vec<(u32, u32)> {
    let mut extra: Vec<(u32, u32)> = raw
        .into_iter()
        .filter(|&(p, c)| cells.get(p as usize).is_some_and(|&own| own != c))
        .collect();
    extra.sort_unstable();
    extra.dedup();
    extra
}

/// A strategy of up to `n / 2 + 2` random extra pairs for a camera of `n` pixels and a map of
/// `cells` cells (filter them with [`extras_of`]).
pub fn raw_extras(n: u32, cells: u32) -> impl Strategy<Value = Vec<(u32, u32)>> {
    proptest::collection::vec((0..n, 0..cells), 0..(n as usize / 2 + 2))
}

/// One random site and frame.
#[derive(Debug, Clone)]
pub struct Case {
    pub cols: u32,
    pub rows: u32,
    pub tables: Vec<CameraTable>,
    pub live: Vec<Vec<u8>>,
    pub bg: Vec<Vec<u8>>,
    /// The tables the LUT holds: the host's, the plain ones only, or the device's.
    pub lut_tables: Tables,
}

impl Case {
    pub fn lut_bytes(&self) -> Vec<u8> {
        encode_tables(self.cols, self.rows, &self.tables, None, self.lut_tables)
            .unwrap()
            .bytes
    }

    pub fn cells(&self) -> usize {
        (self.cols * self.rows) as usize
    }

    /// The frame-based kernel's map of the whole frame.
    pub fn frame_map(&self, lut: &Lut<'_>) -> Vec<u8> {
        let l: Vec<&[u8]> = self.live.iter().map(|x| x.as_slice()).collect();
        let b: Vec<&[u8]> = self.bg.iter().map(|x| x.as_slice()).collect();
        let frames = FrameSet::new(lut, &l, &b).unwrap();
        let mut map =
            OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; self.cells() + 1]).unwrap();
        compute(&frames, Variant::ImageSentinel, &mut map).unwrap();
        map.as_bytes().to_vec()
    }

    /// Equation 5 written out over the pixels of the delivered lines only.
    pub fn reference(&self, delivered: impl Fn(usize, usize) -> bool) -> Vec<u8> {
        let cells = self.cells();
        let mut seen = vec![false; cells];
        let mut free = vec![false; cells];
        for (c, t) in self.tables.iter().enumerate() {
            let extra = t.extra.iter().map(|&(p, cell)| (p as usize, cell));
            for (p, cell) in t.cells.iter().copied().enumerate().chain(extra) {
                if cell == NO_CELL || !delivered(c, p / t.width as usize) {
                    continue;
                }
                seen[cell as usize] = true;
                if self.live[c][p].abs_diff(self.bg[c][p]) <= t.threshold {
                    free[cell as usize] = true;
                }
            }
        }
        (0..cells)
            .map(|i| match (seen[i], free[i]) {
                (false, _) => Cell::Unknown as u8,
                (true, true) => Cell::Free as u8,
                (true, false) => Cell::Occupied as u8,
            })
            .collect()
    }
}

/// Cells as a real camera's row sees them: a walk of small steps over the map (the compact
/// `L_I`'s coded blocks), now and then a pixel that views no cell.
pub fn walk(cols: u32, rows: u32, n: usize) -> impl Strategy<Value = Vec<u32>> {
    (
        0..cols * rows,
        proptest::collection::vec((-2i64..3, -1i64..2, 0u8..30), n),
    )
        .prop_map(move |(start, steps)| {
            let (mut c, mut r) = ((start % cols) as i64, (start / cols) as i64);
            steps
                .into_iter()
                .map(|(dc, dr, hole)| {
                    c = (c + dc).clamp(0, cols as i64 - 1);
                    r = (r + dr).clamp(0, rows as i64 - 1);
                    if hole == 0 {
                        NO_CELL
                    } else {
                        (r * cols as i64 + c) as u32
                    }
                })
                .collect()
        })
}

/// One camera's `L_I` of `n` pixels on a `cols x rows` map: uniform cells with a share of
/// pixels that view none, or a [`walk`].
pub fn cell_table(cols: u32, rows: u32, n: usize) -> impl Strategy<Value = Vec<u32>> {
    prop_oneof![
        proptest::collection::vec(prop_oneof![1 => Just(NO_CELL), 4 => 0..cols * rows], n),
        walk(cols, rows, n),
    ]
}

/// One camera of a random site on a `cols x rows` map, of a width from `widths`: its table
/// ([`cell_table`] and valid extras), background and live image (the background moved by up
/// to 80 grey levels a pixel), and a threshold.
pub fn camera(
    cols: u32,
    rows: u32,
    widths: impl Strategy<Value = u32>,
) -> impl Strategy<Value = (CameraTable, Vec<u8>, Vec<u8>)> {
    (widths, 1u32..9, 0u8..60).prop_flat_map(move |(w, h, tau)| {
        let n = (w * h) as usize;
        (
            cell_table(cols, rows, n),
            proptest::collection::vec(any::<u8>(), n),
            proptest::collection::vec(-80i16..80, n),
            raw_extras(w * h, cols * rows),
        )
            .prop_map(move |(cells, bg, delta, raw)| {
                let live: Vec<u8> = bg
                    .iter()
                    .zip(&delta)
                    .map(|(&b, &d)| (b as i16 + d).clamp(0, 255) as u8)
                    .collect();
                (
                    CameraTable {
                        width: w,
                        height: h,
                        threshold: tau,
                        extra: extras_of(&cells, raw),
                        cells,
                    },
                    bg,
                    live,
                )
            })
    })
}

pub fn case() -> impl Strategy<Value = Case> {
    let sets = prop_oneof![
        Just(Tables::HOST),
        Just(Tables {
            image: true,
            map: true,
            compact: false
        }),
        Just(Tables::DEVICE),
    ];
    (1u32..12, 1u32..12, 1usize..5, sets).prop_flat_map(|(cols, rows, ncam, lut_tables)| {
        let cam = camera(cols, rows, prop_oneof![1u32..10, 30u32..80]);
        proptest::collection::vec(cam, ncam).prop_map(move |cams| {
            let mut tables = Vec::new();
            let mut bg = Vec::new();
            let mut live = Vec::new();
            for (t, b, l) in cams {
                tables.push(t);
                bg.push(b);
                live.push(l);
            }
            Case {
                cols,
                rows,
                tables,
                live,
                bg,
                lut_tables,
            }
        })
    })
}
