//! Which pixels of a camera may see the floor: [`FloorMask`] (every pixel, polygons in image
//! pixels, or a mask image) and the reading of mask images. Uses only std and `image`.

use std::path::Path;

/// Which pixels of a camera's image may see the floor. Pixel `(x, y)` is tested at its centre,
/// image coordinates `(x as f64, y as f64)`.
#[derive(Debug, Clone, PartialEq)]
pub enum FloorMask {
    /// Every pixel.
    All,
    /// The union of closed polygons in image coordinates (pixels), each with at least three
    /// points; the last point connects back to the first.
    Polygons(Vec<Vec<[f64; 2]>>),
    /// A per-pixel mask in row-major order (`floor[y * width + x]`).
    Image {
        /// Mask width in pixels.
        width: u32,
        /// Mask height in pixels.
        height: u32,
        /// `true` where the pixel is floor; `width * height` entries.
        floor: Vec<bool>,
    },
}

impl FloorMask {
    /// Whether the centre of pixel `(x, y)` is floor.
    ///
    /// For [`FloorMask::Polygons`] a point is inside a polygon when it lies on its boundary
    /// (edges and vertices count as inside, so a polygon through pixel centres includes them)
    /// or in its interior by the **even-odd rule**; it is floor when it is inside any polygon.
    /// For [`FloorMask::Image`], pixels outside the mask image are not floor.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        match self {
            FloorMask::All => true,
            FloorMask::Polygons(polygons) => {
                let p = [f64::from(x), f64::from(y)];
                polygons.iter().any(|poly| polygon_contains(poly, p))
            }
            FloorMask::Image {
                width,
                height,
                floor,
            } => {
                if x >= *width || y >= *height {
                    return false;
                }
                let i = y as usize * *width as usize + x as usize;
                floor.get(i).copied().unwrap_or(false)
            }
        }
    }

    /// The mask as `width * height` flags in row-major order, `contains(x, y)` at
    /// `y * width + x`.
    pub fn rasterize(&self, width: u32, height: u32) -> Vec<bool> {
        let mut out = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            for x in 0..width {
                out.push(self.contains(x, y));
            }
        }
        out
    }
}

/// Whether `p` is on the boundary of the closed polygon `poly` or inside it (even-odd rule).
fn polygon_contains(poly: &[[f64; 2]], p: [f64; 2]) -> bool {
    let n = poly.len();
    if n == 0 {
        return false;
    }
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[j], poly[i]);
        if on_segment(a, b, p) {
            return true;
        }
        // Crossing test on the half-open rule: an edge counts when it straddles the
        // horizontal line through p, and the crossing lies to the right of p.
        if (b[1] > p[1]) != (a[1] > p[1]) {
            let t = (p[1] - b[1]) / (a[1] - b[1]);
            let x_cross = b[0] + t * (a[0] - b[0]);
            if p[0] < x_cross {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Whether `p` lies on the segment `a`-`b` (exactly, up to a relative tolerance for rounding).
fn on_segment(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> bool {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (px, py) = (p[0] - a[0], p[1] - a[1]);
    let cross = dx * py - dy * px;
    let len2 = dx * dx + dy * dy;
    if len2 == 0.0 {
        return px == 0.0 && py == 0.0;
    }
    // |cross| / |ab| is the distance from the line; allow a hair for rounding.
    if cross * cross > 1e-18 * len2 * (1.0 + len2) {
        return false;
    }
    let dot = dx * px + dy * py;
    dot >= 0.0 && dot <= len2
}

/// Why a mask image could not be used; the file system's or the decoder's error is the
/// `source`.
#[derive(Debug, thiserror::Error)]
pub enum MaskImageError {
    /// The file could not be opened or read.
    #[error("cannot read the file")]
    Read(#[source] std::io::Error),
    /// The file is not an image the decoder understands.
    #[error("cannot decode the image")]
    Decode(#[source] image::ImageError),
}

/// Reads a mask image: `(width, height, floor)` with floor where any colour channel is
/// non-zero.
pub(super) fn read_mask_image(path: &Path) -> Result<(u32, u32, Vec<bool>), MaskImageError> {
    let img = image::ImageReader::open(path)
        .map_err(MaskImageError::Read)?
        .with_guessed_format()
        .map_err(MaskImageError::Read)?
        .decode()
        .map_err(MaskImageError::Decode)?;
    let rgb = img.to_rgb16();
    let (w, h) = rgb.dimensions();
    let floor = rgb.pixels().map(|p| p.0.iter().any(|&c| c != 0)).collect();
    Ok((w, h, floor))
}
