//! Calibration reports in the manner of Willson's tools: the parameters, and the errors on the
//! distorted image plane, the undistorted image plane and in object space; and a residual plot.
//!
//! * **Distorted image plane error** (pixels): distance between the observed image point and
//!   the projection of its world point through the full model.
//! * **Undistorted image plane error** (pixels): distance, on the undistorted sensor plane,
//!   between the observed point corrected for lens distortion and the pinhole projection of
//!   the world point, expressed in pixels (Tsai: `sx / dpx`, `1 / dpy`; Brown: `fx`, `fy`).
//! * **Object space error** (mm): distance between the world point and the ray back-projected
//!   from its observed image point.
//!
//! Each is summarised by mean, standard deviation, maximum and RMS.

use std::fmt::Write as _;
use std::path::Path;

use freespace_core::camera::{Camera, CameraModel, CameraParams, TsaiParams};
use image::{Rgb, RgbImage};
use nalgebra::{Point2, Point3, Vector3};

use super::{CalibrateError, Correspondence};

/// Mean, standard deviation, maximum and RMS of a list of non-negative errors.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ErrorStats {
    /// Number of values.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Standard deviation (population).
    pub std: f64,
    /// Largest value.
    pub max: f64,
    /// Root mean square.
    pub rms: f64,
}

impl ErrorStats {
    /// The statistics of `values` (all zero for an empty list).
    pub fn of(values: &[f64]) -> ErrorStats {
        if values.is_empty() {
            return ErrorStats::default();
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let ms = values.iter().map(|v| v * v).sum::<f64>() / n;
        ErrorStats {
            n: values.len(),
            mean,
            std: (ms - mean * mean).max(0.0).sqrt(),
            max: values.iter().copied().fold(0.0, f64::max),
            rms: ms.sqrt(),
        }
    }

    fn line(&self, unit: &str) -> String {
        format!(
            "mean {:.4} {unit}, std {:.4} {unit}, max {:.4} {unit}, rms {:.4} {unit}",
            self.mean, self.std, self.max, self.rms
        )
    }
}

/// The three error measures of a calibration on its data.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Errors {
    /// Distorted image plane error, pixels.
    pub distorted: ErrorStats,
    /// Undistorted image plane error, pixels.
    pub undistorted: ErrorStats,
    /// Object space error, mm.
    pub object: ErrorStats,
    /// Points that could not be evaluated (behind the camera or outside the lens domain).
    pub failed: usize,
}

/// Per point: predicted minus observed image position (pixels), `None` where the world point
/// does not project.
pub fn residuals(camera: &impl CameraModel, points: &[Correspondence]) -> Vec<Option<[f64; 2]>> {
    points
        .iter()
        .map(|p| {
            camera
                .project(Point3::from(p.world))
                .map(|q| [q.x - p.image[0], q.y - p.image[1]])
        })
        .collect()
}

/// The RMS of the distorted image-plane error (pixels) of `camera` on `points`; points that do
/// not project count as infinite.
pub fn rms(camera: &impl CameraModel, points: &[Correspondence]) -> f64 {
    let r = residuals(camera, points);
    if r.iter().any(Option::is_none) {
        return f64::INFINITY;
    }
    let ss: f64 = r.iter().flatten().map(|[a, b]| a * a + b * b).sum();
    (ss / points.len().max(1) as f64).sqrt()
}

/// Undistorted sensor-plane error in pixels of one point.
fn undistorted_error(camera: &Camera, p: &Correspondence) -> Option<f64> {
    let c = camera.world_to_camera(Point3::from(p.world));
    if c.z <= 0.0 {
        return None;
    }
    match camera.params() {
        CameraParams::Tsai(t) => {
            let xd = t.sensor.dpx * (p.image[0] - t.cx) / t.sx;
            let yd = t.sensor.dpy * (p.image[1] - t.cy);
            let g = 1.0 + t.kappa1 * (xd * xd + yd * yd);
            let (ex, ey) = (xd * g - t.f * c.x / c.z, yd * g - t.f * c.y / c.z);
            Some((ex * t.sx / t.sensor.dpx).hypot(ey / t.sensor.dpy))
        }
        CameraParams::Brown(b) => {
            let Camera::Brown(bc) = camera else {
                return None;
            };
            let (x, y) = bc.undistort((p.image[0] - b.cx) / b.fx, (p.image[1] - b.cy) / b.fy)?;
            Some(((x - c.x / c.z) * b.fx).hypot((y - c.y / c.z) * b.fy))
        }
    }
}

