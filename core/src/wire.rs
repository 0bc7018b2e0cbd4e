//! The map-frame wire format: how a device sends an occupancy map over a serial link.
//!
//! The output of A. Hoover and B. D. Olsen's "A real-time occupancy map from multiple video
//! streams" is the map of each frame (the paper's section 3); this is its byte form for a UART
//! or any byte stream. One frame is, before framing:
//!
//! | bytes | field |
//! |---|---|
//! | 2 | magic `b"FM"` |
//! | 1 | format version, [`VERSION`] |
//! | 6..=31 | header, postcard: site id `u32`, sequence number `u32`, timestamp µs `u64`, columns `u32`, rows `u32`, encoding `u8` (varints) |
//! | ... | payload: the cells in row-major order, [`Encoding::Packed`] or [`Encoding::RunLength`] |
//! | 4 | CRC-32/ISO-HDLC ([`freespace_luts::CRC`]) of every byte before it, little-endian |
//!
//! The whole is COBS-encoded (no zero byte inside) and closed by one `0x00` delimiter, so a
//! receiver that joins mid-stream or loses bytes resynchronises at the next zero
//! ([`Deframer`]). The encoder picks run-length encoding when it is shorter than bit packing.
//!
//! - **Packed**: 2 bits per cell (the [`Cell`] value), four cells per byte, cell `i` in bits
//!   `2 (i % 4)` of byte `i / 4`; unused bits of the last byte are zero.
//! - **RunLength**: runs of equal cells, each a byte `state | n << 2` (`state` the [`Cell`]
//!   value, `n` in 0..=63): `n < 63` is a run of `n + 1` cells, `n = 63` is followed by a
//!   LEB128 varint `v` for a run of `64 + v` cells. The runs cover exactly `cols * rows` cells.
//!
//! Decoding checks, in order: COBS, length, magic ([`WireError::Foreign`]), CRC, version,
//! header, the map size against the receiver's [`SizeLimit`], and the whole payload; a
//! [`MapFrame`] that parsed cannot fail afterwards except against a map of another size.
//! Run-length encoding lets a few bytes claim billions of cells, so a receiver that collects
//! the cells says which sizes it takes ([`MapFrame::decode_limited`],
//! [`Deframer::with_limit`]) and a frame beyond them is rejected before any cell is looked at.
//! Nothing here allocates or panics.

use crate::map::{Cell, OccupancyMap};
use freespace_luts::CRC;
use serde::{Deserialize, Serialize};

/// The magic bytes that open every map frame.
pub const MAGIC: [u8; 2] = *b"FM";
/// The wire format version this crate writes and reads.
pub const VERSION: u8 = 1;
/// The longest postcard header (every varint at its widest).
pub const MAX_HEADER_LEN: usize = 5 + 5 + 10 + 5 + 5 + 1;
const PREFIX_LEN: usize = MAGIC.len() + 1;
const CRC_LEN: usize = 4;
const MIN_FRAME_LEN: usize = PREFIX_LEN + 6 + CRC_LEN;

/// How the cells of a frame are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Encoding {
    /// Two bits per cell.
    Packed = 0,
    /// Runs of equal cells.
    RunLength = 1,
}

/// What a sender says about a map besides its cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FrameMeta {
    /// Which site (LUT) the map belongs to; the firmware sends the LUT's CRC-32.
    pub site_id: u32,
    /// Frame sequence number from the capture interface.
    pub seq: u32,
    /// Capture time of the frame, microseconds since the capture started.
    pub timestamp_us: u64,
}

/// The decoded header of a map frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FrameHeader {
    /// Site id, sequence number and timestamp.
    pub meta: FrameMeta,
    /// Map columns.
    pub cols: u32,
    /// Map rows.
    pub rows: u32,
    /// Encoding of the payload.
    pub encoding: Encoding,
}

#[derive(Serialize, Deserialize)]
struct HeaderRepr {
    site_id: u32,
    seq: u32,
    timestamp_us: u64,
    cols: u32,
    rows: u32,
    encoding: u8,
}

