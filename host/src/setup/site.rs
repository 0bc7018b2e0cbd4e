//! The site description: the floor grid and the calibrated cameras that view it, in one TOML
//! file.
//!
//! ```toml
//! name = "demo"
//!
//! [grid]              # core's Grid, world units (mm)
//! origin_x = 0.0
//! origin_y = 0.0
//! cell_size = 50.0
//! cols = 160
//! rows = 120
//!
//! [[camera]]
//! name = "cam0"
//! calibration = "cam0.toml"   # relative to the site file; .toml (native) or .xml (Tsai XML)
//! width = 640
//! height = 480
//! threshold = 25              # optional, default 25
//! # optional: polygons in image pixels whose union is the floor
//! mask = [[[0.0, 200.0], [639.0, 200.0], [639.0, 479.0], [0.0, 479.0]]]
//!
//! [[camera]]
//! name = "cam1"
//! calibration = "View_001.xml"
//! width = 768
//! height = 576
//! mask_image = "cam1_mask.png"  # optional alternative to `mask`: non-zero pixels are floor
//! device = "/dev/video1"        # optional: the V4L2 device `freespace live` captures from
//! ```
//!
//! Keys:
//!
//! * `name`: the site's name.
//! * `[grid]`: the map grid [`Grid`]: `origin_x`, `origin_y` (finite), `cell_size` (finite,
//!   `> 0`), `cols`, `rows` (`> 0`, `cols * rows < 2^31`).
//! * `[[camera]]`, one table per camera, 1 to 255 of them, names unique and non-empty:
//!   * `calibration`: the camera's calibration file (see [`crate::setup::camera_file`]), relative to the
//!     directory of the site file unless absolute. A Tsai XML file states the image size; it
//!     must equal `width` x `height`.
//!   * `width`, `height`: the image size in pixels, `> 0`.
//!   * `threshold`: the background-difference threshold, `0..=255`, default
//!     [`DEFAULT_THRESHOLD`] (the paper finds 15 to 35 useful).
//!   * `device`, optional: the V4L2 capture device of this camera for `freespace live`
//!     (`--device NAME=PATH` overrides it).
//!   * `mask` *or* `mask_image` (not both), optional: which pixels can see the floor (see
//!     [`FloorMask`]). Without either, every pixel counts. `mask` is a list of polygons, each a
//!     list of at least 3 `[x, y]` points in image pixels. `mask_image` is a PNG or PNM (PGM)
//!     file of exactly `width` x `height`, relative like `calibration`; a pixel is floor when
//!     any of its colour channels is non-zero (alpha is ignored).
//!
//! Unknown keys are errors, so typos are reported. Every error is a [`SiteError`] whose
//! `Display` is one line naming the site file and the field.

use std::path::{Path, PathBuf};

use freespace_core::camera::{Camera, CameraParams};
use freespace_core::map::Grid;
use serde::Deserialize;

use crate::setup::camera_file::{self, CalibError};

/// The threshold used when a camera does not set one (the paper's useful range is 15 to 35).
pub const DEFAULT_THRESHOLD: u8 = 25;

/// The largest number of cameras a site may have (camera indices fit a byte).
pub const MAX_CAMERAS: usize = 255;

/// A loaded and validated site description.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    /// The site's name.
    pub name: String,
    /// The site file this was read from (relative files were resolved against its directory).
    pub path: PathBuf,
    /// The map grid on the floor.
    pub grid: Grid,
    /// The cameras, in file order (at least one, at most [`MAX_CAMERAS`]).
    pub cameras: Vec<SiteCamera>,
}

/// One camera of a site.
#[derive(Debug, Clone, PartialEq)]
pub struct SiteCamera {
    /// The camera's name, unique within the site.
    pub name: String,
    /// The camera parameters from the calibration file (either model).
    pub params: CameraParams,
    /// The camera built from `params` (Tsai or pinhole + Brown-Conrady).
    pub camera: Camera,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Background-difference threshold (grey levels).
    pub threshold: u8,
    /// Which pixels may see the floor.
    pub mask: FloorMask,
    /// The V4L2 capture device, when the site names one.
    pub device: Option<PathBuf>,
}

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

