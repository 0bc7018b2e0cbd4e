//! Binary PGM (`P5`, 8-bit grey) images, the one reader and writer of the host: recorded
//! camera frames and ROS map images go through it. Built on the `image` crate's pnm codec,
//! which parses the header (comments included) and reads or writes the pixels; this module
//! adds the checks the host needs (binary grey only, maxval 255, a pixel count that matches).
//!
//! Pixels are row-major, row 0 first (the top row of the picture). Bytes after the last pixel
//! are ignored when reading.
//!
//! Depends on std and `image` only.

use image::codecs::pnm::{PnmDecoder, PnmEncoder, PnmSubtype, SampleEncoding};
use image::{ExtendedColorType, ImageDecoder, ImageError};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// The subtype of every image here: grey, binary samples (`P5`).
const GREY_BINARY: PnmSubtype = PnmSubtype::Graymap(SampleEncoding::Binary);

/// An 8-bit grey image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pgm {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` pixels, row-major, row 0 (the top row) first.
    pub pixels: Vec<u8>,
}

/// What is wrong with PGM bytes, or with pixels to be encoded as PGM.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    /// The header cannot be parsed (not a PNM file, or cut short in its header).
    #[error("not a PGM header")]
    Header(#[source] ImageError),
    /// A PNM file, but not a binary grey one.
    #[error("not a binary PGM (magic {magic})")]
    NotBinaryGrey {
        /// The file's magic number, e.g. `P2` or `P6`.
        magic: String,
    },
    /// Samples are not 8-bit with 255 as white.
    #[error("PGM maxval {maxval}, expected 255")]
    MaxVal {
        /// The header's maxval.
        maxval: u32,
    },
    /// Fewer pixel bytes than the header's size.
    #[error("truncated: {got} of {need} pixel bytes")]
    Truncated {
        /// Pixel bytes present.
        got: usize,
        /// Pixel bytes the header's size needs.
        need: usize,
    },
    /// The codec failed on the pixel bytes.
    #[error("cannot read the pixels")]
    Pixels(#[source] ImageError),
    /// Pixels to encode that do not fill the image.
    #[error("{got} pixel bytes for a {width}x{height} image")]
    Length {
        /// Pixel bytes given.
        got: usize,
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// The codec failed to encode.
    #[error("cannot encode the PGM")]
    Encode(#[source] ImageError),
}

/// A PGM file that cannot be read, decoded, encoded or written.
#[derive(Debug, thiserror::Error)]
pub enum PgmError {
    /// The file cannot be read.
    #[error("{}: cannot read the file", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file cannot be written.
    #[error("{}: cannot write the file", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file's bytes are not a usable PGM, or the pixels to write are not an image.
    #[error("{}: not a usable 8-bit binary PGM", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        #[source]
        source: FormatError,
    },
}

/// Decodes a binary 8-bit PGM.
pub fn decode(bytes: &[u8]) -> Result<Pgm, FormatError> {
    // The header alone first, to tell a truncated pixel block from other faults: the codec
    // leaves its reader just after the header.
    let mut rest = bytes;
    let (_, header) = PnmDecoder::new(&mut rest)
        .map_err(FormatError::Header)?
        .into_inner();
    if header.subtype() != GREY_BINARY {
        let magic = header.subtype().magic_constant();
        return Err(FormatError::NotBinaryGrey {
            magic: String::from_utf8_lossy(magic).into_owned(),
        });
    }
    if header.maximal_sample() != 255 {
        return Err(FormatError::MaxVal {
            maxval: header.maximal_sample(),
        });
    }
    let (width, height) = (header.width(), header.height());
    let need = width as usize * height as usize;
    if rest.len() < need {
        return Err(FormatError::Truncated {
            got: rest.len(),
            need,
        });
    }
    let decoder = PnmDecoder::new(bytes).map_err(FormatError::Header)?;
    let mut pixels = vec![0; need];
    decoder
        .read_image(&mut pixels)
        .map_err(FormatError::Pixels)?;
    Ok(Pgm {
        width,
        height,
        pixels,
    })
}

/// Encodes `pixels` (`width * height`, row 0 first) as a binary 8-bit PGM into `out`.
pub fn encode_into<W: Write>(
    out: W,
    width: u32,
    height: u32,
    pixels: &[u8],
) -> Result<(), FormatError> {
    if pixels.len() != width as usize * height as usize {
        return Err(FormatError::Length {
            got: pixels.len(),
            width,
            height,
        });
    }
    PnmEncoder::new(out)
        .with_subtype(GREY_BINARY)
        .encode(pixels, width, height, ExtendedColorType::L8)
        .map_err(FormatError::Encode)
}

/// Encodes `pixels` (`width * height`, row 0 first) as a binary 8-bit PGM.
pub fn encode(width: u32, height: u32, pixels: &[u8]) -> Result<Vec<u8>, FormatError> {
    let mut out = Vec::with_capacity(pixels.len() + 32);
    encode_into(&mut out, width, height, pixels)?;
    Ok(out)
}

/// Reads the binary 8-bit PGM at `path`.
pub fn read(path: &Path) -> Result<Pgm, PgmError> {
    let bytes = std::fs::read(path).map_err(|source| PgmError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    decode(&bytes).map_err(|source| PgmError::Format {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `pixels` (`width * height`, row 0 first) as a binary 8-bit PGM at `path`.
pub fn write(path: &Path, width: u32, height: u32, pixels: &[u8]) -> Result<(), PgmError> {
    let write_error = |source| PgmError::Write {
        path: path.to_path_buf(),
        source,
    };
    // Check the size before creating the file, so a bad call leaves nothing behind.
    if pixels.len() != width as usize * height as usize {
        return Err(PgmError::Format {
            path: path.to_path_buf(),
            source: FormatError::Length {
                got: pixels.len(),
                width,
                height,
            },
        });
    }
    let mut out = BufWriter::new(File::create(path).map_err(write_error)?);
    encode_into(&mut out, width, height, pixels).map_err(|e| match e {
        FormatError::Encode(ImageError::IoError(source)) => write_error(source),
        source => PgmError::Format {
            path: path.to_path_buf(),
            source,
        },
    })?;
    out.flush().map_err(write_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_through_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.pgm");
        let pixels: Vec<u8> = (0..12).map(|i| i * 20).collect();
        write(&path, 4, 3, &pixels).unwrap();
        let back = read(&path).unwrap();
        assert_eq!((back.width, back.height), (4, 3));
        assert_eq!(back.pixels, pixels);
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.starts_with(b"P5"), "{bytes:?}");
        assert!(bytes.ends_with(&pixels));
        assert_eq!(encode(4, 3, &pixels).unwrap(), bytes);
    }

    #[test]
    fn reads_comments_and_ignores_trailing_bytes() {
        let p = decode(b"P5\n# a comment\n2 1\n# another\n255\n\x07\x09rest").unwrap();
        assert_eq!(
            p,
            Pgm {
                width: 2,
                height: 1,
                pixels: vec![7, 9]
            }
        );
        // Row 0 is the first row of the file.
        let p = decode(b"P5 2 2 255\n\x01\x02\x03\x04").unwrap();
        assert_eq!(p.pixels, [1, 2, 3, 4]);
    }

    #[test]
    fn faults_are_named() {
        let e = decode(b"P2\n1 1\n255\n0\n").unwrap_err();
        assert!(
            matches!(e, FormatError::NotBinaryGrey { ref magic } if magic == "P2"),
            "{e}"
        );
        let e = decode(b"P5\n2 2\n255\n\x00").unwrap_err();
        assert!(
            matches!(e, FormatError::Truncated { got: 1, need: 4 }),
            "{e}"
        );
        assert_eq!(e.to_string(), "truncated: 1 of 4 pixel bytes");
        let e = decode(b"P5\n1 1\n15\n\x00").unwrap_err();
        assert!(matches!(e, FormatError::MaxVal { maxval: 15 }), "{e}");
        assert!(matches!(decode(b"P5\n2"), Err(FormatError::Header(_))));
        assert!(matches!(decode(b"GIF89a"), Err(FormatError::Header(_))));
        assert!(matches!(
            encode(2, 2, &[0; 3]),
            Err(FormatError::Length { got: 3, .. })
        ));
    }

    #[test]
    fn file_errors_name_the_file_once() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.pgm");
        let e = read(&missing).unwrap_err();
        let text = crate::error_chain(&e);
        assert!(
            text.contains("missing.pgm: cannot read the file: "),
            "{text}"
        );
        assert_eq!(text.matches("missing.pgm").count(), 1, "{text}");
        let cut = dir.path().join("cut.pgm");
        std::fs::write(&cut, b"P5\n4 3\n255\n\x00\x00").unwrap();
        let text = crate::error_chain(&read(&cut).unwrap_err());
        assert!(text.ends_with("truncated: 2 of 12 pixel bytes"), "{text}");
        assert_eq!(text.matches("cut.pgm").count(), 1, "{text}");
        let bad = dir.path().join("bad.pgm");
        assert!(matches!(
            write(&bad, 2, 2, &[0; 5]),
            Err(PgmError::Format { .. })
        ));
        assert!(
            !bad.exists(),
            "nothing written for pixels that are not an image"
        );
        let e = write(&dir.path().join("no/such/dir.pgm"), 1, 1, &[0]).unwrap_err();
        assert!(matches!(e, PgmError::Write { .. }), "{e}");
    }
}
