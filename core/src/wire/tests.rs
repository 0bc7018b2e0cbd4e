//! The wire format: round trips of random maps, the encoding choice, and typed errors for
//! corrupted, truncated and foreign frames, with resynchronisation at the next frame.

use super::*;
use proptest::prelude::*;
use std::vec::Vec;

fn map_of(cols: u32, rows: u32, cells: &[u8]) -> OccupancyMap<Vec<u8>> {
    let mut s = cells.to_vec();
    s.push(Cell::Unknown as u8);
    OccupancyMap::from_storage(cols, rows, s).unwrap()
}

fn meta(seq: u32) -> FrameMeta {
    FrameMeta {
        site_id: 0xdead_beef,
        seq,
        timestamp_us: 40_000 * seq as u64 + 7,
    }
}

fn encode(m: &OccupancyMap<Vec<u8>>, seq: u32) -> Vec<u8> {
    let mut out = vec![0u8; max_frame_len(m.cell_count())];
    let n = encode_frame(&meta(seq), m, &mut out).unwrap();
    out.truncate(n);
    out
}

/// Decodes every frame of a byte stream.
fn decode_all(bytes: &[u8], cells: usize) -> Vec<Result<(FrameHeader, Vec<Cell>), WireError>> {
    let mut d = Deframer::new(vec![0u8; max_frame_len(cells)]);
    let mut out = Vec::new();
    for &b in bytes {
        if let Some(r) = d.push(b) {
            out.push(r.map(|f| (*f.header(), f.cells().collect())));
        }
    }
    out
}

fn cells_strategy() -> impl Strategy<Value = (u32, u32, Vec<u8>)> {
    (1u32..40, 1u32..40, 0u8..3).prop_flat_map(|(cols, rows, bias)| {
        let n = (cols * rows) as usize;
        let cell = prop_oneof![
            6 => Just(bias),
            1 => 0u8..3,
        ];
        (Just(cols), Just(rows), proptest::collection::vec(cell, n))
    })
}

