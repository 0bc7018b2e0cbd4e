//! Tests of the format against real encoded bytes: every error of the checked parse, and a
//! property test that parsing arbitrary or corrupted bytes never panics.

use super::*;
use proptest::prelude::*;

/// Two cameras (3x2 and 2x2) over a 3x2 map, with known mappings.
fn tables() -> Vec<CameraTable> {
    vec![
        CameraTable {
            width: 3,
            height: 2,
            threshold: 25,
            cells: vec![0, 0, 1, NO_CELL, 4, 4],
            extra: vec![],
        },
        CameraTable {
            width: 2,
            height: 2,
            threshold: 30,
            cells: vec![0, 1, NO_CELL, 0],
            extra: vec![],
        },
    ]
}

/// The plain tables only: the layout the offset-based tests below patch.
const PLAIN: Tables = Tables {
    image: true,
    map: true,
    compact: false,
};

fn sample() -> Vec<u8> {
    encode_tables(3, 2, &tables(), Some(2), PLAIN)
        .unwrap()
        .bytes
}

/// A version-3 file with the plain tables as a file of `version` (1 or 2): the 32-byte
/// header of those versions, the length and the CRC rewritten.
fn downgrade(b: &[u8], version: u16) -> Vec<u8> {
    assert_eq!(b[32], PLAIN.bits());
    let mut out = [&b[..32], &b[40..]].concat();
    out[4..6].copy_from_slice(&version.to_le_bytes());
    let n = out.len() as u32;
    out[24..28].copy_from_slice(&n.to_le_bytes());
    reseal(&mut out);
    out
}

/// Rewrites the CRC so that a deliberate header change is seen by the later checks.
fn reseal(b: &mut [u8]) {
    let n = b.len() - 4;
    let crc = CRC.checksum(&b[..n]);
    b[n..].copy_from_slice(&crc.to_le_bytes());
}

#[test]
fn round_trip() {
    let bytes = sample();
    let lut = Lut::parse(&bytes).unwrap();
    assert_eq!((lut.cols(), lut.rows(), lut.camera_count()), (3, 2, 2));
    assert_eq!(lut.cell_sentinel(), 6);
    assert_eq!(lut.pixel_sentinel(), 10);
    let c1 = lut.camera(1).unwrap();
    assert_eq!(
        (c1.width, c1.height, c1.threshold, c1.first_pixel),
        (2, 2, 30, 6)
    );
    let li: Vec<u32> = lut.image_table(0).unwrap().iter().collect();
    assert_eq!(li, vec![0, 0, 1, 6, 4, 4]);
    // Cell 0 is viewed by pixels 0, 1 (camera 0) and 6, 9 (camera 1): two in slots, two spilled.
    let s0: Vec<u32> = lut.map_slots(0).unwrap().iter().collect();
    assert_eq!(s0, vec![0, 1]);
    let spill: Vec<(u32, u32)> = lut.spill_entries().collect();
    assert_eq!(spill, vec![(0, 6), (0, 9)]);
    assert_eq!(lut.coverage(), &[2, 2, 0, 0, 1, 0]);
    let s2: Vec<u32> = lut.map_slots(2).unwrap().iter().collect();
    assert_eq!(s2, vec![10, 10]);
    assert_eq!(lut.locate_pixel(7), Some((1, 1)));
    assert_eq!(lut.locate_pixel(10), None);
    assert!(lut.image_table(2).is_none());
    assert!(lut.map_slots(6).is_none());
}

#[test]
fn parse_works_at_any_alignment() {
    let bytes = sample();
    let mut buf = vec![0u8; bytes.len() + 3];
    for off in 0..4 {
        buf[off..off + bytes.len()].copy_from_slice(&bytes);
        let lut = Lut::parse(&buf[off..off + bytes.len()]).unwrap();
        assert_eq!(lut.image_table(1).unwrap().get(3), Some(0));
    }
}

#[test]
fn k_chosen_for_95_percent() {
    // 19 cells of one mapping and one of 21: 40 mappings, K = 1 holds 20 (50%), K = 17 holds
    // 36 (90%), K = 19 holds 38 (95%).
    let mut per_cell = vec![1u32; 19];
    per_cell.push(21);
    assert_eq!(choose_k(&per_cell, 0.95), 19);
    assert_eq!(choose_k(&per_cell, 0.5), 1);
    assert_eq!(choose_k(&[0, 0], 0.95), 0);
    let e = encode(3, 2, &tables(), None).unwrap();
    assert!(e.slot_coverage() >= 0.95);
    assert_eq!(e.mappings, 8);
}

#[test]
fn truncated() {
    let bytes = sample();
    assert!(matches!(
        Lut::parse(&bytes[..10]),
        Err(LutError::Truncated { .. })
    ));
    assert_eq!(
        Lut::parse(&bytes[..bytes.len() - 1]).unwrap_err(),
        LutError::Truncated {
            needed: bytes.len() as u64,
            got: bytes.len() as u64 - 1
        }
    );
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(matches!(
        Lut::parse(&longer),
        Err(LutError::TrailingBytes { .. })
    ));
}

