//! Rewrites the length field and the CRC of each LUT record in an input, so that mutated
//! inputs get past those two checks to the ones behind them (sizes, indices, spans).

/// Offset of the length field in a record's header.
const LEN_AT: usize = 24;

/// Each record from the start: its length clamped to what is left (at least the header and
/// the CRC), written back, and its CRC recomputed.
pub fn fix_records(bytes: &mut [u8]) {
    let mut at = 0usize;
    while bytes.len() - at >= freespace_luts::HEADER_LEN + freespace_luts::CRC_LEN {
        let rest = bytes.len() - at;
        let field = &bytes[at + LEN_AT..at + LEN_AT + 4];
        let declared = u32::from_le_bytes([field[0], field[1], field[2], field[3]]) as usize;
        let len = declared.clamp(freespace_luts::HEADER_LEN + freespace_luts::CRC_LEN, rest);
        bytes[at + LEN_AT..at + LEN_AT + 4].copy_from_slice(&(len as u32).to_le_bytes());
        let crc = freespace_luts::CRC.checksum(&bytes[at..at + len - 4]);
        bytes[at + len - 4..at + len].copy_from_slice(&crc.to_le_bytes());
        at += len;
    }
}
