//! The capture interface: how camera lines reach the streaming kernel ([`crate::stream`]).
//!
//! embedded-hal has no camera trait, so this is the project's own: a source yields
//! [`Event`]s (frame start, one line of one camera, frame end) and lends each line's pixels
//! until the next call. Two implementations:
//!
//! - [`ReplayCapture`]: replays a recorded sequence, in the byte format of [`replay`], from any
//!   [`embedded_io::Read`] (a slice in flash, a semihosting file, a host file);
//! - [`LineQueue`]: a double (or deeper) line buffer as a DCMI or parallel-port DMA fills it:
//!   the interrupt side ([`LineProducer`]) takes an empty buffer, lets the DMA fill it and
//!   hands it over; the main loop ([`LineConsumer`]) processes it and gives it back. A line
//!   that arrives while no buffer is free is dropped and counted, which is exactly how a
//!   camera "misses lines" on a device whose kernel falls behind. The frame-sync (VSYNC)
//!   input is an embedded-hal [`InputPin`].
//!
//! The paper's kernel processes every pixel independently (section 4.1), which is what makes
//! a line the natural unit: nothing of a frame needs to be kept once its line is consumed.

use embedded_hal::digital::InputPin;
use heapless::spsc::{Consumer, Producer};

/// One camera line lent by a capture source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Line<'a> {
    /// Camera index (the LUT's order).
    pub camera: u8,
    /// Image row, 0 at the top.
    pub row: u16,
    /// The row's grey values, left to right.
    pub pixels: &'a [u8],
}

/// What a capture source delivers next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event<'a> {
    /// A frame starts (frame sync).
    FrameStart {
        /// Frame sequence number.
        seq: u32,
        /// Capture time of the frame, microseconds.
        timestamp_us: u64,
    },
    /// One line of one camera.
    Line(Line<'a>),
    /// The frame's last line has been delivered (or the next frame sync came).
    FrameEnd,
    /// The source has nothing more, ever.
    End,
}

/// A source of camera lines (the capture interface of the device).
pub trait CaptureInterface {
    /// Errors of the underlying transport.
    type Error: core::fmt::Debug;

    /// The next event, or `Ok(None)` when none is ready yet (poll again, or sleep until an
    /// interrupt). A line's pixels are lent until the next call.
    fn next_event(&mut self) -> Result<Option<Event<'_>>, Self::Error>;
}

/// The replay byte format: a recorded capture session, as the host writes it
/// (`freespace export-firmware`) and [`ReplayCapture`] reads it. All integers little-endian.
///
/// | bytes | record |
/// |---|---|
/// | 4 + 1 | file header: [`replay::MAGIC`], version [`replay::VERSION`] |
/// | 1 + 4 + 8 | frame start: [`replay::FRAME_START`], sequence `u32`, timestamp µs `u64` |
/// | 1 + 1 + 2 + 2 + `len` | line: [`replay::LINE`], camera `u8`, row `u16`, `len` `u16`, pixels |
/// | 1 | frame end: [`replay::FRAME_END`] |
/// | 1 | end of the recording: [`replay::END`] |
///
/// Lines a camera missed are simply absent from the recording.
pub mod replay {
    /// File magic.
    pub const MAGIC: [u8; 4] = *b"FSRP";
    /// Format version.
    pub const VERSION: u8 = 1;
    /// Tag of a frame-start record.
    pub const FRAME_START: u8 = b'F';
    /// Tag of a line record.
    pub const LINE: u8 = b'L';
    /// Tag of a frame-end record.
    pub const FRAME_END: u8 = b'E';
    /// Tag of the end record.
    pub const END: u8 = b'Z';

    /// The file header.
    pub const fn header() -> [u8; 5] {
        [MAGIC[0], MAGIC[1], MAGIC[2], MAGIC[3], VERSION]
    }

    /// A frame-start record.
    pub fn frame_start(seq: u32, timestamp_us: u64) -> [u8; 13] {
        let mut r = [0u8; 13];
        r[0] = FRAME_START;
        r[1..5].copy_from_slice(&seq.to_le_bytes());
        r[5..13].copy_from_slice(&timestamp_us.to_le_bytes());
        r
    }

