//! Frames from image files, for `freespace map`, `freespace background` and `freespace eval`.
//!
//! Naming inside the frames folder, for every camera `NAME` of the site file, either flat:
//! - `NAME_background.EXT`: the background, taken while the floor was empty;
//! - `NAME_0000.EXT`, `NAME_0001.EXT`, ...: the live frames; the digits are the frame number,
//!   any count of digits, and every camera must have every frame number;
//!
//! or one folder per camera, as multi-camera data sets ship them: `NAME/background.EXT` and
//! `NAME/0000.EXT`, `NAME/0001.EXT`, ... Both may be mixed; a frame number found twice for one
//! camera is an error.
//!
//! `EXT` is any format this build reads: `png`, `jpg` / `jpeg`, `pgm` / `ppm` / `pnm`, `gif`.
//! Colour or grey, every image becomes the kernel's 8-bit luma by one rule
//! ([`crate::io::luma::image_luma`]: BT.601 on the gamma-encoded values, the luma of JPEG and
//! of camera YUV).

use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A grayscale image read from a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayFrame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major 8-bit luminance.
    pub pixels: Vec<u8>,
}

/// The image file extensions frames and backgrounds may have (lower case).
pub const EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "pgm", "ppm", "pnm", "gif"];

fn is_image(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// Fails, naming the file, when an image of `got` pixels is not of the site's size `want`.
fn check_size(path: &Path, got: (u32, u32), want: (u32, u32)) -> Result<()> {
    if got != want {
        bail!(
            "{}: image is {}x{}, the site says {}x{}",
            path.display(),
            got.0,
            got.1,
            want.0,
            want.1
        );
    }
    Ok(())
}

/// Reads an image file as planar Y, U, V (`width * height` bytes each, in that order) by the
/// JPEG rule ([`freespace_core::difference::Yuv::from_rgb`]; its Y is the luma of
/// [`load_gray`]), for the colour test, and checks its size.
pub fn load_yuv_planar(path: &Path, width: u32, height: u32) -> Result<Vec<u8>> {
    let img = image::open(path)
        .with_context(|| format!("{}: cannot read image", path.display()))?
        .into_rgb8();
    check_size(path, img.dimensions(), (width, height))?;
    let n = width as usize * height as usize;
    let mut out = vec![0u8; 3 * n];
    for (i, p) in img.pixels().enumerate() {
        let yuv = freespace_core::difference::Yuv::from_rgb(p.0[0], p.0[1], p.0[2]);
        out[i] = yuv.y;
        out[n + i] = yuv.u;
        out[2 * n + i] = yuv.v;
    }
    Ok(out)
}

/// The Y, U and V planes of `n` pixels each of an image [`load_yuv_planar`] read (shorter
/// planes when the image holds fewer bytes).
pub fn yuv_planes(planar: &[u8], n: usize) -> [&[u8]; 3] {
    let (y, uv) = planar.split_at(n.min(planar.len()));
    let (u, v) = uv.split_at(n.min(uv.len()));
    [y, u, v]
}

/// Reads an image file as the kernel's 8-bit luma (module documentation) and checks its size.
pub fn load_gray(path: &Path, width: u32, height: u32) -> Result<GrayFrame> {
    let img = crate::io::luma::image_luma(
        image::open(path).with_context(|| format!("{}: cannot read image", path.display()))?,
    );
    check_size(path, img.dimensions(), (width, height))?;
    Ok(GrayFrame {
        width,
        height,
        pixels: img.into_raw(),
    })
}

/// The files of one frames folder: per camera its background, and per frame number the file of
/// every camera in site order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameFiles {
    /// Background file per camera.
    pub backgrounds: Vec<PathBuf>,
    /// Frame number and the live file per camera.
    pub frames: Vec<(u64, Vec<PathBuf>)>,
}

fn split_name<'a>(stem: &'a str, cameras: &[&str]) -> Option<(usize, &'a str)> {
    // The longest camera name that prefixes the stem, so `cam1` does not take `cam10_0001`.
    let mut best: Option<(usize, &str)> = None;
    for (i, c) in cameras.iter().enumerate() {
        if let Some(rest) = stem.strip_prefix(c).and_then(|r| r.strip_prefix('_')) {
            if best.is_none_or(|(b, _)| cameras[b].len() < c.len()) {
                best = Some((i, rest));
            }
        }
    }
    best
}