/// Why a map frame cannot be encoded or decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum WireError {
    /// The output buffer is too small for the frame.
    BufferTooSmall {
        /// Bytes needed at most.
        needed: usize,
        /// Bytes given.
        got: usize,
    },
    /// The COBS framing is broken (a block runs past the frame's end).
    Cobs,
    /// Fewer bytes than the smallest frame.
    Truncated,
    /// The frame does not start with [`MAGIC`]: another protocol, or a damaged start.
    Foreign,
    /// The CRC does not match: the frame is corrupted.
    Crc {
        /// CRC in the frame.
        stored: u32,
        /// CRC of the bytes received.
        computed: u32,
    },
    /// A format version this build does not read.
    UnsupportedVersion(u8),
    /// The header does not decode, or names an unknown encoding or an empty map.
    Header,
    /// The payload does not decode to exactly `cols * rows` valid cells.
    Payload,
    /// A decoded map does not fit the map it is written into.
    MapSize {
        /// `(cols, rows)` of the frame.
        frame: (u32, u32),
        /// `(cols, rows)` of the map.
        map: (u32, u32),
    },
    /// The [`Deframer`]'s buffer overflowed; the bytes up to the next delimiter were dropped.
    Overflow,
    /// The frame's map has more cells than the receiver takes ([`SizeLimit::AtMost`]).
    TooLarge {
        /// `(cols, rows)` of the frame.
        frame: (u32, u32),
        /// The most cells the receiver takes.
        max_cells: u32,
    },
}

/// The map sizes a receiver takes, checked right after the header and before the payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SizeLimit {
    /// Any map of at most this many cells ([`WireError::TooLarge`] otherwise).
    AtMost(u32),
    /// Only a map of these columns and rows ([`WireError::MapSize`] otherwise).
    Exactly {
        /// Map columns.
        cols: u32,
        /// Map rows.
        rows: u32,
    },
}

impl SizeLimit {
    /// The widest limit: every map the format can describe (at most `u32::MAX` cells).
    pub const ANY: SizeLimit = SizeLimit::AtMost(u32::MAX);

    fn check(self, cols: u32, rows: u32) -> Result<(), WireError> {
        let cells = cols as u64 * rows as u64;
        match self {
            SizeLimit::AtMost(max) if cells > max as u64 => Err(WireError::TooLarge {
                frame: (cols, rows),
                max_cells: max,
            }),
            SizeLimit::Exactly { cols: c, rows: r } if (c, r) != (cols, rows) => {
                Err(WireError::MapSize {
                    frame: (cols, rows),
                    map: (c, r),
                })
            }
            _ => Ok(()),
        }
    }
}

impl core::fmt::Display for WireError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            WireError::BufferTooSmall { needed, got } => {
                write!(
                    f,
                    "map frame needs up to {needed} bytes, the buffer has {got}"
                )
            }
            WireError::Cobs => write!(f, "map frame: broken COBS framing"),
            WireError::Truncated => write!(f, "map frame truncated"),
            WireError::Foreign => write!(f, "not a map frame (bad magic)"),
            WireError::Crc { stored, computed } => write!(
                f,
                "map frame CRC mismatch: stored {stored:#010x}, computed {computed:#010x}"
            ),
            WireError::UnsupportedVersion(v) => write!(
                f,
                "map frame version {v} is not supported (this build reads {VERSION})"
            ),
            WireError::Header => write!(f, "map frame header does not decode"),
            WireError::Payload => write!(f, "map frame cells do not decode"),
            WireError::MapSize { frame, map } => write!(
                f,
                "map frame is {}x{} cells, the map {}x{}",
                frame.0, frame.1, map.0, map.1
            ),
            WireError::Overflow => write!(f, "map frame longer than the receive buffer"),
            WireError::TooLarge { frame, max_cells } => write!(
                f,
                "map frame is {}x{} cells, more than the {max_cells} this receiver takes",
                frame.0, frame.1
            ),
        }
    }
}

impl core::error::Error for WireError {}

/// Payload bytes of the packed encoding for `cells` cells.
pub const fn packed_len(cells: usize) -> usize {
    cells.div_ceil(4)
}

/// The longest frame before COBS for `cells` cells (the encoder never exceeds packing).
pub const fn max_raw_len(cells: usize) -> usize {
    PREFIX_LEN + MAX_HEADER_LEN + packed_len(cells) + CRC_LEN
}

const fn cobs_overhead(raw: usize) -> usize {
    1 + raw / 254
}

/// The buffer size [`encode_frame`] needs for a map of `cells` cells: the longest frame, its
/// COBS overhead and the delimiter.
pub const fn max_frame_len(cells: usize) -> usize {
    let raw = max_raw_len(cells);
    raw + cobs_overhead(raw) + 1
}

fn varint_len(mut v: usize) -> usize {
    let mut n = 1;
    while v >= 0x80 {
        v >>= 7;
        n += 1;
    }
    n
}

