//! From inputs on disk to calibration files on disk: Tsai's method on point files, Zhang's
//! method on checkerboard images, and the import of OpenCV or Tsai XML calibrations to the
//! native TOML. These are the steps behind `freespace calibrate points|checkerboard` and
//! `freespace import-calib`; each takes plain options and returns what it computed and wrote,
//! for the caller to print.
//!
//! May use the rest of [`crate::calibrate`] and [`crate::setup::camera_file`].

use std::path::{Path, PathBuf};

use freespace_core::camera::{Camera, CameraParams, Sensor, TsaiCamera, TsaiParams};

use super::checkerboard::{self, Pattern, View};
use super::opencv::{self, ImportOptions};
use super::tsai::{self, Method, Setup};
use super::{orientation, points, report, zhang, CalibrateError, Correspondence};
use crate::setup::camera_file::{self, TsaiXml};

/// Where the world <-> image points come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PointsInput {
    /// A Willson point file (`xw yw zw Xf Yf` per line).
    Willson(PathBuf),
    /// A world points file (`xw yw` or `xw yw zw` per line) and an image points file
    /// (`Xf Yf` per line), paired line by line.
    Split {
        /// The world points.
        world: PathBuf,
        /// The image points.
        image: PathBuf,
    },
}

impl PointsInput {
    /// The file that names the calibration in messages and gives the default output prefix:
    /// the point file, or the image points file.
    pub fn source(&self) -> &Path {
        match self {
            PointsInput::Willson(f) => f,
            PointsInput::Split { image, .. } => image,
        }
    }

    /// Reads the correspondences.
    pub fn read(&self) -> Result<Vec<Correspondence>, CalibrateError> {
        match self {
            PointsInput::Willson(f) => points::read_willson(f),
            PointsInput::Split { world, image } => points::read_split(world, image),
        }
    }
}

/// What [`calibrate_points`] does.
#[derive(Debug, Clone, PartialEq)]
pub struct PointsOptions {
    /// The points.
    pub input: PointsInput,
    /// Tsai's case (`None`: coplanar when every `zw` is 0, else non-coplanar).
    pub method: Option<Method>,
    /// The camera constants and the initial principal point.
    pub setup: Setup,
    /// The coplanar target is a grid of separate squares (see [`tsai::Options`]).
    pub square_target: bool,
    /// Image size for the Tsai XML file and the residual plot (`None`: from the points).
    pub image_size: Option<(u32, u32)>,
    /// Output prefix (`None`: the source file without its extension).
    pub out: Option<PathBuf>,
    /// Camera name recorded in the files (`None`: the output file name).
    pub name: Option<String>,
}

/// The files a calibration wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// The native calibration file.
    pub toml: PathBuf,
    /// The Tsai XML file (Tsai's method only).
    pub xml: Option<PathBuf>,
    /// The residual plot.
    pub residuals: PathBuf,
    /// How much the plot magnifies the error vectors.
    pub plot_scale: f64,
}

/// The outcome of [`calibrate_points`].
#[derive(Debug, Clone, PartialEq)]
pub struct PointsOutcome {
    /// The case of Tsai's method used.
    pub method: Method,
    /// The file that named the points.
    pub source: PathBuf,
    /// The calibration.
    pub calibration: tsai::Calibration,
    /// The points as the calibration models them ([`tsai::Calibration::modelled`]).
    pub points: Vec<Correspondence>,
    /// Willson's error measures on them.
    pub errors: report::Errors,
    /// The files written.
    pub written: Written,
}

/// Calibrates a camera by Tsai's method from world <-> image points and writes `PREFIX.toml`,
/// `PREFIX.xml` (Tsai XML) and `PREFIX.residuals.png`.
pub fn calibrate_points(opts: &PointsOptions) -> Result<PointsOutcome, CalibrateError> {
    let pts = opts.input.read()?;
    let source = opts.input.source().to_path_buf();
    let method = opts
        .method
        .unwrap_or(if pts.iter().all(|p| p.world[2] == 0.0) {
            Method::Coplanar
        } else {
            Method::NonCoplanar
        });
    let options = tsai::Options {
        square_target: opts.square_target,
    };
    let cal = tsai::calibrate_with(&pts, &opts.setup, method, &options).map_err(|e| {
        CalibrateError::Calibration {
            file: source.clone(),
            source: Box::new(e),
        }
    })?;
    let pts = cal.modelled(&pts);
    let cam = Camera::Tsai(tsai_camera(method, cal.params)?);
    let errors = report::errors(&cam, &pts);

    let prefix = opts
        .out
        .clone()
        .unwrap_or_else(|| source.with_extension(""));
    let name = opts.name.clone().unwrap_or_else(|| {
        prefix
            .file_name()
            .map_or_else(|| "camera".into(), |n| n.to_string_lossy().into_owned())
    });
    let size = opts.image_size.unwrap_or_else(|| bounds_size(&pts));
    let toml = with_suffix(&prefix, ".toml");
    let xml = with_suffix(&prefix, ".xml");
    camera_file::write_toml(&toml, &CameraParams::Tsai(cal.params), Some(&name))?;
    camera_file::write_tsai_xml(
        &xml,
        &TsaiXml {
            name,
            params: cal.params,
            width: size.0,
            height: size.1,
        },
    )?;
    let (residuals, plot_scale) = write_plot(&prefix, &cam, &pts, size)?;
    Ok(PointsOutcome {
        method,
        source,
        calibration: cal,
        points: pts,
        errors,
        written: Written {
            toml,
            xml: Some(xml),
            residuals,
            plot_scale,
        },
    })
}

