//! The kernel path allocates nothing: a counting global allocator sees zero allocations over
//! 1000 map frames of every variant and every decomposition (run in place, one worker after
//! another), once the LUT, images and map exist; and likewise over the streaming kernel, every
//! stage of the long-term layers, the obstacle rule and its dilation, `Lut::parse`, and the
//! wire encoder, decoder and deframer, on a LUT of more than 65535 cells (32-bit cell indices).

use freespace_core::kernel::{self, compute, FrameSet, Variant};
use freespace_core::map::OccupancyMap;
use freespace_luts::{encode, CameraTable, Lut, NO_CELL};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    /// Allocations made by this thread: the tests run on threads of their own, and each counts
    /// only what its own loop allocates (the test harness allocates on other threads).
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: nothing to count while the thread's locals are being torn down.
    let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(|n| n.get())
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn kernel_path_allocates_nothing() {
    let (w, h, cols, rows) = (96u32, 40u32, 30u32, 20u32);
    let tables = tables(w, h, cols, rows);
    let bytes = encode(cols, rows, &tables, Some(3)).unwrap().bytes;
    let lut = Lut::parse(&bytes).unwrap();
    let n = (w * h) as usize;
    let bg: Vec<Vec<u8>> = (0..3)
        .map(|c| (0..n).map(|p| ((p * 7 + c) % 200) as u8).collect())
        .collect();
    let lives: Vec<Vec<Vec<u8>>> = (0..4)
        .map(|f| {
            bg.iter()
                .map(|b| {
                    b.iter()
                        .enumerate()
                        .map(|(p, &v)| if (p + f) % 9 == 0 { v ^ 0x80 } else { v })
                        .collect()
                })
                .collect()
        })
        .collect();
    let bg_refs: Vec<&[u8]> = bg.iter().map(|b| b.as_slice()).collect();
    let live_refs: Vec<Vec<&[u8]>> = lives
        .iter()
        .map(|l| l.iter().map(|x| x.as_slice()).collect())
        .collect();
    let sets: Vec<FrameSet<'_>> = live_refs
        .iter()
        .map(|l| FrameSet::new(&lut, l, &bg_refs).unwrap())
        .collect();
    let mut map = OccupancyMap::new(cols, rows, vec![0u8; (cols * rows) as usize + 1]).unwrap();
    let mut other = map.clone();

    let before = allocations();
    let mut free = 0usize;
    for i in 0..1000 {
        let f = &sets[i % sets.len()];
        for v in Variant::ALL {
            compute(f, v, &mut map).unwrap();
        }
        kernel::begin(&lut, &mut map).unwrap();
        kernel::begin(&lut, &mut other).unwrap();
        kernel::image_level(f, 0..1, &mut map).unwrap();
        kernel::image_level(f, 1..3, &mut other).unwrap();
        kernel::merge(map.cells_mut(), other.as_bytes());
        kernel::begin(&lut, &mut map).unwrap();
        kernel::begin(&lut, &mut other).unwrap();
        kernel::pixel_level(f, 0..h / 2, &mut map).unwrap();
        kernel::pixel_level(f, h / 2..h, &mut other).unwrap();
        kernel::merge(map.cells_mut(), other.as_bytes());
        kernel::begin(&lut, &mut map).unwrap();
        let (top, bottom) = map.cells_mut().split_at_mut((rows / 2 * cols) as usize);
        kernel::map_level(f, 0..rows / 2, top);
        kernel::map_level(f, rows / 2..rows, bottom);
        free += map.count(freespace_core::map::Cell::Free);
    }
    let after = allocations();
    assert!(
        free > 0,
        "the frames mark cells free, so the kernel did run"
    );
    assert_eq!(
        after - before,
        0,
        "allocations on the kernel path over 1000 frames"
    );
}

/// Three cameras of `w x h` over a `cols x rows` map: pixel `p` of camera `c` views cell
/// `(p * 13 + c * 7) % cells`, every eleventh pixel none; every seventeenth pixel also views
/// the next cell (an extra mapping).
fn tables(w: u32, h: u32, cols: u32, rows: u32) -> Vec<CameraTable> {
    (0..3u32)
        .map(|c| CameraTable {
            width: w,
            height: h,
            threshold: 25,
            cells: (0..w * h)
                .map(|p| {
                    if (p + c) % 11 == 0 {
                        NO_CELL
                    } else {
                        (p * 13 + c * 7) % (cols * rows)
                    }
                })
                .collect(),
            extra: (0..w * h)
                .step_by(17)
                .map(|p| (p, (p * 13 + c * 7 + 1) % (cols * rows)))
                .collect(),
        })
        .collect()
}