    /// The head of a line record; the pixels follow.
    pub fn line_head(camera: u8, row: u16, len: u16) -> [u8; 6] {
        let [r0, r1] = row.to_le_bytes();
        let [l0, l1] = len.to_le_bytes();
        [LINE, camera, r0, r1, l0, l1]
    }
}

/// Why a replay cannot be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ReplayError<E> {
    /// The reader failed.
    Io(E),
    /// The recording ends in the middle of a record, or has no end record.
    UnexpectedEof,
    /// The file does not start with the replay magic and version.
    BadHeader,
    /// An unknown record tag.
    BadRecord(u8),
    /// A line longer than the reader's buffer.
    LineTooLong(u16),
}

impl<E: core::fmt::Debug> core::fmt::Display for ReplayError<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ReplayError::Io(e) => write!(f, "replay read failed: {e:?}"),
            ReplayError::UnexpectedEof => write!(f, "replay ends inside a record"),
            ReplayError::BadHeader => write!(f, "not a replay file (bad magic or version)"),
            ReplayError::BadRecord(t) => write!(f, "unknown replay record tag {t:#04x}"),
            ReplayError::LineTooLong(n) => {
                write!(f, "replay line of {n} pixels exceeds the line buffer")
            }
        }
    }
}

impl<E: core::fmt::Debug> core::error::Error for ReplayError<E> {}

/// The simulated capture source: replays a recording line by line through a single line
/// buffer of `W` bytes (the widest camera).
pub struct ReplayCapture<R, const W: usize> {
    reader: R,
    line: [u8; W],
    started: bool,
    ended: bool,
}

impl<R: embedded_io::Read, const W: usize> ReplayCapture<R, W> {
    /// Wraps `reader`; the header is checked on the first [`CaptureInterface::next_event`].
    pub fn new(reader: R) -> Self {
        ReplayCapture {
            reader,
            line: [0; W],
            started: false,
            ended: false,
        }
    }

    fn read_into(reader: &mut R, buf: &mut [u8]) -> Result<(), ReplayError<R::Error>> {
        reader.read_exact(buf).map_err(|e| match e {
            embedded_io::ReadExactError::UnexpectedEof => ReplayError::UnexpectedEof,
            embedded_io::ReadExactError::Other(e) => ReplayError::Io(e),
        })
    }

    fn bytes<const K: usize>(&mut self) -> Result<[u8; K], ReplayError<R::Error>> {
        let mut out = [0u8; K];
        Self::read_into(&mut self.reader, &mut out)?;
        Ok(out)
    }
}

impl<R: embedded_io::Read, const W: usize> CaptureInterface for ReplayCapture<R, W>
where
    R::Error: core::fmt::Debug,
{
    type Error = ReplayError<R::Error>;

    fn next_event(&mut self) -> Result<Option<Event<'_>>, Self::Error> {
        if self.ended {
            return Ok(Some(Event::End));
        }
        if !self.started {
            if self.bytes::<5>()? != replay::header() {
                return Err(ReplayError::BadHeader);
            }
            self.started = true;
        }
        let [tag] = self.bytes::<1>()?;
        match tag {
            replay::FRAME_START => {
                let b = self.bytes::<12>()?;
                let seq = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                let ts = u64::from_le_bytes([b[4], b[5], b[6], b[7], b[8], b[9], b[10], b[11]]);
                Ok(Some(Event::FrameStart {
                    seq,
                    timestamp_us: ts,
                }))
            }
            replay::LINE => {
                let [camera, r0, r1, l0, l1] = self.bytes::<5>()?;
                let len = u16::from_le_bytes([l0, l1]);
                if len as usize > W {
                    return Err(ReplayError::LineTooLong(len));
                }
                let buf = self
                    .line
                    .get_mut(..len as usize)
                    .ok_or(ReplayError::LineTooLong(len))?;
                Self::read_into(&mut self.reader, buf)?;
                Ok(Some(Event::Line(Line {
                    camera,
                    row: u16::from_le_bytes([r0, r1]),
                    pixels: self.line.get(..len as usize).unwrap_or(&[]),
                })))
            }
            replay::FRAME_END => Ok(Some(Event::FrameEnd)),
            replay::END => {
                self.ended = true;
                Ok(Some(Event::End))
            }
            t => Err(ReplayError::BadRecord(t)),
        }
    }
}

