//! Camera pixel formats and their conversion to the 8-bit luminance the kernel compares.
//!
//! The paper differences grey levels (section 4.1, equation 4), so every camera frame is
//! reduced to one byte per pixel, its luma: `GREY` is copied, `YUYV` (4:2:2, `Y0 U Y1 V`) and
//! `NV12` (4:2:0, a Y plane followed by interleaved chroma) give their Y samples. Lines may be
//! padded: `stride` is the bytes per line of the first plane, as V4L2's `bytesperline` reports.
//!
//! Image files (PNG, JPEG, PNM, GIF) reach the same luma by one rule, [`rgb_luma`]: a grey
//! image is copied, a colour one becomes `Y' = 0.299 R' + 0.587 G' + 0.114 B'` on its
//! gamma-encoded values (ITU-R BT.601, the luma that JPEG's YCbCr and the cameras' YUV carry), so
//! a frame gives the same bytes whether it came as YUYV from a camera or as a JPEG of it.

use std::fmt;

/// A pixel format the capture path can convert to luminance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    /// 8-bit greyscale (`GREY`).
    Grey,
    /// Packed 4:2:2 `Y0 U Y1 V` (`YUYV`).
    Yuyv,
    /// Planar 4:2:0, Y plane then interleaved `U V` plane (`NV12`).
    Nv12,
}

impl PixelFormat {
    /// Every supported format, most preferred first (least bandwidth per luma byte).
    pub const ALL: [PixelFormat; 3] = [PixelFormat::Grey, PixelFormat::Nv12, PixelFormat::Yuyv];

    /// The V4L2 four-character code.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Grey => *b"GREY",
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Nv12 => *b"NV12",
        }
    }

    /// The format of a four-character code, if supported.
    pub fn from_fourcc(code: [u8; 4]) -> Option<PixelFormat> {
        PixelFormat::ALL.into_iter().find(|f| f.fourcc() == code)
    }

    /// The format named by `name` (its four-character code, any case).
    pub fn parse(name: &str) -> Option<PixelFormat> {
        let up = name.to_ascii_uppercase();
        PixelFormat::ALL
            .into_iter()
            .find(|f| f.fourcc() == up.as_bytes())
    }

    /// The smallest line stride of the first plane for `width` pixels.
    pub fn min_stride(self, width: usize) -> usize {
        match self {
            PixelFormat::Grey | PixelFormat::Nv12 => width,
            PixelFormat::Yuyv => 2 * width,
        }
    }

    /// Bytes a frame of `height` lines with `stride` needs to hold every luma sample (the
    /// chroma of NV12 after the Y plane is not read).
    pub fn luma_bytes(self, stride: usize, width: usize, height: usize) -> usize {
        if height == 0 {
            return 0;
        }
        stride * (height - 1) + self.min_stride(width)
    }
}

impl fmt::Display for PixelFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(std::str::from_utf8(&self.fourcc()).unwrap_or("????"))
    }
}

/// The BT.601 luma of a gamma-encoded RGB pixel, `0.299 R + 0.587 G + 0.114 B` rounded, in
/// integers (weights 77, 150, 29 out of 256: every grey `(v, v, v)` gives `v`).
pub fn rgb_luma(r: u8, g: u8, b: u8) -> u8 {
    ((77 * u32::from(r) + 150 * u32::from(g) + 29 * u32::from(b) + 128) >> 8) as u8
}

/// An image file's pixels as luma by the rule of the module documentation: 8-bit grey copied,
/// deeper grey scaled to 8 bits, colour (any depth, alpha ignored) through [`rgb_luma`].
pub fn image_luma(img: image::DynamicImage) -> image::GrayImage {
    use image::DynamicImage as D;
    match img {
        D::ImageLuma8(g) => g,
        g @ (D::ImageLuma16(_) | D::ImageLumaA8(_) | D::ImageLumaA16(_)) => g.into_luma8(),
        other => {
            let rgb = other.into_rgb8();
            let (w, h) = rgb.dimensions();
            let px = rgb.pixels().map(|p| rgb_luma(p[0], p[1], p[2])).collect();
            image::GrayImage::from_raw(w, h, px).unwrap_or_default()
        }
    }
}

/// Why a frame cannot be converted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LumaError {
    /// The stride is narrower than one line of the format.
    #[error("line stride {stride} B is below the {min} B one line of {format} needs")]
    Stride {
        /// The format.
        format: PixelFormat,
        /// The stride given.
        stride: usize,
        /// The smallest valid stride.
        min: usize,
    },
    /// The frame is shorter than its size and stride need (a truncated buffer).
    #[error("frame has {got} B, {format} at this size needs {need} B")]
    Short {
        /// The format.
        format: PixelFormat,
        /// Bytes needed.
        need: usize,
        /// Bytes delivered.
        got: usize,
    },
    /// The output is not `width * height` bytes.
    #[error("output holds {got} B, not the frame's {need} pixels")]
    Output {
        /// Pixels of the frame.
        need: usize,
        /// Bytes of the output.
        got: usize,
    },
}

