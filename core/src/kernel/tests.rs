//! The variants against each other and against a plain reference written from equation 5
//! directly, over random LUTs and images.

use super::*;
use crate::luts::{encode, encode_tables, CameraTable, Tables, NO_CELL};
use crate::testcase::camera;
use proptest::prelude::*;
use std::vec::Vec;

/// Equation 5 written out on the raw tables, without the LUT format: every pixel's `L_I` cell
/// and its extra cells.
fn reference(cells: usize, tables: &[CameraTable], live: &[Vec<u8>], bg: &[Vec<u8>]) -> Vec<Cell> {
    let mut viewed = vec![false; cells];
    let mut free = vec![false; cells];
    for (c, t) in tables.iter().enumerate() {
        let extra = t.extra.iter().map(|&(p, cell)| (p as usize, cell));
        for (p, cell) in t.cells.iter().copied().enumerate().chain(extra) {
            if cell == NO_CELL {
                continue;
            }
            viewed[cell as usize] = true;
            if live[c][p].abs_diff(bg[c][p]) <= t.threshold {
                free[cell as usize] = true;
            }
        }
    }
    (0..cells)
        .map(|i| match (viewed[i], free[i]) {
            (false, _) => Cell::Unknown,
            (true, true) => Cell::Free,
            (true, false) => Cell::Occupied,
        })
        .collect()
}

/// Rewrites a LUT file's CRC (its last four bytes) after a deliberate change to its body, so
/// that the change reaches the checks after the CRC's.
fn reseal(bytes: &mut [u8]) {
    let body = bytes.len() - 4;
    let crc = crate::luts::CRC.checksum(&bytes[..body]);
    bytes[body..].copy_from_slice(&crc.to_le_bytes());
}

/// The table sets every variant is run on: the host's (the fast kernel reads the compact
/// `L_I`), the plain tables only (it reads the plain `L_I`), and the device's (compact only:
/// the literal loops decode it, the map-based variant is refused).
const TABLE_SETS: [Tables; 3] = [
    Tables::HOST,
    Tables {
        image: true,
        map: true,
        compact: false,
    },
    Tables::DEVICE,
];

/// Every variant a LUT of `tables` runs.
fn variants(tables: Tables) -> impl Iterator<Item = Variant> {
    Variant::ALL
        .into_iter()
        .filter(move |&v| v != Variant::MapBased || tables.map)
}

fn run(lut: &Lut<'_>, live: &[Vec<u8>], bg: &[Vec<u8>], v: Variant) -> Vec<Cell> {
    let l: Vec<&[u8]> = live.iter().map(|x| x.as_slice()).collect();
    let b: Vec<&[u8]> = bg.iter().map(|x| x.as_slice()).collect();
    let frames = FrameSet::new(lut, &l, &b).unwrap();
    let mut map =
        OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1]).unwrap();
    compute(&frames, v, &mut map).unwrap();
    map.cells().collect()
}

/// The change-driven kernel ([`Tally`]) on `lut`, counted afresh.
fn run_tally(lut: &Lut<'_>, live: &[Vec<u8>], bg: &[Vec<u8>]) -> Vec<Cell> {
    let l: Vec<&[u8]> = live.iter().map(|x| x.as_slice()).collect();
    let b: Vec<&[u8]> = bg.iter().map(|x| x.as_slice()).collect();
    let frames = FrameSet::new(lut, &l, &b).unwrap();
    let mut map =
        OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1]).unwrap();
    let mut tally = Tally::new(lut, vec![0u8; Tally::<Vec<u8>>::storage_len(lut)]).unwrap();
    tally.compute(&frames, &mut map).unwrap();
    map.cells().collect()
}

/// Runs a decomposition with workers given the split points `cuts` of `0..n` (sorted, in
/// range), one after another: the hazards are the same as on threads, only their timing is not.
fn parts(n: u32, cuts: &[u32]) -> Vec<core::ops::Range<u32>> {
    let mut points: Vec<u32> = cuts.iter().map(|&c| c % (n + 1)).collect();
    points.push(0);
    points.push(n);
    points.sort_unstable();
    points.windows(2).map(|w| w[0]..w[1]).collect()
}