/// What [`calibrate_checkerboard`] does.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckerboardOptions {
    /// Grayscale (or colour) images of the board.
    pub images: Vec<PathBuf>,
    /// The board.
    pub pattern: Pattern,
    /// Zhang's refinement: `fx = fy`, `k3` held at zero.
    pub zhang: zhang::Options,
    /// Also calibrate Tsai coplanar per view, with square pixels of this size (mm).
    pub tsai_pixel_mm: Option<f64>,
}

/// Tsai's coplanar method on one view of the board.
#[derive(Debug)]
pub struct TsaiView {
    /// The view's image name.
    pub name: String,
    /// The parameters and the RMS reprojection error (pixels), or why the view failed.
    pub result: Result<(TsaiParams, f64), CalibrateError>,
}

/// The outcome of [`calibrate_checkerboard`].
#[derive(Debug)]
pub struct CheckerboardCalibration {
    /// The views where the board was found, in image order.
    pub views: Vec<View>,
    /// Images given.
    pub images: usize,
    /// The image size of every view.
    pub image_size: (u32, u32),
    /// Zhang's calibration over the views.
    pub zhang: zhang::Calibration,
    /// With [`CheckerboardOptions::tsai_pixel_mm`]: Tsai coplanar per view.
    pub tsai: Vec<TsaiView>,
}

/// Detects the board in the images (`warn` gets a line per image skipped), calibrates the
/// pinhole + Brown-Conrady model by Zhang's method and, if asked, Tsai coplanar per view.
pub fn calibrate_checkerboard(
    opts: &CheckerboardOptions,
    warn: &mut dyn FnMut(String),
) -> Result<CheckerboardCalibration, CalibrateError> {
    let p = &opts.pattern;
    if p.cols < 2 || p.rows < 2 || !(p.square.is_finite() && p.square > 0.0) {
        return Err(CalibrateError::BadBoard);
    }
    let views = checkerboard::detect_all(&opts.images, p, warn)?;
    if views.len() < zhang::MIN_VIEWS {
        return Err(CalibrateError::TooFewViews {
            found: views.len(),
            total: opts.images.len(),
            cols: p.cols,
            rows: p.rows,
            needed: zhang::MIN_VIEWS,
        });
    }
    let size = views[0].image_size;
    if let Some(v) = views.iter().find(|v| v.image_size != size) {
        return Err(CalibrateError::ViewSize {
            name: v.name.clone(),
            size: v.image_size,
            first: size,
        });
    }
    let cal = zhang::calibrate(&views, size, &opts.zhang)?;
    let tsai = match opts.tsai_pixel_mm {
        Some(pixel) => tsai_per_view(&views, size, pixel)?,
        None => Vec::new(),
    };
    Ok(CheckerboardCalibration {
        images: opts.images.len(),
        image_size: size,
        views,
        zhang: cal,
        tsai,
    })
}

/// Tsai coplanar on each view, square pixels of `pixel` mm, principal point at the centre.
pub(crate) fn tsai_per_view(
    views: &[View],
    size: (u32, u32),
    pixel: f64,
) -> Result<Vec<TsaiView>, CalibrateError> {
    let setup = Setup {
        sensor: Sensor::square(f64::from(size.0), pixel),
        cx: f64::from(size.0) / 2.0,
        cy: f64::from(size.1) / 2.0,
        sx: 1.0,
    };
    let mut out = Vec::with_capacity(views.len());
    for v in views {
        let pts = v.correspondences();
        let result = match tsai::calibrate(&pts, &setup, Method::Coplanar) {
            Ok(c) => {
                let cam = tsai_camera(Method::Coplanar, c.params)?;
                Ok((c.params, report::rms(&cam, &pts)))
            }
            Err(e) => Err(e),
        };
        out.push(TsaiView {
            name: v.name.clone(),
            result,
        });
    }
    Ok(out)
}