/// Where the raw frame's bytes go: the CRC and the COBS encoder (see [`encode_frame`]).
type Sink<'s> = dyn FnMut(&[u8]) -> Result<(), WireError> + 's;

fn put_varint(out: &mut Sink<'_>, mut v: usize) -> Result<(), WireError> {
    while v >= 0x80 {
        out(&[(v as u8 & 0x7f) | 0x80])?;
        v >>= 7;
    }
    out(&[v as u8])
}

/// Runs of equal cells, in order.
fn runs(cells: &[u8]) -> impl Iterator<Item = (u8, usize)> + '_ {
    let mut i = 0;
    core::iter::from_fn(move || {
        let first = Cell::from_byte(*cells.get(i)?) as u8;
        let len = cells
            .get(i..)?
            .iter()
            .take_while(|&&c| Cell::from_byte(c) as u8 == first)
            .count();
        i += len;
        Some((first, len))
    })
}

fn run_len_bytes(len: usize) -> usize {
    if len < 64 {
        1
    } else {
        1 + varint_len(len - 64)
    }
}

/// Payload bytes of the run-length encoding of `cells` (values of [`Cell`] as bytes).
pub fn run_length_len(cells: &[u8]) -> usize {
    runs(cells).map(|(_, len)| run_len_bytes(len)).sum()
}

fn put_payload(out: &mut Sink<'_>, cells: &[u8], encoding: Encoding) -> Result<(), WireError> {
    match encoding {
        Encoding::Packed => {
            for chunk in cells.chunks(4) {
                let mut b = 0u8;
                for (k, &c) in chunk.iter().enumerate() {
                    b |= (Cell::from_byte(c) as u8) << (2 * k);
                }
                out(&[b])?;
            }
        }
        Encoding::RunLength => {
            for (state, len) in runs(cells) {
                if len < 64 {
                    out(&[state | ((len - 1) as u8) << 2])?;
                } else {
                    out(&[state | 63 << 2])?;
                    put_varint(out, len - 64)?;
                }
            }
        }
    }
    Ok(())
}

/// Encodes `map` with `meta` as one complete frame (COBS, trailing `0x00`) into `out`, which
/// must hold [`max_frame_len`] bytes; returns the frame's length. Run-length encoding is
/// chosen when shorter than packing.
pub fn encode_frame<S: AsRef<[u8]> + AsMut<[u8]>>(
    meta: &FrameMeta,
    map: &OccupancyMap<S>,
    out: &mut [u8],
) -> Result<usize, WireError> {
    let cells = map.as_bytes();
    let needed = max_frame_len(cells.len());
    if out.len() < needed {
        return Err(WireError::BufferTooSmall {
            needed,
            got: out.len(),
        });
    }
    let encoding = if run_length_len(cells) < packed_len(cells.len()) {
        Encoding::RunLength
    } else {
        Encoding::Packed
    };
    let header = HeaderRepr {
        site_id: meta.site_id,
        seq: meta.seq,
        timestamp_us: meta.timestamp_us,
        cols: map.cols(),
        rows: map.rows(),
        encoding: encoding as u8,
    };
    let too_small = WireError::BufferTooSmall {
        needed,
        got: out.len(),
    };
    let mut head = [0u8; MAX_HEADER_LEN];
    let head = postcard::to_slice(&header, &mut head).map_err(|_| WireError::Header)?;
    // The raw frame is never stored: its bytes go through the CRC and the COBS encoder
    // straight into `out`.
    let mut digest = CRC.digest();
    let mut cobs = cobs::CobsEncoder::new(out);
    {
        let mut put = |bytes: &[u8]| -> Result<(), WireError> {
            digest.update(bytes);
            cobs.push(bytes).map_err(|_| too_small)
        };
        put(&MAGIC)?;
        put(&[VERSION])?;
        put(head)?;
        put_payload(&mut put, cells, encoding)?;
    }
    cobs.push(&digest.finalize().to_le_bytes())
        .map_err(|_| too_small)?;
    let n = cobs.finalize();
    let delim = out.get_mut(n).ok_or(too_small)?;
    *delim = 0;
    Ok(n + 1)
}

/// COBS-decodes `buf` (no delimiter, no zero byte) in place; returns the decoded length.
fn cobs_decode_in_place(buf: &mut [u8]) -> Result<usize, WireError> {
    if buf.is_empty() {
        return Ok(0);
    }
    // The decoder would stop at a zero; inside a frame it is damage.
    if buf.contains(&0) {
        return Err(WireError::Cobs);
    }
    cobs::decode_in_place(buf).map_err(|_| WireError::Cobs)
}

