//! The inputs Tsai's method refuses before it starts: camera constants that are not positive
//! numbers, and point sets that cannot determine the camera (collinear points, points off
//! `zw = 0` for the coplanar method, points in one plane for the non-coplanar one, image points
//! on a line).

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::{Method, Setup};
use crate::calibrate::{CalibrateError, Correspondence};

pub(super) fn check_setup(setup: &Setup, name: &'static str) -> Result<(), CalibrateError> {
    let s = &setup.sensor;
    for (key, v) in [
        ("ncx", s.ncx),
        ("nfx", s.nfx),
        ("dx", s.dx),
        ("dy", s.dy),
        ("dpx", s.dpx),
        ("dpy", s.dpy),
        ("sx", setup.sx),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(CalibrateError::Degenerate {
                method: name,
                reason: format!("camera constant {key} must be a positive number, found {v}"),
            });
        }
    }
    for (key, v) in [("cx", setup.cx), ("cy", setup.cy)] {
        if !v.is_finite() {
            return Err(CalibrateError::Degenerate {
                method: name,
                reason: format!("initial {key} must be a finite number, found {v}"),
            });
        }
    }
    Ok(())
}

/// Refuses point sets the method cannot use: collinear points; for the coplanar method points
/// off `zw = 0`; for the non-coplanar method points in one plane.
pub(super) fn check_geometry(
    points: &[Correspondence],
    method: Method,
) -> Result<(), CalibrateError> {
    let name = method.name();
    let degenerate = |reason: String| CalibrateError::Degenerate {
        method: name,
        reason,
    };
    let n = points.len() as f64;
    let mean = points
        .iter()
        .fold(Vector3::zeros(), |a, p| a + Vector3::from(p.world))
        / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = Vector3::from(p.world) - mean;
        cov += d * d.transpose();
    }
    cov /= n;
    let mut ev: Vec<f64> = SymmetricEigen::new(cov)
        .eigenvalues
        .iter()
        .copied()
        .collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    let spread = ev[0].max(0.0).sqrt();
    if spread == 0.0 {
        return Err(degenerate("all world points are the same point".into()));
    }
    if ev[1].max(0.0).sqrt() < 1e-4 * spread {
        return Err(degenerate(
            "all world points are (nearly) collinear: the camera is not determined".into(),
        ));
    }
    let flat = ev[2].max(0.0).sqrt() < 1e-3 * spread;
    match method {
        Method::Coplanar => {
            if !flat {
                return Err(degenerate(
                    "the world points are not coplanar: use the non-coplanar method".into(),
                ));
            }
            let tol = 1e-9 * (spread + mean.norm());
            if let Some((i, p)) = points
                .iter()
                .enumerate()
                .find(|(_, p)| p.world[2].abs() > tol)
            {
                return Err(degenerate(format!(
                    "the coplanar method needs every point on zw = 0; point {} has zw = {}",
                    i + 1,
                    p.world[2]
                )));
            }
        }
        Method::NonCoplanar => {
            if flat {
                return Err(degenerate(
                    "all world points lie in one plane: use the coplanar method".into(),
                ));
            }
        }
    }
    // The image points must not be collinear either (e.g. a plane seen edge-on).
    if !image_points_spread(points) {
        return Err(degenerate(
            "the image points are (nearly) collinear: the target is seen edge-on".into(),
        ));
    }
    Ok(())
}

/// Whether the image points span two dimensions (not all on one line).
fn image_points_spread(points: &[Correspondence]) -> bool {
    let n = points.len() as f64;
    let mi = points.iter().fold([0.0, 0.0], |a, p| {
        [a[0] + p.image[0] / n, a[1] + p.image[1] / n]
    });
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p.image[0] - mi[0], p.image[1] - mi[1]);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let tr = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let collinear = tr <= 0.0 || det <= 1e-8 * tr * tr;
    !collinear
}
