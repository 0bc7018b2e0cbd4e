//! Tsai's calibration method (Tsai 1987), both cases as in Willson's reference implementation
//! (Tsai-method v3.0b3): **coplanar** (all points on `zw = 0`, the floor case) and
//! **non-coplanar** (points on several planes).
//!
//! Stage 1 (linear, Tsai's steps (i)-(iv) of section III-D):
//! 1. distorted sensor coordinates `Xd = dpx (Xf - Cx) / sx`, `Yd = dpy (Yf - Cy)` from the
//!    given initial principal point;
//! 2. the radial alignment constraint `Xd (r4 xw + r5 yw [+ r6 zw] + Ty) = Yd (sx) (r1 xw + r2 yw
//!    [+ r3 zw] + Tx)` solved by linear least squares for 5 (coplanar) or 7 (non-coplanar)
//!    unknowns;
//! 3. `|Ty|` from them (coplanar: from the 2x2 sub-matrix; non-coplanar: the norm of the second
//!    row), its sign from the point farthest from the image centre, `sx` (non-coplanar), `Tx`
//!    and the rotation `R` (completed by orthogonality, then made exactly orthonormal).
//!
//! Stage 2 (Tsai's step (v)): `f` and `Tz` by linear least squares ignoring distortion; a
//! negative `f` (coplanar) flips the signs of `r3 r6 r7 r8` as in Tsai; then `f`, `Tz` and
//! `kappa1` by Levenberg-Marquardt with the rest held.
//!
//! Stage 3 (Willson's full optimisation): Levenberg-Marquardt over every parameter, `Rx Ry Rz
//! Tx Ty Tz f kappa1 Cx Cy` and, non-coplanar, `sx`. Unlike Willson, whose error is measured on
//! the undistorted sensor plane, the refinement minimises the distorted image-plane residual
//! in pixels (the forward model), which is the maximum-likelihood estimate for pixel noise.
//! [`refit`] can minimise Willson's measure instead, to compare the two.
//!
//! A target of separate squares (dark squares on a light ground, four corners each) can be
//! declared ([`Options::square_target`]): its corners come in pairs, the two edges of each
//! square, so when the world file puts them on one uniform pitch every other corner along each
//! axis is off by the difference between the square and half the pitch. The full optimisation then
//! also estimates that offset, one along `xw` and one along `yw`.
//!
//! Degenerate inputs are refused with a [`CalibrateError`]: too few points, collinear points,
//! a coplanar set given to the non-coplanar method (and non-planar points, or a plane other
//! than `zw = 0`, given to the coplanar method), and a target plane nearly parallel to the
//! image plane (Tsai's coplanar degeneracy: `f` and `Tz` cannot be separated).

use freespace_core::camera::CameraModel;
use freespace_core::camera::{
    rotation_from_rpy, rpy_from_rotation, Sensor, TsaiCamera, TsaiParams,
};
use nalgebra::{DMatrix, DVector, Matrix3, Point3, SymmetricEigen, Vector3};

use super::lm::{self, Residuals};
use super::{CalibrateError, Correspondence};

/// The two cases of Tsai's method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// All points on the plane `zw = 0`; `sx` is known (given in [`Setup`]).
    Coplanar,
    /// Points spanning three dimensions; `sx` is estimated.
    NonCoplanar,
}

impl Method {
    /// The method's name in messages and reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Coplanar => "Tsai coplanar",
            Method::NonCoplanar => "Tsai non-coplanar",
        }
    }

    /// The fewest points the method accepts (Willson asks 5 and 7 for the linear stage; the
    /// full refinement of 10 or 11 parameters needs at least 6 points either way).
    pub fn min_points(self) -> usize {
        match self {
            Method::Coplanar => 6,
            Method::NonCoplanar => 7,
        }
    }
}

/// What is known before calibrating: the sensor constants (`Ncx Nfx dx dy dpx dpy`), the
/// initial principal point (`Cx Cy`, pixels) and `sx` (fixed for the coplanar method, the
/// starting value is irrelevant for the non-coplanar one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setup {
    /// Sensor constants.
    pub sensor: Sensor,
    /// Initial principal point x, pixels.
    pub cx: f64,
    /// Initial principal point y, pixels.
    pub cy: f64,
    /// Horizontal scale factor (coplanar: held fixed).
    pub sx: f64,
}