fn run_parallel(
    lut: &Lut<'_>,
    live: &[Vec<u8>],
    bg: &[Vec<u8>],
    how: usize,
    cuts: &[u32],
) -> Vec<Cell> {
    let l: Vec<&[u8]> = live.iter().map(|x| x.as_slice()).collect();
    let b: Vec<&[u8]> = bg.iter().map(|x| x.as_slice()).collect();
    let frames = FrameSet::new(lut, &l, &b).unwrap();
    let new_map =
        || OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1]).unwrap();
    let mut map = new_map();
    begin(lut, &mut map).unwrap();
    match how {
        0 | 1 => {
            let ranges = if how == 0 {
                parts(lut.camera_count() as u32, cuts)
            } else {
                parts(lut.cameras().map(|c| c.height).max().unwrap(), cuts)
            };
            for (i, r) in ranges.into_iter().enumerate() {
                let mut mine = new_map();
                // Worker maps may start either way: as a full frame or as evidence only.
                if i % 2 == 0 {
                    begin(lut, &mut mine).unwrap();
                } else {
                    begin_worker(lut, &mut mine).unwrap();
                }
                if how == 0 {
                    image_level(&frames, r.start as usize..r.end as usize, &mut mine).unwrap();
                } else {
                    pixel_level(&frames, r, &mut mine).unwrap();
                }
                merge(map.cells_mut(), mine.as_bytes());
            }
        }
        _ => {
            let cols = lut.cols() as usize;
            let mut rest = map.cells_mut();
            for r in parts(lut.rows(), cuts) {
                let (mine, tail) = rest.split_at_mut(r.len() * cols);
                map_level(&frames, r, mine);
                rest = tail;
            }
        }
    }
    map.cells().collect()
}

#[derive(Debug, Clone)]
struct Case {
    cols: u32,
    rows: u32,
    tables: Vec<CameraTable>,
    live: Vec<Vec<u8>>,
    bg: Vec<Vec<u8>>,
    k: Option<u16>,
}

fn case() -> impl Strategy<Value = Case> {
    case_sized(1..9)
}

/// Images wider than the fast kernel's lanes, with masked spans at the row ends.
fn wide_case() -> impl Strategy<Value = Case> {
    case_sized(33..140)
}

fn case_sized(width: core::ops::Range<u32>) -> impl Strategy<Value = Case> {
    (1u32..12, 1u32..12, 1usize..5, proptest::option::of(0u16..5)).prop_flat_map(
        move |(cols, rows, ncam, k)| {
            let cam = camera(cols, rows, width.clone());
            proptest::collection::vec(cam, ncam).prop_map(move |cams| {
                let mut c = Case {
                    cols,
                    rows,
                    tables: vec![],
                    live: vec![],
                    bg: vec![],
                    k,
                };
                for (t, b, l) in cams {
                    c.tables.push(t);
                    c.live.push(l);
                    c.bg.push(b);
                }
                c
            })
        },
    )
}

