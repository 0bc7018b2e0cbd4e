//! Stages 1 and the linear part of stage 2 of Tsai's method (see the module documentation of
//! [`super`]): the radial alignment constraint, `Ty`, `sx`, `Tx`, `R`, then `f` and `Tz`
//! ignoring distortion, in Willson's steps for each case.

use freespace_core::camera::{rpy_from_rotation, TsaiParams};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::Setup;
use crate::calibrate::Correspondence;

/// Why the linear stages cannot determine the camera; the caller reports it as the reason of
/// a [`crate::calibrate::CalibrateError::Degenerate`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub(super) enum LinearError {
    /// A linear system is (nearly) rank deficient.
    #[error(
        "{what}: the linear system is singular (condition {condition:.1e}); the points do not \
         determine the camera"
    )]
    Singular {
        /// Which system.
        what: &'static str,
        /// Largest over smallest singular value.
        condition: f64,
    },
    /// The least-squares solver refused the system.
    #[error("{what}: least squares failed: {message}")]
    LeastSquares {
        /// Which system.
        what: &'static str,
        /// The solver's message.
        message: &'static str,
    },
    /// `Ty` does not follow from the radial alignment constraint.
    #[error("cannot determine Ty from the radial alignment constraint")]
    NoTy,
    /// The linear estimate of `f` is not positive (coplanar case).
    #[error("the linear estimate of f is not positive (f = {0:.4e})")]
    NegativeF(f64),
    /// The linear estimate of `f` is not positive (non-coplanar case: a mirrored frame).
    #[error(
        "the linear estimate of f is not positive (f = {0:.4e}): the world frame is \
         left-handed or the image mirrored"
    )]
    Mirrored(f64),
}

/// Linear least squares with column scaling; `Err` when the system is rank deficient.
fn solve_ls(
    a: DMatrix<f64>,
    b: DVector<f64>,
    what: &'static str,
) -> Result<DVector<f64>, LinearError> {
    let mut a = a;
    let scales: Vec<f64> = (0..a.ncols())
        .map(|j| {
            let n = a.column(j).norm();
            if n > 0.0 {
                1.0 / n
            } else {
                1.0
            }
        })
        .collect();
    for (j, s) in scales.iter().enumerate() {
        a.column_mut(j).scale_mut(*s);
    }
    let svd = a.svd(true, true);
    let max = svd.singular_values.max();
    let min = svd.singular_values.min();
    if max.is_nan() || max <= 0.0 || min < 1e-9 * max {
        return Err(LinearError::Singular {
            what,
            condition: max / min,
        });
    }
    let x = svd
        .solve(&b, 0.0)
        .map_err(|message| LinearError::LeastSquares { what, message })?;
    Ok(DVector::from_iterator(
        x.len(),
        x.iter().zip(&scales).map(|(v, s)| v * s),
    ))
}

/// The nearest rotation (Frobenius norm) to `m`, by SVD.
fn nearest_rotation(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return *m;
    };
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    u * d * vt
}

/// The point farthest from the principal point (Tsai's choice for the sign of `Ty`).
fn farthest(xd: &[f64], yd: &[f64]) -> usize {
    (0..xd.len())
        .max_by(|&a, &b| {
            (xd[a] * xd[a] + yd[a] * yd[a]).total_cmp(&(xd[b] * xd[b] + yd[b] * yd[b]))
        })
        .unwrap_or(0)
}

/// `f` and `Tz` ignoring distortion (Tsai's step (v), linear part): for every point
/// `[xc, -Xd] [f, Tz]ᵀ = w Xd` and `[yc, -Yd] [f, Tz]ᵀ = w Yd` with `xc = r1 xw + r2 yw + r3 zw +
/// Tx`, `yc` likewise and `w = r7 xw + r8 yw + r9 zw`.
fn f_and_tz(
    points: &[Correspondence],
    r: &Matrix3<f64>,
    tx: f64,
    ty: f64,
    xd: &[f64],
    yd: &[f64],
) -> Result<(f64, f64), LinearError> {
    let n = points.len();
    let mut a = DMatrix::zeros(2 * n, 2);
    let mut b = DVector::zeros(2 * n);
    for (i, p) in points.iter().enumerate() {
        let c = r * Vector3::from(p.world);
        let (xc, yc, w) = (c.x + tx, c.y + ty, c.z);
        a[(2 * i, 0)] = xc;
        a[(2 * i, 1)] = -xd[i];
        b[2 * i] = w * xd[i];
        a[(2 * i + 1, 0)] = yc;
        a[(2 * i + 1, 1)] = -yd[i];
        b[2 * i + 1] = w * yd[i];
    }
    let x = solve_ls(a, b, "f and Tz")?;
    Ok((x[0], x[1]))
}