#[test]
fn bad_magic_and_version() {
    let mut b = sample();
    b[0] = b'X';
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::BadMagic);
    let mut b = sample();
    b[4] = 4;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::UnsupportedVersion(4));
    let mut b = sample();
    b[4] = 0;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::UnsupportedVersion(0));
}

#[test]
fn crc_mismatch() {
    let mut b = sample();
    let mid = b.len() / 2;
    b[mid] ^= 0x40;
    assert!(matches!(Lut::parse(&b), Err(LutError::CrcMismatch { .. })));
}

#[test]
fn out_of_range_indices_rejected_even_with_valid_crc() {
    let good = sample();
    let lut = Lut::parse(&good).unwrap();
    let li_off = HEADER_LEN + 2 * CAMERA_LEN;
    // L_I entry 0 -> cell 7 (past the sentinel 6).
    let mut b = good.clone();
    b[li_off] = 7;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::CellIndexOutOfRange);
    // L_M slot of cell 0 -> pixel 11 (past the sentinel 10).
    let map_off = li_off + lut.total_pixels() * 2 + 4 * SPAN_LEN + lut.cell_count();
    let mut b = good.clone();
    b[map_off] = 11;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::PixelIndexOutOfRange);
    // Cell 2's slots are [sentinel, sentinel]; a used slot after an unused one is refused.
    let mut b = good.clone();
    b[map_off + 2 * 2 * 2 + 2] = 3;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::PixelIndexOutOfRange);
    // Spill out of order.
    let spill_off = map_off + lut.cell_count() * 2 * 2;
    let mut b = good.clone();
    b[spill_off] = 5; // (5, 6) then (0, 9)
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::BadSpill);
}

#[test]
fn row_spans() {
    let bytes = sample();
    let lut = Lut::parse(&bytes).unwrap();
    // Camera 0 rows: [0, 0, 1] -> 0..3; [-, 4, 4] -> 1..3. Camera 1: [0, 1] -> 0..2; [-, 0] -> 1..2.
    assert_eq!(lut.row_spans(0).collect::<Vec<_>>(), vec![(0, 3), (1, 3)]);
    assert_eq!(lut.row_spans(1).collect::<Vec<_>>(), vec![(0, 2), (1, 2)]);
    assert_eq!(lut.row_span(1, 1), Some((1, 2)));
    assert_eq!(lut.row_span(1, 2), None);
    let spans_off = HEADER_LEN + 2 * CAMERA_LEN + lut.total_pixels() * 2;
    // A span that leaves out a mapped pixel: camera 0 row 1 as 2..3 hides pixel 1 (cell 4).
    let mut b = bytes.clone();
    b[spans_off + SPAN_LEN] = 2;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::BadSpan);
    // A span past the row's end.
    let mut b = bytes.clone();
    b[spans_off + 4] = 4;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::BadSpan);
}

#[test]
fn dimension_errors() {
    let good = sample();
    // A different map size with the same announced length.
    let mut b = good.clone();
    b[12] = 4;
    reseal(&mut b);
    assert!(matches!(
        Lut::parse(&b),
        Err(LutError::LengthMismatch { .. })
    ));
    let mut b = good.clone();
    b[8] = 0;
    b[9] = 0;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::BadDimensions);
    let mut b = good.clone();
    b[6] = 3;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::BadIndexWidth(3));
    let mut b = good.clone();
    b[HEADER_LEN + 9] = 1;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::ReservedNotZero);
    let mut b = good.clone();
    b[33] = 1;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::ReservedNotZero);
    // Table bits: none of the two L_I, an unknown table, slots without L_M.
    for bits in [0b010, 0b1011] {
        let mut b = good.clone();
        b[32] = bits;
        reseal(&mut b);
        assert_eq!(Lut::parse(&b).unwrap_err(), LutError::BadTables(bits));
    }
    let mut b = good.clone();
    b[32] = 0b001;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::BadTables(0b001));
}

/// The sample's tables encoded as the record of plane `z`.
fn plane(z: i32) -> Vec<u8> {
    let mut e = encode(3, 2, &tables(), None).unwrap();
    e.set_plane_z(z);
    e.bytes
}

#[test]
fn a_stack_holds_the_floor_then_planes() {
    let floor = sample();
    let one = LutStack::parse(&floor).unwrap();
    assert_eq!((one.floor().plane_z_mm(), one.plane_count()), (0, 0));
    let file = [floor.clone(), plane(500), plane(1000)].concat();
    let st = LutStack::parse(&file).unwrap();
    assert_eq!(st.floor().as_bytes(), &floor[..]);
    let z: Vec<i32> = st.planes().map(|p| p.plane_z_mm()).collect();
    assert_eq!(z, vec![500, 1000]);
    // Each plane is a complete LUT of its own.
    assert_eq!(Lut::parse(&plane(500)).unwrap().plane_z_mm(), 500);
    // A one-record view of a stack file sees the trailing records.
    assert!(matches!(
        Lut::parse(&file),
        Err(LutError::TrailingBytes { .. })
    ));
}