/// One slot passed from the interrupt side to the main loop.
#[derive(Debug)]
pub enum Slot<'b> {
    /// A frame starts.
    FrameStart {
        /// Sequence number (counted by the producer).
        seq: u32,
        /// Capture time, microseconds.
        timestamp_us: u64,
    },
    /// A filled line buffer.
    Line {
        /// Camera index.
        camera: u8,
        /// Image row.
        row: u16,
        /// Valid bytes at the start of `buf`.
        len: u16,
        /// The buffer, owned by the main loop until it is given back.
        buf: &'b mut [u8],
    },
    /// The frame ended.
    FrameEnd,
    /// The capture stopped.
    End,
}

/// The double line buffer: two lock-free single-producer single-consumer queues
/// (heapless `spsc`), one carrying filled slots to the main loop, one carrying empty line
/// buffers back. The buffers are the caller's (`&'b mut [u8]`, e.g. two static lines).
pub struct LineQueue;

impl LineQueue {
    /// Splits the queues into the interrupt side and the main-loop side, handing every buffer
    /// of `buffers` to the producer's free list (at most the free queue's capacity).
    pub fn split<'q, 'b>(
        filled: (Producer<'q, Slot<'b>>, Consumer<'q, Slot<'b>>),
        free: (Producer<'q, &'b mut [u8]>, Consumer<'q, &'b mut [u8]>),
        buffers: impl IntoIterator<Item = &'b mut [u8]>,
    ) -> (LineProducer<'q, 'b>, LineConsumer<'q, 'b>) {
        let (fill_tx, fill_rx) = filled;
        let (mut free_tx, free_rx) = free;
        for b in buffers {
            if free_tx.enqueue(b).is_err() {
                break;
            }
        }
        (
            LineProducer {
                filled: fill_tx,
                free: free_rx,
                current: None,
                seq: 0,
                in_frame: false,
                vsync_was_high: false,
                dropped: 0,
            },
            LineConsumer {
                filled: fill_rx,
                free: free_tx,
                held: None,
            },
        )
    }
}

/// The interrupt/DMA side of a [`LineQueue`].
pub struct LineProducer<'q, 'b> {
    filled: Producer<'q, Slot<'b>>,
    free: Consumer<'q, &'b mut [u8]>,
    current: Option<&'b mut [u8]>,
    seq: u32,
    in_frame: bool,
    vsync_was_high: bool,
    dropped: u32,
}

impl<'b> LineProducer<'_, 'b> {
    /// Samples the frame-sync input; on a rising edge closes the open frame and starts the
    /// next one (timestamp `timestamp_us`). Returns whether a frame started.
    pub fn poll_frame_sync<P: InputPin>(
        &mut self,
        vsync: &mut P,
        timestamp_us: u64,
    ) -> Result<bool, P::Error> {
        let high = vsync.is_high()?;
        let rising = high && !self.vsync_was_high;
        self.vsync_was_high = high;
        if rising {
            self.end_frame();
            if self
                .filled
                .enqueue(Slot::FrameStart {
                    seq: self.seq,
                    timestamp_us,
                })
                .is_ok()
            {
                self.in_frame = true;
            }
            self.seq = self.seq.wrapping_add(1);
        }
        Ok(rising)
    }

    /// Closes the open frame (also done by the next frame sync).
    pub fn end_frame(&mut self) {
        if self.in_frame && self.filled.enqueue(Slot::FrameEnd).is_ok() {
            self.in_frame = false;
        }
    }

    /// Ends the capture: closes the frame and tells the main loop nothing more comes.
    pub fn end(&mut self) {
        self.end_frame();
        let _ = self.filled.enqueue(Slot::End);
    }

    /// The buffer the next line is to be written into (the DMA target), or `None` when every
    /// buffer is still with the main loop: the next line will be dropped.
    pub fn line_buffer(&mut self) -> Option<&mut [u8]> {
        if self.current.is_none() {
            self.current = self.free.dequeue();
        }
        self.current.as_deref_mut()
    }

    /// The DMA finished a line of `len` bytes of camera `camera`, row `row`, in the buffer of
    /// [`LineProducer::line_buffer`]: hands it to the main loop. Without a buffer (or with the
    /// filled queue full, or outside a frame) the line is dropped and counted.
    pub fn line_done(&mut self, camera: u8, row: u16, len: u16) {
        let Some(buf) = self.current.take() else {
            self.dropped = self.dropped.saturating_add(1);
            return;
        };
        if !self.in_frame {
            self.current = Some(buf);
            self.dropped = self.dropped.saturating_add(1);
            return;
        }
        if let Err(Slot::Line { buf, .. }) = self.filled.enqueue(Slot::Line {
            camera,
            row,
            len,
            buf,
        }) {
            self.current = Some(buf);
            self.dropped = self.dropped.saturating_add(1);
        }
    }

    /// Lines dropped so far because no buffer was free.
    pub fn dropped(&self) -> u32 {
        self.dropped
    }
}

