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
//!
//! Here live the types, [`calibrate_with`] and [`refit`]; the refusals of bad input are in
//! `checks`, stages 1 and 2's linear steps in `linear`, the parameter vector, residuals and
//! refinements in `residuals`. May use [`crate::calibrate::lm`] and the camera models of
//! `freespace_core`.

use freespace_core::camera::CameraModel;
use freespace_core::camera::{
    rotation_from_rpy, rpy_from_rotation, Sensor, TsaiCamera, TsaiParams,
};
use nalgebra::Point3;

use super::lm;
use super::{CalibrateError, Correspondence};

mod checks;
mod linear;
mod residuals;

use checks::{check_geometry, check_setup};
use residuals::{
    from_vector, grid_pitch, problem, refine, to_vector, CX, CY, F, KAPPA1, NPARAM, OX, OY, RX, RY,
    RZ, SX, TX, TY, TZ,
};
pub use residuals::{grid_parity, GridError};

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
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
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
    if points.len() < method.min_points() {
        return Err(CalibrateError::TooFewPoints {
            method: name,
            needed: method.min_points(),
            found: points.len(),
        });
    }
    check_setup(setup, name)?;
    check_geometry(points, method)?;
    let parity = square_parity(points, method, options)?;
    let initial = linear_estimate(points, setup, method)?;

    // Step (v), nonlinear part: f, Tz, kappa1 with the rest held.
    let base = to_vector(&initial);
    let stage2 = refine(points, None, &initial, &base, &[F, TZ, KAPPA1]);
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
    let (std_errors, offset_se) = standard_errors(points, parity, &two_stage, &full.x, &free);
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
    check_projects(points, params, name)?;
    Ok(Calibration {
        method,
        params,
        initial: two_stage,
        evaluations: stage2.evaluations + full.evaluations,
        converged: full.converged,
        std_errors,
        square_offsets,
    })
}

fn degenerate(method: Method, reason: impl ToString) -> CalibrateError {
    CalibrateError::Degenerate {
        method: method.name(),
        reason: reason.to_string(),
    }
}

/// With a square target: the parity of every point's column and row (the target must be
/// coplanar and its points on a uniform grid).
fn square_parity(
    points: &[Correspondence],
    method: Method,
    options: &Options,
) -> Result<Option<Vec<[bool; 2]>>, CalibrateError> {
    if !options.square_target {
        return Ok(None);
    }
    if method != Method::Coplanar {
        return Err(degenerate(
            method,
            "a square target is a coplanar target: use the coplanar method",
        ));
    }
    grid_parity(points)
        .map(Some)
        .map_err(|e| degenerate(method, e))
}

/// Stage 1 and the linear part of stage 2; a coplanar target nearly parallel to the image
/// plane is refused.
fn linear_estimate(
    points: &[Correspondence],
    setup: &Setup,
    method: Method,
) -> Result<TsaiParams, CalibrateError> {
    let initial = match method {
        Method::Coplanar => linear::linear_coplanar(points, setup),
        Method::NonCoplanar => linear::linear_noncoplanar(points, setup),
    }
    .map_err(|e| degenerate(method, e))?;
    if method == Method::Coplanar {
        let tilt = (rotation_from_rpy(initial.rx, initial.ry, initial.rz)[(2, 2)]
            .abs()
            .min(1.0))
        .acos()
        .to_degrees();
        if tilt < MIN_TILT_DEG {
            return Err(degenerate(
                method,
                format!(
                    "the target plane is only {tilt:.2}° from parallel to the image plane (at \
                     least {MIN_TILT_DEG}° needed, Tsai recommends 30°): f and Tz cannot be \
                     separated"
                ),
            ));
        }
    }
    Ok(initial)
}

/// The standard errors of the refined parameters `x` over `free` (sensor constants zero), and
/// those of the square target's offsets; `None` when the Jacobian is singular.
fn standard_errors(
    points: &[Correspondence],
    parity: Option<&[[bool; 2]]>,
    template: &TsaiParams,
    x: &[f64],
    free: &[usize],
) -> (Option<TsaiParams>, Option<[f64; 2]>) {
    let (problem, min_step) = problem(points, parity, template, x, free);
    let xf: Vec<f64> = free.iter().map(|&i| x[i]).collect();
    let Some(se) = lm::standard_errors(&problem, &xf, &min_step) else {
        return (None, None);
    };
    let mut v = vec![0.0; NPARAM];
    for (k, &i) in free.iter().enumerate() {
        v[i] = se[k];
    }
    let mut p = from_vector(&v, template);
    p.sensor = Sensor {
        ncx: 0.0,
        nfx: 0.0,
        dx: 0.0,
        dy: 0.0,
        dpx: 0.0,
        dpy: 0.0,
    };
    (Some(p), Some([v[OX], v[OY]]))
}

/// The refined parameters make a camera through which every point projects.
fn check_projects(
    points: &[Correspondence],
    params: TsaiParams,
    name: &'static str,
) -> Result<(), CalibrateError> {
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
    Ok(())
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

#[cfg(test)]
mod tests;