#[test]
fn stack_errors() {
    let floor = sample();
    assert_eq!(
        LutStack::parse(&plane(500)).unwrap_err(),
        LutError::FloorNotFirst
    );
    let file = [floor.clone(), plane(1000), plane(500)].concat();
    assert_eq!(
        LutStack::parse(&file).unwrap_err(),
        LutError::PlaneOrder { index: 2 }
    );
    let file = [floor.clone(), plane(0)].concat();
    assert_eq!(
        LutStack::parse(&file).unwrap_err(),
        LutError::PlaneOrder { index: 1 }
    );
    // Another grid.
    let mut other = encode(2, 3, &tables(), None).unwrap();
    other.set_plane_z(500);
    let file = [floor.clone(), other.bytes].concat();
    assert_eq!(
        LutStack::parse(&file).unwrap_err(),
        LutError::PlaneMismatch { index: 1 }
    );
    // Another threshold.
    let mut t = tables();
    t[0].threshold += 1;
    let mut other = encode(3, 2, &t, None).unwrap();
    other.set_plane_z(500);
    let file = [floor.clone(), other.bytes].concat();
    assert_eq!(
        LutStack::parse(&file).unwrap_err(),
        LutError::PlaneMismatch { index: 1 }
    );
    let mut file = floor.clone();
    for k in 1..=(MAX_PLANES as i32 + 1) {
        file.extend(plane(100 * k));
    }
    assert_eq!(LutStack::parse(&file).unwrap_err(), LutError::TooManyPlanes);
    // A truncated last record, and a corrupt one, are the record's own errors.
    let file = [floor.clone(), plane(500)].concat();
    assert!(matches!(
        LutStack::parse(&file[..file.len() - 3]),
        Err(LutError::Truncated { .. })
    ));
    let mut bad = file.clone();
    let n = bad.len();
    bad[n - 10] ^= 1;
    assert!(matches!(
        LutStack::parse(&bad),
        Err(LutError::CrcMismatch { .. })
    ));
    assert!(matches!(
        LutStack::parse(&[]),
        Err(LutError::Truncated { .. })
    ));
    // A few stray bytes after the floor.
    let file = [floor.clone(), vec![0; 5]].concat();
    assert!(matches!(
        LutStack::parse(&file),
        Err(LutError::Truncated { .. })
    ));
}

proptest! {
    /// Any byte string is a stack or an error, never a panic.
    #[test]
    fn stack_parse_never_panics(cut in 0usize..600, flip in 0usize..600, bit in 0u8..8) {
        let mut file = [sample(), plane(500)].concat();
        if flip < file.len() {
            file[flip] ^= 1 << bit;
        }
        let cut = cut.min(file.len());
        let _ = LutStack::parse(&file[..cut]);
    }
}

#[test]
fn encode_errors() {
    assert_eq!(
        encode(3, 2, &[], None).unwrap_err(),
        EncodeError::CameraCount(0)
    );
    assert_eq!(
        encode(0, 2, &tables(), None).unwrap_err(),
        EncodeError::MapSize
    );
    let mut t = tables();
    t[1].cells.pop();
    assert_eq!(
        encode(3, 2, &t, None).unwrap_err(),
        EncodeError::TableSize { camera: 1 }
    );
    let mut t = tables();
    t[0].cells[2] = 6;
    assert_eq!(
        encode(3, 2, &t, None).unwrap_err(),
        EncodeError::CellOutOfRange {
            camera: 0,
            pixel: 2
        }
    );
}

#[test]
fn errors_display_one_line() {
    let errs = [
        LutError::Truncated { needed: 9, got: 1 },
        LutError::BadMagic,
        LutError::UnsupportedVersion(7),
        LutError::CrcMismatch {
            stored: 1,
            computed: 2,
        },
        LutError::BadDimensions,
        LutError::FloorNotFirst,
        LutError::PlaneOrder { index: 2 },
        LutError::PlaneMismatch { index: 1 },
        LutError::TooManyPlanes,
        LutError::BadExtra { camera: 1 },
        LutError::MappingOrder { cell: 3 },
        LutError::StrayMapping { cell: 3, pixel: 4 },
        LutError::MappingCount { map: 1, image: 2 },
        LutError::Coverage {
            cell: 1,
            stored: 2,
            cameras: 1,
        },
    ];
    for e in errs {
        let s = e.to_string();
        assert!(!s.is_empty() && !s.contains('\n'), "{s}");
    }
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        let _ = Lut::parse(&bytes);
    }

    #[test]
    fn corrupted_lut_is_refused_or_consistent(pos in 0usize..400, val in any::<u8>(), seal in any::<bool>()) {
        let mut b = sample();
        let pos = pos % b.len();
        b[pos] = val;
        if seal { reseal(&mut b); }
        if let Ok(lut) = Lut::parse(&b) {
            // A view that passed the check answers every accessor without panicking.
            for c in 0..lut.camera_count() + 1 {
                if let Some(t) = lut.image_table(c) {
                    prop_assert!(t.iter().all(|x| x <= lut.cell_sentinel()));
                }
            }
            for cell in 0..lut.cell_count() + 1 {
                let _ = lut.map_slots(cell).map(|s| s.iter().count());
            }
            let _ = lut.spill_entries().count();
            let _ = lut.coverage().len();
        }
    }
}