/// Every variant on every table set of [`TABLE_SETS`] gives the reference's map for `c`.
fn agree_with_reference(c: &Case) -> Result<(), TestCaseError> {
    for tables in TABLE_SETS {
        let enc = encode_tables(c.cols, c.rows, &c.tables, c.k, tables).unwrap();
        let lut = Lut::parse(&enc.bytes).unwrap();
        let want = reference(lut.cell_count(), &c.tables, &c.live, &c.bg);
        for v in variants(tables) {
            prop_assert_eq!(
                &run(&lut, &c.live, &c.bg, v),
                &want,
                "variant {} on {:?}",
                v.name(),
                tables
            );
        }
        prop_assert_eq!(
            &run_tally(&lut, &c.live, &c.bg),
            &want,
            "change-driven on {:?}",
            tables
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    #[test]
    fn variants_agree_with_reference(c in case()) {
        agree_with_reference(&c)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(150))]
    #[test]
    fn wide_images_agree(c in wide_case()) {
        agree_with_reference(&c)?;
    }

    #[test]
    fn decompositions_equal_sequential(
        c in wide_case(),
        how in 0usize..3,
        cuts in proptest::collection::vec(any::<u32>(), 0..4),
    ) {
        for tables in TABLE_SETS {
            // The map-level decomposition reads `L_M`.
            if how == 2 && !tables.map {
                continue;
            }
            let enc = encode_tables(c.cols, c.rows, &c.tables, c.k, tables).unwrap();
            let lut = Lut::parse(&enc.bytes).unwrap();
            let want = reference(lut.cell_count(), &c.tables, &c.live, &c.bg);
            prop_assert_eq!(&run_parallel(&lut, &c.live, &c.bg, how, &cuts), &want, "decomposition {} on {:?}", how, tables);
        }
    }
}

#[test]
fn decompositions_on_threads() {
    // Two cameras of 64x6 over a 5x4 map: workers on real threads, then merged.
    let tables: Vec<CameraTable> = (0..2)
        .map(|c| CameraTable {
            width: 64,
            height: 6,
            threshold: 20,
            cells: (0..384u32).map(|p| (p * 7 + c) % 20).collect(),
            // Each camera's pixel 5 + 64 k also views cell 19 - k (pixel rows 0..6).
            extra: (0..6u32)
                .map(|k| (5 + 64 * k, 19 - k))
                .filter(|&(p, cell)| (p * 7 + c) % 20 != cell)
                .collect(),
        })
        .collect();
    let bytes = encode(5, 4, &tables, None).unwrap().bytes;
    let lut = Lut::parse(&bytes).unwrap();
    let bg = vec![vec![100u8; 384]; 2];
    let live: Vec<Vec<u8>> = (0..2)
        .map(|c| {
            (0..384u32)
                .map(|p| if (p + c) % 5 == 0 { 100 } else { 200 })
                .collect()
        })
        .collect();
    let want = reference(20, &tables, &live, &bg);
    let l: Vec<&[u8]> = live.iter().map(|x| x.as_slice()).collect();
    let b: Vec<&[u8]> = bg.iter().map(|x| x.as_slice()).collect();
    let frames = FrameSet::new(&lut, &l, &b).unwrap();
    let mut a = OccupancyMap::new(5, 4, vec![0u8; 21]).unwrap();
    let mut z = a.clone();
    std::thread::scope(|s| {
        s.spawn(|| {
            begin(&lut, &mut a).unwrap();
            pixel_level(&frames, 0..3, &mut a).unwrap();
        });
        s.spawn(|| {
            begin(&lut, &mut z).unwrap();
            pixel_level(&frames, 3..6, &mut z).unwrap();
        });
    });
    merge(a.cells_mut(), z.as_bytes());
    assert_eq!(a.cells().collect::<Vec<_>>(), want);
    let mut wrong = OccupancyMap::new(4, 5, vec![0u8; 21]).unwrap();
    assert_eq!(
        image_level(&frames, 0..2, &mut wrong).unwrap_err(),
        FrameError::MapSize {
            expected: (5, 4),
            got: (4, 5)
        }
    );
}

fn small() -> (Vec<u8>, Vec<Vec<u8>>, Vec<Vec<u8>>) {
    let tables = vec![
        CameraTable {
            width: 2,
            height: 2,
            threshold: 10,
            cells: vec![0, 1, NO_CELL, 1],
            extra: vec![],
        },
        CameraTable {
            width: 2,
            height: 1,
            threshold: 10,
            cells: vec![1, 2],
            extra: vec![],
        },
    ];
    let bytes = encode(2, 2, &tables, Some(1)).unwrap().bytes;
    let bg = vec![vec![100; 4], vec![100; 2]];
    // Camera 0: pixel 0 sees floor (cell 0), pixels 1 and 3 differ (cell 1).
    // Camera 1: pixel 0 differs (cell 1), pixel 1 sees floor (cell 2). Cell 3 is unseen.
    let live = vec![vec![105, 200, 0, 20], vec![140, 95]];
    (bytes, live, bg)
}

#[test]
fn hand_made_scene() {
    let (bytes, live, bg) = small();
    let lut = Lut::parse(&bytes).unwrap();
    for v in Variant::ALL {
        assert_eq!(
            run(&lut, &live, &bg, v),
            vec![Cell::Free, Cell::Occupied, Cell::Free, Cell::Unknown],
            "{}",
            v.name()
        );
    }
}

#[test]
fn threshold_override() {
    let (bytes, live, bg) = small();
    let lut = Lut::parse(&bytes).unwrap();
    let l: Vec<&[u8]> = live.iter().map(|x| x.as_slice()).collect();
    let b: Vec<&[u8]> = bg.iter().map(|x| x.as_slice()).collect();
    let frames = FrameSet::new(&lut, &l, &b).unwrap();
    assert_eq!(
        frames.with_thresholds(&[1]).unwrap_err(),
        FrameError::ThresholdCount {
            expected: 2,
            got: 1
        }
    );
    // With tau = 100 every pixel that sees cell 1 matches its background.
    let frames = frames.with_thresholds(&[100, 100]).unwrap();
    let mut map = OccupancyMap::new(2, 2, vec![0u8; 5]).unwrap();
    compute(&frames, Variant::ImageSentinel, &mut map).unwrap();
    assert_eq!(map.get(1, 0), Some(Cell::Free));
}

#[test]
fn frame_errors() {
    let (bytes, live, bg) = small();
    let lut = Lut::parse(&bytes).unwrap();
    let l: Vec<&[u8]> = live.iter().map(|x| x.as_slice()).collect();
    let b: Vec<&[u8]> = bg.iter().map(|x| x.as_slice()).collect();
    assert_eq!(
        FrameSet::new(&lut, &l[..1], &b).unwrap_err(),
        FrameError::CameraCount {
            expected: 2,
            got: 1
        }
    );
    let short = [&live[0][..], &live[1][..1]];
    assert_eq!(
        FrameSet::new(&lut, &short, &b).unwrap_err(),
        FrameError::LiveSize {
            camera: 1,
            expected: 2,
            got: 1
        }
    );
    let short = [&bg[0][..3], &bg[1][..]];
    assert_eq!(
        FrameSet::new(&lut, &l, &short).unwrap_err(),
        FrameError::BackgroundSize {
            camera: 0,
            expected: 4,
            got: 3
        }
    );
    let frames = FrameSet::new(&lut, &l, &b).unwrap();
    let mut map = OccupancyMap::new(4, 1, vec![0u8; 5]).unwrap();
    assert_eq!(
        compute(&frames, Variant::MapBased, &mut map).unwrap_err(),
        FrameError::MapSize {
            expected: (2, 2),
            got: (4, 1)
        }
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    /// A LUT damaged anywhere, its CRC made valid again, is refused by `Lut::parse` or gives
    /// the same map from every variant: the parse proves the tables agree.
    #[test]
    fn damaged_luts_that_parse_give_one_map(
        c in case(),
        damage in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..4),
    ) {
        let mut bytes = encode(c.cols, c.rows, &c.tables, c.k).unwrap().bytes;
        let body = bytes.len() - 4;
        for (at, v) in damage {
            bytes[at % body] = v;
        }
        reseal(&mut bytes);
        let Ok(lut) = Lut::parse(&bytes) else {
            return Ok(());
        };
        // A damaged camera size leaves frames that do not fit: nothing to compare.
        let fits = lut.camera_count() == c.live.len()
            && lut.cameras().zip(&c.live).all(|(cam, l)| cam.pixel_count() == l.len());
        if !fits {
            return Ok(());
        }
        let first = run(&lut, &c.live, &c.bg, Variant::ImageSentinel);
        for v in variants(lut.tables()) {
            prop_assert_eq!(&run(&lut, &c.live, &c.bg, v), &first, "variant {}", v.name());
        }
        // The damage may leave a cell with more mappings than a u16 counts, or a coverage that
        // disagrees with the mappings: refused, not wrong.
        if let Ok(mut tally) = Tally::new(&lut, vec![0u8; Tally::<Vec<u8>>::storage_len(&lut)]) {
            let l: Vec<&[u8]> = c.live.iter().map(|x| x.as_slice()).collect();
            let b: Vec<&[u8]> = c.bg.iter().map(|x| x.as_slice()).collect();
            let mut map = OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1]).unwrap();
            tally.compute(&FrameSet::new(&lut, &l, &b).unwrap(), &mut map).unwrap();
            prop_assert_eq!(map.cells().collect::<Vec<_>>(), first, "change-driven");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    /// A record whose extras are only those of cells no pixel centre names covers the same
    /// cells as the full record; its map with the full record's extras added equals the full
    /// record's map, for every variant and table set of the smaller record.
    #[test]
    fn added_extras_give_the_full_map(c in wide_case()) {
        let cells = (c.cols * c.rows) as usize;
        let mut centred = vec![false; cells];
        for t in &c.tables {
            for &cell in t.cells.iter().filter(|&&x| x != NO_CELL) {
                centred[cell as usize] = true;
            }
        }
        let mut fewer = c.tables.clone();
        for t in &mut fewer {
            t.extra.retain(|&(_, cell)| !centred[cell as usize]);
        }
        let full_bytes = encode(c.cols, c.rows, &c.tables, c.k).unwrap().bytes;
        let full = Lut::parse(&full_bytes).unwrap();
        let want = run(&full, &c.live, &c.bg, Variant::ImageSentinel);
        let l: Vec<&[u8]> = c.live.iter().map(|x| x.as_slice()).collect();
        let b: Vec<&[u8]> = c.bg.iter().map(|x| x.as_slice()).collect();
        for tables in TABLE_SETS {
            let enc = encode_tables(c.cols, c.rows, &fewer, c.k, tables).unwrap();
            let lut = Lut::parse(&enc.bytes).unwrap();
            for v in variants(tables) {
                let mut map = OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; cells + 1]).unwrap();
                compute(&FrameSet::new(&lut, &l, &b).unwrap(), v, &mut map).unwrap();
                add_extras(&FrameSet::new(&full, &l, &b).unwrap(), &mut map).unwrap();
                prop_assert_eq!(map.cells().collect::<Vec<_>>(), want.clone(), "variant {}", v.name());
            }
        }
    }
}