/// Backgrounds and four live frames per camera: every ninth pixel changed, shifted a pixel
/// per frame, and in the last frame every pixel (so that the layers see obstacles).
fn images(n: usize) -> (Vec<Vec<u8>>, Vec<Vec<Vec<u8>>>) {
    let bg: Vec<Vec<u8>> = (0..3)
        .map(|c| (0..n).map(|p| ((p * 7 + c) % 200) as u8).collect())
        .collect();
    let lives = (0..4)
        .map(|f| {
            bg.iter()
                .map(|b| {
                    b.iter()
                        .enumerate()
                        .map(|(p, &v)| {
                            if f == 3 || (p + f) % 9 == 0 {
                                v ^ 0x80
                            } else {
                                v
                            }
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    (bg, lives)
}

/// The streaming kernel and every stage of the long-term layers, in the order of one frame
/// (`freespace_core::layers`), over 1000 frames: background adaptation, blocks, the temporal
/// filter and static layer (separately and combined), obstacles, tracking and heights; on a
/// LUT of 70 400 cells, so that cell indices are 32 bits wide.
#[test]
fn streaming_kernel_and_long_term_layers_allocate_nothing() {
    use freespace_core::layers::active::ActiveUpdate;
    use freespace_core::layers::background::{AdaptiveBackground, BackgroundParams};
    use freespace_core::layers::blocks::{BlockRule, Blocks};
    use freespace_core::layers::filter::{FilterParams, TemporalFilter};
    use freespace_core::layers::height::{self, Images, Plane};
    use freespace_core::layers::obstacle_map::{self, ObstacleRule};
    use freespace_core::layers::obstacles::ObstacleSet;
    use freespace_core::layers::statics::StaticLayer;
    use freespace_core::layers::tracking::{TrackParams, Tracker};
    use freespace_core::map::{Cell, Grid};
    use freespace_core::stream::StreamKernel;
    use freespace_luts::IndexWidth;

    let (w, h, cols, rows) = (96u32, 40u32, 320u32, 220u32);
    let bytes = encode(cols, rows, &tables(w, h, cols, rows), Some(3))
        .unwrap()
        .bytes;
    let lut = Lut::parse(&bytes).unwrap();
    assert_eq!(lut.cell_index_width(), IndexWidth::U32);
    let n = (w * h) as usize;
    let cells = (cols * rows) as usize;
    let (bg, lives) = images(n);
    let bg_refs: Vec<&[u8]> = bg.iter().map(|b| b.as_slice()).collect();
    let mut k: StreamKernel<'_, Vec<u8>, 4> =
        StreamKernel::new(&lut, &bg_refs, vec![0; cells + 1], vec![0; cells + 1]).unwrap();
    let mut adapt: Vec<_> = bg
        .iter()
        .map(|b| {
            AdaptiveBackground::new(w, h, BackgroundParams::default(), b, vec![], vec![0u8; n])
                .unwrap()
        })
        .collect();
    let blocks = Blocks::new(BlockRule::for_cell_size(12.5, 50.0), cols, rows).unwrap();
    let (lc, lr) = blocks.shape();
    let lcells = (lc * lr) as usize;
    let mut layer = OccupancyMap::new(lc, lr, vec![0u8; lcells + 1]).unwrap();
    let mut active = layer.clone();
    let mut active2 = layer.clone();
    let mut filter =
        TemporalFilter::new(lcells, FilterParams::default(), vec![0i8; lcells]).unwrap();
    let mut filter2 =
        TemporalFilter::new(lcells, FilterParams::default(), vec![0i8; lcells]).unwrap();
    let mut statics = StaticLayer::new(lc, lr, 10, 5, vec![0u16; lcells]).unwrap();
    let mut statics2 = StaticLayer::new(lc, lr, 10, 5, vec![0u16; lcells]).unwrap();
    let mut update = ActiveUpdate::new(
        lc,
        lr,
        vec![0u64; ActiveUpdate::<Vec<u64>>::storage_len(lc, lr)],
    )
    .unwrap();
    let grid = Grid {
        origin_x: 0.0,
        origin_y: 0.0,
        cell_size: 50.0,
        cols: lc,
        rows: lr,
    };
    let mut obstacles: Box<ObstacleSet<4096, 64>> = Box::new(ObstacleSet::new());
    let mut tracker: Tracker<32> = Tracker::new(TrackParams::for_cell_size(50.0));
    let planes = [Plane {
        z: 500.0,
        lut: &lut,
    }];
    let taus = [25u8; 3];
    let mut saved = vec![0u8; statics.saved_len()];
    // The obstacle rule over the layer map, as floor and as its one plane.
    let mut plane_maps = [layer.clone()];
    let plane_coverage = vec![2u8; lcells];
    let (mut raw, mut joined) = (vec![0u8; lcells], vec![0u8; lcells]);
    let rule = ObstacleRule {
        floor_radius_cells: 2,
        min_cameras: 2,
        plane_radius_cells: 1,
        merge_cells: 3,
    };

    let before = allocations();
    let (mut occupied, mut heights, mut found) = (0usize, 0usize, 0usize);
    let mut obstacle_cells = 0usize;
    for i in 0..1000 {
        let live = &lives[i % lives.len()];
        let live_refs: [&[u8]; 3] = [&live[0], &live[1], &live[2]];
        k.begin_frame();
        for row in 0..h as usize {
            for (c, px) in live_refs.iter().enumerate() {
                k.push_line(c, row, &px[row * w as usize..(row + 1) * w as usize])
                    .unwrap();
            }
        }
        assert!(k.finish_frame().is_complete());
        for (a, l) in adapt.iter_mut().zip(&live_refs) {
            a.update(l, 25).unwrap();
        }
        blocks.reduce(k.map(), &mut layer).unwrap();
        filter.update(&layer, &mut active).unwrap();
        statics.update(&active).unwrap();
        update
            .update(&layer, &mut filter2, &mut statics2, &mut active2, true)
            .unwrap();
        obstacles.extract_mask(update.obstacle_mask(), lc, &grid, 1);
        found += obstacles.obstacles().len();
        obstacles.extract(&layer, &grid, 1, |c| statics.is_static(c));
        found += obstacles.obstacles().len();
        tracker.update(obstacles.obstacles());
        let images = Images {
            live: &live_refs,
            background: &bg_refs,
            tau: &taus,
        };
        let squares = (0..lcells).step_by(97).filter_map(|b| blocks.square_of(b));
        heights += height::estimate(&planes, &images, squares).is_some() as usize;
        statics.save(&mut saved).unwrap();
        statics2.load(&saved).unwrap();
        occupied += k.map().count(Cell::Occupied);
        plane_maps[0].cells_mut().copy_from_slice(layer.as_bytes());
        obstacle_cells += obstacle_map::obstacle_mask(
            &layer,
            &plane_maps,
            &[&plane_coverage],
            rule,
            &mut raw,
            &mut joined,
        )
        .unwrap();
        obstacle_map::dilate(&mut raw, lc as usize, lr as usize, 4).unwrap();
    }
    let after = allocations();
    assert!(
        occupied > 0 && found > 0 && heights > 0 && obstacle_cells > 0,
        "{occupied} {found} {heights} {obstacle_cells}"
    );
    assert_eq!(
        after - before,
        0,
        "allocations on the streaming kernel and the layers over 1000 frames"
    );
}

/// `Lut::parse` of a 32-bit LUT, and the wire encoder, decoder and deframer, over 1000 maps.
#[test]
fn lut_parse_and_the_wire_format_allocate_nothing() {
    use freespace_core::map::Cell;
    use freespace_core::wire::{self, Deframer, FrameMeta, MapFrame, SizeLimit};
    let (w, h, cols, rows) = (96u32, 40u32, 320u32, 205u32);
    let bytes = encode(cols, rows, &tables(w, h, cols, rows), None)
        .unwrap()
        .bytes;
    let cells = (cols * rows) as usize;
    let mut map = OccupancyMap::new(cols, rows, vec![0u8; cells + 1]).unwrap();
    let mut back = map.clone();
    let mut out = vec![0u8; wire::max_frame_len(cells)];
    let mut copy = vec![0u8; wire::max_frame_len(cells)];
    let mut d = Deframer::with_limit(
        vec![0u8; wire::max_frame_len(cells)],
        SizeLimit::Exactly { cols, rows },
    );
    let garbage = [0x55u8; 64];

    let before = allocations();
    let (mut parsed, mut decoded, mut deframed) = (0usize, 0usize, 0usize);
    for i in 0..1000usize {
        parsed += Lut::parse(&bytes).unwrap().cell_count();
        // A map with noise (packed) or with long runs (run-length), by turns.
        for (j, c) in map.cells_mut().iter_mut().enumerate() {
            *c = if i % 2 == 0 {
                ((j * 7 + i) % 3) as u8
            } else {
                (j * 3 / cells) as u8
            };
        }
        let meta = FrameMeta {
            site_id: 1,
            seq: i as u32,
            timestamp_us: i as u64,
        };
        let n = wire::encode_frame(&meta, &map, &mut out).unwrap();
        copy[..n - 1].copy_from_slice(&out[..n - 1]);
        let f =
            MapFrame::decode_limited(&mut copy[..n - 1], SizeLimit::AtMost(cells as u32)).unwrap();
        f.write_map(&mut back).unwrap();
        decoded += (back == map) as usize;
        for &b in garbage.iter().chain(&[0]).chain(&out[..n]) {
            if let Some(Ok(f)) = d.push(b) {
                deframed += f.cells().filter(|&c| c == Cell::Free).count().min(1);
            }
        }
    }
    let after = allocations();
    assert_eq!((decoded, deframed), (1000, 1000));
    assert!(parsed > 0);
    assert_eq!(
        after - before,
        0,
        "allocations of Lut::parse and the wire format over 1000 maps"
    );
}