/// The sample's tables with extra mappings: camera 0's pixel 2 (cell 1) also views cell 2,
/// camera 1's pixel 3 (cell 0) also views cell 2 and its pixel 1 (cell 1) cell 5.
fn tables_with_extras() -> Vec<CameraTable> {
    let mut t = tables();
    t[0].extra = vec![(2, 2)];
    t[1].extra = vec![(3, 2), (1, 5)];
    t
}

fn sample_with_extras() -> Vec<u8> {
    encode_tables(3, 2, &tables_with_extras(), Some(2), PLAIN)
        .unwrap()
        .bytes
}

#[test]
fn extras_round_trip() {
    let e = encode(3, 2, &tables_with_extras(), Some(2)).unwrap();
    assert_eq!((e.mappings, e.extras), (11, 3));
    let lut = Lut::parse(&e.bytes).unwrap();
    assert_eq!(lut.version(), VERSION);
    assert_eq!(lut.extra_count(), 3);
    let x0: Vec<(u32, u32)> = lut.extras(0).unwrap().iter().collect();
    assert_eq!(x0, vec![(2, 2)]);
    // Sorted by pixel, offsets in the camera's image.
    let x1: Vec<(u32, u32)> = lut.extras(1).unwrap().iter().collect();
    assert_eq!(x1, vec![(1, 5), (3, 2)]);
    assert!(lut.extras(2).is_none());
    let x1 = lut.extras(1).unwrap();
    assert_eq!(x1.pixels(2, 4).iter().collect::<Vec<_>>(), vec![(3, 2)]);
    assert_eq!(x1.pixels(0, 2).iter().collect::<Vec<_>>(), vec![(1, 5)]);
    assert!(x1.pixels(4, 9).is_empty());
    assert!(x1.contains(3, 2) && !x1.contains(3, 0));
    // Extras are mappings like any other: cell 2 <- pixels 2 (camera 0) and 9 (camera 1).
    let s2: Vec<u32> = lut.map_slots(2).unwrap().iter().collect();
    assert_eq!(s2, vec![2, 9]);
    let s5: Vec<u32> = lut.map_slots(5).unwrap().iter().collect();
    assert_eq!(s5, vec![7, 10]);
    assert_eq!(lut.coverage(), &[2, 2, 2, 0, 1, 1]);
    // L_I is unchanged.
    let li: Vec<u32> = lut.image_table(1).unwrap().iter().collect();
    assert_eq!(li, vec![0, 1, 6, 0]);
}

#[test]
fn version_1_reads_as_no_extras() {
    let b = downgrade(&sample(), 1);
    let lut = Lut::parse(&b).unwrap();
    assert_eq!((lut.version(), lut.extra_count()), (1, 0));
    assert!(lut.extras(0).unwrap().is_empty());
    assert_eq!(lut.tables(), PLAIN);
    // Version 1 has no extra count: those bytes are reserved.
    let b = downgrade(&sample_with_extras(), 1);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::ReservedNotZero);
    // Version 2 reads its extras, and the same tables as version 3.
    let b = downgrade(&sample_with_extras(), 2);
    let v2 = Lut::parse(&b).unwrap();
    let good = sample_with_extras();
    let v3 = Lut::parse(&good).unwrap();
    assert_eq!((v2.version(), v2.extra_count()), (2, 3));
    for c in 0..2 {
        assert_eq!(v2.image_table(c), v3.image_table(c));
        assert_eq!(v2.extras(c), v3.extras(c));
    }
    assert_eq!(v2.map_table(), v3.map_table());
}

/// Offsets of the sample's sections (2-byte indices, two cameras of 6 and 4 pixels, 6 cells,
/// K = 2): `(L_I, L_M, spill)`.
fn offsets(lut: &Lut<'_>) -> (usize, usize, usize) {
    assert_eq!(lut.tables(), PLAIN);
    let li = HEADER_LEN + 2 * CAMERA_LEN;
    let map = li + lut.total_pixels() * 2 + 4 * SPAN_LEN + lut.cell_count();
    (li, map, map + lut.cell_count() * 2 * 2)
}

