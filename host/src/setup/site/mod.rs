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
//!   * `calibration`: the camera's calibration file (see [`crate::setup::camera_file`]), relative
//!     to the directory of the site file unless absolute. A Tsai XML file states the image size; it
//!     must equal `width` x `height`.
//!   * `width`, `height`: the image size in pixels, `> 0`; all cameras together have at most
//!     [`crate::setup::limits::MAX_PIXELS`] pixels.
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
//! `Display` is one line naming the site file and the field; the cause it wraps (an I/O error,
//! a calibration file's error) is its `source`, printed after it by whoever reports the chain.
//!
//! Here live the types and [`Site::load`]; the TOML form and its conversion ([`Site::parse`])
//! are in `parse`, the range and consistency checks in `validate`, and [`FloorMask`] with the
//! mask images in `floor_mask`. May use [`crate::setup::camera_file`] and the `image` crate.

use std::path::{Path, PathBuf};

use freespace_core::camera::{Camera, CameraParams};
use freespace_core::map::Grid;

use crate::setup::camera_file::CalibError;

mod floor_mask;
mod name;
mod parse;
mod validate;
mod zone;

pub use floor_mask::{FloorMask, MaskImageError};
pub use name::{check_level, NameError, MAX_NAME_LEN};
pub use zone::{Zone, DEFAULT_MIN_AREA_M2, DEFAULT_OFF_DELAY_S};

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
    /// The zones on the floor whose occupancy the fuser publishes (the `[[zone]]` tables),
    /// in file order; none when the file has none.
    pub zones: Vec<Zone>,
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

/// Why a site file could not be loaded. `Display` is one line starting with the site file's
/// path; a wrapped cause is the error's `source`.
#[derive(Debug, thiserror::Error)]
pub enum SiteError {
    /// The site file could not be read.
    #[error("{}: cannot read the file", .file.display())]
    Read {
        /// The site file.
        file: PathBuf,
        /// The underlying I/O error.
        #[source]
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
    #[error("{}: camera \"{camera}\" calibration", .file.display())]
    Calibration {
        /// The site file.
        file: PathBuf,
        /// The camera's name.
        camera: String,
        /// The calibration file's error (it names that file).
        #[source]
        source: Box<CalibError>,
    },
    /// A camera's mask image could not be read or decoded.
    #[error("{}: camera \"{camera}\" mask_image: {}", .file.display(), .image.display())]
    MaskImage {
        /// The site file.
        file: PathBuf,
        /// The camera's name.
        camera: String,
        /// The mask image file.
        image: PathBuf,
        /// Why it could not be read or decoded.
        #[source]
        source: Box<MaskImageError>,
    },
    /// The cameras have more pixels than a LUT can number (checked before anything of a
    /// camera is loaded).
    #[error("{}: cameras too large", .file.display())]
    Limit {
        /// The site file.
        file: PathBuf,
        /// The limit exceeded.
        #[source]
        source: crate::setup::limits::LimitError,
    },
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
}

#[cfg(test)]
mod tests;