/// The outcome of a Tsai calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Which case of the method was used.
    pub method: Method,
    /// The refined parameters (stage 3).
    pub params: TsaiParams,
    /// The two-stage estimate before the full refinement.
    pub initial: TsaiParams,
    /// Residual evaluations of the nonlinear stages.
    pub evaluations: usize,
    /// Whether the final refinement reported convergence.
    pub converged: bool,
    /// Standard errors of the refined parameters from the residual variance and the Jacobian
    /// (`s² (JᵀJ)⁻¹`): how well the data determine each one. Fields not refined (`sx` of the
    /// coplanar method, the sensor constants) are zero; `None` when the Jacobian is singular.
    pub std_errors: Option<TsaiParams>,
    /// With [`Options::square_target`]: the estimated offsets of the odd corners.
    pub square_offsets: Option<SquareOffsets>,
}

/// How far the odd corners of a square target are from the uniform pitch of the world file,
/// as estimated by the full optimisation ([`Options::square_target`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquareOffsets {
    /// Offset along `xw` of every corner in an odd column of the grid, mm.
    pub dx: f64,
    /// Offset along `yw` of every corner in an odd row of the grid, mm.
    pub dy: f64,
    /// Standard errors of `dx` and `dy`, mm (`None` when the Jacobian is singular).
    pub std_errors: Option<[f64; 2]>,
    /// Uniform pitch of the world file along `xw` and `yw`, mm.
    pub pitch: [f64; 2],
}

impl Calibration {
    /// The correspondences with the world points as the calibration models them: unchanged,
    /// or with the odd corners of a square target moved by [`Calibration::square_offsets`].
    /// Residuals and errors of the calibration are measured on these.
    pub fn modelled(&self, points: &[Correspondence]) -> Vec<Correspondence> {
        let Some(o) = self.square_offsets else {
            return points.to_vec();
        };
        let parity = grid_parity(points).unwrap_or_default();
        points
            .iter()
            .zip(
                parity
                    .iter()
                    .copied()
                    .chain(std::iter::repeat([false, false])),
            )
            .map(|(p, [ox, oy])| {
                let mut q = *p;
                q.world[0] += if ox { o.dx } else { 0.0 };
                q.world[1] += if oy { o.dy } else { 0.0 };
                q
            })
            .collect()
    }
}

/// Choices of a calibration beyond the method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Options {
    /// The coplanar target is a grid of separate squares whose corners the world file puts on
    /// one uniform pitch: estimate the offset of the odd corners along `xw` and `yw` (see the
    /// module documentation). The world points must lie on a uniform grid.
    pub square_target: bool,
}

/// Smallest angle between the target plane and the image plane that the coplanar method
/// accepts, degrees (Tsai recommends at least 30°).
pub const MIN_TILT_DEG: f64 = 5.0;

/// Calibrates with Tsai's method (see the module documentation).
pub fn calibrate(
    points: &[Correspondence],
    setup: &Setup,
    method: Method,
) -> Result<Calibration, CalibrateError> {
    calibrate_with(points, setup, method, &Options::default())
}