fn set_u16(b: &mut [u8], at: usize, v: u16) {
    b[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

#[test]
fn tables_that_disagree_are_refused() {
    let good = sample_with_extras();
    let lut = Lut::parse(&good).unwrap();
    let (li, map, spill) = offsets(&lut);
    let extra = spill + lut.spill_count() * 4;
    // L_M gives cell 4 pixel 1, whose L_I entry is cell 0: slots [4, 5] become [1, 5].
    let mut b = good.clone();
    set_u16(&mut b, map + 4 * 4, 1);
    reseal(&mut b);
    assert_eq!(
        Lut::parse(&b).unwrap_err(),
        LutError::StrayMapping { cell: 4, pixel: 1 }
    );
    // Cell 4's slots in descending order.
    let mut b = good.clone();
    set_u16(&mut b, map + 4 * 4, 5);
    set_u16(&mut b, map + 4 * 4 + 2, 4);
    reseal(&mut b);
    assert_eq!(
        Lut::parse(&b).unwrap_err(),
        LutError::MappingOrder { cell: 4 }
    );
    // L_M forgets a mapping of L_I: cell 0's slots [0, 1] become [0, sentinel] (its spill
    // entries keep both cameras on it).
    let mut b = good.clone();
    set_u16(&mut b, map + 2, lut.pixel_sentinel() as u16);
    reseal(&mut b);
    assert_eq!(
        Lut::parse(&b).unwrap_err(),
        LutError::MappingCount { map: 10, image: 11 }
    );
    // The same with a pixel inside its row's span: camera 1's pixel 1 -> cell 3 instead of
    // cell 1 leaves cell 1's L_M naming a pixel that no longer views it.
    let mut b = good.clone();
    set_u16(&mut b, li + 7 * 2, 3);
    reseal(&mut b);
    assert_eq!(
        Lut::parse(&b).unwrap_err(),
        LutError::StrayMapping { cell: 1, pixel: 7 }
    );
    // Coverage that does not count the cameras.
    let mut b = good.clone();
    b[map - lut.cell_count() + 2] = 1;
    reseal(&mut b);
    assert_eq!(
        Lut::parse(&b).unwrap_err(),
        LutError::Coverage {
            cell: 2,
            stored: 1,
            cameras: 2
        }
    );
    // An extra whose cell is the pixel's own L_I cell: camera 0's (2, 2) -> (2, 1).
    let mut b = good.clone();
    set_u16(&mut b, extra + 2, 1);
    reseal(&mut b);
    assert_eq!(
        Lut::parse(&b).unwrap_err(),
        LutError::BadExtra { camera: 0 }
    );
    // Camera 1's extras out of order: (7, 5), (9, 2) -> (9, 2), (7, 5).
    let mut b = good.clone();
    let x = extra + 4;
    let (first, second) = (b[x..x + 4].to_vec(), b[x + 4..x + 8].to_vec());
    b[x..x + 4].copy_from_slice(&second);
    b[x + 4..x + 8].copy_from_slice(&first);
    reseal(&mut b);
    assert_eq!(
        Lut::parse(&b).unwrap_err(),
        LutError::BadExtra { camera: 1 }
    );
    // An extra of camera 0 naming a pixel of camera 1.
    let mut b = good.clone();
    set_u16(&mut b, extra, 6);
    reseal(&mut b);
    assert_eq!(
        Lut::parse(&b).unwrap_err(),
        LutError::BadExtra { camera: 0 }
    );
    // An extra that L_M does not hold: camera 1's (9, 2) -> (9, 3).
    let mut b = good.clone();
    set_u16(&mut b, extra + 8 + 2, 3);
    reseal(&mut b);
    assert_eq!(
        Lut::parse(&b).unwrap_err(),
        LutError::StrayMapping { cell: 2, pixel: 9 }
    );
}

#[test]
fn bad_extras_are_not_encoded() {
    for (extra, index) in [
        (vec![(6, 1)], 0),         // pixel outside the image
        (vec![(0, 6)], 0),         // cell outside the map
        (vec![(0, 0)], 0),         // the pixel's own cell
        (vec![(3, 5), (3, 5)], 1), // twice
    ] {
        let mut t = tables();
        t[0].extra = extra;
        assert_eq!(
            encode(3, 2, &t, None).unwrap_err(),
            EncodeError::BadExtra { camera: 0, index }
        );
    }
}

/// Random tables of up to three cameras over a map of up to 5 x 4 cells, with random extras.
fn random_tables() -> impl Strategy<Value = (u32, u32, Vec<CameraTable>)> {
    (1u32..6, 1u32..5).prop_flat_map(|(cols, rows)| {
        let cells = cols * rows;
        let camera = (1u32..5, 1u32..4).prop_flat_map(move |(w, h)| {
            let n = (w * h) as usize;
            let cell = prop_oneof![Just(NO_CELL), 0..cells];
            (
                proptest::collection::vec(cell, n),
                proptest::collection::vec((0..w * h, 0..cells), 0..8),
            )
                .prop_map(move |(cells, extra)| {
                    let mut extra: Vec<(u32, u32)> = extra
                        .into_iter()
                        .filter(|&(p, c)| cells[p as usize] != c)
                        .collect();
                    extra.sort_unstable();
                    extra.dedup();
                    CameraTable {
                        width: w,
                        height: h,
                        threshold: 20,
                        cells,
                        extra,
                    }
                })
        });
        (
            Just(cols),
            Just(rows),
            proptest::collection::vec(camera, 1..4),
        )
    })
}

proptest! {
    /// Whatever the tables and `K`, the encoder's output passes the agreement check, and its
    /// `L_M` with the spill list holds exactly the mappings of `L_I` and the extras.
    #[test]
    fn encoded_luts_agree((cols, rows, tables) in random_tables(), k in proptest::option::of(0u16..4)) {
        let e = encode(cols, rows, &tables, k).unwrap();
        let lut = Lut::parse(&e.bytes).unwrap();
        let mut from_image = Vec::new();
        let mut first = 0u32;
        for t in &tables {
            for (p, &c) in t.cells.iter().enumerate() {
                if c != NO_CELL {
                    from_image.push((c, first + p as u32));
                }
            }
            from_image.extend(t.extra.iter().map(|&(p, c)| (c, first + p)));
            first += t.cells.len() as u32;
        }
        from_image.sort_unstable();
        let mut from_map = Vec::new();
        for cell in 0..lut.cell_count() {
            let slots = lut.map_slots(cell).unwrap();
            let used = slots.iter().take_while(|&p| p != lut.pixel_sentinel());
            from_map.extend(used.map(|p| (cell as u32, p)));
        }
        from_map.extend(lut.spill_entries());
        from_map.sort_unstable();
        prop_assert_eq!(from_map, from_image);
        prop_assert_eq!(lut.extra_count() as u64, e.extras);
    }
}

/// One camera of 70 x 3 pixels over a 40 x 30 map: row 0 steps one column per pixel (coded
/// blocks), row 1 jumps 20 rows at pixel 40 (a raw block) and views no cell at pixel 5 (a
/// raw block), row 2 views nothing.
fn compact_tables() -> Vec<CameraTable> {
    let mut cells = vec![NO_CELL; 70 * 3];
    for (x, c) in cells.iter_mut().enumerate().take(70) {
        *c = (x as u32 % 40) + 40 * (x as u32 / 40);
    }
    for x in 2..70 {
        cells[70 + x] = if x < 40 {
            400 + x as u32
        } else {
            1200 - 40 + x as u32 % 40
        };
    }
    cells[70 + 5] = NO_CELL;
    vec![CameraTable {
        width: 70,
        height: 3,
        threshold: 20,
        cells,
        extra: vec![(0, 2)],
    }]
}

/// The compact `L_I` of every row, decoded and laid out as the plain table.
fn decoded(lut: &Lut<'_>, c: usize) -> Vec<u32> {
    let cam = lut.camera(c).unwrap();
    let mut out = vec![lut.cell_sentinel(); cam.pixel_count()];
    for y in 0..cam.height {
        let row = lut.compact_row(c, y).unwrap();
        let at = (y * cam.width + row.start) as usize;
        for (i, cell) in row.cells().enumerate() {
            out[at + i] = cell;
        }
    }
    out
}

#[test]
fn compact_round_trip() {
    let t = compact_tables();
    let host = encode(40, 30, &t, None).unwrap();
    let device = encode_tables(40, 30, &t, None, Tables::DEVICE).unwrap();
    // Row 0: 3 coded blocks (70 pixels; the step from 39 to 40 is one row down and 39 columns
    // back, which does not fit, so block 1 is raw); row 1: 3 raw-or-coded blocks; row 2: none.
    let f = host.compact;
    assert_eq!(f.mapped_pixels, 70 + 67);
    assert_eq!(f.blocks, 3 + 3);
    assert_eq!(f.raw_blocks, 3);
    assert_eq!(f.bytes, 3 * 4 + 3 * (4 + 32) + 3 * (4 + 64));
    assert_eq!(device.compact, f);
    for e in [&host, &device] {
        let lut = Lut::parse(&e.bytes).unwrap();
        assert_eq!(lut.compact_block_bytes() as u64, f.bytes - 12);
        let plain: Vec<u32> = t[0]
            .cells
            .iter()
            .map(|&x| if x == NO_CELL { lut.cell_sentinel() } else { x })
            .collect();
        assert_eq!(decoded(&lut, 0), plain);
        for (i, &x) in plain.iter().enumerate() {
            assert_eq!(lut.image_cell(0, i), Some(x));
        }
        assert_eq!(lut.image_cell(0, plain.len()), None);
        assert_eq!(lut.extras(0).unwrap().iter().collect::<Vec<_>>(), [(0, 2)]);
    }
    let lut = Lut::parse(&device.bytes).unwrap();
    assert_eq!(lut.tables(), Tables::DEVICE);
    assert!(lut.image_table(0).is_none());
    assert_eq!((lut.slots_per_cell(), lut.spill_count()), (0, 0));
    assert!(device.bytes.len() < host.bytes.len());
    // Coded block 0 of row 0: start 0, then one column per pixel.
    let row = lut.compact_row(0, 0).unwrap();
    match row.blocks().next().unwrap() {
        Block::Coded { start, codes } => {
            assert_eq!(start, 0);
            assert_eq!(codes[..3], [compact::code(0, 0).unwrap(), 0x01, 0x01]);
        }
        Block::Raw(_) => panic!("row 0 block 0 is coded"),
    }
    assert_eq!(row.blocks().count(), 3);
    assert_eq!(lut.compact_row(0, 2).unwrap().blocks().count(), 0);
}

#[test]
fn compact_steps() {
    for (dcol, drow) in [(0, 0), (1, 0), (-8, 0), (7, -7), (-3, 7)] {
        let c = compact::code(dcol, drow).unwrap();
        assert_ne!(c, compact::PAD);
        let cell = 500u32;
        let next = cell.wrapping_add(compact::step(c, 40));
        assert_eq!(next as i64, 500 + dcol + 40 * drow);
        assert_eq!(compact::steps(40)[c as usize], compact::step(c, 40));
    }
    assert_eq!(compact::code(8, 0), None);
    assert_eq!(compact::code(0, -8), None);
    assert_eq!(compact::step(compact::PAD, 40), 0);
}

#[test]
fn compact_damage_refused() {
    let t = compact_tables();
    let device = encode_tables(40, 30, &t, None, Tables::DEVICE)
        .unwrap()
        .bytes;
    let host = encode(40, 30, &t, None).unwrap().bytes;
    let lut = Lut::parse(&device).unwrap();
    // Offsets of the device file: header, camera, spans (3 rows), row offsets, blocks.
    let offsets = HEADER_LEN + CAMERA_LEN + 3 * SPAN_LEN;
    let blocks = offsets + 3 * 4;
    assert_eq!(
        lut.compact_block_bytes(),
        device.len() - blocks - 1200 - 4 - 4
    );
    let bad = |camera, row| LutError::BadCompact { camera, row };
    // Row 0's first block walks a row up from cell 0: below the map.
    let mut b = device.clone();
    b[blocks + 4 + 1] = compact::code(0, -1).unwrap();
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), bad(0, 0));
    // A pixel inside the span coded as padding.
    let mut b = device.clone();
    b[blocks + 4 + 1] = compact::PAD;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), bad(0, 0));
    // Padding past the span's end that is not `PAD` (row 0, block 2, pixel 70 - 64 = 6).
    let third = blocks + 36 + 68;
    let mut b = device.clone();
    b[third + 4 + 6] = 0x01;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), bad(0, 0));
    // Row 1's offset off by one.
    let mut b = device.clone();
    b[offsets + 4] += 1;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), bad(0, 1));
    // With the plain L_I present, a valid step that disagrees with it.
    let hl = Lut::parse(&host).unwrap();
    let hblocks = HEADER_LEN + CAMERA_LEN + hl.total_pixels() * 2 + 3 * SPAN_LEN + 3 * 4;
    let mut b = host.clone();
    b[hblocks + 4 + 2] = compact::code(2, 0).unwrap();
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), bad(0, 0));
}