/// The change-driven kernel refuses storage too small and frames of another LUT, and reuses
/// its counts frame after frame.
#[test]
fn tally_contract() {
    let (bytes, live, bg) = small();
    let lut = Lut::parse(&bytes).unwrap();
    let need = Tally::<Vec<u8>>::storage_len(&lut);
    assert_eq!(need, 4 * (lut.cell_count() + changes::SPARE));
    assert_eq!(
        Tally::new(&lut, vec![0u8; need - 1]).unwrap_err(),
        TallyError::Storage {
            needed: need,
            got: need - 1
        }
    );
    let mut tally = Tally::new(&lut, vec![0u8; need]).unwrap();
    assert!(
        tally.narrow(),
        "no cell of the small LUT has more than 255 mappings"
    );
    let l: Vec<&[u8]> = live.iter().map(|x| x.as_slice()).collect();
    let b: Vec<&[u8]> = bg.iter().map(|x| x.as_slice()).collect();
    let frames = FrameSet::new(&lut, &l, &b).unwrap();
    let mut map =
        OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1]).unwrap();
    let want = run(&lut, &live, &bg, Variant::ImageSentinel);
    // Frames that differ nowhere, in turn with those: nothing carries over from one to the next.
    let empty = FrameSet::new(&lut, &b, &b).unwrap();
    let all_free = run(&lut, &bg, &bg, Variant::ImageSentinel);
    assert_ne!(want, all_free);
    for _ in 0..3 {
        tally.compute(&frames, &mut map).unwrap();
        assert_eq!(map.cells().collect::<Vec<_>>(), want);
        tally.compute(&empty, &mut map).unwrap();
        assert_eq!(map.cells().collect::<Vec<_>>(), all_free);
    }
    // Another LUT of the same size and cameras: refused.
    let cam = |width, height, cells: Vec<u32>| CameraTable {
        width,
        height,
        threshold: 10,
        cells,
        extra: vec![],
    };
    let tables = [cam(2, 2, vec![3, 3, 3, 3]), cam(2, 1, vec![0, 0])];
    let other = encode(2, 2, &tables, Some(1)).unwrap().bytes;
    let other = Lut::parse(&other).unwrap();
    let frames = FrameSet::new(&other, &l, &b).unwrap();
    assert_eq!(tally.compute(&frames, &mut map), Err(FrameError::OtherLut));
    assert!(TallyError::TooManyMappings { cell: 3 }
        .to_string()
        .contains("65535"));
    // A device LUT (no `L_M`, so `Lut::parse` cannot check its coverage) whose coverage
    // disagrees with its mappings, in either direction, resealed: refused, with the cell.
    let device = encode_tables(2, 2, &tables, Some(1), Tables::DEVICE)
        .unwrap()
        .bytes;
    let at = {
        let lut = Lut::parse(&device).unwrap();
        assert_eq!(lut.coverage(), &[1, 0, 0, 1]);
        lut.coverage().as_ptr() as usize - device.as_ptr() as usize
    };
    for (cell, value) in [(1usize, 1u8), (3, 0)] {
        let mut bytes = device.clone();
        bytes[at + cell] = value;
        reseal(&mut bytes);
        let lut = Lut::parse(&bytes).unwrap();
        let err = Tally::new(&lut, vec![0u8; Tally::<Vec<u8>>::storage_len(&lut)]).unwrap_err();
        assert_eq!(err, TallyError::Coverage { cell: cell as u32 });
        assert!(err.to_string().contains("freespace lutgen"), "{err}");
    }
}

