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
use freespace_core::wire::{self, Deframer, FrameHeader, SizeLimit, WireError};
use std::fmt;
use std::path::{Path, PathBuf};

/// One decoded frame of a stream: header and cells, or why it was rejected.
pub type Decoded = Result<(FrameHeader, Vec<Cell>), WireError>;

/// The most cells a map frame of the host's stream may have (a 2048 x 2048 map).
pub const MAX_CELLS: usize = 1 << 22;

/// Decodes every map frame of a byte stream (the host decoder), resynchronising after errors;
/// a frame of more than `max_cells` cells is an error before its cells are collected.
pub fn decode_stream(bytes: &[u8], max_cells: usize) -> Vec<Decoded> {
    let limit = SizeLimit::AtMost(u32::try_from(max_cells).unwrap_or(u32::MAX));
    frames(bytes, max_cells, limit).collect()
}

/// The frames of `bytes` one by one, decoded with `limit` over a buffer for `max_cells` cells.
fn frames(bytes: &[u8], max_cells: usize, limit: SizeLimit) -> impl Iterator<Item = Decoded> + '_ {
    let mut d = Deframer::with_limit(vec![0u8; wire::max_frame_len(max_cells)], limit);
    bytes.iter().filter_map(move |&b| {
        d.push(b)
            .map(|r| r.map(|f| (*f.header(), f.cells().collect())))
    })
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
/// byte. Fails only when the host's stream does not decode. The host's frames (at most
/// [`MAX_CELLS`] cells each) set the map size: a device frame of another size is an error before
/// its cells are read, and the device's frames are decoded one at a time, so a hostile device
/// stream costs no more memory than one map.
pub fn check(expected: &[u8], device: &[u8]) -> Result<Comparison, CheckFramesError> {
    let want = decode_stream(expected, MAX_CELLS);
    let mut out = Comparison {
        frames: Vec::new(),
        expected_frames: want.len(),
        device_bytes: device.len(),
        difference: None,
    };
    let mut want_ok = Vec::with_capacity(want.len());
    for (i, w) in want.iter().enumerate() {
        want_ok.push(w.as_ref().map_err(|e| CheckFramesError::Expected {
            index: i,
            source: *e,
        })?);
    }
    let (limit, cells) = match want_ok.first() {
        Some((h, _)) => (
            SizeLimit::Exactly {
                cols: h.cols,
                rows: h.rows,
            },
            h.cols as usize * h.rows as usize,
        ),
        None => (SizeLimit::AtMost(MAX_CELLS as u32), MAX_CELLS),
    };
    let mut got = frames(device, cells, limit);
    let mut device_frames = 0;
    for (i, w) in want_ok.iter().enumerate() {
        let g = match got.next() {
            Some(Ok(g)) => g,
            Some(Err(e)) => {
                out.difference = Some(Difference::Undecodable { index: i, error: e });
                return Ok(out);
            }
            None => {
                out.difference = Some(Difference::Count {
                    device: i,
                    host: want.len(),
                });
                return Ok(out);
            }
        };
        device_frames += 1;
        let count = |c: Cell| g.1.iter().filter(|&&x| x == c).count();
        out.frames.push(ComparedFrame {
            header: g.0,
            free: count(Cell::Free),
            occupied: count(Cell::Occupied),
            unknown: count(Cell::Unknown),
            equal: &g == *w,
        });
        if &g != *w {
            out.difference = Some(Difference::Frame {
                index: i,
                cells: g.1.iter().zip(&w.1).filter(|(a, b)| a != b).count(),
                device: g.0,
                host: w.0,
            });
            return Ok(out);
        }
    }
    device_frames += got.count();
    out.difference = if device_frames != want.len() {
        Some(Difference::Count {
            device: device_frames,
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

#[cfg(test)]
mod tests {
    use super::*;
    use freespace_core::map::OccupancyMap;
    use freespace_core::wire::{encode_frame, FrameMeta, MAGIC, VERSION};

    fn frame(cols: u32, rows: u32, seq: u32) -> Vec<u8> {
        let cells = (cols * rows) as usize;
        let map = OccupancyMap::new(cols, rows, vec![Cell::Free as u8; cells + 1]).unwrap();
        let meta = FrameMeta {
            site_id: 1,
            seq,
            timestamp_us: 0,
        };
        let mut out = vec![0u8; wire::max_frame_len(cells)];
        let n = encode_frame(&meta, &map, &mut out).unwrap();
        out.truncate(n);
        out
    }

    /// A complete frame (COBS, delimiter) with a valid CRC whose header claims 65535 x 65535
    /// cells, covered by one run-length run of a few bytes.
    fn huge_frame() -> Vec<u8> {
        let mut raw = MAGIC.to_vec();
        raw.push(VERSION);
        // site id, seq, timestamp as one-byte varints; cols, rows 65535 as varints.
        raw.extend_from_slice(&[0, 0, 0, 0xff, 0xff, 0x03, 0xff, 0xff, 0x03, 1]);
        raw.push(Cell::Unknown as u8 | 63 << 2);
        let mut v = 65_535u64 * 65_535 - 64;
        while v >= 0x80 {
            raw.push((v as u8 & 0x7f) | 0x80);
            v >>= 7;
        }
        raw.push(v as u8);
        raw.extend_from_slice(&freespace_luts::CRC.checksum(&raw).to_le_bytes());
        cobs(&raw)
    }

    /// COBS of `raw` (no block reaches 254 bytes here) and the delimiter.
    fn cobs(raw: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        for block in raw.split(|&b| b == 0) {
            assert!(block.len() < 254);
            out.push(block.len() as u8 + 1);
            out.extend_from_slice(block);
        }
        out.push(0);
        out
    }

    #[test]
    fn a_huge_device_frame_is_rejected_before_its_cells_are_collected() {
        let bad = huge_frame();
        assert!(bad.len() <= 27, "{} bytes", bad.len());
        // The frame is valid for the format: an unbounded decoder takes it.
        let mut raw = bad[..bad.len() - 1].to_vec();
        assert!(wire::MapFrame::decode(&mut raw).is_ok());
        let expected = [frame(8, 4, 0), frame(8, 4, 1)].concat();
        let t = std::time::Instant::now();
        let c = check(&expected, &[frame(8, 4, 0), bad.clone()].concat()).unwrap();
        assert!(t.elapsed().as_secs() < 5, "{:?}", t.elapsed());
        assert!(
            matches!(
                c.difference,
                Some(Difference::Undecodable {
                    index: 1,
                    error: WireError::MapSize {
                        frame: (65_535, 65_535),
                        map: (8, 4)
                    }
                })
            ),
            "{:?}",
            c.difference
        );
        // Many of them after the expected frames are counted, not collected.
        let mut device = expected.clone();
        for _ in 0..1000 {
            device.extend_from_slice(&bad);
        }
        let c = check(&expected, &device).unwrap();
        assert_eq!(
            c.difference,
            Some(Difference::Count {
                device: 1002,
                host: 2
            })
        );
        // As the host's stream, it is refused by the size limit.
        assert!(matches!(
            check(&bad, &bad),
            Err(CheckFramesError::Expected {
                index: 0,
                source: WireError::TooLarge { .. }
            })
        ));
        // Identical streams still pass.
        assert_eq!(check(&expected, &expected).unwrap().difference, None);
    }
}
