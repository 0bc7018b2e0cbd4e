//! Both capture sources driving the streaming kernel: the replay reader, and the double line
//! buffer filled by a simulated DMA producer on another thread, frame sync on a mock pin.

use super::*;
use crate::luts::Lut;
use crate::stream::StreamKernel;
use crate::testcase::{case, Case};
use heapless::spsc::Queue;
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use std::vec::Vec;

/// A recording of `frames` copies of the case's frame, camera lines interleaved row by row;
/// in frame 1 camera 0 misses its odd rows.
fn recording(case: &Case, frames: u32) -> Vec<u8> {
    let mut out = replay::header().to_vec();
    for f in 0..frames {
        out.extend_from_slice(&replay::frame_start(f + 10, 40_000 * f as u64));
        let h = case.tables.iter().map(|t| t.height).max().unwrap();
        for r in 0..h {
            for (c, t) in case.tables.iter().enumerate() {
                if r >= t.height || (f == 1 && c == 0 && r % 2 == 1) {
                    continue;
                }
                let w = t.width as usize;
                out.extend_from_slice(&replay::line_head(c as u8, r as u16, w as u16));
                out.extend_from_slice(&case.live[c][r as usize * w..(r as usize + 1) * w]);
            }
        }
        out.push(replay::FRAME_END);
    }
    out.push(replay::END);
    out
}

fn kernel<'a>(lut: &Lut<'a>, case: &'a Case) -> StreamKernel<'a, Vec<u8>, 4> {
    let bg: Vec<&[u8]> = case.bg.iter().map(|b| b.as_slice()).collect();
    let n = lut.cell_count() + 1;
    StreamKernel::new(lut, &bg, vec![0u8; n], vec![0u8; n]).unwrap()
}

proptest! {
    #[test]
    fn replayed_frames_equal_the_frame_kernel(case in case()) {
        // The capture's line buffer holds 16 pixels.
        prop_assume!(case.tables.iter().all(|t| t.width <= 16));
        let bytes = case.lut_bytes();
        let lut = Lut::parse(&bytes).unwrap();
        let rec = recording(&case, 3);
        let mut cap: ReplayCapture<&[u8], 16> = ReplayCapture::new(&rec[..]);
        let mut k = kernel(&lut, &case);
        let mut start = None;
        let mut n = 0;
        while let Some(Finished { seq, timestamp_us: ts, report }) = next_map(&mut cap, &mut k, &mut start).unwrap() {
            prop_assert_eq!((seq, ts), (n + 10, 40_000 * n as u64));
            if n == 1 {
                let h = case.tables[0].height as usize;
                let want = case.reference(|c, r| c != 0 || r % 2 == 0);
                prop_assert_eq!(report.missing_lines(0) as usize, h / 2);
                prop_assert_eq!(k.map().as_bytes(), &want[..]);
            } else {
                prop_assert!(report.is_complete());
                prop_assert_eq!(k.map().as_bytes(), &case.frame_map(&lut)[..]);
            }
            n += 1;
        }
        prop_assert_eq!(n, 3);
    }
}

#[test]
fn bad_recordings_are_typed_errors() {
    let mut cap: ReplayCapture<&[u8], 4> = ReplayCapture::new(&b"FSRQ\x01"[..]);
    assert_eq!(cap.next_event().unwrap_err(), ReplayError::BadHeader);
    let mut rec = replay::header().to_vec();
    rec.push(b'?');
    let mut cap: ReplayCapture<&[u8], 4> = ReplayCapture::new(&rec[..]);
    assert_eq!(cap.next_event().unwrap_err(), ReplayError::BadRecord(b'?'));
    let mut rec = replay::header().to_vec();
    rec.extend_from_slice(&replay::line_head(0, 0, 5));
    rec.extend_from_slice(&[0; 5]);
    let mut cap: ReplayCapture<&[u8], 4> = ReplayCapture::new(&rec[..]);
    assert_eq!(cap.next_event().unwrap_err(), ReplayError::LineTooLong(5));
    let mut rec = replay::header().to_vec();
    rec.extend_from_slice(&replay::frame_start(1, 2)[..7]);
    let mut cap: ReplayCapture<&[u8], 4> = ReplayCapture::new(&rec[..]);
    assert_eq!(cap.next_event().unwrap_err(), ReplayError::UnexpectedEof);
}