/// Writes the luminance of `bytes` (a `width x height` frame in `format`, lines `stride`
/// bytes apart) into `out` (`width * height` bytes, row-major).
pub fn to_luma(
    format: PixelFormat,
    width: usize,
    height: usize,
    stride: usize,
    bytes: &[u8],
    out: &mut [u8],
) -> Result<(), LumaError> {
    let min = format.min_stride(width);
    if stride < min {
        return Err(LumaError::Stride {
            format,
            stride,
            min,
        });
    }
    let need = format.luma_bytes(stride, width, height);
    if bytes.len() < need {
        return Err(LumaError::Short {
            format,
            need,
            got: bytes.len(),
        });
    }
    if out.len() != width * height {
        return Err(LumaError::Output {
            need: width * height,
            got: out.len(),
        });
    }
    if width == 0 {
        return Ok(());
    }
    for (dst, src) in out.chunks_exact_mut(width).zip(bytes.chunks(stride)) {
        match format {
            PixelFormat::Grey | PixelFormat::Nv12 => dst.copy_from_slice(&src[..width]),
            PixelFormat::Yuyv => {
                for (d, pair) in dst.iter_mut().zip(src.chunks_exact(2)) {
                    *d = pair[0];
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb_luma_is_bt601_and_keeps_grey() {
        for v in 0..=255u8 {
            assert_eq!(rgb_luma(v, v, v), v);
        }
        // 0.299 * 255 = 76.2, 0.587 * 255 = 149.7, 0.114 * 255 = 29.1.
        assert_eq!(rgb_luma(255, 0, 0), 77);
        assert_eq!(rgb_luma(0, 255, 0), 149);
        assert_eq!(rgb_luma(0, 0, 255), 29);
        let img = image::RgbImage::from_pixel(2, 1, image::Rgb([200, 100, 50]));
        let g = image_luma(image::DynamicImage::ImageRgb8(img));
        let want = (0.299f64 * 200.0 + 0.587 * 100.0 + 0.114 * 50.0).round() as u8;
        assert_eq!(g.as_raw(), &vec![want; 2]);
    }

    #[test]
    fn fourcc_round_trip_and_names() {
        for f in PixelFormat::ALL {
            assert_eq!(PixelFormat::from_fourcc(f.fourcc()), Some(f));
            assert_eq!(PixelFormat::parse(&f.to_string().to_lowercase()), Some(f));
        }
        assert_eq!(PixelFormat::from_fourcc(*b"MJPG"), None);
        assert_eq!(PixelFormat::parse("rgb3"), None);
    }

    #[test]
    fn grey_with_padding_drops_the_padding() {
        // 3x2, stride 5: the two padding bytes per line must not leak into the output.
        let bytes = [1, 2, 3, 99, 99, 4, 5, 6];
        let mut out = [0; 6];
        to_luma(PixelFormat::Grey, 3, 2, 5, &bytes, &mut out).unwrap();
        assert_eq!(out, [1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn yuyv_takes_every_y_sample() {
        // 4x1: Y0 U Y1 V Y2 U Y3 V.
        let bytes = [10, 128, 20, 129, 30, 130, 40, 131];
        let mut out = [0; 4];
        to_luma(PixelFormat::Yuyv, 4, 1, 8, &bytes, &mut out).unwrap();
        assert_eq!(out, [10, 20, 30, 40]);
    }

    #[test]
    fn nv12_reads_the_y_plane_only() {
        // 2x2 Y plane, stride 4, then one chroma line.
        let bytes = [1, 2, 0, 0, 3, 4, 0, 0, 200, 201];
        let mut out = [0; 4];
        to_luma(PixelFormat::Nv12, 2, 2, 4, &bytes, &mut out).unwrap();
        assert_eq!(out, [1, 2, 3, 4]);
    }

    #[test]
    fn bad_sizes_are_errors_not_panics() {
        let mut out = [0; 4];
        assert_eq!(
            to_luma(PixelFormat::Yuyv, 2, 2, 3, &[0; 8], &mut out),
            Err(LumaError::Stride {
                format: PixelFormat::Yuyv,
                stride: 3,
                min: 4
            })
        );
        assert_eq!(
            to_luma(PixelFormat::Grey, 2, 2, 2, &[0; 3], &mut out),
            Err(LumaError::Short {
                format: PixelFormat::Grey,
                need: 4,
                got: 3
            })
        );
        assert!(matches!(
            to_luma(PixelFormat::Grey, 2, 2, 2, &[0; 4], &mut [0; 3]),
            Err(LumaError::Output { need: 4, got: 3 })
        ));
        // The last line may be unpadded (drivers trim it).
        to_luma(PixelFormat::Grey, 2, 2, 4, &[1, 2, 0, 0, 3, 4], &mut out).unwrap();
        assert_eq!(out, [1, 2, 3, 4]);
    }
}