proptest! {
    #[test]
    fn frames_round_trip((cols, rows, cells) in cells_strategy(), seq in any::<u32>()) {
        let m = map_of(cols, rows, &cells);
        let bytes = encode(&m, seq);
        prop_assert_eq!(bytes.iter().position(|&b| b == 0), Some(bytes.len() - 1));
        prop_assert!(bytes.len() <= max_frame_len(cells.len()));
        let got = decode_all(&bytes, cells.len());
        prop_assert_eq!(got.len(), 1);
        let (h, c) = got[0].clone().unwrap();
        prop_assert_eq!(h.meta, meta(seq));
        prop_assert_eq!((h.cols, h.rows), (cols, rows));
        let want_rle = run_length_len(&cells) < packed_len(cells.len());
        prop_assert_eq!(h.encoding == Encoding::RunLength, want_rle);
        prop_assert_eq!(c, m.cells().collect::<Vec<_>>());
        // And into a map.
        let mut frame = bytes[..bytes.len() - 1].to_vec();
        let f = MapFrame::decode(&mut frame).unwrap();
        let mut back = OccupancyMap::new(cols, rows, vec![0u8; cells.len() + 1]).unwrap();
        f.write_map(&mut back).unwrap();
        prop_assert_eq!(back, m);
    }

    #[test]
    fn any_single_corruption_is_an_error_and_the_next_frame_decodes(
        (cols, rows, cells) in cells_strategy(),
        pos in any::<prop::sample::Index>(),
        flip in 1u8..=255,
    ) {
        let m = map_of(cols, rows, &cells);
        let first = encode(&m, 1);
        let mut bad = first.clone();
        let p = pos.index(bad.len() - 1); // not the delimiter itself
        bad[p] ^= flip;
        let mut stream = bad;
        stream.extend_from_slice(&encode(&m, 2));
        let got = decode_all(&stream, cells.len());
        // The damaged frame is rejected (possibly split in two at a new zero byte), never
        // accepted; the frame after it decodes.
        let (last, rest) = got.split_last().unwrap();
        prop_assert!(!rest.is_empty());
        for r in rest {
            prop_assert!(r.is_err(), "corrupted frame accepted: {:?}", r);
        }
        let (h, c) = last.clone().unwrap();
        prop_assert_eq!(h.meta.seq, 2);
        prop_assert_eq!(c, m.cells().collect::<Vec<_>>());
    }

    #[test]
    fn a_frame_is_the_cobs_encoding_of_its_raw_bytes(
        (cols, rows, cells) in cells_strategy(),
        seq in any::<u32>(),
    ) {
        let m = map_of(cols, rows, &cells);
        let bytes = encode(&m, seq);
        let mut raw = bytes[..bytes.len() - 1].to_vec();
        let n = cobs_decode_in_place(&mut raw).unwrap();
        raw.truncate(n);
        prop_assert_eq!(&raw[..3], b"FM\x01");
        let (body, crc) = raw.split_at(n - 4);
        prop_assert_eq!(crc, &CRC.checksum(body).to_le_bytes()[..]);
        let mut want = vec![0u8; cobs::max_encoding_length(n)];
        let k = cobs::encode(&raw, &mut want);
        prop_assert_eq!(&bytes[..bytes.len() - 1], &want[..k]);
    }

    /// The encoder takes the raw frame in pieces (header, payload byte by byte, CRC); pushed
    /// so, with long zero-free stretches across 254-byte block ends, it must give the one-shot
    /// encoding, and decode back.
    #[test]
    fn cobs_in_pieces_is_cobs_in_one_go(
        runs in proptest::collection::vec(
            (prop_oneof![Just(253usize), Just(254), Just(255), Just(508), 0usize..600], 1u8..=255),
            1..5,
        ),
        cuts in proptest::collection::vec(any::<prop::sample::Index>(), 0..40),
    ) {
        // Zero-free runs (some exactly at a block's end) with a zero after each but the last.
        let mut raw = Vec::new();
        for (i, &(len, seed)) in runs.iter().enumerate() {
            if i > 0 {
                raw.push(0);
            }
            raw.extend((0..len).map(|k| seed.wrapping_add(k as u8).max(1)));
        }
        prop_assume!(!raw.is_empty());
        let mut want = vec![0u8; cobs::max_encoding_length(raw.len())];
        let n = cobs::encode(&raw, &mut want);
        let mut at: Vec<usize> = cuts.iter().map(|c| c.index(raw.len())).collect();
        at.push(raw.len());
        at.sort_unstable();
        // The room `max_frame_len` leaves for the encoding, delimiter aside.
        let mut got = vec![0u8; raw.len() + cobs_overhead(raw.len())];
        let mut enc = cobs::CobsEncoder::new(&mut got);
        let mut from = 0;
        for to in at {
            enc.push(&raw[from..to]).unwrap();
            from = to;
        }
        let k = enc.finalize();
        prop_assert_eq!(&got[..k], &want[..n]);
        let mut back = got[..k].to_vec();
        let m = cobs_decode_in_place(&mut back).unwrap();
        prop_assert_eq!(&back[..m], &raw[..]);
    }

    #[test]
    fn truncated_frames_are_errors((cols, rows, cells) in cells_strategy(), cut in any::<prop::sample::Index>()) {
        let m = map_of(cols, rows, &cells);
        let bytes = encode(&m, 3);
        let n = cut.index(bytes.len() - 1);
        let mut frame = bytes[..n].to_vec();
        frame.push(0);
        let got = decode_all(&frame, cells.len());
        if n > 0 {
            prop_assert_eq!(got.len(), 1);
            prop_assert!(got[0].is_err());
        } else {
            prop_assert!(got.is_empty());
        }
    }
}

/// A valid COBS frame with the given raw content (CRC appended when `crc`).
fn raw_frame(raw: &[u8], crc: bool) -> Vec<u8> {
    let mut body = raw.to_vec();
    if crc {
        body.extend_from_slice(&CRC.checksum(raw).to_le_bytes());
    }
    let mut buf = vec![0u8; cobs::max_encoding_length(body.len())];
    let n = cobs::encode(&body, &mut buf);
    buf.truncate(n);
    buf
}