proptest! {
    /// Random tables: the compact `L_I` of the host's and the device's file decodes to the
    /// plain table, and every damage of a device file is refused or parses consistently.
    #[test]
    fn compact_equals_plain(
        w in 1u32..80,
        h in 1u32..4,
        seed in any::<u64>(),
        jump in 0u32..20,
        pos in any::<usize>(),
        val in any::<u8>(),
    ) {
        let (cols, rows) = (50u32, 40u32);
        let mut x = seed;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 33) as u32
        };
        let mut cells = Vec::new();
        let mut cell = next() % (cols * rows);
        for _ in 0..w * h {
            let r = next();
            cell = if r % 20 < jump { r % (cols * rows) } else {
                let (c, rr) = ((cell % cols) as i64, (cell / cols) as i64);
                let c = (c + (r % 5) as i64 - 2).clamp(0, cols as i64 - 1);
                let rr = (rr + (r / 5 % 3) as i64 - 1).clamp(0, rows as i64 - 1);
                (rr * cols as i64 + c) as u32
            };
            cells.push(if r % 17 == 0 { NO_CELL } else { cell });
        }
        let t = vec![CameraTable { width: w, height: h, threshold: 9, cells, extra: vec![] }];
        let host = encode(cols, rows, &t, None).unwrap();
        let device = encode_tables(cols, rows, &t, None, Tables::DEVICE).unwrap();
        let hl = Lut::parse(&host.bytes).unwrap();
        let dl = Lut::parse(&device.bytes).unwrap();
        let plain: Vec<u32> = hl.image_table(0).unwrap().iter().collect();
        prop_assert_eq!(&decoded(&hl, 0), &plain);
        prop_assert_eq!(&decoded(&dl, 0), &plain);
        let mut b = device.bytes.clone();
        let p = pos % b.len();
        b[p] = val;
        reseal(&mut b);
        if let Ok(lut) = Lut::parse(&b) {
            for y in 0..h {
                let row = lut.compact_row(0, y).unwrap();
                prop_assert!(row.cells().all(|c| c <= lut.cell_sentinel()));
            }
        }
    }
}

