//! Index tables: little-endian entries of 2 or 4 bytes over bytes of any alignment, as `L_I`,
//! `L_M` and the lists of a LUT hold them.
//!
//! May use nothing else of the crate.

/// Width of the entries of an index table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum IndexWidth {
    /// Little-endian `u16` entries.
    U16,
    /// Little-endian `u32` entries.
    U32,
}

impl IndexWidth {
    /// Size of one entry in bytes.
    pub const fn bytes(self) -> usize {
        match self {
            IndexWidth::U16 => 2,
            IndexWidth::U32 => 4,
        }
    }

    /// The narrowest width that holds every value up to and including `max`.
    pub const fn for_max(max: u64) -> Option<IndexWidth> {
        if max <= u16::MAX as u64 {
            Some(IndexWidth::U16)
        } else if max <= u32::MAX as u64 {
            Some(IndexWidth::U32)
        } else {
            None
        }
    }

    pub(crate) fn from_byte(b: u8) -> Option<IndexWidth> {
        match b {
            2 => Some(IndexWidth::U16),
            4 => Some(IndexWidth::U32),
            _ => None,
        }
    }
}

/// A read-only table of little-endian indices over bytes of any alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndexTable<'a> {
    bytes: &'a [u8],
    width: IndexWidth,
}

impl<'a> IndexTable<'a> {
    pub(crate) fn new(bytes: &'a [u8], width: IndexWidth) -> Self {
        IndexTable { bytes, width }
    }

    /// Width of the entries.
    pub fn width(&self) -> IndexWidth {
        self.width
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.bytes.len() / self.width.bytes()
    }

    /// Whether the table has no entries.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The raw little-endian bytes of the table.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Entry `i`, or `None` past the end.
    #[inline]
    pub fn get(&self, i: usize) -> Option<u32> {
        let w = self.width.bytes();
        let b = self
            .bytes
            .get(i.checked_mul(w)?..i.checked_mul(w)?.checked_add(w)?)?;
        Some(match *b {
            [a, b] => u16::from_le_bytes([a, b]) as u32,
            [a, b, c, d] => u32::from_le_bytes([a, b, c, d]),
            _ => return None,
        })
    }

    /// The entries `start..end` as a table, or `None` when out of range.
    pub fn slice(&self, start: usize, end: usize) -> Option<IndexTable<'a>> {
        let w = self.width.bytes();
        let bytes = self.bytes.get(start.checked_mul(w)?..end.checked_mul(w)?)?;
        Some(IndexTable::new(bytes, self.width))
    }

    /// Iterates over the entries in order.
    pub fn iter(&self) -> Entries<'a> {
        Entries {
            bytes: self.bytes,
            width: self.width,
        }
    }
}

/// The entries of an [`IndexTable`] in order: [`IndexTable::iter`]. Each step takes a chunk
/// of the width's constant size off the front (a trailing partial entry is never yielded).
#[derive(Debug, Clone)]
pub struct Entries<'a> {
    bytes: &'a [u8],
    width: IndexWidth,
}

impl Iterator for Entries<'_> {
    type Item = u32;

    #[inline]
    fn next(&mut self) -> Option<u32> {
        match self.width {
            IndexWidth::U16 => {
                let (e, rest) = self.bytes.split_first_chunk::<2>()?;
                self.bytes = rest;
                Some(u16::from_le_bytes(*e) as u32)
            }
            IndexWidth::U32 => {
                let (e, rest) = self.bytes.split_first_chunk::<4>()?;
                self.bytes = rest;
                Some(u32::from_le_bytes(*e))
            }
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.bytes.len() / self.width.bytes();
        (n, Some(n))
    }
}
