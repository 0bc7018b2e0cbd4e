//! The site check picture: do calibration, floor mask and map agree?
//!
//! `freespace preview <site.toml>` writes, per camera, `<camera>_preview.png`: the camera's
//! background (mid grey when there is none yet) with
//!
//! * the pixels outside the floor mask darkened,
//! * each pixel that views a map cell tinted by how many cameras see that cell (red: only this
//!   one, yellow: two, green: three or more), so blind spots stand out (the cell is the one
//!   under the pixel's centre, `L_I`; the LUT's extra mappings give a pixel further cells,
//!   which the tint leaves out: the picture is for checking calibration and mask),
//! * the map grid projected through the camera model: every `grid_every`-th cell line in cyan,
//!   the map's outline in magenta.
//!
//! If the calibration is right the projected grid lies on the floor's own lines (tiles, tape);
//! if the mask is right the tint stops where the floor does. It also writes `coverage.png`,
//! cameras per cell over the map ([`picture::coverage_image`]).
//!
//! May use [`crate::setup`], [`crate::io`] and [`crate::progress`]; it reports each picture
//! to the caller's callback and never writes to the terminal.

use crate::io::picture;
use crate::progress::Progress;
use crate::setup::lutgen;
use crate::setup::site::{Site, SiteCamera};
use anyhow::{Context, Result};
use freespace_core::camera::CameraModel;
use freespace_core::map::Grid;
use freespace_luts::Lut;
use image::{Rgb, RgbImage};
use nalgebra::Point3;
use std::path::PathBuf;

/// Colour of the projected grid lines.
pub const GRID: Rgb<u8> = Rgb([0, 220, 255]);
/// Colour of the projected map outline.
pub const OUTLINE: Rgb<u8> = Rgb([255, 0, 255]);

/// Tint of a pixel whose cell `n` cameras see.
pub fn coverage_tint(n: u8) -> Rgb<u8> {
    match n {
        0 | 1 => Rgb([230, 40, 40]),
        2 => Rgb([240, 200, 0]),
        _ => Rgb([40, 200, 60]),
    }
}

/// One camera's preview picture from its background (row-major luminance, the camera's
/// size; `None`: mid grey), the site's LUT and the camera's index in it.
pub fn camera_preview(
    cam: &SiteCamera,
    index: usize,
    grid: &Grid,
    lut: &Lut<'_>,
    background: Option<&[u8]>,
    grid_every: u32,
) -> RgbImage {
    let (w, h) = (cam.width, cam.height);
    let mask = cam.mask.rasterize(w, h);
    let table: Option<Vec<u32>> = lut.image_cells(index).map(Iterator::collect);
    let cov = lut.coverage();
    let cells = lut.cell_count();
    let mut img = RgbImage::from_fn(w, h, |x, y| {
        let i = (y * w + x) as usize;
        let g = background.and_then(|b| b.get(i)).copied().unwrap_or(128);
        if !mask.get(i).copied().unwrap_or(false) {
            let d = g / 3;
            return Rgb([d, d, d]);
        }
        match table
            .as_ref()
            .and_then(|t| t.get(i).copied())
            .filter(|&c| (c as usize) < cells)
        {
            Some(cell) => {
                let t = coverage_tint(cov.get(cell as usize).copied().unwrap_or(0));
                let mix = |a: u8, b: u8| ((a as u16 * 65 + b as u16 * 35) / 100) as u8;
                Rgb([mix(g, t[0]), mix(g, t[1]), mix(g, t[2])])
            }
            None => Rgb([g, g, g]),
        }
    });
    let (x0, y0, x1, y1) = grid.extent();
    let every = grid_every.max(1);
    let step = grid.cell_size / 4.0;
    let mut lines: Vec<([f64; 2], [f64; 2], Rgb<u8>)> = Vec::new();
    for c in (0..=grid.cols).step_by(every as usize) {
        let x = x0 + c as f64 * grid.cell_size;
        lines.push(([x, y0], [x, y1], GRID));
    }
    for r in (0..=grid.rows).step_by(every as usize) {
        let y = y0 + r as f64 * grid.cell_size;
        lines.push(([x0, y], [x1, y], GRID));
    }
    lines.extend([
        ([x0, y0], [x1, y0], OUTLINE),
        ([x1, y0], [x1, y1], OUTLINE),
        ([x1, y1], [x0, y1], OUTLINE),
        ([x0, y1], [x0, y0], OUTLINE),
    ]);
    for (a, b, colour) in lines {
        let len = ((b[0] - a[0]).hypot(b[1] - a[1])).max(1e-9);
        let n = (len / step).ceil() as usize;
        let mut prev = None;
        for k in 0..=n {
            let t = k as f64 / n.max(1) as f64;
            let p = Point3::new(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), 0.0);
            let q = cam.camera.project(p).map(|q| (q.x, q.y));
            if let (Some(p0), Some(p1)) = (prev, q) {
                draw_segment(&mut img, p0, p1, colour);
            }
            prev = q;
        }
    }
    img
}

/// Draws a segment between two image points, clipped to the image (long jumps, e.g. across
/// the horizon, are skipped).
fn draw_segment(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), colour: Rgb<u8>) {
    let (w, h) = (img.width() as f64, img.height() as f64);
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    if !len.is_finite() || len > w + h {
        return;
    }
    let n = len.ceil().max(1.0) as usize;
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        if x >= 0.0 && y >= 0.0 && x < w && y < h {
            img.put_pixel(x as u32, y as u32, colour);
        }
    }
}