/// Calibrates with Tsai's method and the choices of `options` (see the module documentation).
pub fn calibrate_with(
    points: &[Correspondence],
    setup: &Setup,
    method: Method,
    options: &Options,
) -> Result<Calibration, CalibrateError> {
    let name = method.name();
    let degenerate = |reason: String| CalibrateError::Degenerate {
        method: name,
        reason,
    };
    if points.len() < method.min_points() {
        return Err(CalibrateError::TooFewPoints {
            method: name,
            needed: method.min_points(),
            found: points.len(),
        });
    }
    check_setup(setup, name)?;
    check_geometry(points, method)?;
    let parity = if options.square_target {
        if method != Method::Coplanar {
            return Err(degenerate(
                "a square target is a coplanar target: use the coplanar method".into(),
            ));
        }
        Some(grid_parity(points).map_err(degenerate)?)
    } else {
        None
    };

    let initial = match method {
        Method::Coplanar => linear_coplanar(points, setup).map_err(degenerate)?,
        Method::NonCoplanar => linear_noncoplanar(points, setup).map_err(degenerate)?,
    };
    if method == Method::Coplanar {
        let tilt = (rotation_from_rpy(initial.rx, initial.ry, initial.rz)[(2, 2)]
            .abs()
            .min(1.0))
        .acos()
        .to_degrees();
        if tilt < MIN_TILT_DEG {
            return Err(degenerate(format!(
                "the target plane is only {tilt:.2}° from parallel to the image plane (at least \
                 {MIN_TILT_DEG}° needed, Tsai recommends 30°): f and Tz cannot be separated"
            )));
        }
    }

    // Step (v), nonlinear part: f, Tz, kappa1 with the rest held.
    let mut evaluations = 0;
    let base = to_vector(&initial);
    let stage2 = refine(points, None, &initial, &base, &[F, TZ, KAPPA1]);
    evaluations += stage2.evaluations;
    let two_stage = from_vector(&stage2.x, &initial);

    // Full optimisation of every parameter.
    let mut free = vec![RX, RY, RZ, TX, TY, TZ, F, KAPPA1, CX, CY];
    if method == Method::NonCoplanar {
        free.push(SX);
    }
    if parity.is_some() {
        free.extend([OX, OY]);
    }
    let parity = parity.as_deref();
    let full = refine(points, parity, &two_stage, &stage2.x, &free);
    evaluations += full.evaluations;
    let mut offset_se = None;
    let std_errors = {
        let (problem, min_step) = problem(points, parity, &two_stage, &full.x, &free);
        let x: Vec<f64> = free.iter().map(|&i| full.x[i]).collect();
        lm::standard_errors(&problem, &x, &min_step).map(|se| {
            let mut v = vec![0.0; NPARAM];
            for (k, &i) in free.iter().enumerate() {
                v[i] = se[k];
            }
            offset_se = Some([v[OX], v[OY]]);
            let mut p = from_vector(&v, &two_stage);
            p.sensor = Sensor {
                ncx: 0.0,
                nfx: 0.0,
                dx: 0.0,
                dy: 0.0,
                dpx: 0.0,
                dpy: 0.0,
            };
            p
        })
    };
    let mut params = from_vector(&full.x, &two_stage);
    // Keep the angles in their principal range.
    let (rx, ry, rz) = rpy_from_rotation(&rotation_from_rpy(params.rx, params.ry, params.rz));
    (params.rx, params.ry, params.rz) = (rx, ry, rz);
    let square_offsets = parity.map(|_| SquareOffsets {
        dx: full.x[OX],
        dy: full.x[OY],
        std_errors: offset_se,
        pitch: [grid_pitch(points, 0), grid_pitch(points, 1)],
    });
    let camera = TsaiCamera::new(params).map_err(|e| CalibrateError::Failed {
        method: name,
        reason: e.to_string(),
    })?;
    if points
        .iter()
        .any(|p| camera.project(Point3::from(p.world)).is_none())
    {
        return Err(CalibrateError::Failed {
            method: name,
            reason: "some points do not project with the refined parameters (behind the camera \
                     or beyond the lens model's domain)"
                .into(),
        });
    }
    Ok(Calibration {
        method,
        params,
        initial: two_stage,
        evaluations,
        converged: full.converged,
        std_errors,
        square_offsets,
    })
}

/// What [`refit`] holds and frees besides the parameters of the full optimisation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Refit {
    /// Hold `f` at this value (with `Tz` started at `Tz f / f_start`, along the valley where
    /// `f / Tz` is constant): one point of the cost profile along `f`.
    pub fixed_f: Option<f64>,
    /// Refine `sx` too, also for coplanar data, which Willson's coplanar method never does
    /// (section 3.1 of his FAQ): a diagnostic of what one more degree of freedom buys.
    pub refine_sx: bool,
    /// Minimise Willson's error measure instead of the image-plane residual: the distance on
    /// the undistorted sensor plane between the projection `f (xc, yc) / zc` and the measured
    /// point undistorted (`Xd (1 + kappa1 Rd²)`), as his `cc_full_optimization_error`.
    pub sensor_plane_error: bool,
}