/// A checked view of one decoded map frame. Built by [`MapFrame::decode`]; every cell of the
/// payload was validated, so [`MapFrame::cells`] and [`MapFrame::write_map`] cannot fail on
/// the content.
#[derive(Debug, Clone, Copy)]
pub struct MapFrame<'a> {
    header: FrameHeader,
    payload: &'a [u8],
}

impl<'a> MapFrame<'a> {
    /// Decodes one frame in place: `frame` holds the COBS bytes between two delimiters
    /// (without them). Checks COBS, length, magic, CRC, version, header and payload; takes
    /// any map size the format allows ([`SizeLimit::ANY`]).
    pub fn decode(frame: &'a mut [u8]) -> Result<MapFrame<'a>, WireError> {
        Self::decode_limited(frame, SizeLimit::ANY)
    }

    /// [`MapFrame::decode`] for a receiver that takes only the map sizes of `limit`: the size
    /// is checked right after the header, before the payload is read.
    pub fn decode_limited(
        frame: &'a mut [u8],
        limit: SizeLimit,
    ) -> Result<MapFrame<'a>, WireError> {
        let n = cobs_decode_in_place(frame)?;
        let raw: &'a [u8] = frame.get(..n).ok_or(WireError::Cobs)?;
        if raw.len() < MIN_FRAME_LEN {
            return Err(WireError::Truncated);
        }
        if raw.get(..MAGIC.len()) != Some(&MAGIC[..]) {
            return Err(WireError::Foreign);
        }
        let (body, crc) = raw.split_at(raw.len() - CRC_LEN);
        let stored = match *crc {
            [a, b, c, d] => u32::from_le_bytes([a, b, c, d]),
            _ => return Err(WireError::Truncated),
        };
        let computed = CRC.checksum(body);
        if stored != computed {
            return Err(WireError::Crc { stored, computed });
        }
        let version = body.get(MAGIC.len()).copied().unwrap_or(0);
        if version != VERSION {
            return Err(WireError::UnsupportedVersion(version));
        }
        let rest = body.get(PREFIX_LEN..).ok_or(WireError::Truncated)?;
        let (h, payload) =
            postcard::take_from_bytes::<HeaderRepr>(rest).map_err(|_| WireError::Header)?;
        let encoding = match h.encoding {
            0 => Encoding::Packed,
            1 => Encoding::RunLength,
            _ => return Err(WireError::Header),
        };
        let cells = h.cols as u64 * h.rows as u64;
        if cells == 0 || cells > u32::MAX as u64 {
            return Err(WireError::Header);
        }
        limit.check(h.cols, h.rows)?;
        let frame = MapFrame {
            header: FrameHeader {
                meta: FrameMeta {
                    site_id: h.site_id,
                    seq: h.seq,
                    timestamp_us: h.timestamp_us,
                },
                cols: h.cols,
                rows: h.rows,
                encoding,
            },
            payload,
        };
        frame.check_payload()?;
        Ok(frame)
    }

    /// The header.
    pub fn header(&self) -> &FrameHeader {
        &self.header
    }

    /// Number of cells, `cols * rows`.
    pub fn cell_count(&self) -> usize {
        self.header.cols as usize * self.header.rows as usize
    }

