//! The comparison of the device's map frames with the host's: both streams are decoded (the
//! host's [`Deframer`]), compared frame by frame, then byte for byte.
//!
//! `freespace check-frames firmware/data/expected.bin firmware/data/device.bin` passes only
//! when they are identical. A device stream that differs, has a frame that does not decode,
//! or has a frame too many or too few is a failed check ([`Comparison::verdict`]); a stream
//! of the host's that does not decode, or a file that cannot be read, is an error
//! ([`CheckFramesError`]).
//!
//! May use [`freespace_core::wire`].

use crate::CheckFailed;
use freespace_core::map::Cell;
use freespace_core::wire::{self, Deframer, FrameHeader, WireError};
use std::fmt;
use std::path::{Path, PathBuf};

/// One decoded frame of a stream: header and cells, or why it was rejected.
pub type Decoded = Result<(FrameHeader, Vec<Cell>), WireError>;

/// Decodes every map frame of a byte stream (the host decoder), resynchronising after errors.
pub fn decode_stream(bytes: &[u8], max_cells: usize) -> Vec<Decoded> {
    let mut d = Deframer::new(vec![0u8; wire::max_frame_len(max_cells)]);
    bytes
        .iter()
        .filter_map(|&b| {
            d.push(b)
                .map(|r| r.map(|f| (*f.header(), f.cells().collect())))
        })
        .collect()
}

/// Why the streams could not be compared.
#[derive(Debug, thiserror::Error)]
pub enum CheckFramesError {
    /// A file cannot be read.
    #[error("{}: cannot read", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A frame of the host's stream does not decode: that stream is not a reference.
    #[error("expected frame {index}")]
    Expected {
        /// The frame's position in the stream.
        index: usize,
        /// Why it does not decode.
        #[source]
        source: WireError,
    },
}

/// One frame the device sent, as it decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ComparedFrame {
    /// The device's header.
    pub header: FrameHeader,
    /// Free cells.
    pub free: usize,
    /// Occupied cells.
    pub occupied: usize,
    /// Unknown cells.
    pub unknown: usize,
    /// Whether header and cells equal the host's.
    pub equal: bool,
}

/// The first way the device's stream differs from the host's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Difference {
    /// A device frame does not decode.
    Undecodable {
        /// Its position in the stream.
        index: usize,
        /// Why.
        error: WireError,
    },
    /// A frame's header or cells differ.
    Frame {
        /// Its position in the stream.
        index: usize,
        /// Cells that differ.
        cells: usize,
        /// The device's header.
        device: FrameHeader,
        /// The host's header.
        host: FrameHeader,
    },
    /// The device sent another number of frames.
    Count {
        /// Frames the device sent.
        device: usize,
        /// Frames the host expects.
        host: usize,
    },
    /// The frames decode equal but the bytes differ.
    Bytes,
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Difference::Undecodable { index, error } => write!(f, "device frame {index}: {error}"),
            Difference::Frame {
                index,
                cells,
                device,
                host,
            } => write!(
                f,
                "frame {index}: device and host differ ({cells} cells, headers {device:?} / {host:?})"
            ),
            Difference::Count { device, host } => {
                write!(f, "device sent {device} frames, {host} expected")
            }
            Difference::Bytes => write!(f, "the frames decode equal but the bytes differ"),
        }
    }
}

/// The comparison of two map-frame streams.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Comparison {
    /// The device's frames in order, up to and including the first that differs.
    pub frames: Vec<ComparedFrame>,
    /// Frames of the host's stream.
    pub expected_frames: usize,
    /// Bytes of the device's stream.
    pub device_bytes: usize,
    /// The first difference; `None` when the streams are identical byte for byte.
    pub difference: Option<Difference>,
}

impl Comparison {
    /// `Ok` when the streams are identical, else the failed check naming the difference.
    pub fn verdict(&self) -> Result<(), CheckFailed> {
        match &self.difference {
            None => Ok(()),
            Some(d) => Err(CheckFailed(d.to_string())),
        }
    }
}

impl fmt::Display for Comparison {
    /// A line per compared frame, then the outcome when the streams are identical (no newline
    /// after the last line).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, g) in self.frames.iter().enumerate() {
            let h = &g.header;
            if i > 0 {
                writeln!(f)?;
            }
            write!(
                f,
                "frame {:2}: seq {} t {} us site {:#010x} {}x{} {:?}: {} free {} occupied {} unknown: {}",
                i,
                h.meta.seq,
                h.meta.timestamp_us,
                h.meta.site_id,
                h.cols,
                h.rows,
                h.encoding,
                g.free,
                g.occupied,
                g.unknown,
                if g.equal { "equal" } else { "DIFFERENT" }
            )?;
        }
        if self.difference.is_none() {
            if !self.frames.is_empty() {
                writeln!(f)?;
            }
            write!(
                f,
                "{} map frames, {} bytes: device and host identical byte for byte",
                self.expected_frames, self.device_bytes
            )?;
        }
        Ok(())
    }
}

/// Compares the device's stream with the host's (`expected`), frame by frame, then byte for
/// byte. Fails only when the host's stream does not decode.
pub fn check(expected: &[u8], device: &[u8]) -> Result<Comparison, CheckFramesError> {
    let cells = 1 << 22;
    let want = decode_stream(expected, cells);
    let got = decode_stream(device, cells);
    let mut out = Comparison {
        frames: Vec::new(),
        expected_frames: want.len(),
        device_bytes: device.len(),
        difference: None,
    };
    for (i, w) in want.iter().enumerate() {
        let w = w.as_ref().map_err(|e| CheckFramesError::Expected {
            index: i,
            source: *e,
        })?;
        let g = match got.get(i) {
            Some(Ok(g)) => g,
            Some(Err(e)) => {
                out.difference = Some(Difference::Undecodable {
                    index: i,
                    error: *e,
                });
                return Ok(out);
            }
            None => {
                out.difference = Some(Difference::Count {
                    device: got.len(),
                    host: want.len(),
                });
                return Ok(out);
            }
        };
        let count = |c: Cell| g.1.iter().filter(|&&x| x == c).count();
        out.frames.push(ComparedFrame {
            header: g.0,
            free: count(Cell::Free),
            occupied: count(Cell::Occupied),
            unknown: count(Cell::Unknown),
            equal: g == w,
        });
        if g != w {
            out.difference = Some(Difference::Frame {
                index: i,
                cells: g.1.iter().zip(&w.1).filter(|(a, b)| a != b).count(),
                device: g.0,
                host: w.0,
            });
            return Ok(out);
        }
    }
    out.difference = if got.len() != want.len() {
        Some(Difference::Count {
            device: got.len(),
            host: want.len(),
        })
    } else if expected != device {
        Some(Difference::Bytes)
    } else {
        None
    };
    Ok(out)
}

/// [`check`] on two files.
pub fn check_files(expected: &Path, device: &Path) -> Result<Comparison, CheckFramesError> {
    let read = |p: &Path| {
        std::fs::read(p).map_err(|source| CheckFramesError::Read {
            path: p.to_path_buf(),
            source,
        })
    };
    check(&read(expected)?, &read(device)?)
}