fn assemble(setup: &Setup, r: &Matrix3<f64>, t: [f64; 3], f: f64, sx: f64) -> TsaiParams {
    let (rx, ry, rz) = rpy_from_rotation(r);
    TsaiParams {
        sensor: setup.sensor,
        f,
        kappa1: 0.0,
        cx: setup.cx,
        cy: setup.cy,
        sx,
        tx: t[0],
        ty: t[1],
        tz: t[2],
        rx,
        ry,
        rz,
    }
}

/// Stage 1 and the linear part of stage 2, coplanar case (Willson's `cc_compute_U`,
/// `cc_compute_Tx_and_Ty`, `cc_compute_R`, `cc_compute_approximate_f_and_Tz`).
pub(super) fn linear_coplanar(
    points: &[Correspondence],
    setup: &Setup,
) -> Result<TsaiParams, LinearError> {
    let s = &setup.sensor;
    let xd: Vec<f64> = points
        .iter()
        .map(|p| s.dpx * (p.image[0] - setup.cx) / setup.sx)
        .collect();
    let yd: Vec<f64> = points
        .iter()
        .map(|p| s.dpy * (p.image[1] - setup.cy))
        .collect();
    let n = points.len();
    let mut a = DMatrix::zeros(n, 5);
    let mut b = DVector::zeros(n);
    for (i, p) in points.iter().enumerate() {
        let [xw, yw, _] = p.world;
        a[(i, 0)] = yd[i] * xw;
        a[(i, 1)] = yd[i] * yw;
        a[(i, 2)] = yd[i];
        a[(i, 3)] = -xd[i] * xw;
        a[(i, 4)] = -xd[i] * yw;
        b[i] = xd[i];
    }
    let u = solve_ls(a, b, "radial alignment constraint")?;
    let (u1, u2, u3, u4, u5) = (u[0], u[1], u[2], u[3], u[4]);
    // |Ty| from the 2x2 matrix [[u1 u2] [u4 u5]] (Tsai, eq. (15) of the coplanar case).
    let sr = u1 * u1 + u2 * u2 + u4 * u4 + u5 * u5;
    let det = u1 * u5 - u4 * u2;
    let ty2 = if det.abs() > 1e-12 * sr {
        (sr - (sr * sr - 4.0 * det * det).max(0.0).sqrt()) / (2.0 * det * det)
    } else {
        // A row or column is zero: Ty² = 1 / (sum of squares of the other two elements).
        let pairs = [
            u1 * u1 + u2 * u2,
            u4 * u4 + u5 * u5,
            u1 * u1 + u4 * u4,
            u2 * u2 + u5 * u5,
        ];
        1.0 / pairs.iter().copied().fold(0.0, f64::max)
    };
    if !(ty2.is_finite() && ty2 > 0.0) {
        return Err(LinearError::NoTy);
    }
    let k = farthest(&xd, &yd);
    let [xw, yw, _] = points[k].world;
    let mut ty = ty2.sqrt();
    let x = (u1 * xw + u2 * yw + u3) * ty;
    let y = (u4 * xw + u5 * yw + 1.0) * ty;
    if x.signum() != xd[k].signum() || y.signum() != yd[k].signum() {
        ty = -ty;
    }
    let (r1, r2, r4, r5, tx) = (u1 * ty, u2 * ty, u4 * ty, u5 * ty, u3 * ty);
    let r3 = (1.0 - r1 * r1 - r2 * r2).max(0.0).sqrt();
    let r6 = -(r1 * r4 + r2 * r5).signum() * (1.0 - r4 * r4 - r5 * r5).max(0.0).sqrt();
    let row1 = Vector3::new(r1, r2, r3);
    let row2 = Vector3::new(r4, r5, r6);
    let row3 = row1.cross(&row2);
    let mut r = nearest_rotation(&Matrix3::from_rows(&[
        row1.transpose(),
        row2.transpose(),
        row3.transpose(),
    ]));
    let (mut f, mut tz) = f_and_tz(points, &r, tx, ty, &xd, &yd)?;
    if f < 0.0 {
        // The other sign of r3 and r6: R -> D R D with D = diag(1, 1, -1).
        let d = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        r = d * r * d;
        (f, tz) = f_and_tz(points, &r, tx, ty, &xd, &yd)?;
    }
    if !(f > 0.0 && tz.is_finite()) {
        return Err(LinearError::NegativeF(f));
    }
    Ok(assemble(setup, &r, [tx, ty, tz], f, setup.sx))
}