/// A frame-sync input driven by the simulated camera.
struct MockVsync(std::sync::Arc<std::sync::atomic::AtomicBool>);

impl embedded_hal::digital::ErrorType for MockVsync {
    type Error = core::convert::Infallible;
}

impl InputPin for MockVsync {
    fn is_high(&mut self) -> Result<bool, Self::Error> {
        Ok(self.0.load(std::sync::atomic::Ordering::SeqCst))
    }
    fn is_low(&mut self) -> Result<bool, Self::Error> {
        self.is_high().map(|h| !h)
    }
}

/// The simulated DMA: for every frame, a VSYNC pulse then every camera's lines row by row,
/// each copied into the buffer the producer offers (or dropped if none is free).
fn produce(case: &Case, frames: u32, producer: &mut LineProducer<'_, '_>, pace: bool) -> u32 {
    use std::sync::atomic::{AtomicBool, Ordering};
    let level = std::sync::Arc::new(AtomicBool::new(false));
    let mut pin = MockVsync(level.clone());
    for f in 0..frames {
        level.store(true, Ordering::SeqCst);
        assert!(producer.poll_frame_sync(&mut pin, 1000 * f as u64).unwrap());
        assert!(!producer.poll_frame_sync(&mut pin, 0).unwrap());
        level.store(false, Ordering::SeqCst);
        producer.poll_frame_sync(&mut pin, 0).unwrap();
        let h = case.tables.iter().map(|t| t.height).max().unwrap();
        for r in 0..h {
            for (c, t) in case.tables.iter().enumerate() {
                if r >= t.height {
                    continue;
                }
                let w = t.width as usize;
                let px = &case.live[c][r as usize * w..(r as usize + 1) * w];
                // A paced producer waits for a free buffer (a camera slow enough for the
                // kernel); an unpaced one drops the line, as a DMA overrun does.
                loop {
                    if let Some(buf) = producer.line_buffer() {
                        buf[..w].copy_from_slice(px);
                        break;
                    }
                    if !pace {
                        break;
                    }
                    std::thread::yield_now();
                }
                producer.line_done(c as u8, r as u16, w as u16);
            }
        }
    }
    loop {
        // Wait until the end marker fits (the consumer may be behind).
        let before = producer.dropped();
        producer.end();
        if producer.dropped() == before {
            break;
        }
    }
    producer.dropped()
}

#[test]
fn double_line_buffer_with_a_simulated_dma_producer() {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    for _ in 0..40 {
        // Lines of at most 16 pixels: the size of the line buffers below.
        let case = loop {
            let c = case().new_tree(&mut runner).unwrap().current();
            if c.tables.iter().all(|t| t.width <= 16) {
                break c;
            }
        };
        let bytes = case.lut_bytes();
        let lut = Lut::parse(&bytes).unwrap();
        for pace in [true, false] {
            let mut bufs = [[0u8; 16]; 2];
            let mut filled: Queue<Slot<'_>, 16> = Queue::new();
            let mut free: Queue<&mut [u8], 4> = Queue::new();
            let [a, b] = &mut bufs;
            let (mut producer, mut consumer) =
                LineQueue::split(filled.split(), free.split(), [&mut a[..], &mut b[..]]);
            let mut k = kernel(&lut, &case);
            let frames = 3;
            std::thread::scope(|s| {
                let prod = s.spawn(|| produce(&case, frames, &mut producer, pace));
                let mut start = None;
                let mut n = 0;
                let mut delivered = 0u32;
                while let Some(Finished { seq, report, .. }) =
                    next_map(&mut consumer, &mut k, &mut start).unwrap()
                {
                    assert_eq!(seq, n);
                    delivered += report.lines.iter().map(|&l| l as u32).sum::<u32>();
                    if report.is_complete() {
                        assert_eq!(k.map().as_bytes(), &case.frame_map(&lut)[..]);
                    }
                    n += 1;
                }
                let dropped = prod.join().unwrap();
                assert_eq!(n, frames);
                let total: u32 = case.tables.iter().map(|t| t.height).sum::<u32>() * frames;
                assert_eq!(delivered + dropped, total);
                if pace {
                    assert_eq!(dropped, 0);
                }
            });
        }
    }
}