/// The change-driven kernel on a camera with hundreds of extra mappings (several chunks of
/// them) and runs of differing pixels starting and ending everywhere: the same map as the
/// reference. Each cell has a few mappings, so runs make cells occupied and leave their
/// neighbours free. The extras come one, two, three and five to a pixel, so that a chunk of
/// them spans more than two blocks of pixels, two blocks, or one (the kernel reads a chunk's
/// differences differently in each case); and either into the cells of neighbouring pixels,
/// or each into a cell of its own, which then shows that one pixel's difference alone.
#[test]
fn tally_many_extras() {
    let (w, h, cols, rows) = (64u32, 8u32, 64u32, 50u32);
    let n = (w * h) as usize;
    let cells: Vec<u32> = (0..n as u32)
        .map(|p| if p % 9 == 4 { NO_CELL } else { p / 4 })
        .collect();
    // The cells after those the pixels' centres name.
    let own = n as u32 / 4;
    for (per_pixel, shared) in [1, 2, 3, 5]
        .into_iter()
        .flat_map(|k| [(k, true), (k, false)])
    {
        let raw: Vec<(u32, u32)> = (0..n as u32)
            .filter(|p| p % 3 != 0)
            .flat_map(|p| {
                (1..=per_pixel).map(move |j| match shared {
                    true => (p, (p / 4 + j) % own),
                    false => (p, own + p * per_pixel + j - 1),
                })
            })
            .collect();
        let extra = crate::testcase::extras_of(&cells, raw);
        assert!(extra.len() > 300, "{} extras", extra.len());
        let table = CameraTable {
            width: w,
            height: h,
            threshold: 10,
            cells: cells.clone(),
            extra,
        };
        let bg = vec![vec![100u8; n]];
        for tables in TABLE_SETS {
            let enc =
                encode_tables(cols, rows, core::slice::from_ref(&table), Some(2), tables).unwrap();
            let lut = Lut::parse(&enc.bytes).unwrap();
            let mut occupied = 0;
            for start in (0..n).step_by(5) {
                for len in [1, 6, 13, 40, 97, n] {
                    let mut live = bg.clone();
                    for x in live[0].iter_mut().skip(start).take(len) {
                        *x = 200;
                    }
                    let want =
                        reference(lut.cell_count(), core::slice::from_ref(&table), &live, &bg);
                    occupied += want.iter().filter(|&&c| c == Cell::Occupied).count();
                    assert_eq!(
                        run_tally(&lut, &live, &bg),
                        want,
                        "{per_pixel} extras a pixel (shared {shared}), {start}+{len} on {tables:?}"
                    );
                }
            }
            assert!(
                occupied > 1000,
                "{per_pixel} extras a pixel (shared {shared}): only {occupied} occupied cells"
            );
        }
    }
}

