//! Camera calibration: Tsai's method from world <-> image correspondences (coplanar and
//! non-coplanar, as in Willson's reference implementation), reports in the manner of Willson's
//! tools, import of OpenCV calibrations, and checkerboard detection with Zhang's multi-view
//! method for the pinhole + Brown-Conrady model.
//!
//! * [`points`]: Willson's point files (`xw yw zw Xf Yf` per line) and split world / image
//!   files.
//! * [`tsai`]: Tsai's two-stage method, then a Levenberg-Marquardt refinement ([`lm`]) of every
//!   parameter.
//! * [`report`]: error statistics (distorted and undistorted image plane, object space), the
//!   parameter listing and the residual plot.
//! * [`opencv`]: OpenCV `FileStorage` XML / YAML files to a [`BrownParams`] camera.
//! * [`orientation`]: whether a calibration puts the floor in front of its camera, and
//!   calibrations made in a left-handed or z-down world converted to the project's frame.
//! * [`checkerboard`]: inner corners of a printed checkerboard, sub-pixel refined.
//! * [`zhang`]: Zhang's method (homographies, closed-form intrinsics, then refinement of all
//!   views with Brown-Conrady distortion).
//! * [`check`]: every accuracy and speed figure of the calibration methods on the reference
//!   sets, with their targets, for `freespace calibrate check`.
//! * [`workflow`]: from point files or board images to written calibration files, and the
//!   import of other formats: the steps behind `freespace calibrate` and
//!   `freespace import-calib`, as values for the command line to print.
//!
//! Every failure is a [`CalibrateError`] whose `Display` is one line naming the file (and line)
//! or the condition at fault; a wrapped cause (an I/O error, a decoder's error) is its `source`.
//!
//! May use [`crate::setup::camera_file`] (the calibration files it writes) and
//! [`crate::reference_data`]; nothing here writes to the terminal.
//!
//! [`BrownParams`]: freespace_core::camera::BrownParams

pub mod check;
pub mod checkerboard;
pub mod lm;
pub mod opencv;
pub mod orientation;
pub mod points;
pub mod report;
pub mod synthetic;
pub mod tsai;
pub mod workflow;
pub mod zhang;

use std::path::PathBuf;

/// Why a calibration could not be made or a file not read.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// A file could not be read.
    #[error("{}: cannot read the file", .file.display())]
    Read {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A file could not be written.
    #[error("{}: cannot write the file", .file.display())]
    Write {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A picture could not be encoded or written.
    #[error("{}: cannot write the file", .file.display())]
    WriteImage {
        /// The picture file.
        file: PathBuf,
        /// The encoder's error.
        #[source]
        source: image::ImageError,
    },
    /// A line or field of an input file is malformed (unparsable, NaN, wrong count).
    #[error("{}:{line}: {message}", .file.display())]
    Parse {
        /// The file.
        file: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A file is malformed in a way that has no single line (missing key, bad structure).
    #[error("{}: {message}", .file.display())]
    Format {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An imported calibration does not see the floor: the message says why and what to try.
    #[error("{}: camera {camera}: {message}", .file.display())]
    FloorNotInView {
        /// The (first) calibration file.
        file: PathBuf,
        /// The camera's name.
        camera: String,
        /// What is wrong and what to try.
        message: String,
    },
    /// Fewer points than the method needs.
    #[error("{method}: needs at least {needed} points, found {found}")]
    TooFewPoints {
        /// The method.
        method: &'static str,
        /// Points needed.
        needed: usize,
        /// Points given.
        found: usize,
    },
    /// The data cannot determine the camera (collinear points, coplanar points given to the
    /// non-coplanar method, a target parallel to the image plane, ...).
    #[error("{method}: {reason}")]
    Degenerate {
        /// The method.
        method: &'static str,
        /// Why, and what to do.
        reason: String,
    },
    /// The calibration produced an unusable camera.
    #[error("{method}: the calibrated parameters do not make a camera: {reason}")]
    Failed {
        /// The method.
        method: &'static str,
        /// Why.
        reason: String,
    },
    /// An image could not be decoded.
    #[error("{}: cannot decode the image", .file.display())]
    Image {
        /// The image file.
        file: PathBuf,
        /// The decoder's error.
        #[source]
        source: image::ImageError,
    },
    /// Not enough checkerboard views were found.
    #[error("checkerboard: {found} of {total} images show the {cols}x{rows} board, at least {needed} are needed")]
    TooFewViews {
        /// Views where the board was found.
        found: usize,
        /// Images given.
        total: usize,
        /// Inner corners per row.
        cols: usize,
        /// Inner corners per column.
        rows: usize,
        /// Views needed.
        needed: usize,
    },
    /// The calibration of the points of a file failed (the cause says why).
    #[error("{}: calibration failed", .file.display())]
    Calibration {
        /// The points file.
        file: PathBuf,
        /// Why.
        #[source]
        source: Box<CalibrateError>,
    },
    /// The checkerboard's description cannot be a board.
    #[error("the board needs at least 2x2 inner corners and a positive square size")]
    BadBoard,
    /// The board images are not all of one size.
    #[error("{name}: {}x{} pixels, but the first view is {}x{}", .size.0, .size.1, .first.0, .first.1)]
    ViewSize {
        /// The image that differs.
        name: String,
        /// Its size, pixels.
        size: (u32, u32),
        /// The first view's size, pixels.
        first: (u32, u32),
    },
    /// A view was asked for that is not among those found.
    #[error("view {view}: only {found} views were found")]
    NoSuchView {
        /// The view asked for (0-based).
        view: usize,
        /// Views found.
        found: usize,
    },
    /// No input file was given.
    #[error("no calibration file given")]
    NoInput,
    /// A calibration file of the project could not be read or written.
    #[error(transparent)]
    Calib(#[from] crate::setup::camera_file::CalibError),
}

/// One world <-> image correspondence: a world point (mm) and where it is seen (pixels,
/// Willson's frame-buffer coordinates `Xf, Yf`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// World coordinates `xw, yw, zw`, mm.
    pub world: [f64; 3],
    /// Image coordinates `Xf, Yf`, pixels.
    pub image: [f64; 2],
}