#[test]
fn typed_errors() {
    let m = map_of(3, 2, &[0, 1, 2, 2, 1, 0]);
    let good = encode(&m, 9);
    let mut cobs = good[..good.len() - 1].to_vec();
    let raw_len = cobs_decode_in_place(&mut cobs).unwrap();
    let raw = cobs[..raw_len].to_vec();
    let body = &raw[..raw.len() - 4];

    let decode = |f: Vec<u8>| {
        let mut f = f;
        MapFrame::decode(&mut f).map(|f| *f.header())
    };
    // Another protocol on the link.
    assert_eq!(
        decode(raw_frame(b"$GPGGA,123519,4807.038,N", false)),
        Err(WireError::Foreign)
    );
    // Too short to be a frame.
    assert_eq!(
        decode(raw_frame(b"FM\x01", false)),
        Err(WireError::Truncated)
    );
    // A damaged CRC.
    let mut b = raw.clone();
    *b.last_mut().unwrap() ^= 0x40;
    assert!(matches!(
        decode(raw_frame(&b, false)),
        Err(WireError::Crc { .. })
    ));
    // A future version, with a valid CRC.
    let mut v = body.to_vec();
    v[2] = 2;
    assert_eq!(
        decode(raw_frame(&v, true)),
        Err(WireError::UnsupportedVersion(2))
    );
    // An unknown encoding, with a valid CRC.
    let mut e = body.to_vec();
    let enc_pos = e.len() - packed_len(6).min(run_length_len(&[0, 1, 2, 2, 1, 0])) - 1;
    e[enc_pos] = 7;
    assert_eq!(decode(raw_frame(&e, true)), Err(WireError::Header));
    // A payload one cell short, with a valid CRC.
    let mut p = body.to_vec();
    p.pop();
    assert!(matches!(
        decode(raw_frame(&p, true)),
        Err(WireError::Payload)
    ));
    // Broken COBS: a block longer than the frame, a zero inside the frame.
    assert_eq!(decode(vec![0x09, 1, 2]), Err(WireError::Cobs));
    assert_eq!(decode(vec![0x03, 1, 0, 0x01]), Err(WireError::Cobs));
    // Nothing between two delimiters.
    assert_eq!(decode(Vec::new()), Err(WireError::Truncated));
    // Into a map of another size.
    let mut f = good[..good.len() - 1].to_vec();
    let frame = MapFrame::decode(&mut f).unwrap();
    let mut other = OccupancyMap::new(2, 3, vec![0u8; 7]).unwrap();
    assert_eq!(
        frame.write_map(&mut other),
        Err(WireError::MapSize {
            frame: (3, 2),
            map: (2, 3)
        })
    );
    // The encoder needs its worst-case buffer.
    let mut small = vec![0u8; max_frame_len(6) - 1];
    assert!(matches!(
        encode_frame(&meta(1), &m, &mut small),
        Err(WireError::BufferTooSmall { .. })
    ));
}

#[test]
fn deframer_resynchronises_after_garbage_and_overflow() {
    let m = map_of(4, 4, &[2; 16]);
    let frame = encode(&m, 5);
    let mut stream = Vec::new();
    stream.extend_from_slice(&frame[3..]); // joined mid-frame
    stream.extend_from_slice(&[0, 0, 0]); // idle delimiters
    stream.extend_from_slice(&[0x55; 500]); // line noise longer than the buffer
    stream.push(0);
    stream.extend_from_slice(&frame);
    let got = decode_all(&stream, 16);
    assert_eq!(got.len(), 3, "{got:?}");
    assert!(got[0].is_err());
    assert_eq!(got[1], Err(WireError::Overflow));
    let (h, c) = got[2].clone().unwrap();
    assert_eq!(h.meta.seq, 5);
    assert_eq!(h.encoding, Encoding::RunLength);
    assert_eq!(c, vec![Cell::Unknown; 16]);
}