/// Distance (world units) from the world point to the ray of its observed image point.
fn object_error(camera: &Camera, p: &Correspondence) -> Option<f64> {
    let ray = camera.back_project(Point2::new(p.image[0], p.image[1]))?;
    let d = ray.direction.normalize();
    let v: Vector3<f64> = Point3::from(p.world) - ray.origin;
    Some((v - d * v.dot(&d)).norm())
}

/// The three error measures (module documentation) of `camera` on `points`.
pub fn errors(camera: &Camera, points: &[Correspondence]) -> Errors {
    let mut dist = Vec::new();
    let mut und = Vec::new();
    let mut obj = Vec::new();
    let mut failed = 0;
    for p in points {
        let d = camera
            .project(Point3::from(p.world))
            .map(|q| (q.x - p.image[0]).hypot(q.y - p.image[1]));
        match (d, undistorted_error(camera, p), object_error(camera, p)) {
            (Some(d), Some(u), Some(o)) => {
                dist.push(d);
                und.push(u);
                obj.push(o);
            }
            _ => failed += 1,
        }
    }
    Errors {
        distorted: ErrorStats::of(&dist),
        undistorted: ErrorStats::of(&und),
        object: ErrorStats::of(&obj),
        failed,
    }
}

/// The errors as Willson's tools list them, one measure a line.
pub fn errors_text(e: &Errors) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "  distorted image plane error:   {}",
        e.distorted.line("px")
    );
    let _ = writeln!(
        s,
        "  undistorted image plane error: {}",
        e.undistorted.line("px")
    );
    let _ = writeln!(
        s,
        "  object space error:            {}",
        e.object.line("mm")
    );
    if e.failed > 0 {
        let _ = writeln!(s, "  {} points could not be evaluated", e.failed);
    }
    s
}

/// The parameters of a Tsai camera, one a line, with units (angles also in degrees).
pub fn tsai_text(p: &TsaiParams) -> String {
    let s = &p.sensor;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "  Ncx = {}, Nfx = {}, dx = {} mm, dy = {} mm, dpx = {} mm, dpy = {} mm",
        s.ncx, s.nfx, s.dx, s.dy, s.dpx, s.dpy
    );
    let _ = writeln!(
        out,
        "  f = {:.6} mm ({:.3} px), kappa1 = {:.6e} 1/mm^2, Cx = {:.4} px, Cy = {:.4} px, sx = {:.6}",
        p.f,
        p.f / s.dpy,
        p.kappa1,
        p.cx,
        p.cy,
        p.sx
    );
    let _ = writeln!(
        out,
        "  Tx = {:.4} mm, Ty = {:.4} mm, Tz = {:.4} mm",
        p.tx, p.ty, p.tz
    );
    let _ = writeln!(
        out,
        "  Rx = {:.6} deg, Ry = {:.6} deg, Rz = {:.6} deg  ({:.8}, {:.8}, {:.8} rad)",
        p.rx.to_degrees(),
        p.ry.to_degrees(),
        p.rz.to_degrees(),
        p.rx,
        p.ry,
        p.rz
    );
    out
}

/// The parameters of either model, one a line, with units.
pub fn params_text(params: &CameraParams) -> String {
    match params {
        CameraParams::Tsai(p) => tsai_text(p),
        CameraParams::Brown(b) => {
            let mut out = String::new();
            let _ = writeln!(
                out,
                "  fx = {:.4} px, fy = {:.4} px, cx = {:.4} px, cy = {:.4} px",
                b.fx, b.fy, b.cx, b.cy
            );
            let _ = writeln!(
                out,
                "  k1 = {:.6}, k2 = {:.6}, p1 = {:.6}, p2 = {:.6}, k3 = {:.6}",
                b.k1, b.k2, b.p1, b.p2, b.k3
            );
            let _ = writeln!(
                out,
                "  rvec = [{:.6}, {:.6}, {:.6}] rad, tvec = [{:.4}, {:.4}, {:.4}] mm",
                b.rvec[0], b.rvec[1], b.rvec[2], b.tvec[0], b.tvec[1], b.tvec[2]
            );
            out
        }
    }
}