/// What [`write_previews`] draws and where.
#[derive(Debug, Clone, PartialEq)]
pub struct PreviewOptions {
    /// The site file (TOML).
    pub site: PathBuf,
    /// Folder with `<camera>_background.png|pgm` (`None`: the site's folder).
    pub backgrounds: Option<PathBuf>,
    /// A LUT from `freespace lutgen` (`None`: generated from the site).
    pub lut: Option<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Draw every N-th grid line.
    pub grid_every: u32,
}

/// Writes the site check pictures (`<camera>_preview.png` per camera and `coverage.png`) and
/// returns their paths. `log` gets a line per picture.
pub fn write_previews(args: &PreviewOptions, log: &mut dyn FnMut(&str)) -> Result<Vec<PathBuf>> {
    let site = Site::load(&args.site)?;
    let bytes = lutgen::site_lut(&site, args.lut.as_deref(), <dyn Progress>::none())?;
    let lut = freespace_luts::LutStack::parse(&bytes)
        .context("LUT checked by site_lut")?
        .floor();
    let bg_dir = args
        .backgrounds
        .clone()
        .unwrap_or_else(|| site.dir().to_path_buf());
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create folder", args.out.display()))?;
    let mut written = Vec::new();
    for (c, cam) in site.cameras.iter().enumerate() {
        let found = crate::io::frames::background_file(&bg_dir, &cam.name);
        let bg = match &found {
            Some(p) => Some(crate::io::frames::load_gray(p, cam.width, cam.height)?.pixels),
            None => None,
        };
        let img = camera_preview(cam, c, &site.grid, &lut, bg.as_deref(), args.grid_every);
        let p = args.out.join(format!("{}_preview.png", cam.name));
        img.save(&p)
            .with_context(|| format!("{}: cannot write", p.display()))?;
        log(&format!(
            "{}: {} -> {}",
            cam.name,
            match &found {
                Some(b) => format!("background {}", b.display()),
                None => "no background yet (grey)".into(),
            },
            p.display()
        ));
        written.push(p);
    }
    let p = args.out.join("coverage.png");
    picture::coverage_image(&lut)
        .save(&p)
        .with_context(|| format!("{}: cannot write", p.display()))?;
    log(&format!("cameras per cell -> {}", p.display()));
    written.push(p);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use freespace_core::camera::{Sensor, TsaiParams};

    /// A one-camera site looking down at a 1 x 1 m floor, with a mask covering the left half.
    fn site() -> (Site, Vec<u8>) {
        let text = r#"
name = "t"
[grid]
origin_x = 0.0
origin_y = 0.0
cell_size = 50.0
cols = 20
rows = 20
[[camera]]
name = "c"
calibration = "c.toml"
width = 160
height = 120
mask = [[[0.0, 0.0], [79.0, 0.0], [79.0, 119.0], [0.0, 119.0]]]
"#;
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().to_path_buf();
        // A 4 mm lens on a 160-pixel, 10 um sensor, 3 m above a 1 x 1 m floor, looking down.
        let params = TsaiParams::look_at(
            Sensor::square(160.0, 0.01),
            4.0,
            0.0,
            79.5,
            59.5,
            1.0,
            [500.0, 500.0, 3000.0],
            [500.0, 500.0, 0.0],
        );
        std::fs::write(base.join("c.toml"), toml::to_string(&params).unwrap()).unwrap();
        let p = base.join("site.toml");
        std::fs::write(&p, text).unwrap();
        let site = Site::load(&p).unwrap();
        let lut = lutgen::generate(&site, None, <dyn Progress>::none())
            .unwrap()
            .0
            .bytes;
        (site, lut)
    }

    #[test]
    fn preview_darkens_outside_the_mask_tints_inside_and_draws_the_grid() {
        let (site, bytes) = site();
        let lut = Lut::parse(&bytes).unwrap();
        let cam = &site.cameras[0];
        let bg = vec![200u8; 160 * 120];
        let img = camera_preview(cam, 0, &site.grid, &lut, Some(&bg), 5);
        // Right half is outside the mask: dark grey, except where grid lines are drawn.
        let dark = (80..160)
            .flat_map(|x| (0..120).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y)[0] == 200 / 3)
            .count();
        assert!(dark > 80 * 120 * 8 / 10, "{dark} dark pixels");
        // Left half sees the floor with one camera: red-tinted background.
        let tinted = (0..80)
            .flat_map(|x| (0..120).map(move |y| (x, y)))
            .filter(|&(x, y)| {
                let p = img.get_pixel(x, y);
                p[0] > p[1] && p[1] == p[2] && p[1] < 200
            })
            .count();
        assert!(tinted > 80 * 120 / 2, "{tinted} tinted pixels");
        // The projected grid and outline are present.
        let grid = img.pixels().filter(|p| **p == GRID).count();
        let outline = img.pixels().filter(|p| **p == OUTLINE).count();
        assert!(
            grid > 200 && outline > 100,
            "grid {grid}, outline {outline}"
        );
        // The grid line x = 500 mm passes through the image centre column (the camera looks
        // straight down at x = 500).
        assert!((0..120).any(|y| img.get_pixel(80, y) == &GRID || img.get_pixel(79, y) == &GRID));
    }
}
