//! The kernel path allocates nothing: a counting global allocator sees zero allocations over
//! 1000 map frames of every variant and every decomposition (run in place, one worker after
//! another), once the LUT, images and map exist.

use freespace_core::kernel::{self, compute, FrameSet, Variant};
use freespace_core::map::OccupancyMap;
use freespace_luts::{encode, CameraTable, Lut, NO_CELL};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn kernel_path_allocates_nothing() {
    let (w, h, cols, rows) = (96u32, 40u32, 30u32, 20u32);
    let tables: Vec<CameraTable> = (0..3u32)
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
        })
        .collect();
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

    let before = ALLOCATIONS.load(Ordering::Relaxed);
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
    let after = ALLOCATIONS.load(Ordering::Relaxed);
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
