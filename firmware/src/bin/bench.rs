//! `bench`: the per-frame cost of the long-term layers (background adaptation, filter, static
//! layer, obstacles, tracking) on the small node, against the streaming kernel's own, measured
//! in one run on the target (QEMU `mps2-an386`).
//!
//! QEMU is not cycle-accurate. `qemu-run.sh` runs it with `-icount`, so virtual time, and
//! with it SysTick, advances by a fixed step per executed instruction: SysTick counts are
//! instruction counts up to a constant factor, the same for the kernel and for the layers, and
//! they repeat exactly from run to run. The ratios are what this prints; a real Cortex-M4
//! spends more cycles on loads and taken branches than on arithmetic, which no ratio here
//! shows.
//!
//! The frames are those of `data/replay.bin` (the rendered demo scene: people, a chair and a
//! robot moving), read into RAM before each frame is measured, so the file reads are not
//! counted. Per frame:
//!
//! - **kernel**: every line of every camera pushed into the streaming kernel, and the frame
//!   finished (section 4.1 of A. Hoover and B. D. Olsen, "A real-time occupancy map from
//!   multiple video streams");
//! - **background**: every camera's adaptive background updated with the frame
//!   ([`AdaptiveBackground::update`]; the kernel keeps the embedded backgrounds, as the replay
//!   has no change of light);
//! - **blocks**: the layer map from the kernel map (the small node's layer cells are its 50 mm
//!   kernel cells, so factor 1);
//! - **filter + static**: [`ActiveUpdate::update`];
//! - **obstacles**: [`ObstacleSet::extract_mask`];
//! - **tracking**: [`Tracker::update`].
//!
//! Heights are not measured: the small node's LUT carries no planes. A reduction by 4 x 4
//! blocks, as for a kernel map four times finer than its layers, is measured on the same maps
//! for comparison.
#![no_std]
#![no_main]

use cortex_m::peripheral::SYST;
use cortex_m_rt::entry;
use freespace_core::capture::{CaptureInterface, Event, ReplayCapture};
use freespace_core::layers::active::ActiveUpdate;
use freespace_core::layers::background::{AdaptiveBackground, BackgroundParams};
use freespace_core::layers::blocks::{BlockRule, Blocks};
use freespace_core::layers::filter::{FilterParams, TemporalFilter};
use freespace_core::layers::obstacles::ObstacleSet;
use freespace_core::layers::statics::StaticLayer;
use freespace_core::layers::tracking::{TrackParams, Tracker};
use freespace_core::map::{Cell, Grid, OccupancyMap};
use freespace_core::stream::StreamKernel;
use freespace_firmware::{
    backgrounds, exit_failure, exit_success, start_clock, HostFile, CAMERAS, CELLS, COLS, HEIGHT,
    LUT, ROWS, WIDTH,
};
use freespace_luts::Lut;

const PIXELS: usize = WIDTH * HEIGHT;
/// The small node's cells, mm (`luts/small/site.toml`).
const CELL_MM: f64 = 50.0;
const WORDS: usize = ActiveUpdate::<[u64; 0]>::storage_len(COLS, ROWS);
/// Layer cells of the 4 x 4 comparison.
const COARSE: usize = (COLS as usize / 4) * (ROWS as usize / 4);
/// Frames occupied before a cell is static: 10 s at 10 frames a second, the host's default.
const STATIC_FRAMES: u16 = 100;
/// Frames free before a static cell is released: 5 s, the host's default.
const RELEASE_FRAMES: u16 = 50;
/// Smallest obstacle, cells: 0.01 m^2, as the host's default.
const MIN_CELLS: u32 = 4;
/// Passes over the replay; the first is not counted.
const PASSES: usize = 3;
/// Frames counted at most.
const MAX_FRAMES: usize = 64;
/// The stages of the layers' total: background to tracking.
const LAYER_STAGES: usize = 5;
/// Stages measured after the kernel, in the order printed.
const STAGES: [&str; 6] = [
    "background",
    "blocks",
    "filter + static",
    "obstacles",
    "tracking",
    "blocks 4 x 4",
];

/// The value of `$e`, its ticks written to `$slot`. A macro, not a function taking a
/// closure: the code measured stays where it is, compiled as it would be without the
/// measurement (a closure made the layer update measure 17% more).
macro_rules! timed {
    ($slot:expr, $e:expr) => {{
        let t = Ticks::now();
        let r = $e;
        *$slot = Ticks::since(t);
        r
    }};
}

/// SysTick, which `start_clock` runs as a free-running 24-bit down-counter of core clocks,
/// read directly (no critical section inside the pieces measured).
struct Ticks;

impl Ticks {
    fn now() -> u32 {
        SYST::get_current()
    }

    /// Ticks from `start` (an earlier [`Ticks::now`]) to now; pieces stay well below the
    /// 2^24 of one wrap.
    fn since(start: u32) -> u32 {
        start.wrapping_sub(Self::now()) & 0x00ff_ffff
    }
}

