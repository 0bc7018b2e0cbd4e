//! Pictures: maps, camera views and montages as images, animated GIFs.

use crate::sim::score::Truth;
use freespace_core::map::{Cell, OccupancyMap};
use image::{codecs::gif, Delay, Frame, GrayImage, Rgb, RgbImage, RgbaImage};
use std::path::Path;

/// Colour of a free cell.
pub const FREE: Rgb<u8> = Rgb([250, 250, 250]);
/// Colour of an occupied cell.
pub const OCCUPIED: Rgb<u8> = Rgb([40, 40, 40]);
/// Colour of an unknown cell (seen by no camera).
pub const UNKNOWN: Rgb<u8> = Rgb([150, 160, 200]);
/// Occupied and under an obstacle (ground truth overlay).
pub const HIT: Rgb<u8> = Rgb([210, 40, 40]);
/// Free although fully under an obstacle: a miss (ground truth overlay).
pub const MISS: Rgb<u8> = Rgb([255, 200, 0]);

/// The map as an image, `scale` pixels per cell, world y pointing up (row 0 at the bottom).
pub fn map_image<S: AsRef<[u8]> + AsMut<[u8]>>(map: &OccupancyMap<S>, scale: u32) -> RgbImage {
    paint(map, scale, |_, c| match c {
        Cell::Free => FREE,
        Cell::Occupied => OCCUPIED,
        Cell::Unknown => UNKNOWN,
    })
}

/// The map with the ground truth overlaid: occupied cells under an obstacle red, free cells
/// fully under an obstacle (misses) yellow, other occupied cells (occluded floor) dark.
pub fn map_truth_image<S: AsRef<[u8]> + AsMut<[u8]>>(
    map: &OccupancyMap<S>,
    truth: &[Truth],
    scale: u32,
) -> RgbImage {
    paint(map, scale, |i, c| {
        let t = truth.get(i).copied().unwrap_or(Truth::Empty);
        match (c, t) {
            (Cell::Occupied, Truth::Full | Truth::Partial) => HIT,
            (Cell::Free | Cell::Unknown, Truth::Full) => MISS,
            (Cell::Free, _) => FREE,
            (Cell::Occupied, _) => OCCUPIED,
            (Cell::Unknown, _) => UNKNOWN,
        }
    })
}

fn paint<S: AsRef<[u8]> + AsMut<[u8]>>(
    map: &OccupancyMap<S>,
    scale: u32,
    colour: impl Fn(usize, Cell) -> Rgb<u8>,
) -> RgbImage {
    let (cols, rows) = (map.cols(), map.rows());
    let scale = scale.max(1);
    RgbImage::from_fn(cols * scale, rows * scale, |x, y| {
        let col = x / scale;
        let row = rows - 1 - y / scale;
        let i = row as usize * cols as usize + col as usize;
        colour(i, map.cell(i).unwrap_or(Cell::Unknown))
    })
}

/// A grayscale buffer as an image; `None` when the size does not match.
pub fn gray_image(pixels: &[u8], width: u32, height: u32) -> Option<GrayImage> {
    GrayImage::from_raw(width, height, pixels.to_vec())
}

/// Camera views in a grid of two columns, each scaled to `view_w` pixels wide, beside the map
/// scaled to the grid's height.
pub fn montage(views: &[GrayImage], map: &RgbImage, view_w: u32) -> RgbImage {
    use image::imageops::{self, FilterType};
    let n = views.len().max(1) as u32;
    let cols = n.min(2);
    let rows = n.div_ceil(2);
    let view_h = views
        .first()
        .map(|v| (v.height() as u64 * view_w as u64 / v.width().max(1) as u64) as u32)
        .unwrap_or(view_w * 3 / 4);
    let grid_h = rows * view_h;
    let map_w = (map.width() as u64 * grid_h as u64 / map.height().max(1) as u64) as u32;
    let mut out = RgbImage::from_pixel(cols * view_w + 8 + map_w, grid_h, Rgb([255, 255, 255]));
    for (i, v) in views.iter().enumerate() {
        let small = imageops::resize(v, view_w, view_h, FilterType::Triangle);
        let rgb = image::DynamicImage::ImageLuma8(small).to_rgb8();
        let (x, y) = ((i as u32 % 2) * view_w, (i as u32 / 2) * view_h);
        imageops::replace(&mut out, &rgb, x as i64, y as i64);
    }
    let m = imageops::resize(map, map_w, grid_h, FilterType::Nearest);
    imageops::replace(&mut out, &m, (cols * view_w + 8) as i64, 0);
    out
}

/// Writes `frames` as an animated GIF, `delay_ms` per frame, looping.
pub fn write_gif(path: &Path, frames: &[RgbImage], delay_ms: u32) -> Result<(), image::ImageError> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = gif::GifEncoder::new_with_speed(file, 30);
    enc.set_repeat(gif::Repeat::Infinite)?;
    for f in frames {
        let rgba: RgbaImage = image::DynamicImage::ImageRgb8(f.clone()).to_rgba8();
        enc.encode_frame(Frame::from_parts(
            rgba,
            0,
            0,
            Delay::from_numer_denom_ms(delay_ms, 1),
        ))?;
    }
    Ok(())
}

/// Cameras per cell as a picture: unseen cells in the unknown colour, then darker blues for
/// more cameras; 4 pixels per cell, world y up.
pub fn coverage_image(lut: &freespace_luts::Lut<'_>) -> RgbImage {
    let (cols, rows) = (lut.cols(), lut.rows());
    let cov = lut.coverage();
    let max = cov.iter().copied().max().unwrap_or(1).max(1) as f64;
    let scale = 4;
    RgbImage::from_fn(cols * scale, rows * scale, |x, y| {
        let (c, r) = (x / scale, rows - 1 - y / scale);
        let n = cov.get((r * cols + c) as usize).copied().unwrap_or(0);
        if n == 0 {
            UNKNOWN
        } else {
            let t = n as f64 / max;
            Rgb([(230.0 - 200.0 * t) as u8, (240.0 - 150.0 * t) as u8, 255])
        }
    })
}