/// Levenberg-Marquardt over the parameters of the full optimisation (stage 3 of the module
/// documentation) from `start`, with the changes of `how`. Returns the refined parameters and
/// whether the solver reported convergence. Used to probe a calibration: the cost along `f`
/// (Tsai 1987, section III-D: `f` and `Tz` separate only through perspective) and the effect
/// of freeing `sx`.
pub fn refit(
    points: &[Correspondence],
    start: &TsaiParams,
    method: Method,
    how: Refit,
) -> (TsaiParams, bool) {
    let mut start = *start;
    let mut free = vec![RX, RY, RZ, TX, TY, TZ, F, KAPPA1, CX, CY];
    if let Some(f) = how.fixed_f {
        start.tz *= f / start.f;
        start.f = f;
        free.retain(|&i| i != F);
    }
    if method == Method::NonCoplanar || how.refine_sx {
        free.push(SX);
    }
    let base = to_vector(&start);
    let (mut problem, min_step) = problem(points, None, &start, &base, &free);
    problem.sensor_plane = how.sensor_plane_error;
    let x0: Vec<f64> = free.iter().map(|&i| base[i]).collect();
    let out = lm::minimize(&problem, &x0, &min_step);
    let mut v = base.clone();
    for (k, &i) in free.iter().enumerate() {
        v[i] = out.x[k];
    }
    (from_vector(&v, &start), out.converged)
}

fn check_setup(setup: &Setup, name: &'static str) -> Result<(), CalibrateError> {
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
fn check_geometry(points: &[Correspondence], method: Method) -> Result<(), CalibrateError> {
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
    if tr <= 0.0 || det <= 1e-8 * tr * tr {
        return Err(degenerate(
            "the image points are (nearly) collinear: the target is seen edge-on".into(),
        ));
    }
    Ok(())
}

/// Linear least squares with column scaling; `Err` when the system is rank deficient.
fn solve_ls(a: DMatrix<f64>, b: DVector<f64>, what: &str) -> Result<DVector<f64>, String> {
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
        return Err(format!(
            "{what}: the linear system is singular (condition {:.1e}); the points do not \
             determine the camera",
            max / min
        ));
    }
    let x = svd
        .solve(&b, 0.0)
        .map_err(|e| format!("{what}: least squares failed: {e}"))?;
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
) -> Result<(f64, f64), String> {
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
fn linear_coplanar(points: &[Correspondence], setup: &Setup) -> Result<TsaiParams, String> {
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
        return Err("cannot determine Ty from the radial alignment constraint".into());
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
        return Err(format!(
            "the linear estimate of f is not positive (f = {f:.4e})"
        ));
    }
    Ok(assemble(setup, &r, [tx, ty, tz], f, setup.sx))
}

/// Stage 1 and the linear part of stage 2, non-coplanar case (Willson's `ncc_compute_U`,
/// `ncc_compute_Tx_and_Ty`, `ncc_compute_sx`, `ncc_compute_R`,
/// `ncc_compute_approximate_f_and_Tz`).
fn linear_noncoplanar(points: &[Correspondence], setup: &Setup) -> Result<TsaiParams, String> {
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
        return Err("cannot determine Ty from the radial alignment constraint".into());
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
        return Err(format!(
            "the linear estimate of f is not positive (f = {f:.4e}): the world frame is \
             left-handed or the image mirrored"
        ));
    }
    let mut setup = *setup;
    setup.sx = sx;
    Ok(assemble(&setup, &r, [tx, ty, tz], f, sx))
}