/// A cell viewed by more mappings than a `u16` counts is refused with its index; one mapping
/// fewer is counted.
#[test]
fn tally_counts_in_u16_past_255_mappings() {
    // Cell 1 has 300 mappings, more than a byte counts; the others fewer.
    let cells: Vec<u32> = (0..400u32)
        .map(|p| {
            if p < 300 {
                1
            } else {
                [0, 2, 3][p as usize % 3]
            }
        })
        .collect();
    let table = CameraTable {
        width: 20,
        height: 20,
        threshold: 10,
        cells,
        extra: vec![],
    };
    let lut_bytes = encode(2, 2, &[table], Some(1)).unwrap().bytes;
    let lut = Lut::parse(&lut_bytes).unwrap();
    let mut tally = Tally::new(&lut, vec![0u8; Tally::<Vec<u8>>::storage_len(&lut)]).unwrap();
    assert!(!tally.narrow());
    assert_eq!(tally.views(1), Some(300));
    assert_eq!(tally.views(0), Some(34));
    let bg = vec![vec![100u8; 400]];
    // Every pixel differs; all but the last of cell 1's; and pseudo-random ones, each frame
    // after the others on the same tally, so that a count left unrestored would show.
    let mut frames = vec![vec![200u8; 400], vec![200u8; 400]];
    frames[1][299] = 100;
    let mut x = 12345u32;
    for _ in 0..6 {
        frames.push(
            (0..400)
                .map(|_| {
                    x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                    if (x >> 16).is_multiple_of(50) {
                        100
                    } else {
                        200
                    }
                })
                .collect(),
        );
    }
    let b: Vec<&[u8]> = bg.iter().map(|x| x.as_slice()).collect();
    let mut map =
        OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1]).unwrap();
    for (i, live) in frames.iter().enumerate() {
        let l = vec![live.as_slice()];
        tally
            .compute(&FrameSet::new(&lut, &l, &b).unwrap(), &mut map)
            .unwrap();
        let want = run(
            &lut,
            std::slice::from_ref(live),
            &bg,
            Variant::ImageSentinel,
        );
        assert_eq!(map.cells().collect::<Vec<_>>(), want, "frame {i}");
        if i < 2 {
            let cell1 = [Cell::Occupied, Cell::Free][i];
            assert_eq!(map.get(1, 0), Some(cell1), "frame {i}");
        }
    }
}

#[test]
fn tally_refuses_too_many_mappings() {
    for (width, height, ok) in [(256u32, 256u32, false), (255, 257, true)] {
        let table = CameraTable {
            width,
            height,
            threshold: 10,
            cells: vec![1; (width * height) as usize],
            extra: vec![],
        };
        let lut_bytes = encode(2, 1, &[table], Some(1)).unwrap().bytes;
        let lut = Lut::parse(&lut_bytes).unwrap();
        let got =
            Tally::new(&lut, vec![0u8; Tally::<Vec<u8>>::storage_len(&lut)]).map(|t| t.views(1));
        if ok {
            assert_eq!(got.unwrap(), Some(65535));
        } else {
            assert_eq!(got.unwrap_err(), TallyError::TooManyMappings { cell: 1 });
        }
    }
}