/// Writes the camera of a checkerboard calibration posed as in view `view` (0-based, among
/// the views found) as `PREFIX.toml`, and the residual plot of that view.
pub fn write_checkerboard(
    cal: &CheckerboardCalibration,
    view: usize,
    prefix: &Path,
) -> Result<Written, CalibrateError> {
    let Some(params) = cal.zhang.camera_for_view(view) else {
        return Err(CalibrateError::NoSuchView {
            view,
            found: cal.views.len(),
        });
    };
    let params = CameraParams::Brown(params);
    let cam = Camera::new(params).map_err(|e| CalibrateError::Failed {
        method: "Zhang",
        reason: e.to_string(),
    })?;
    let toml = with_suffix(prefix, ".toml");
    let name = format!("{} (pose of {})", prefix.display(), cal.views[view].name);
    camera_file::write_toml(&toml, &params, Some(&name))?;
    let pts = cal.views[view].correspondences();
    let (residuals, plot_scale) = write_plot(prefix, &cam, &pts, cal.image_size)?;
    Ok(Written {
        toml,
        xml: None,
        residuals,
        plot_scale,
    })
}

/// The outcome of [`import_calibration`].
#[derive(Debug, Clone, PartialEq)]
pub struct Imported {
    /// The camera parameters written.
    pub params: CameraParams,
    /// The image size when the files state it.
    pub image_size: Option<(u32, u32)>,
}

/// Converts OpenCV `FileStorage` files (intrinsics and extrinsics may be separate files) or
/// one Tsai XML file (recognised by its `<Camera>` root) to the native TOML file `out`.
/// `name` is recorded in the file (`None`: the output file stem). The calibration is first
/// converted from `opts.world_axes`; then a calibration that puts the floor behind the camera
/// or out of its view is refused ([`CalibrateError::FloorNotInView`]) before anything is
/// written.
pub fn import_calibration(
    files: &[PathBuf],
    out: &Path,
    opts: &ImportOptions,
    name: Option<&str>,
) -> Result<Imported, CalibrateError> {
    let name = name.map_or_else(
        || {
            out.file_stem()
                .map_or_else(|| "camera".into(), |n| n.to_string_lossy().into_owned())
        },
        str::to_string,
    );
    let first = files.first().ok_or(CalibrateError::NoInput)?;
    let text = std::fs::read_to_string(first).map_err(|source| CalibrateError::Read {
        file: first.clone(),
        source,
    })?;
    let is_tsai_xml = text.contains("<Camera") && !text.contains("<opencv_storage");
    let (params, image_size) = if is_tsai_xml {
        if files.len() > 1 {
            return Err(CalibrateError::Format {
                file: first.clone(),
                message: "a Tsai XML file is a whole calibration; give it alone".into(),
            });
        }
        let xml = camera_file::read_tsai_xml(first)?;
        (
            CameraParams::Tsai(xml.params),
            Some((xml.width, xml.height)),
        )
    } else {
        let imp = opencv::import(files, opts)?;
        (CameraParams::Brown(imp.params), imp.image_size)
    };
    let params = opts.world_axes.apply(&params);
    let camera = Camera::new(params).map_err(|e| CalibrateError::Format {
        file: first.clone(),
        message: format!("after --world-axes {}: {e}", opts.world_axes),
    })?;
    // Without a stated size, the principal point is taken as the image centre.
    let (w, h) = image_size.unwrap_or_else(|| {
        let (cx, cy) = match params {
            CameraParams::Brown(b) => (b.cx, b.cy),
            CameraParams::Tsai(t) => (t.cx, t.cy),
        };
        ((2.0 * cx).max(2.0) as u32, (2.0 * cy).max(2.0) as u32)
    });
    if let Some(message) = orientation::floor_view(&camera, w, h).problem() {
        return Err(CalibrateError::FloorNotInView {
            file: first.clone(),
            camera: name,
            message,
        });
    }
    camera_file::write_toml(out, &params, Some(&name))?;
    Ok(Imported { params, image_size })
}

/// The camera of calibrated Tsai parameters (they were checked by the calibration).
fn tsai_camera(method: Method, params: TsaiParams) -> Result<TsaiCamera, CalibrateError> {
    TsaiCamera::new(params).map_err(|e| CalibrateError::Failed {
        method: method.name(),
        reason: e.to_string(),
    })
}

/// Writes `PREFIX.residuals.png` for `pts` seen by `cam`; returns its path and scale.
fn write_plot(
    prefix: &Path,
    cam: &Camera,
    pts: &[Correspondence],
    size: (u32, u32),
) -> Result<(PathBuf, f64), CalibrateError> {
    let path = with_suffix(prefix, ".residuals.png");
    let res = report::residuals(cam, pts);
    let scale = report::plot_scale(&res, size);
    report::write_residual_plot(&path, pts, &res, size, scale)?;
    Ok((path, scale))
}

fn with_suffix(prefix: &Path, suffix: &str) -> PathBuf {
    let mut s = prefix.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// An image size holding every image point with a margin.
fn bounds_size(pts: &[Correspondence]) -> (u32, u32) {
    let (mx, my) = pts.iter().fold((0f64, 0f64), |a, p| {
        (a.0.max(p.image[0]), a.1.max(p.image[1]))
    });
    (
        (mx + 20.0).ceil().max(16.0) as u32,
        (my + 20.0).ceil().max(16.0) as u32,
    )
}

#[cfg(test)]
mod tests;