/// Stage 1 and the linear part of stage 2, non-coplanar case (Willson's `ncc_compute_U`,
/// `ncc_compute_Tx_and_Ty`, `ncc_compute_sx`, `ncc_compute_R`,
/// `ncc_compute_approximate_f_and_Tz`).
pub(super) fn linear_noncoplanar(
    points: &[Correspondence],
    setup: &Setup,
) -> Result<TsaiParams, LinearError> {
    let s = &setup.sensor;
    // Xd' = sx Xd: sx is still unknown.
    let xs: Vec<f64> = points
        .iter()
        .map(|p| s.dpx * (p.image[0] - setup.cx))
        .collect();
    let yd: Vec<f64> = points
        .iter()
        .map(|p| s.dpy * (p.image[1] - setup.cy))
        .collect();
    let n = points.len();
    let mut a = DMatrix::zeros(n, 7);
    let mut b = DVector::zeros(n);
    for (i, p) in points.iter().enumerate() {
        let [xw, yw, zw] = p.world;
        a[(i, 0)] = yd[i] * xw;
        a[(i, 1)] = yd[i] * yw;
        a[(i, 2)] = yd[i] * zw;
        a[(i, 3)] = yd[i];
        a[(i, 4)] = -xs[i] * xw;
        a[(i, 5)] = -xs[i] * yw;
        a[(i, 6)] = -xs[i] * zw;
        b[i] = xs[i];
    }
    let u = solve_ls(a, b, "radial alignment constraint")?;
    let norm2 = (u[4] * u[4] + u[5] * u[5] + u[6] * u[6]).sqrt();
    if norm2.is_nan() || norm2 <= 0.0 {
        return Err(LinearError::NoTy);
    }
    let k = farthest(&xs, &yd);
    let [xw, yw, zw] = points[k].world;
    let mut ty = 1.0 / norm2;
    let x = (u[0] * xw + u[1] * yw + u[2] * zw + u[3]) * ty;
    let y = (u[4] * xw + u[5] * yw + u[6] * zw + 1.0) * ty;
    if x.signum() != xs[k].signum() || y.signum() != yd[k].signum() {
        ty = -ty;
    }
    let sx = ty.abs() * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    let row1 = Vector3::new(u[0], u[1], u[2]) * (ty / sx);
    let tx = u[3] * ty / sx;
    let row2 = Vector3::new(u[4], u[5], u[6]) * ty;
    let row3 = row1.cross(&row2);
    let r = nearest_rotation(&Matrix3::from_rows(&[
        row1.transpose(),
        row2.transpose(),
        row3.transpose(),
    ]));
    let xd: Vec<f64> = xs.iter().map(|v| v / sx).collect();
    let (f, tz) = f_and_tz(points, &r, tx, ty, &xd, &yd)?;
    if !(f > 0.0 && tz.is_finite()) {
        return Err(LinearError::Mirrored(f));
    }
    let mut setup = *setup;
    setup.sx = sx;
    Ok(assemble(&setup, &r, [tx, ty, tz], f, sx))
}