/// The site id of `tables` in every table selection the writer offers, and as a version-2
/// file: they must all be one.
fn site_ids(cols: u32, rows: u32, tables: &[CameraTable]) -> Vec<u32> {
    let mut ids = Vec::new();
    for t in [Tables::HOST, Tables::DEVICE, PLAIN] {
        let e = encode_tables(cols, rows, tables, None, t).unwrap();
        ids.push(Lut::parse(&e.bytes).unwrap().site_id());
        if t == PLAIN {
            ids.push(Lut::parse(&downgrade(&e.bytes, 2)).unwrap().site_id());
        }
    }
    ids
}

proptest! {
    /// The site id is one mapping's: the same for every table selection and format version of
    /// it, and another when a pixel's cell, an extra mapping, a threshold or the grid changes.
    #[test]
    fn site_id_names_the_mapping((cols, rows, tables) in random_tables(), pick in 0usize..64) {
        let ids = site_ids(cols, rows, &tables);
        prop_assert!(ids.iter().all(|&id| id == ids[0]), "{:x?}", ids);
        let id = ids[0];
        let cells = cols * rows;
        let c = pick % tables.len();
        // One pixel sees another cell (or none).
        let mut moved = tables.clone();
        let p = pick % moved[c].cells.len();
        let old = moved[c].cells[p];
        moved[c].cells[p] = if old == NO_CELL { 0 } else { (old + 1) % (cells + 1) };
        if moved[c].cells[p] == cells {
            moved[c].cells[p] = NO_CELL;
        }
        let now = moved[c].cells[p];
        moved[c].extra.retain(|&(q, x)| q != p as u32 || x != now);
        let e = encode(cols, rows, &moved, None).unwrap();
        prop_assert_ne!(Lut::parse(&e.bytes).unwrap().site_id(), id);
        // Another threshold.
        let mut tau = tables.clone();
        tau[c].threshold = tau[c].threshold.wrapping_add(1);
        let e = encode(cols, rows, &tau, None).unwrap();
        prop_assert_ne!(Lut::parse(&e.bytes).unwrap().site_id(), id);
        // One extra mapping less.
        if !tables[c].extra.is_empty() {
            let mut fewer = tables.clone();
            fewer[c].extra.pop();
            let e = encode(cols, rows, &fewer, None).unwrap();
            prop_assert_ne!(Lut::parse(&e.bytes).unwrap().site_id(), id);
        }
        // The same cells on a grid of one more column.
        let e = encode(cols + 1, rows, &tables, None).unwrap();
        prop_assert_ne!(Lut::parse(&e.bytes).unwrap().site_id(), id);
    }
}