/// Why a site file could not be loaded. `Display` is one line starting with the site file's
/// path.
#[derive(Debug, thiserror::Error)]
pub enum SiteError {
    /// The site file could not be read.
    #[error("{}: cannot read the file: {source}", .file.display())]
    Read {
        /// The site file.
        file: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed, a key is missing or unknown, or a value has the wrong type.
    #[error("{}: {message}", .file.display())]
    Toml {
        /// The site file.
        file: PathBuf,
        /// toml's message (it names the key), with the line and column where known.
        message: String,
    },
    /// A value is out of range or inconsistent with another.
    #[error("{}: {field}: {reason}", .file.display())]
    Invalid {
        /// The site file.
        file: PathBuf,
        /// Which field, e.g. `[grid] cell_size` or `camera "cam0" threshold`.
        field: String,
        /// What is wrong and what was expected.
        reason: String,
    },
    /// A camera's calibration file could not be loaded.
    #[error("{}: camera \"{camera}\" calibration: {source}", .file.display())]
    Calibration {
        /// The site file.
        file: PathBuf,
        /// The camera's name.
        camera: String,
        /// The calibration file's error (it names that file).
        source: Box<CalibError>,
    },
    /// A camera's mask image could not be read or decoded.
    #[error("{}: camera \"{camera}\" mask_image: {}: {reason}", .file.display(), .image.display())]
    MaskImage {
        /// The site file.
        file: PathBuf,
        /// The camera's name.
        camera: String,
        /// The mask image file.
        image: PathBuf,
        /// The decoder's or file system's message.
        reason: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSite {
    name: String,
    grid: Grid,
    #[serde(default)]
    camera: Vec<RawCamera>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    name: String,
    calibration: PathBuf,
    width: u32,
    height: u32,
    // Wide so that an out-of-range value gets our message rather than serde's.
    threshold: Option<i64>,
    // Points as lists so that `[x, y, z]` is reported rather than silently truncated.
    mask: Option<Vec<Vec<Vec<f64>>>>,
    mask_image: Option<PathBuf>,
    device: Option<PathBuf>,
}

impl Site {
    /// The folder of the site file: relative calibration and mask paths start there, and tools
    /// look there for backgrounds and write the LUT there by default.
    pub fn dir(&self) -> &Path {
        self.path.parent().unwrap_or_else(|| Path::new("."))
    }

    /// Reads, parses and validates the site file at `path`, with its calibration files and
    /// mask images.
    pub fn load(path: &Path) -> Result<Site, SiteError> {
        let text = std::fs::read_to_string(path).map_err(|source| SiteError::Read {
            file: path.to_path_buf(),
            source,
        })?;
        Site::parse(&text, path)
    }

    /// Parses and validates site text. `path` is the site file's path: it names the file in
    /// errors and its directory resolves relative calibration and mask image paths.
    pub fn parse(text: &str, path: &Path) -> Result<Site, SiteError> {
        let raw: RawSite = toml::from_str(text).map_err(|e| SiteError::Toml {
            file: path.to_path_buf(),
            message: camera_file::toml_error_line(text, &e),
        })?;
        let invalid = |field: String, reason: String| SiteError::Invalid {
            file: path.to_path_buf(),
            field,
            reason,
        };
        let grid = raw.grid;
        check_grid(&grid).map_err(|(field, reason)| invalid(format!("[grid] {field}"), reason))?;

        if raw.camera.is_empty() {
            return Err(invalid(
                "[[camera]]".into(),
                "at least one camera is required".into(),
            ));
        }
        if raw.camera.len() > MAX_CAMERAS {
            return Err(invalid(
                "[[camera]]".into(),
                format!(
                    "at most {MAX_CAMERAS} cameras are supported, found {}",
                    raw.camera.len()
                ),
            ));
        }

        let base = path.parent().unwrap_or_else(|| Path::new(""));
        let mut cameras: Vec<SiteCamera> = Vec::with_capacity(raw.camera.len());
        for (index, cam) in raw.camera.into_iter().enumerate() {
            let number = index + 1;
            if cam.name.trim().is_empty() {
                return Err(invalid(
                    format!("camera #{number} name"),
                    "must not be empty".into(),
                ));
            }
            let field = |f: &str| format!("camera \"{}\" {f}", cam.name);
            if let Some(first) = cameras.iter().position(|c| c.name == cam.name) {
                return Err(invalid(
                    field("name"),
                    format!(
                        "duplicate camera name (camera #{number} repeats camera #{})",
                        first + 1
                    ),
                ));
            }
            for (key, v) in [("width", cam.width), ("height", cam.height)] {
                if v == 0 {
                    return Err(invalid(
                        field(key),
                        "must be greater than 0, found 0".into(),
                    ));
                }
            }
            let threshold = match cam.threshold {
                None => DEFAULT_THRESHOLD,
                Some(t) => u8::try_from(t).map_err(|_| {
                    invalid(field("threshold"), format!("must be in 0..=255, found {t}"))
                })?,
            };

            let mask = match (cam.mask, cam.mask_image) {
                (Some(_), Some(_)) => {
                    return Err(invalid(
                        field("mask, mask_image"),
                        "give one or the other, not both".into(),
                    ))
                }
                (None, None) => FloorMask::All,
                (Some(polygons), None) => {
                    let polygons = check_polygons(&polygons)
                        .map_err(|(which, reason)| invalid(field(&which), reason))?;
                    FloorMask::Polygons(polygons)
                }
                (None, Some(image)) => {
                    let image_path = base.join(&image);
                    let (w, h, floor) =
                        read_mask_image(&image_path).map_err(|reason| SiteError::MaskImage {
                            file: path.to_path_buf(),
                            camera: cam.name.clone(),
                            image: image_path.clone(),
                            reason,
                        })?;
                    if (w, h) != (cam.width, cam.height) {
                        return Err(invalid(
                            field("mask_image"),
                            format!(
                                "{} is {w}x{h} pixels, expected the camera's {}x{}",
                                image_path.display(),
                                cam.width,
                                cam.height
                            ),
                        ));
                    }
                    FloorMask::Image {
                        width: w,
                        height: h,
                        floor,
                    }
                }
            };

            let calibration_path = base.join(&cam.calibration);
            let loaded = camera_file::load_camera(&calibration_path).map_err(|e| {
                SiteError::Calibration {
                    file: path.to_path_buf(),
                    camera: cam.name.clone(),
                    source: Box::new(e),
                }
            })?;
            if let Some((w, h)) = loaded.image_size {
                if (w, h) != (cam.width, cam.height) {
                    return Err(invalid(
                        field("width, height"),
                        format!(
                            "{}x{} differs from the image size {w}x{h} in {}",
                            cam.width,
                            cam.height,
                            calibration_path.display()
                        ),
                    ));
                }
            }

            cameras.push(SiteCamera {
                name: cam.name,
                params: loaded.params,
                camera: loaded.camera,
                width: cam.width,
                height: cam.height,
                threshold,
                mask,
                device: cam.device,
            });
        }

        Ok(Site {
            name: raw.name,
            path: path.to_path_buf(),
            grid,
            cameras,
        })
    }
}

fn check_grid(grid: &Grid) -> Result<(), (&'static str, String)> {
    for (key, v) in [("origin_x", grid.origin_x), ("origin_y", grid.origin_y)] {
        if !v.is_finite() {
            return Err((key, format!("must be a finite number, found {v}")));
        }
    }
    if !(grid.cell_size.is_finite() && grid.cell_size > 0.0) {
        return Err((
            "cell_size",
            format!(
                "must be a finite number greater than 0, found {}",
                grid.cell_size
            ),
        ));
    }
    for (key, v) in [("cols", grid.cols), ("rows", grid.rows)] {
        if v == 0 {
            return Err((key, "must be greater than 0, found 0".into()));
        }
    }
    let cells = u64::from(grid.cols) * u64::from(grid.rows);
    if cells >= 1 << 31 {
        return Err((
            "cols * rows",
            format!("must be less than 2^31 cells, found {cells}"),
        ));
    }
    Ok(())
}

/// Checks the mask polygons (at least 3 points each, every point two finite numbers) and
/// returns them as `[x, y]` points.
fn check_polygons(polygons: &[Vec<Vec<f64>>]) -> Result<Vec<Vec<[f64; 2]>>, (String, String)> {
    let mut out = Vec::with_capacity(polygons.len());
    for (i, poly) in polygons.iter().enumerate() {
        let which = format!("mask polygon #{}", i + 1);
        if poly.len() < 3 {
            return Err((
                which,
                format!("must have at least 3 points, found {}", poly.len()),
            ));
        }
        let mut points = Vec::with_capacity(poly.len());
        for (k, p) in poly.iter().enumerate() {
            let which = format!("{which} point #{}", k + 1);
            let &[x, y] = p.as_slice() else {
                return Err((which, format!("expected [x, y], found {} numbers", p.len())));
            };
            if !(x.is_finite() && y.is_finite()) {
                return Err((which, format!("expected finite numbers, found [{x}, {y}]")));
            }
            points.push([x, y]);
        }
        out.push(points);
    }
    Ok(out)
}

/// Reads a mask image: `(width, height, floor)` with floor where any colour channel is
/// non-zero.
fn read_mask_image(path: &Path) -> Result<(u32, u32, Vec<bool>), String> {
    let img = image::ImageReader::open(path)
        .map_err(|e| format!("cannot read the file: {e}"))?
        .with_guessed_format()
        .map_err(|e| format!("cannot read the file: {e}"))?
        .decode()
        .map_err(|e| format!("cannot decode the image: {e}"))?;
    let rgb = img.to_rgb16();
    let (w, h) = rgb.dimensions();
    let floor = rgb.pixels().map(|p| p.0.iter().any(|&c| c != 0)).collect();
    Ok((w, h, floor))
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAM0_TOML: &str = "\
f = 4.0
kappa1 = 0.0
cx = 320.0
cy = 240.0
sx = 1.0
tx = 0.0
ty = 0.0
tz = 3000.0
rx = 3.141592653589793
ry = 0.0
rz = 0.0

[sensor]
ncx = 640.0
nfx = 640.0
dx = 0.01
dy = 0.01
dpx = 0.01
dpy = 0.01
";

    const VIEW_XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<Camera name="View_001">
	<Geometry width="768" height="576" ncx="7.9500000000e+02" nfx="7.5200000000e+02" dx="4.8500000000e-03" dy="4.6500000000e-03" dpx="5.1273271277e-03" dpy="4.6500000000e-03"/>
	<Intrinsic focal="5.5549183034e+00" kappa1="5.1113043639e-03" cx="3.2422149053e+02" cy="2.8256650051e+02" sx="1.0937855397e+00"/>
	<Extrinsic tx="8.2873214225e+02" ty="-3.1754796051e+03" tz="3.5469298547e+04" rx="2.0405458695e+00" ry="-8.9337703748e-01" rz="-4.3056124791e-01"/>
 </Camera>
"#;

    const EXAMPLE: &str = r#"
name = "demo"
[grid]              # core's Grid, world units (mm)
origin_x = 0.0
origin_y = 0.0
cell_size = 50.0
cols = 160
rows = 120

[[camera]]
name = "cam0"
calibration = "cam0.toml"   # path relative to the site file
width = 640
height = 480
threshold = 25
mask = [[[0.0, 200.0], [639.0, 200.0], [639.0, 479.0], [0.0, 479.0]]]

[[camera]]
name = "cam1"
calibration = "View_001.xml"
width = 768
height = 576
mask_image = "cam1_mask.png"

[[camera]]
name = "cam2"
calibration = "cam0.toml"
width = 640
height = 480
threshold = 0
"#;

    /// A site directory with the calibration files and a 768x576 mask image (floor where
    /// `y >= 300`).
    fn site_dir() -> tempfile::TempDir {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(dir.path().join("cam0.toml"), CAM0_TOML).expect("write");
        std::fs::write(dir.path().join("View_001.xml"), VIEW_XML).expect("write");
        write_mask(&dir.path().join("cam1_mask.png"), 768, 576);
        dir
    }

    fn write_mask(path: &Path, w: u32, h: u32) {
        let img =
            image::GrayImage::from_fn(w, h, |_, y| image::Luma([if y >= 300 { 255 } else { 0 }]));
        img.save(path).expect("save mask");
    }

    fn parse(dir: &tempfile::TempDir, text: &str) -> Result<Site, SiteError> {
        Site::parse(text, &dir.path().join("site.toml"))
    }

    /// The error message for `text`; checks that it is one line naming the site file.
    fn error(dir: &tempfile::TempDir, text: &str) -> String {
        let path = dir.path().join("site.toml");
        let msg = Site::parse(text, &path)
            .expect_err("should fail")
            .to_string();
        eprintln!("{msg}");
        assert!(!msg.contains('\n'), "one line: {msg}");
        assert!(
            msg.starts_with(&path.display().to_string()),
            "names the site file: {msg}"
        );
        msg
    }

    #[test]
    fn loads_the_example() {
        let dir = site_dir();
        let path = dir.path().join("site.toml");
        std::fs::write(&path, EXAMPLE).expect("write");
        let site = Site::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(site.name, "demo");
        assert_eq!(site.path, path);
        assert_eq!(site.grid.cols, 160);
        assert_eq!(site.grid.rows, 120);
        assert_eq!(site.grid.cell_size, 50.0);
        assert_eq!(site.cameras.len(), 3);

        let c0 = &site.cameras[0];
        assert_eq!(c0.name, "cam0");
        assert_eq!((c0.width, c0.height, c0.threshold), (640, 480, 25));
        let CameraParams::Tsai(p0) = c0.params else {
            panic!("Tsai calibration")
        };
        assert_eq!(p0.f, 4.0);
        assert_eq!(c0.camera.params(), c0.params);
        assert!(matches!(&c0.mask, FloorMask::Polygons(p) if p.len() == 1 && p[0].len() == 4));
        // The polygon through pixel centres includes its boundary rows and columns.
        assert!(
            c0.mask.contains(0, 200) && c0.mask.contains(639, 479) && c0.mask.contains(300, 300)
        );
        assert!(!c0.mask.contains(300, 199));
        let raster = c0.mask.rasterize(640, 480);
        assert_eq!(raster.iter().filter(|&&f| f).count(), 640 * 280);

        let c1 = &site.cameras[1];
        let CameraParams::Tsai(p1) = c1.params else {
            panic!("Tsai calibration")
        };
        assert_eq!(p1.kappa1, 5.1113043639e-03);
        assert_eq!(c1.threshold, DEFAULT_THRESHOLD);
        assert!(c1.mask.contains(10, 300) && !c1.mask.contains(10, 299));
        assert!(!c1.mask.contains(768, 400), "outside the image");
        let raster = c1.mask.rasterize(768, 576);
        assert_eq!(raster.iter().filter(|&&f| f).count(), 768 * 276);

        let c2 = &site.cameras[2];
        assert_eq!(c2.threshold, 0);
        assert_eq!(c2.mask, FloorMask::All);
        assert!(c2.mask.rasterize(4, 3).iter().all(|&f| f));
    }

    #[test]
    fn module_doc_example_parses() {
        // The example of the module documentation, with its files present.
        let dir = site_dir();
        write_mask(&dir.path().join("cam1_mask.png"), 768, 576);
        let doc = include_str!("site.rs");
        let start = doc.find("//! ```toml").expect("doc example");
        let text: String = doc[start..]
            .lines()
            .skip(1)
            .take_while(|l| !l.starts_with("//! ```"))
            .map(|l| format!("{}\n", l.trim_start_matches("//!").trim_start()))
            .collect();
        let site = parse(&dir, &text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(site.cameras.len(), 2);
    }

    #[test]
    fn absolute_and_nested_paths() {
        let dir = site_dir();
        let sub = dir.path().join("sub");
        std::fs::create_dir(&sub).expect("mkdir");
        let abs = dir.path().join("cam0.toml");
        let text = format!(
            "name = \"x\"\n[grid]\norigin_x = 0.0\norigin_y = 0.0\ncell_size = 1.0\ncols = 1\nrows = 1\n\
             [[camera]]\nname = \"a\"\ncalibration = {:?}\nwidth = 640\nheight = 480\n\
             [[camera]]\nname = \"b\"\ncalibration = \"../cam0.toml\"\nwidth = 640\nheight = 480\n",
            abs.display().to_string()
        );
        let site = Site::parse(&text, &sub.join("site.toml")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(site.cameras[0].params, site.cameras[1].params);
    }

    #[test]
    fn polygon_rules() {
        // A concave polygon (an L) and a self-intersecting bow tie; boundary points are inside.
        let l = vec![
            [0.0, 0.0],
            [4.0, 0.0],
            [4.0, 1.0],
            [1.0, 1.0],
            [1.0, 4.0],
            [0.0, 4.0],
        ];
        let m = FloorMask::Polygons(vec![l]);
        assert!(m.contains(0, 0) && m.contains(4, 0) && m.contains(4, 1) && m.contains(0, 4));
        assert!(m.contains(1, 3) && m.contains(3, 1));
        assert!(!m.contains(2, 2) && !m.contains(5, 0) && !m.contains(3, 3));
        // Two overlapping squares: the union, not the even-odd of both.
        let a = vec![[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]];
        let b = vec![[2.0, 2.0], [6.0, 2.0], [6.0, 6.0], [2.0, 6.0]];
        let m = FloorMask::Polygons(vec![a, b]);
        assert!(m.contains(3, 3) && m.contains(1, 1) && m.contains(5, 5));
        assert!(!m.contains(5, 1));
        // A pentagram drawn in one stroke: its centre is outside by the even-odd rule.
        let star: Vec<[f64; 2]> = (0..5)
            .map(|k| {
                let a = std::f64::consts::FRAC_PI_2 + (k * 2) as f64 * std::f64::consts::TAU / 5.0;
                [50.0 + 40.0 * a.cos(), 50.0 - 40.0 * a.sin()]
            })
            .collect();
        let m = FloorMask::Polygons(vec![star]);
        assert!(!m.contains(50, 50));
        assert!(m.contains(50, 15));
        // A diagonal edge through pixel centres.
        let tri = FloorMask::Polygons(vec![vec![[0.0, 0.0], [10.0, 10.0], [0.0, 10.0]]]);
        assert!(tri.contains(3, 3) && tri.contains(7, 7) && !tri.contains(4, 3));
        let raster = tri.rasterize(11, 11);
        assert_eq!(raster.iter().filter(|&&f| f).count(), 66);
    }

    fn site_with_camera(camera: &str) -> String {
        format!(
            "name = \"t\"\n[grid]\norigin_x = 0.0\norigin_y = 0.0\ncell_size = 50.0\ncols = 10\nrows = 10\n\n[[camera]]\n{camera}"
        )
    }

    fn site_with_grid(grid: &str) -> String {
        format!(
            "name = \"t\"\n[grid]\n{grid}\n[[camera]]\nname = \"cam0\"\ncalibration = \"cam0.toml\"\nwidth = 640\nheight = 480\n"
        )
    }

    const CAM0: &str = "name = \"cam0\"\ncalibration = \"cam0.toml\"\nwidth = 640\nheight = 480\n";

    #[test]
    fn grid_errors() {
        let dir = site_dir();
        let base = "origin_x = 0.0\norigin_y = 0.0\ncell_size = 50.0\ncols = 10\nrows = 10\n";
        assert!(parse(&dir, &site_with_grid(base)).is_ok());
        let cases = [
            (
                "cols = 10",
                "cols = 0",
                "[grid] cols: must be greater than 0, found 0",
            ),
            (
                "rows = 10",
                "rows = 0",
                "[grid] rows: must be greater than 0, found 0",
            ),
            (
                "cell_size = 50.0",
                "cell_size = 0.0",
                "[grid] cell_size: must be a finite number greater than 0, found 0",
            ),
            ("cell_size = 50.0", "cell_size = -2.5", "found -2.5"),
            (
                "cell_size = 50.0",
                "cell_size = inf",
                "[grid] cell_size: must be a finite number greater than 0, found inf",
            ),
            ("cell_size = 50.0", "cell_size = nan", "[grid] cell_size"),
            (
                "origin_x = 0.0",
                "origin_x = nan",
                "[grid] origin_x: must be a finite number",
            ),
            (
                "cols = 10\nrows = 10",
                "cols = 65536\nrows = 32768",
                "[grid] cols * rows: must be less than 2^31 cells, found 2147483648",
            ),
        ];
        for (from, to, expected) in cases {
            let msg = error(&dir, &site_with_grid(&base.replace(from, to)));
            assert!(msg.contains(expected), "{to}: {msg}");
        }
        // Just under the limit is fine.
        let ok = base.replace("cols = 10\nrows = 10", "cols = 65535\nrows = 32768");
        assert!(parse(&dir, &site_with_grid(&ok)).is_ok());
        // toml's messages name the key and the line.
        let msg = error(
            &dir,
            &site_with_grid(&base.replace("cols = 10", "cols = -1")),
        );
        assert!(msg.contains("line 6") && msg.contains("cols"), "{msg}");
        let msg = error(
            &dir,
            &site_with_grid(&base.replace("cell_size", "cel_size")),
        );
        assert!(msg.contains("cel_size"), "{msg}");
        let msg = error(&dir, &site_with_grid(&base.replace("rows = 10\n", "")));
        assert!(msg.contains("missing field `rows`"), "{msg}");
    }

    #[test]
    fn camera_count_and_name_errors() {
        let dir = site_dir();
        let msg = error(
            &dir,
            "name = \"t\"\n[grid]\norigin_x = 0.0\norigin_y = 0.0\ncell_size = 50.0\ncols = 10\nrows = 10\n",
        );
        assert!(
            msg.contains("[[camera]]: at least one camera is required"),
            "{msg}"
        );

        let many: String = (0..256)
            .map(|i| format!("[[camera]]\nname = \"c{i}\"\ncalibration = \"cam0.toml\"\nwidth = 640\nheight = 480\n"))
            .collect();
        let msg = error(
            &dir,
            &site_with_camera(&many.replacen("[[camera]]\n", "", 1)),
        );
        assert!(
            msg.contains("at most 255 cameras are supported, found 256"),
            "{msg}"
        );
        let ok: String = many
            .split("[[camera]]")
            .skip(2)
            .map(|c| format!("[[camera]]{c}"))
            .collect();
        assert_eq!(
            parse(&dir, &site_with_camera(&ok.replacen("[[camera]]\n", "", 1)))
                .map(|s| s.cameras.len())
                .ok(),
            Some(255)
        );

        let msg = error(
            &dir,
            &site_with_camera(&format!("{CAM0}[[camera]]\n{CAM0}")),
        );
        assert!(
            msg.contains(
                "camera \"cam0\" name: duplicate camera name (camera #2 repeats camera #1)"
            ),
            "{msg}"
        );

        let msg = error(
            &dir,
            &site_with_camera(&CAM0.replace("\"cam0\"\n", "\"\"\n")),
        );
        assert!(msg.contains("camera #1 name: must not be empty"), "{msg}");

        let msg = error(
            &dir,
            &site_with_camera(&CAM0.replace("name = \"cam0\"\n", "")),
        );
        assert!(msg.contains("missing field `name`"), "{msg}");
    }

    #[test]
    fn camera_field_errors() {
        let dir = site_dir();
        let cases = [
            (
                CAM0.replace("width = 640", "width = 0"),
                "camera \"cam0\" width: must be greater than 0, found 0",
            ),
            (
                CAM0.replace("height = 480", "height = 0"),
                "camera \"cam0\" height: must be greater than 0",
            ),
            (
                format!("{CAM0}threshold = 256\n"),
                "camera \"cam0\" threshold: must be in 0..=255, found 256",
            ),
            (
                format!("{CAM0}threshold = -1\n"),
                "camera \"cam0\" threshold: must be in 0..=255, found -1",
            ),
            (
                format!("{CAM0}mask = [[[0.0, 0.0], [1.0, 1.0]]]\n"),
                "camera \"cam0\" mask polygon #1: must have at least 3 points, found 2",
            ),
            (
                format!("{CAM0}mask = [[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], []]\n"),
                "mask polygon #2: must have at least 3 points, found 0",
            ),
            (
                format!("{CAM0}mask = [[[0.0, 0.0], [1.0, nan], [1.0, 1.0]]]\n"),
                "camera \"cam0\" mask polygon #1 point #2: expected finite numbers, found [1, NaN]",
            ),
            (
                format!(
                    "{CAM0}mask = [[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]]\nmask_image = \"m.png\"\n"
                ),
                "camera \"cam0\" mask, mask_image: give one or the other, not both",
            ),
        ];
        for (camera, expected) in cases {
            let msg = error(&dir, &site_with_camera(&camera));
            assert!(msg.contains(expected), "{camera}: {msg}");
        }
        // Typos and wrong types: toml's message with key and line.
        let msg = error(&dir, &site_with_camera(&format!("{CAM0}treshold = 20\n")));
        assert!(msg.contains("line 14") && msg.contains("treshold"), "{msg}");
        let msg = error(
            &dir,
            &site_with_camera(&format!(
                "{CAM0}mask = [[[0.0, 0.0], [1.0, 0.0, 1.0], [1.0, 1.0]]]\n"
            )),
        );
        assert!(
            msg.contains(
                "camera \"cam0\" mask polygon #1 point #2: expected [x, y], found 3 numbers"
            ),
            "{msg}"
        );
        let msg = error(
            &dir,
            &site_with_camera(&format!("{CAM0}mask = [[0.0, 0.0]]\n")),
        );
        assert!(msg.contains("line 14"), "{msg}");
        let msg = error(
            &dir,
            &site_with_camera(&CAM0.replace("width = 640", "width = \"640\"")),
        );
        assert!(msg.contains("line 12"), "{msg}");
        let msg = error(&dir, "name = \"t\"\n[grid\n");
        assert!(msg.contains("line 2"), "{msg}");
        let msg = error(
            &dir,
            &site_with_camera(CAM0).replace("name = \"t\"\n", "nam = \"t\"\n"),
        );
        assert!(msg.contains("nam"), "{msg}");
    }

    #[test]
    fn mask_image_errors() {
        let dir = site_dir();
        write_mask(&dir.path().join("small.png"), 320, 240);
        let msg = error(
            &dir,
            &site_with_camera(&format!("{CAM0}mask_image = \"small.png\"\n")),
        );
        assert!(
            msg.contains("camera \"cam0\" mask_image: ")
                && msg.contains("small.png is 320x240 pixels, expected the camera's 640x480"),
            "{msg}"
        );

        let msg = error(
            &dir,
            &site_with_camera(&format!("{CAM0}mask_image = \"absent.png\"\n")),
        );
        assert!(
            msg.contains("camera \"cam0\" mask_image: ")
                && msg.contains("absent.png: cannot read the file"),
            "{msg}"
        );

        std::fs::write(dir.path().join("junk.png"), b"not a png").expect("write");
        let msg = error(
            &dir,
            &site_with_camera(&format!("{CAM0}mask_image = \"junk.png\"\n")),
        );
        assert!(msg.contains("junk.png: cannot decode the image"), "{msg}");

        // A PGM mask of the right size loads.
        let pgm = dir.path().join("m.pgm");
        let mut bytes = b"P5\n640 480\n255\n".to_vec();
        bytes.extend((0..640 * 480).map(|i| u8::from(i % 640 < 10)));
        std::fs::write(&pgm, bytes).expect("write");
        let site = parse(
            &dir,
            &site_with_camera(&format!("{CAM0}mask_image = \"m.pgm\"\n")),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let mask = &site.cameras[0].mask;
        assert!(mask.contains(9, 100) && !mask.contains(10, 100));
        assert_eq!(
            mask.rasterize(640, 480).iter().filter(|&&f| f).count(),
            10 * 480
        );
    }

    #[test]
    fn calibration_errors() {
        let dir = site_dir();
        let msg = error(
            &dir,
            &site_with_camera(&CAM0.replace("cam0.toml", "absent.toml")),
        );
        assert!(
            msg.contains("camera \"cam0\" calibration: ")
                && msg.contains("absent.toml: cannot read the file"),
            "{msg}"
        );

        std::fs::write(
            dir.path().join("bad.toml"),
            CAM0_TOML.replace("kappa1 = 0.0\n", ""),
        )
        .expect("write");
        let msg = error(
            &dir,
            &site_with_camera(&CAM0.replace("cam0.toml", "bad.toml")),
        );
        assert!(
            msg.contains("camera \"cam0\" calibration: ")
                && msg.contains("bad.toml: missing field `kappa1`"),
            "{msg}"
        );

        std::fs::write(
            dir.path().join("zero.toml"),
            CAM0_TOML.replace("f = 4.0", "f = 0.0"),
        )
        .expect("write");
        let msg = error(
            &dir,
            &site_with_camera(&CAM0.replace("cam0.toml", "zero.toml")),
        );
        assert!(
            msg.contains("zero.toml: camera parameter `f` must be greater than zero"),
            "{msg}"
        );

        let msg = error(
            &dir,
            &site_with_camera(&CAM0.replace("cam0.toml", "cam0.yaml")),
        );
        assert!(
            msg.contains("unknown calibration format \".yaml\""),
            "{msg}"
        );

        // XML Geometry must match the site's image size.
        let msg = error(
            &dir,
            &site_with_camera(&CAM0.replace("cam0.toml", "View_001.xml")),
        );
        assert!(
            msg.contains(
                "camera \"cam0\" width, height: 640x480 differs from the image size 768x576 in "
            ) && msg.contains("View_001.xml"),
            "{msg}"
        );
    }

    #[test]
    fn load_reports_unreadable_site() {
        let dir = site_dir();
        let path = dir.path().join("absent.toml");
        let msg = Site::load(&path).expect_err("absent").to_string();
        assert!(
            msg.starts_with(&path.display().to_string()) && msg.contains("cannot read the file"),
            "{msg}"
        );
    }
}