// Indices of the parameter vector.
const RX: usize = 0;
const RY: usize = 1;
const RZ: usize = 2;
const TX: usize = 3;
const TY: usize = 4;
const TZ: usize = 5;
const F: usize = 6;
const KAPPA1: usize = 7;
const CX: usize = 8;
const CY: usize = 9;
const SX: usize = 10;
/// Square target: offsets of the odd corners along `xw` and `yw`.
const OX: usize = 11;
const OY: usize = 12;
const NPARAM: usize = 13;

fn to_vector(p: &TsaiParams) -> Vec<f64> {
    vec![
        p.rx, p.ry, p.rz, p.tx, p.ty, p.tz, p.f, p.kappa1, p.cx, p.cy, p.sx, 0.0, 0.0,
    ]
}

/// The pitch of the world points along `axis`: the smallest gap between distinct coordinates.
fn grid_pitch(points: &[Correspondence], axis: usize) -> f64 {
    let mut v: Vec<f64> = points.iter().map(|p| p.world[axis]).collect();
    v.sort_by(f64::total_cmp);
    let span = v.last().copied().unwrap_or(0.0) - v.first().copied().unwrap_or(0.0);
    v.windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 1e-6 * span)
        .fold(f64::INFINITY, f64::min)
}

/// For each point of a uniform grid, whether its column (along `xw`) and its row (along `yw`)
/// are odd, counted from the smallest coordinate; `Err` when the points are not on a uniform
/// grid.
pub fn grid_parity(points: &[Correspondence]) -> Result<Vec<[bool; 2]>, String> {
    let mut index = vec![[false, false]; points.len()];
    for axis in 0..2 {
        let pitch = grid_pitch(points, axis);
        if !pitch.is_finite() {
            return Err(format!(
                "a square target needs a grid of points, but every {} is the same",
                ["xw", "yw"][axis]
            ));
        }
        let min = points
            .iter()
            .map(|p| p.world[axis])
            .fold(f64::INFINITY, f64::min);
        for (k, p) in points.iter().enumerate() {
            let u = (p.world[axis] - min) / pitch;
            if (u - u.round()).abs() > 1e-3 {
                return Err(format!(
                    "a square target needs the world points on a uniform grid; point {} has {} = \
                     {} off the pitch {pitch} from {min}",
                    k + 1,
                    ["xw", "yw"][axis],
                    p.world[axis]
                ));
            }
            index[k][axis] = (u.round() as i64) % 2 == 1;
        }
    }
    Ok(index)
}

fn from_vector(v: &[f64], template: &TsaiParams) -> TsaiParams {
    TsaiParams {
        sensor: template.sensor,
        rx: v[RX],
        ry: v[RY],
        rz: v[RZ],
        tx: v[TX],
        ty: v[TY],
        tz: v[TZ],
        f: v[F],
        kappa1: v[KAPPA1],
        cx: v[CX],
        cy: v[CY],
        sx: v[SX],
    }
}

/// Residual in pixels given to a point the model cannot project during the search.
const PENALTY_PX: f64 = 1e3;

/// Image-plane residuals of the points for the parameters `base` with `free` replaced.
struct ImageResiduals<'a> {
    points: &'a [Correspondence],
    /// Square target: whether each point's column and row are odd (see [`Options`]).
    parity: Option<&'a [[bool; 2]]>,
    /// Willson's error measure (see [`Refit::sensor_plane_error`]), in pixels of the sensor.
    sensor_plane: bool,
    base: &'a [f64],
    free: &'a [usize],
    template: &'a TsaiParams,
}