/// Draws the residual plot: every observed point as a dot and its error vector (predicted
/// minus observed) magnified `scale` times, coloured from green (small) to red (the largest),
/// over an image of `size`; a scale bar of one pixel of error (magnified) sits bottom left.
/// Returns the picture.
pub fn residual_plot(
    points: &[Correspondence],
    residuals: &[Option<[f64; 2]>],
    size: (u32, u32),
    scale: f64,
) -> RgbImage {
    let (w, h) = (size.0.max(16), size.1.max(16));
    let mut img = RgbImage::from_pixel(w, h, Rgb([250, 250, 250]));
    let max = residuals
        .iter()
        .flatten()
        .map(|[a, b]| a.hypot(*b))
        .fold(1e-12, f64::max);
    for (p, r) in points.iter().zip(residuals) {
        let [x, y] = p.image;
        match r {
            Some([dx, dy]) => {
                let t = (dx.hypot(*dy) / max).clamp(0.0, 1.0);
                let colour = Rgb([(40.0 + 215.0 * t) as u8, (170.0 * (1.0 - t)) as u8, 40]);
                line(&mut img, x, y, x + scale * dx, y + scale * dy, colour);
                dot(&mut img, x, y, Rgb([0, 0, 0]));
            }
            None => dot(&mut img, x, y, Rgb([0, 0, 255])),
        }
    }
    // Scale bar: one pixel of error, magnified, with end ticks.
    let (x0, y0) = (10.0, f64::from(h) - 12.0);
    let bar = Rgb([0, 0, 0]);
    line(&mut img, x0, y0, x0 + scale, y0, bar);
    line(&mut img, x0, y0 - 4.0, x0, y0 + 4.0, bar);
    line(&mut img, x0 + scale, y0 - 4.0, x0 + scale, y0 + 4.0, bar);
    img
}

/// Writes the residual plot (see [`residual_plot`]) as PNG.
pub fn write_residual_plot(
    path: &Path,
    points: &[Correspondence],
    residuals: &[Option<[f64; 2]>],
    size: (u32, u32),
    scale: f64,
) -> Result<(), CalibrateError> {
    residual_plot(points, residuals, size, scale)
        .save(path)
        .map_err(|source| CalibrateError::WriteImage {
            file: path.to_path_buf(),
            source,
        })
}

/// A scale for the residual plot: the largest error drawn about a twentieth of the image width.
pub fn plot_scale(residuals: &[Option<[f64; 2]>], size: (u32, u32)) -> f64 {
    let max = residuals
        .iter()
        .flatten()
        .map(|[a, b]| a.hypot(*b))
        .fold(0.0, f64::max);
    let want = f64::from(size.0) / 20.0;
    if max > 0.0 {
        // A round number: 1, 2 or 5 times a power of ten.
        let raw = want / max;
        let p = 10f64.powf(raw.log10().floor());
        [5.0, 2.0, 1.0]
            .iter()
            .map(|m| m * p)
            .find(|v| *v <= raw)
            .unwrap_or(p)
    } else {
        1.0
    }
}

fn put(img: &mut RgbImage, x: f64, y: f64, c: Rgb<u8>) {
    let (xi, yi) = (x.round(), y.round());
    if xi >= 0.0 && yi >= 0.0 && xi < f64::from(img.width()) && yi < f64::from(img.height()) {
        img.put_pixel(xi as u32, yi as u32, c);
    }
}

fn dot(img: &mut RgbImage, x: f64, y: f64, c: Rgb<u8>) {
    for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
        put(img, x + dx, y + dy, c);
    }
}

fn line(img: &mut RgbImage, x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb<u8>) {
    let n = (x1 - x0).abs().max((y1 - y0).abs()).ceil().clamp(1.0, 1e5) as usize;
    for k in 0..=n {
        let t = k as f64 / n as f64;
        put(img, x0 + t * (x1 - x0), y0 + t * (y1 - y0), c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::synthetic;
    use freespace_core::camera::TsaiCamera;

    #[test]
    fn stats_and_zero_errors_on_exact_data() {
        let s = ErrorStats::of(&[3.0, 4.0]);
        assert_eq!((s.n, s.mean, s.max), (2, 3.5, 4.0));
        assert!((s.rms - 12.5f64.sqrt()).abs() < 1e-12 && (s.std - 0.5).abs() < 1e-12);
        let truth = synthetic::willson_cc_truth();
        let pts = synthetic::project_grid(
            &truth,
            &synthetic::plane_grid(10, 10, 20.0, 10.0, 0.0),
            0.0,
            1,
        );
        let cam = Camera::Tsai(TsaiCamera::new(truth).unwrap());
        let e = errors(&cam, &pts);
        assert!(
            e.distorted.max < 1e-9 && e.undistorted.max < 1e-9 && e.object.max < 1e-6,
            "{e:?}"
        );
        let r = residuals(&cam, &pts);
        let img = residual_plot(&pts, &r, (576, 384), plot_scale(&r, (576, 384)));
        assert_eq!(img.dimensions(), (576, 384));
    }
}
