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

fn sample() -> Vec<u8> {
    encode(3, 2, &tables(), Some(2)).unwrap().bytes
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
    b[4] = 3;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::UnsupportedVersion(3));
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
    b[32 + 9] = 1;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::ReservedNotZero);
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
    encode(3, 2, &tables_with_extras(), Some(2)).unwrap().bytes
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
    let mut b = sample();
    b[4] = 1;
    reseal(&mut b);
    let lut = Lut::parse(&b).unwrap();
    assert_eq!((lut.version(), lut.extra_count()), (1, 0));
    assert!(lut.extras(0).unwrap().is_empty());
    // Version 1 has no extra count: those bytes are reserved.
    let mut b = sample_with_extras();
    b[4] = 1;
    reseal(&mut b);
    assert_eq!(Lut::parse(&b).unwrap_err(), LutError::ReservedNotZero);
}

/// Offsets of the sample's sections (2-byte indices, two cameras of 6 and 4 pixels, 6 cells,
/// K = 2): `(L_I, L_M, spill)`.
fn offsets(lut: &Lut<'_>) -> (usize, usize, usize) {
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