impl Residuals for ImageResiduals<'_> {
    fn params(&self) -> usize {
        self.free.len()
    }

    fn residuals(&self) -> usize {
        2 * self.points.len()
    }

    fn eval(&self, x: &[f64], out: &mut [f64]) {
        let mut v = self.base.to_vec();
        for (k, &i) in self.free.iter().enumerate() {
            v[i] = x[k];
        }
        let p = from_vector(&v, self.template);
        let Ok(cam) = TsaiCamera::new(p) else {
            out.fill(PENALTY_PX);
            return;
        };
        if self.sensor_plane {
            let r = rotation_from_rpy(p.rx, p.ry, p.rz);
            let (dpx, dpy) = (p.sensor.dpx, p.sensor.dpy);
            for (i, pt) in self.points.iter().enumerate() {
                let c = r * Vector3::from(pt.world) + Vector3::new(p.tx, p.ty, p.tz);
                let (xu1, yu1) = (p.f * c.x / c.z, p.f * c.y / c.z);
                let xd = dpx * (pt.image[0] - p.cx) / p.sx;
                let yd = dpy * (pt.image[1] - p.cy);
                let k = 1.0 + p.kappa1 * (xd * xd + yd * yd);
                out[2 * i] = (xu1 - xd * k) / dpx;
                out[2 * i + 1] = (yu1 - yd * k) / dpy;
            }
            return;
        }
        for (i, pt) in self.points.iter().enumerate() {
            let mut w = pt.world;
            if let Some(parity) = self.parity {
                let [ox, oy] = parity[i];
                w[0] += if ox { v[OX] } else { 0.0 };
                w[1] += if oy { v[OY] } else { 0.0 };
            }
            match cam.project(Point3::from(w)) {
                Some(q) => {
                    out[2 * i] = q.x - pt.image[0];
                    out[2 * i + 1] = q.y - pt.image[1];
                }
                None => {
                    out[2 * i] = PENALTY_PX;
                    out[2 * i + 1] = PENALTY_PX;
                }
            }
        }
    }
}

/// The image-plane problem over `free` and its finite-difference floors.
fn problem<'a>(
    points: &'a [Correspondence],
    parity: Option<&'a [[bool; 2]]>,
    template: &'a TsaiParams,
    base: &'a [f64],
    free: &'a [usize],
) -> (ImageResiduals<'a>, Vec<f64>) {
    let problem = ImageResiduals {
        points,
        parity,
        sensor_plane: false,
        base,
        free,
        template,
    };
    // Finite-difference floors: the scale of each parameter times ~1e-8.
    let rd_max = points
        .iter()
        .map(|p| {
            let dx = template.sensor.dpx * (p.image[0] - template.cx);
            let dy = template.sensor.dpy * (p.image[1] - template.cy);
            dx.hypot(dy)
        })
        .fold(1e-6, f64::max);
    let tscale = template.tz.abs().max(template.tx.abs()).max(1.0);
    let floor = |i: usize| match i {
        RX | RY | RZ => 1e-9,
        TX | TY | TZ => 1e-9 * tscale,
        OX | OY => 1e-7,
        F => 1e-9 * template.f.abs().max(1e-6),
        KAPPA1 => 1e-9 / (rd_max * rd_max),
        CX | CY => 1e-7,
        _ => 1e-9,
    };
    let min_step: Vec<f64> = free.iter().map(|&i| floor(i)).collect();
    (problem, min_step)
}