    /// The encoded payload bytes.
    pub fn payload(&self) -> &'a [u8] {
        self.payload
    }

    fn check_payload(&self) -> Result<(), WireError> {
        let cells = self.cell_count();
        match self.header.encoding {
            Encoding::Packed => {
                if self.payload.len() != packed_len(cells) {
                    return Err(WireError::Payload);
                }
                for (i, &b) in self.payload.iter().enumerate() {
                    for k in 0..4 {
                        let v = (b >> (2 * k)) & 3;
                        let past_end = i * 4 + k >= cells;
                        if v == 3 || (past_end && v != 0) {
                            return Err(WireError::Payload);
                        }
                    }
                }
                Ok(())
            }
            Encoding::RunLength => {
                let mut total = 0usize;
                let mut it = RunDecoder {
                    bytes: self.payload,
                    pos: 0,
                };
                while let Some(run) = it.next_run() {
                    let (_, len) = run?;
                    total = total.checked_add(len).ok_or(WireError::Payload)?;
                    if total > cells {
                        return Err(WireError::Payload);
                    }
                }
                if total == cells {
                    Ok(())
                } else {
                    Err(WireError::Payload)
                }
            }
        }
    }

    /// The cells in row-major order.
    pub fn cells(&self) -> impl Iterator<Item = Cell> + 'a {
        let cells = self.cell_count();
        let payload = self.payload;
        let packed = self.header.encoding == Encoding::Packed;
        let mut runs = RunDecoder {
            bytes: payload,
            pos: 0,
        };
        let mut current = (Cell::Unknown, 0usize);
        let mut i = 0usize;
        core::iter::from_fn(move || {
            if i >= cells {
                return None;
            }
            let cell = if packed {
                let b = payload.get(i / 4).copied().unwrap_or(0xff);
                Cell::from_byte((b >> (2 * (i % 4))) & 3)
            } else {
                while current.1 == 0 {
                    match runs.next_run() {
                        Some(Ok((state, len))) => current = (Cell::from_byte(state), len),
                        _ => return None,
                    }
                }
                current.1 -= 1;
                current.0
            };
            i += 1;
            Some(cell)
        })
    }

    /// Writes the cells into `map`, which must have the frame's columns and rows.
    pub fn write_map<S: AsRef<[u8]> + AsMut<[u8]>>(
        &self,
        map: &mut OccupancyMap<S>,
    ) -> Result<(), WireError> {
        if (map.cols(), map.rows()) != (self.header.cols, self.header.rows) {
            return Err(WireError::MapSize {
                frame: (self.header.cols, self.header.rows),
                map: (map.cols(), map.rows()),
            });
        }
        for (m, c) in map.storage_mut().iter_mut().zip(self.cells()) {
            *m = c as u8;
        }
        Ok(())
    }
}

struct RunDecoder<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl RunDecoder<'_> {
    fn next_run(&mut self) -> Option<Result<(u8, usize), WireError>> {
        let b = *self.bytes.get(self.pos)?;
        self.pos += 1;
        let state = b & 3;
        if state == 3 {
            return Some(Err(WireError::Payload));
        }
        let n = (b >> 2) as usize;
        if n < 63 {
            return Some(Ok((state, n + 1)));
        }
        let mut v = 0usize;
        for shift in (0..35).step_by(7) {
            let Some(&byte) = self.bytes.get(self.pos) else {
                return Some(Err(WireError::Payload));
            };
            self.pos += 1;
            v |= ((byte & 0x7f) as usize) << shift;
            if byte & 0x80 == 0 {
                return Some(
                    v.checked_add(64)
                        .map(|l| (state, l))
                        .ok_or(WireError::Payload),
                );
            }
        }
        Some(Err(WireError::Payload))
    }
}

/// Splits a byte stream into frames at `0x00` delimiters and decodes each, over a caller
/// buffer of at least [`max_frame_len`] bytes. After any error it resynchronises at the next
/// delimiter: a frame longer than the buffer is dropped and reported as
/// [`WireError::Overflow`]; empty frames (repeated delimiters) are skipped.
#[derive(Debug)]
pub struct Deframer<B> {
    buf: B,
    len: usize,
    overflow: bool,
    limit: SizeLimit,
}

impl<B: AsRef<[u8]> + AsMut<[u8]>> Deframer<B> {
    /// A deframer over `buf`, waiting for the first frame; takes any map size
    /// ([`SizeLimit::ANY`]).
    pub fn new(buf: B) -> Self {
        Self::with_limit(buf, SizeLimit::ANY)
    }

    /// A deframer over `buf` that decodes frames with [`MapFrame::decode_limited`]: a frame of
    /// a map size outside `limit` is an error before its cells are read.
    pub fn with_limit(buf: B, limit: SizeLimit) -> Self {
        Deframer {
            buf,
            len: 0,
            overflow: false,
            limit,
        }
    }

    /// Takes one byte; at a delimiter that closes a frame, returns the decoded frame or why it
    /// was rejected.
    pub fn push(&mut self, byte: u8) -> Option<Result<MapFrame<'_>, WireError>> {
        if byte != 0 {
            match self.buf.as_mut().get_mut(self.len) {
                Some(slot) if !self.overflow => {
                    *slot = byte;
                    self.len += 1;
                }
                _ => self.overflow = true,
            }
            return None;
        }
        let (len, overflow) = (self.len, self.overflow);
        self.len = 0;
        self.overflow = false;
        if overflow {
            return Some(Err(WireError::Overflow));
        }
        if len == 0 {
            return None;
        }
        let limit = self.limit;
        let frame = self.buf.as_mut().get_mut(..len)?;
        Some(MapFrame::decode_limited(frame, limit))
    }
}

#[cfg(test)]
mod tests;