#[test]
fn site_id_is_not_the_file_crc() {
    let e = encode(3, 2, &tables_with_extras(), Some(2)).unwrap();
    let d = encode_tables(3, 2, &tables_with_extras(), Some(2), Tables::DEVICE).unwrap();
    let (host, device) = (Lut::parse(&e.bytes).unwrap(), Lut::parse(&d.bytes).unwrap());
    let crc = |b: &[u8]| u32::from_le_bytes(b[b.len() - 4..].try_into().unwrap());
    assert_ne!(crc(&e.bytes), crc(&d.bytes));
    assert_eq!(host.site_id(), device.site_id());
    // Another K (L_M's slots) changes the bytes, not the mapping.
    let k3 = encode(3, 2, &tables_with_extras(), Some(3)).unwrap();
    assert_ne!(crc(&k3.bytes), crc(&e.bytes));
    assert_eq!(Lut::parse(&k3.bytes).unwrap().site_id(), host.site_id());
}

#[test]
fn index_table_entries() {
    let bytes = [1u8, 0, 2, 1, 0xff, 0xff, 7];
    let t16 = IndexTable::new(&bytes, IndexWidth::U16);
    assert_eq!(t16.iter().collect::<Vec<_>>(), vec![1, 0x0102, 0xffff]);
    assert_eq!(t16.iter().size_hint(), (3, Some(3)));
    let t32 = IndexTable::new(&bytes, IndexWidth::U32);
    assert_eq!(t32.iter().collect::<Vec<_>>(), vec![0x0102_0001]);
    for (i, x) in t16.iter().enumerate() {
        assert_eq!(t16.get(i), Some(x));
    }
}

proptest! {
    /// [`CRC`] is CRC-32/ISO-HDLC whichever implementation the build runs on (`crc32fast`
    /// with `std`, the `crc` crate's table without), whole or piece by piece.
    #[test]
    fn crc_is_iso_hdlc(bytes in proptest::collection::vec(any::<u8>(), 0..3000), cut in 0usize..3000) {
        let reference = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&bytes);
        prop_assert_eq!(CRC.checksum(&bytes), reference);
        let cut = cut.min(bytes.len());
        let mut d = CRC.digest();
        d.update(&bytes[..cut]);
        d.update(&bytes[cut..]);
        prop_assert_eq!(d.finalize(), reference);
    }
}

#[test]
fn crc_check_value() {
    // The catalogue's check value of CRC-32/ISO-HDLC.
    assert_eq!(CRC.checksum(b"123456789"), 0xCBF4_3926);
}