#[test]
fn long_runs_use_varints_and_cobs_handles_long_blocks() {
    // 19200 cells: one long run each side of a single odd cell, and a packed noisy map whose
    // raw frame has zero-free stretches longer than 254 bytes.
    let mut cells = vec![0u8; 19_200];
    cells[10_000] = 1;
    let m = map_of(160, 120, &cells);
    let bytes = encode(&m, 1);
    assert!(bytes.len() < 32, "{} bytes", bytes.len());
    let got = decode_all(&bytes, 19_200);
    assert_eq!(got[0].clone().unwrap().1, m.cells().collect::<Vec<_>>());
    let noisy: Vec<u8> = (0..19_200u32)
        .map(|i| (1 + (i * 7 % 5) % 2) as u8)
        .collect();
    let m = map_of(160, 120, &noisy);
    let bytes = encode(&m, 2);
    let got = decode_all(&bytes, 19_200);
    let (h, c) = got[0].clone().unwrap();
    assert_eq!(h.encoding, Encoding::Packed);
    assert_eq!(c, m.cells().collect::<Vec<_>>());
}

/// The raw bytes (before COBS, CRC appended) of a frame whose header claims `cols x rows`
/// cells and whose run-length payload covers them in a handful of bytes.
fn huge_frame(cols: u32, rows: u32) -> Vec<u8> {
    let header = HeaderRepr {
        site_id: 0,
        seq: 0,
        timestamp_us: 0,
        cols,
        rows,
        encoding: Encoding::RunLength as u8,
    };
    let mut raw = MAGIC.to_vec();
    raw.push(VERSION);
    let mut head = [0u8; MAX_HEADER_LEN];
    raw.extend_from_slice(postcard::to_slice(&header, &mut head).unwrap());
    // One run of `64 + v` unknown cells.
    raw.push(Cell::Unknown as u8 | 63 << 2);
    let mut v = cols as u64 * rows as u64 - 64;
    while v >= 0x80 {
        raw.push((v as u8 & 0x7f) | 0x80);
        v >>= 7;
    }
    raw.push(v as u8);
    raw_frame(&raw, true)
}

#[test]
fn a_receiver_bounds_the_map_size_before_reading_cells() {
    // 26 bytes that claim 65535 x 65535 cells: valid for the format, far beyond a receiver.
    let mut f = huge_frame(65_535, 65_535);
    assert!(f.len() <= 26, "{} bytes", f.len());
    assert_eq!(
        MapFrame::decode(&mut f.clone()).unwrap().cell_count(),
        65_535 * 65_535
    );
    assert_eq!(
        MapFrame::decode_limited(&mut f, SizeLimit::AtMost(1 << 22)).map(|f| *f.header()),
        Err(WireError::TooLarge {
            frame: (65_535, 65_535),
            max_cells: 1 << 22
        })
    );
    let mut f = huge_frame(65_535, 65_535);
    assert_eq!(
        MapFrame::decode_limited(&mut f, SizeLimit::Exactly { cols: 4, rows: 4 })
            .map(|f| *f.header()),
        Err(WireError::MapSize {
            frame: (65_535, 65_535),
            map: (4, 4)
        })
    );
    // Through a deframer with a limit; a frame of the expected size still decodes after it.
    let good = encode(&map_of(4, 4, &[1; 16]), 3);
    let mut stream = huge_frame(65_535, 65_535);
    stream.push(0);
    stream.extend_from_slice(&good);
    let mut d = Deframer::with_limit(
        vec![0u8; max_frame_len(16)],
        SizeLimit::Exactly { cols: 4, rows: 4 },
    );
    let got: Vec<_> = stream
        .iter()
        .filter_map(|&b| d.push(b).map(|r| r.map(|f| f.header().meta.seq)))
        .collect();
    assert!(matches!(got[0], Err(WireError::MapSize { .. })), "{got:?}");
    assert_eq!(got[1], Ok(3));
    // A limit at the size itself lets the frame through.
    let mut f = huge_frame(100, 100);
    assert!(MapFrame::decode_limited(&mut f, SizeLimit::AtMost(10_000)).is_ok());
}