/// The background file of `camera` in `dir`, `<camera>_background.EXT` or
/// `<camera>/background.EXT`, if there is one.
pub fn background_file(dir: &Path, camera: &str) -> Option<PathBuf> {
    EXTENSIONS.iter().find_map(|e| {
        [
            dir.join(format!("{camera}_background.{e}")),
            dir.join(camera).join(format!("background.{e}")),
        ]
        .into_iter()
        .find(|p| p.is_file())
    })
}

/// Writes `pixels` (row-major, `width x height`) as the background `dir/<camera>_background.png`,
/// where [`background_file`] finds it; returns the path.
pub fn save_background(
    dir: &Path,
    camera: &str,
    width: u32,
    height: u32,
    pixels: &[u8],
) -> Result<PathBuf> {
    let p = dir.join(format!("{camera}_background.png"));
    image::GrayImage::from_raw(width, height, pixels.to_vec())
        .context("background size")?
        .save(&p)
        .with_context(|| format!("{}: cannot write", p.display()))?;
    Ok(p)
}

/// Finds backgrounds and frames in `dir` for the named cameras (see the module doc); every
/// camera must have a background.
pub fn find(dir: &Path, cameras: &[&str]) -> Result<FrameFiles> {
    let (backgrounds, frames) = scan(dir, cameras)?;
    let backgrounds = backgrounds
        .into_iter()
        .zip(cameras)
        .map(|(b, c)| {
            b.with_context(|| {
                format!(
                    "{}: no background for camera `{c}` (expected {c}_background.png or \
                     {c}/background.png, or another image type)",
                    dir.display()
                )
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(FrameFiles {
        backgrounds,
        frames: complete(dir, cameras, frames)?,
    })
}

/// The live frames in `dir` for the named cameras, by frame number, without backgrounds (to
/// take a background from).
pub fn find_frames(dir: &Path, cameras: &[&str]) -> Result<Vec<(u64, Vec<PathBuf>)>> {
    complete(dir, cameras, scan(dir, cameras)?.1)
}

/// Files of one folder: per camera its background if any, and per frame number each camera's
/// file if any.
type Scanned = (Vec<Option<PathBuf>>, BTreeMap<u64, Vec<Option<PathBuf>>>);

fn scan(dir: &Path, cameras: &[&str]) -> Result<Scanned> {
    let mut backgrounds: Vec<Option<PathBuf>> = vec![None; cameras.len()];
    let mut frames: BTreeMap<u64, Vec<Option<PathBuf>>> = BTreeMap::new();
    let mut put = |cam: usize, rest: &str, path: &Path| -> Result<()> {
        if rest == "background" {
            backgrounds[cam] = Some(path.to_path_buf());
        } else if !rest.is_empty() && rest.bytes().all(|b| b.is_ascii_digit()) {
            let n: u64 = rest
                .parse()
                .with_context(|| format!("{}: frame number too large", path.display()))?;
            let slot = frames.entry(n).or_insert_with(|| vec![None; cameras.len()]);
            if let Some(other) = &slot[cam] {
                bail!(
                    "{} and {}: two images of camera `{}` for frame {n}",
                    other.display(),
                    path.display(),
                    cameras[cam]
                );
            }
            slot[cam] = Some(path.to_path_buf());
        }
        Ok(())
    };
    for path in list(dir)? {
        if path.is_dir() {
            let Some(cam) = path
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| cameras.iter().position(|c| *c == n))
            else {
                continue;
            };
            for inner in list(&path)?.into_iter().filter(|p| is_image(p)) {
                if let Some(stem) = inner.file_stem().and_then(|s| s.to_str()) {
                    put(cam, stem, &inner)?;
                }
            }
            continue;
        }
        if !is_image(&path) {
            continue;
        }
        let Some(stem) = path.file_stem().and_then(|s| s.to_str()) else {
            continue;
        };
        if let Some((cam, rest)) = split_name(stem, cameras) {
            put(cam, rest, &path)?;
        }
    }
    Ok((backgrounds, frames))
}

/// The entries of a folder, sorted (so that messages do not depend on the listing order).
fn list(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for e in
        std::fs::read_dir(dir).with_context(|| format!("{}: cannot list folder", dir.display()))?
    {
        out.push(
            e.with_context(|| format!("{}: cannot list folder", dir.display()))?
                .path(),
        );
    }
    out.sort();
    Ok(out)
}

/// Every frame number with a file for every camera, or an error naming the first gap.
fn complete(
    dir: &Path,
    cameras: &[&str],
    frames: BTreeMap<u64, Vec<Option<PathBuf>>>,
) -> Result<Vec<(u64, Vec<PathBuf>)>> {
    if frames.is_empty() {
        bail!(
            "{}: no frames found (expected files such as {}_0000.png or {0}/0000.jpg)",
            dir.display(),
            cameras.first().unwrap_or(&"NAME")
        );
    }
    frames
        .into_iter()
        .map(|(n, files)| {
            let files = files
                .into_iter()
                .zip(cameras)
                .map(|(f, c)| {
                    f.with_context(|| {
                        format!("{}: frame {n} has no image of camera `{c}`", dir.display())
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            Ok((n, files))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_frames_and_reports_gaps() {
        let dir = tempfile::tempdir().unwrap();
        let img = image::GrayImage::from_pixel(4, 3, image::Luma([9]));
        for name in [
            "a_background.pgm",
            "a10_background.png",
            "a_0001.pgm",
            "a10_0001.pgm",
            "a_0002.png",
            "notes.txt",
        ] {
            if name.ends_with(".txt") {
                std::fs::write(dir.path().join(name), "x").unwrap();
            } else {
                img.save(dir.path().join(name)).unwrap();
            }
        }
        let err = find(dir.path(), &["a", "a10"]).unwrap_err().to_string();
        assert!(
            err.contains("frame 2 has no image of camera `a10`"),
            "{err}"
        );
        img.save(dir.path().join("a10_0002.pgm")).unwrap();
        let f = find(dir.path(), &["a", "a10"]).unwrap();
        assert_eq!(f.frames.len(), 2);
        assert!(f.frames[0].1[1].ends_with("a10_0001.pgm"));
        assert!(f.backgrounds[1].ends_with("a10_background.png"));
        let err = find(dir.path(), &["a", "b"]).unwrap_err().to_string();
        assert!(err.contains("no background for camera `b`"), "{err}");
        let g = load_gray(&f.backgrounds[0], 4, 3).unwrap();
        assert_eq!(g.pixels, vec![9; 12]);
        let err = load_gray(&f.backgrounds[0], 5, 3).unwrap_err().to_string();
        assert!(err.contains("image is 4x3, the site says 5x3"), "{err}");
    }

    /// A data set's layout: one folder per camera of colour JPEGs, read as BT.601 luma.
    #[test]
    fn camera_folders_of_colour_jpegs() {
        let dir = tempfile::tempdir().unwrap();
        let colour = image::RgbImage::from_pixel(8, 8, image::Rgb([200, 100, 50]));
        for cam in ["C1", "C2"] {
            std::fs::create_dir(dir.path().join(cam)).unwrap();
            for n in ["0000", "0001", "background"] {
                colour
                    .save(dir.path().join(cam).join(format!("{n}.jpg")))
                    .unwrap();
            }
        }
        let f = find(dir.path(), &["C1", "C2"]).unwrap();
        assert_eq!(f.frames.len(), 2);
        assert!(f.frames[1].1[1].ends_with("C2/0001.jpg"));
        assert!(background_file(dir.path(), "C2")
            .unwrap()
            .ends_with("C2/background.jpg"));
        let g = load_gray(&f.frames[0].1[0], 8, 8).unwrap();
        // JPEG is lossy: within a few levels of the BT.601 luma of the colour.
        let want = f64::from(crate::io::luma::rgb_luma(200, 100, 50));
        assert!(
            g.pixels.iter().all(|&p| (f64::from(p) - want).abs() <= 3.0),
            "{:?}",
            &g.pixels[..8]
        );
        // The same frame number twice for one camera is refused.
        colour.save(dir.path().join("C1_0001.png")).unwrap();
        let err = find(dir.path(), &["C1", "C2"]).unwrap_err().to_string();
        assert!(
            err.contains("two images of camera `C1` for frame 1"),
            "{err}"
        );
    }
}