/// The value of `$e`, or a logged error and exit failure.
macro_rules! must {
    ($e:expr, $msg:literal) => {
        match $e {
            Ok(v) => v,
            Err(_) => {
                defmt::error!($msg);
                exit_failure()
            }
        }
    };
}

#[entry]
fn main() -> ! {
    let cp = must!(
        cortex_m::Peripherals::take().ok_or(()),
        "no core peripherals"
    );
    start_clock(cp.SYST);
    let lut = must!(Lut::parse(LUT), "bad LUT");
    let backgrounds = backgrounds();
    let (build, front, images, present, adapted, layer, active, filt, stat, words, coarse) = must!(
        cortex_m::singleton!(:
        ([u8; CELLS + 1], [u8; CELLS + 1], [u8; CAMERAS * PIXELS], [bool; CAMERAS * HEIGHT],
         [u8; CAMERAS * PIXELS], [u8; CELLS + 1], [u8; CELLS + 1], [i8; CELLS], [u16; CELLS],
         [u64; WORDS], [u8; COARSE + 1]) =
        ([0; CELLS + 1], [0; CELLS + 1], [0; CAMERAS * PIXELS], [false; CAMERAS * HEIGHT],
         [0; CAMERAS * PIXELS], [0; CELLS + 1], [0; CELLS + 1], [0; CELLS], [0; CELLS],
         [0; WORDS], [0; COARSE + 1]))
        .ok_or(()),
        "no room for the buffers"
    );
    let obstacles = must!(
        cortex_m::singleton!(: ObstacleSet<4096, 32> = ObstacleSet::new()).ok_or(()),
        "no room for the obstacles"
    );
    let grid = Grid {
        origin_x: 0.0,
        origin_y: 0.0,
        cell_size: CELL_MM,
        cols: COLS,
        rows: ROWS,
    };
    let mut kernel: StreamKernel<'_, &mut [u8], CAMERAS> = must!(
        StreamKernel::new(&lut, &backgrounds, &mut build[..], &mut front[..]),
        "cannot start the kernel"
    );
    let mut bgs: heapless::Vec<AdaptiveBackground<[u16; 0], &mut [u8]>, CAMERAS> =
        heapless::Vec::new();
    for (img, initial) in adapted.chunks_exact_mut(PIXELS).zip(backgrounds) {
        let bg = must!(
            AdaptiveBackground::new(
                WIDTH as u32,
                HEIGHT as u32,
                BackgroundParams::default(),
                initial,
                [],
                img,
            ),
            "cannot start a background"
        );
        must!(bgs.push(bg).map_err(|_| ()), "too many cameras");
    }
    let blocks = must!(
        Blocks::new(BlockRule::for_cell_size(CELL_MM, 50.0), COLS, ROWS),
        "bad block rule"
    );
    let coarse_blocks = must!(
        Blocks::new(
            BlockRule {
                factor: 4,
                occupied_percent: 100,
            },
            COLS,
            ROWS,
        ),
        "bad block rule"
    );
    let mut layer = must!(OccupancyMap::new(COLS, ROWS, &mut layer[..]), "map size");
    let mut active = must!(OccupancyMap::new(COLS, ROWS, &mut active[..]), "map size");
    let mut coarse = must!(
        OccupancyMap::new(COLS / 4, ROWS / 4, &mut coarse[..]),
        "map size"
    );
    let mut filter = must!(
        TemporalFilter::new(CELLS, FilterParams::FREESPACE, &mut filt[..]),
        "filter size"
    );
    let mut statics = must!(
        StaticLayer::new(COLS, ROWS, STATIC_FRAMES, RELEASE_FRAMES, &mut stat[..]),
        "static layer size"
    );
    let mut update = must!(
        ActiveUpdate::new(COLS, ROWS, &mut words[..]),
        "active layer size"
    );
    let mut tracker: Tracker<32> = Tracker::new(TrackParams::for_cell_size(CELL_MM as f32));
    let mut tau = [0u8; CAMERAS];
    for (t, cam) in tau.iter_mut().zip(lut.cameras()) {
        *t = cam.threshold;
    }

    // Three passes over the replay, as the host's cost: the first warms the layers up (the
    // filter starts unknown) and is not counted.
    let mut rec = [[0u32; 1 + STAGES.len()]; MAX_FRAMES];
    let mut counted = 0usize;
    for pass in 0..PASSES {
        let source = must!(
            HostFile::open_read(c"data/replay.bin"),
            "cannot open data/replay.bin on the host"
        );
        let mut capture: ReplayCapture<HostFile, WIDTH> = ReplayCapture::new(source);
        let (mut open, mut done) = (false, false);
        while !done {
            let ev = match capture.next_event() {
                Ok(Some(ev)) => ev,
                Ok(None) => continue,
                Err(_) => {
                    defmt::error!("cannot read data/replay.bin");
                    exit_failure()
                }
            };
            let frame_ends = match ev {
                Event::Line(l) => {
                    let (c, r) = (l.camera as usize, l.row as usize);
                    let at = c * PIXELS + r * WIDTH;
                    if let (Some(dst), Some(p)) = (
                        images.get_mut(at..at + WIDTH),
                        present.get_mut(c * HEIGHT + r),
                    ) {
                        if l.pixels.len() == WIDTH {
                            dst.copy_from_slice(l.pixels);
                            *p = true;
                        }
                    }
                    open = true;
                    false
                }
                Event::FrameStart { .. } | Event::FrameEnd => core::mem::replace(&mut open, false),
                Event::End => {
                    done = true;
                    core::mem::replace(&mut open, false)
                }
            };
            if !frame_ends {
                continue;
            }
            let mut t_frame = [0u32; 1 + STAGES.len()];
            let [t_kernel, t_bg, t_blocks, t_active, t_obst, t_track, t_coarse] = &mut t_frame;
            // The kernel: the frame's lines, rows in order, cameras interleaved.
            timed!(t_kernel, {
                kernel.begin_frame();
                for r in 0..HEIGHT {
                    for c in 0..CAMERAS {
                        let at = c * PIXELS + r * WIDTH;
                        if let (Some(true), Some(line)) =
                            (present.get(c * HEIGHT + r), images.get(at..at + WIDTH))
                        {
                            let _ = kernel.push_line(c, r, line);
                        }
                    }
                }
                kernel.finish_frame()
            });
            timed!(t_bg, {
                for ((bg, live), &tau) in bgs.iter_mut().zip(images.chunks_exact(PIXELS)).zip(&tau)
                {
                    let _ = bg.update(live, tau);
                }
            });
            let map = kernel.map();
            let ok = timed!(t_blocks, blocks.reduce(map, &mut layer)).is_ok()
                && timed!(
                    t_active,
                    update.update(&layer, &mut filter, &mut statics, &mut active, true)
                )
                .is_ok();
            timed!(
                t_obst,
                obstacles.extract_mask(update.obstacle_mask(), COLS, &grid, MIN_CELLS)
            );
            timed!(t_track, tracker.update(obstacles.obstacles()));
            let ok = ok && timed!(t_coarse, coarse_blocks.reduce(map, &mut coarse)).is_ok();
            if !ok {
                defmt::error!("a layer rejected its maps");
                exit_failure()
            }
            present.fill(false);
            if pass > 0 {
                if let Some(r) = rec.get_mut(counted) {
                    *r = t_frame;
                    counted += 1;
                }
            }
            defmt::info!(
                "pass {} frame {}: {} occupied cells, {} active, {} obstacles, {} confirmed tracks",
                pass,
                tracker.frame(),
                map.count(Cell::Occupied),
                active.count(Cell::Occupied),
                obstacles.obstacles().len(),
                tracker.tracks().iter().filter(|t| t.id != 0).count()
            );
        }
    }
    let rec = &rec[..counted];
    if rec.is_empty() {
        defmt::error!("no frames in data/replay.bin");
        exit_failure()
    }
    // Median and mean over the counted frames of column `k` (or, for `None`, of the layers'
    // total, background to tracking).
    let value = |r: &[u32; 1 + STAGES.len()], k: Option<usize>| match k {
        Some(k) => r[k],
        None => r[1..=LAYER_STAGES].iter().sum(),
    };
    let stats = |k: Option<usize>| {
        let mut v = [0u32; MAX_FRAMES];
        for (d, r) in v.iter_mut().zip(rec) {
            *d = value(r, k);
        }
        let v = &mut v[..rec.len()];
        v.sort_unstable();
        let mean = v.iter().map(|&x| x as u64).sum::<u64>() / v.len() as u64;
        (v[v.len() / 2] as u64, mean)
    };
    let (kernel, kernel_mean) = stats(Some(0));
    // Hundredths of a percent of the kernel's median (or mean), printed as a percentage.
    let pct = |t: u64, of: u64| (t * 10_000 / of.max(1)) as u32;
    defmt::info!(
        "medians (means) per frame over {} frames, passes 2 to {} (SysTick under -icount: instruction counts up to one factor)",
        rec.len(),
        PASSES
    );
    defmt::info!("kernel: {} ticks ({})", kernel, kernel_mean);
    for (k, name) in STAGES.iter().enumerate() {
        let (m, mean) = stats(Some(k + 1));
        let p = pct(m, kernel);
        defmt::info!(
            "{=str}: {} ticks = {}.{=u32:02}% of the kernel (mean {})",
            name,
            m,
            p / 100,
            p % 100,
            mean
        );
    }
    let (m, mean) = stats(None);
    let (p, q) = (pct(m, kernel), pct(mean, kernel_mean));
    defmt::info!(
        "layers (background to tracking): {} ticks = {}.{=u32:02}% of the kernel, mean {}.{=u32:02}% (target <= 20%)",
        m,
        p / 100,
        p % 100,
        q / 100,
        q % 100
    );
    exit_success()
}