/// Levenberg-Marquardt over the parameters `free` of `base`, image-plane residuals.
fn refine(
    points: &[Correspondence],
    parity: Option<&[[bool; 2]]>,
    template: &TsaiParams,
    base: &[f64],
    free: &[usize],
) -> lm::Outcome {
    let (problem, min_step) = problem(points, parity, template, base, free);
    let x0: Vec<f64> = free.iter().map(|&i| base[i]).collect();
    let mut out = lm::minimize(&problem, &x0, &min_step);
    let mut full = base.to_vec();
    for (k, &i) in free.iter().enumerate() {
        full[i] = out.x[k];
    }
    debug_assert_eq!(full.len(), NPARAM);
    out.x = full;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::synthetic;

    fn willson_setup() -> Setup {
        Setup {
            sensor: Sensor::square(576.0, 0.023),
            cx: 288.0,
            cy: 192.0,
            sx: 1.0,
        }
    }

    #[test]
    fn noise_free_coplanar_recovers_truth() {
        let truth = synthetic::willson_cc_truth();
        let pts = synthetic::project_grid(
            &truth,
            &synthetic::plane_grid(10, 10, 20.0, 10.0, 0.0),
            0.0,
            1,
        );
        let cal = calibrate(&pts, &willson_setup(), Method::Coplanar).unwrap();
        let p = cal.params;
        assert!((p.f / truth.f - 1.0).abs() < 1e-6, "{p:?}");
        assert!((p.kappa1 / truth.kappa1 - 1.0).abs() < 1e-5, "{p:?}");
        assert!(
            (p.cx - truth.cx).abs() < 1e-3 && (p.cy - truth.cy).abs() < 1e-3,
            "{p:?}"
        );
        // Willson's sensor-plane error measure has the same exact solution.
        let mut start = cal.params;
        (start.f, start.cx, start.kappa1) = (1.02 * start.f, start.cx + 3.0, 0.9 * start.kappa1);
        let how = Refit {
            sensor_plane_error: true,
            ..Refit::default()
        };
        let (q, ok) = refit(&pts, &start, Method::Coplanar, how);
        assert!(ok && (q.f / truth.f - 1.0).abs() < 1e-6, "{q:?}");
        assert!((q.kappa1 / truth.kappa1 - 1.0).abs() < 1e-5, "{q:?}");
    }

    #[test]
    fn bad_inputs_are_refused() {
        let truth = synthetic::willson_cc_truth();
        let setup = willson_setup();
        let grid = synthetic::plane_grid(10, 10, 20.0, 10.0, 0.0);
        let pts = synthetic::project_grid(&truth, &grid, 0.0, 1);
        let msg = |r: Result<Calibration, CalibrateError>| r.unwrap_err().to_string();

        let e = msg(calibrate(&pts[..5], &setup, Method::Coplanar));
        assert_eq!(e, "Tsai coplanar: needs at least 6 points, found 5");

        // One row of the grid: collinear.
        let row: Vec<Correspondence> = pts.iter().copied().filter(|p| p.world[1] == 10.0).collect();
        let e = msg(calibrate(&row, &setup, Method::Coplanar));
        assert!(e.contains("collinear"), "{e}");

        let e = msg(calibrate(&pts, &setup, Method::NonCoplanar));
        assert!(
            e.contains("lie in one plane: use the coplanar method"),
            "{e}"
        );

        let ncc = synthetic::noncoplanar_sets(0.0, 1).remove(0);
        let e = msg(calibrate(&ncc.points[..6], &ncc.setup, Method::NonCoplanar));
        assert_eq!(e, "Tsai non-coplanar: needs at least 7 points, found 6");
        // Points along one line in space: collinear for the non-coplanar method too.
        let line: Vec<Correspondence> = (0..20)
            .map(|k| {
                let t = f64::from(k);
                Correspondence {
                    world: [10.0 * t, 5.0 * t, 3.0 * t],
                    image: [100.0 + 7.0 * t, 50.0 + 4.0 * t],
                }
            })
            .collect();
        let e = msg(calibrate(&line, &ncc.setup, Method::NonCoplanar));
        assert!(e.contains("collinear"), "{e}");
        let e = msg(calibrate(&ncc.points, &ncc.setup, Method::Coplanar));
        assert!(
            e.contains("not coplanar: use the non-coplanar method"),
            "{e}"
        );

        let mut lifted = pts.clone();
        for p in &mut lifted {
            p.world[2] = 100.0;
        }
        let e = msg(calibrate(&lifted, &setup, Method::Coplanar));
        assert!(
            e.contains("needs every point on zw = 0; point 1 has zw = 100"),
            "{e}"
        );

        // A target facing the camera squarely: Tsai's coplanar degeneracy.
        let mut facing = truth;
        (facing.rx, facing.ry) = (0.0, 0.5f64.to_radians());
        let pts = synthetic::project_grid(&facing, &grid, 0.0, 1);
        let e = msg(calibrate(&pts, &setup, Method::Coplanar));
        assert!(e.contains("from parallel to the image plane"), "{e}");

        let mut bad = setup;
        bad.sensor.dpx = f64::NAN;
        let e = msg(calibrate(
            &synthetic::project_grid(&truth, &grid, 0.0, 1),
            &bad,
            Method::Coplanar,
        ));
        assert!(e.contains("dpx must be a positive number"), "{e}");
    }
}
