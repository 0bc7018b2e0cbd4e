//! The freespace small-node firmware: 4 cameras 320x240 -> a 160x120 occupancy map per frame
//! (the image-based algorithm of A. Hoover and B. D. Olsen, "A real-time occupancy map from
//! multiple video streams", section 4.1, streamed line by line).
//!
//! Boot: the embedded LUT is checked once with `Lut::parse` (a bad LUT is a logged error and
//! exit failure), the backgrounds against it. Then camera lines come from the capture
//! interface (here the simulated source replaying `data/replay.bin` over semihosting), each
//! consumed at once by the streaming kernel; at every frame end the map is encoded as a wire
//! frame and written, COBS-framed, to the output link: the board's UART0 at [`BAUD`] (QEMU's
//! `-serial`; `qemu-run.sh` sends it to `data/device.bin`, or where `FIRMWARE_SERIAL` says).
//! Zero heap: there is no allocator; the two maps and the frame buffer are statics.
//!
//! Semihosting command line (QEMU `-semihosting-config arg=`, see `qemu-run.sh`), words:
//! `truncate-lut` hands the LUT check a truncated LUT, to show the boot-time rejection;
//! `camera=N` (repeated) names this node's cameras when the LUT is a whole site's and other
//! nodes map the rest: lines of other cameras never come, and only this node's cameras are
//! warned about when they miss lines (without it, every camera of the LUT is this node's).
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use freespace_core::capture::{next_map, Finished, ReplayCapture};
use freespace_core::stream::StreamKernel;
use freespace_core::wire::{self, FrameMeta};
use freespace_firmware::{
    backgrounds, command_line, exit_failure, exit_success, paint_stack, stack_peak, start_clock,
    HostFile, Uart, BACKGROUNDS, CAMERAS, CELLS, HEIGHT, LUT, WIDTH,
};
use freespace_luts::Lut;

const FRAME_LEN: usize = wire::max_frame_len(CELLS);
/// The output link's speed, bits per second.
const BAUD: u32 = 115_200;

#[entry]
fn main() -> ! {
    paint_stack();
    let Some(core) = cortex_m::Peripherals::take() else {
        exit_failure()
    };
    start_clock(core.SYST);
    let mut cmd = [0u8; 128];
    // "<program> <arguments>" (see qemu-run.sh): look for the words.
    let line = command_line(&mut cmd);
    let truncate = line.split(|&b| b == b' ').any(|w| w == b"truncate-lut");
    let named = line
        .split(|&b| b == b' ')
        .filter_map(|w| w.strip_prefix(b"camera="))
        .filter_map(|n| core::str::from_utf8(n).ok()?.parse::<u32>().ok())
        .filter(|&c| (c as usize) < CAMERAS)
        .fold(0u32, |m, c| m | 1 << c);
    // Bit c: camera c is this node's.
    let mine = if named == 0 {
        (1u32 << CAMERAS) - 1
    } else {
        named
    };
    defmt::info!(
        "freespace small node: {} cameras {}x{}, LUT {} bytes, backgrounds {} bytes",
        CAMERAS,
        WIDTH,
        HEIGHT,
        LUT.len(),
        BACKGROUNDS.len()
    );
    let lut_bytes = if truncate { &LUT[..LUT.len() - 1] } else { LUT };
    let lut = match Lut::parse(lut_bytes) {
        Ok(l) => l,
        Err(e) => {
            defmt::error!("bad LUT, halting: {}", e);
            exit_failure()
        }
    };
    if lut.camera_count() != CAMERAS || lut.cell_count() != CELLS {
        defmt::error!(
            "LUT is for {} cameras and {} cells, this node has {} and {}",
            lut.camera_count(),
            lut.cell_count(),
            CAMERAS,
            CELLS
        );
        exit_failure()
    }
    let backgrounds = backgrounds();
    // The map being built, the map published, and the outgoing frame: statics, no heap.
    let (Some(build), Some(front), Some(frame)) = (
        cortex_m::singleton!(: [u8; CELLS + 1] = [0; CELLS + 1]),
        cortex_m::singleton!(: [u8; CELLS + 1] = [0; CELLS + 1]),
        cortex_m::singleton!(: [u8; FRAME_LEN] = [0; FRAME_LEN]),
    ) else {
        exit_failure()
    };
    let mut kernel: StreamKernel<'_, &mut [u8], CAMERAS> =
        match StreamKernel::new(&lut, &backgrounds, &mut build[..], &mut front[..]) {
            Ok(k) => k,
            Err(e) => {
                defmt::error!("cannot start the kernel: {}", e);
                exit_failure()
            }
        };
    // Once, at boot: it reads every pixel's cell.
    let site_id = lut.site_id();
    defmt::info!(
        "LUT ok: {}x{} map, {}-byte cell indices, site id {=u32:#010x}; this node's cameras {=u32:#06b}",
        lut.cols(),
        lut.rows(),
        lut.cell_index_width().bytes(),
        site_id,
        mine
    );

    let Ok(source) = HostFile::open_read(c"data/replay.bin") else {
        defmt::error!("cannot open data/replay.bin on the host");
        exit_failure()
    };
    let Some(mut link) = Uart::take(BAUD) else {
        defmt::error!("the UART is taken");
        exit_failure()
    };
    let mut capture: ReplayCapture<HostFile, WIDTH> = ReplayCapture::new(source);
    let mut start = None;
    let mut frames = 0u32;
    loop {
        let Finished {
            seq,
            timestamp_us,
            report,
        } = match next_map(&mut capture, &mut kernel, &mut start) {
            Ok(Some(done)) => done,
            Ok(None) => break,
            Err(e) => {
                defmt::error!("capture failed: {}", e);
                exit_failure()
            }
        };
        let meta = FrameMeta {
            site_id,
            seq,
            timestamp_us,
        };
        let n = match wire::encode_frame(&meta, kernel.map(), &mut frame[..]) {
            Ok(n) => n,
            Err(e) => {
                defmt::error!("cannot encode map frame {}: {}", seq, e);
                exit_failure()
            }
        };
        if let Err(e) = embedded_io::Write::write_all(&mut link, &frame[..n]) {
            defmt::error!("output link failed: {}", e);
            exit_failure()
        }
        let map = kernel.map();
        defmt::info!(
            "frame {}: {} free, {} occupied, {} unknown; {} bytes sent",
            seq,
            map.count(freespace_core::map::Cell::Free),
            map.count(freespace_core::map::Cell::Occupied),
            map.count(freespace_core::map::Cell::Unknown),
            n
        );
        for c in (0..report.cameras).filter(|&c| mine & 1 << c != 0) {
            if report.missing_lines(c) > 0 {
                defmt::warn!(
                    "frame {}: camera {} missed {} of {} lines{}",
                    seq,
                    c,
                    report.missing_lines(c),
                    report.expected[c],
                    if report.camera_missing(c) {
                        " (whole frame)"
                    } else {
                        ""
                    }
                );
            }
        }
        if report.rejected > 0 {
            defmt::warn!("frame {}: {} lines rejected", seq, report.rejected);
        }
        frames += 1;
    }
    defmt::info!(
        "replay done: {} map frames sent; stack peak {} bytes",
        frames,
        stack_peak()
    );
    exit_success()
}