/// The main-loop side of a [`LineQueue`]: a [`CaptureInterface`].
pub struct LineConsumer<'q, 'b> {
    filled: Consumer<'q, Slot<'b>>,
    free: Producer<'q, &'b mut [u8]>,
    held: Option<&'b mut [u8]>,
}

impl CaptureInterface for LineConsumer<'_, '_> {
    type Error = core::convert::Infallible;

    fn next_event(&mut self) -> Result<Option<Event<'_>>, Self::Error> {
        // The line lent by the previous call is done with: give its buffer back.
        if let Some(b) = self.held.take() {
            if let Err(b) = self.free.enqueue(b) {
                self.held = Some(b);
            }
        }
        let Some(slot) = self.filled.dequeue() else {
            return Ok(None);
        };
        Ok(Some(match slot {
            Slot::FrameStart { seq, timestamp_us } => Event::FrameStart { seq, timestamp_us },
            Slot::FrameEnd => Event::FrameEnd,
            Slot::End => Event::End,
            Slot::Line {
                camera,
                row,
                len,
                buf,
            } => {
                let held: &mut [u8] = self.held.insert(buf);
                Event::Line(Line {
                    camera,
                    row,
                    pixels: held.get(..len as usize).unwrap_or(&[]),
                })
            }
        }))
    }
}

/// A frame the streaming kernel finished: its start event and what arrived.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Finished<const N: usize> {
    /// Frame sequence number (from the frame start).
    pub seq: u32,
    /// Capture time, microseconds (from the frame start).
    pub timestamp_us: u64,
    /// Lines delivered and missed per camera.
    pub report: crate::stream::FrameReport<N>,
}

/// Drives a [`crate::stream::StreamKernel`] from a capture source until a frame is finished
/// or the source ends: the loop the firmware runs. Returns the finished frame, `Ok(None)` at
/// the end of the capture; lines the kernel rejects are counted in the report. `start` keeps
/// the open frame's start between calls. Polls while the source has nothing ready.
pub fn next_map<C, S, const N: usize>(
    capture: &mut C,
    kernel: &mut crate::stream::StreamKernel<'_, S, N>,
    start: &mut Option<(u32, u64)>,
) -> Result<Option<Finished<N>>, C::Error>
where
    C: CaptureInterface,
    S: AsRef<[u8]> + AsMut<[u8]>,
{
    loop {
        let Some(ev) = capture.next_event()? else {
            continue;
        };
        match ev {
            Event::FrameStart { seq, timestamp_us } => {
                let prev = start.replace((seq, timestamp_us));
                let was_open = kernel.frame_open();
                let report = kernel.finish_frame();
                kernel.begin_frame();
                if let (true, Some(p)) = (was_open, prev) {
                    return Ok(Some(finished(p, report)));
                }
            }
            Event::Line(l) => {
                // A rejected line is counted in the frame report and otherwise ignored.
                let _ = kernel.push_line(l.camera as usize, l.row as usize, l.pixels);
            }
            Event::FrameEnd => {
                if kernel.frame_open() {
                    let report = kernel.finish_frame();
                    if let Some(p) = start.take() {
                        return Ok(Some(finished(p, report)));
                    }
                }
            }
            Event::End => {
                if kernel.frame_open() {
                    let report = kernel.finish_frame();
                    if let Some(p) = start.take() {
                        return Ok(Some(finished(p, report)));
                    }
                }
                return Ok(None);
            }
        }
    }
}

fn finished<const N: usize>(
    (seq, timestamp_us): (u32, u64),
    report: crate::stream::FrameReport<N>,
) -> Finished<N> {
    Finished {
        seq,
        timestamp_us,
        report,
    }
}

#[cfg(test)]
mod tests;
