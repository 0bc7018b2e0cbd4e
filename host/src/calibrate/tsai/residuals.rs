//! The nonlinear stages of Tsai's method: the parameter vector, the image-plane residuals
//! (or Willson's sensor-plane measure) of the points, and Levenberg-Marquardt over a chosen
//! set of parameters; and the grid structure of a square target.

use freespace_core::camera::CameraModel;
use freespace_core::camera::{rotation_from_rpy, TsaiCamera, TsaiParams};
use nalgebra::{Point3, Vector3};

use crate::calibrate::lm::{self, Residuals};
use crate::calibrate::Correspondence;

// Indices of the parameter vector.
pub(super) const RX: usize = 0;
pub(super) const RY: usize = 1;
pub(super) const RZ: usize = 2;
pub(super) const TX: usize = 3;
pub(super) const TY: usize = 4;
pub(super) const TZ: usize = 5;
pub(super) const F: usize = 6;
pub(super) const KAPPA1: usize = 7;
pub(super) const CX: usize = 8;
pub(super) const CY: usize = 9;
pub(super) const SX: usize = 10;
/// Square target: offsets of the odd corners along `xw` and `yw`.
pub(super) const OX: usize = 11;
pub(super) const OY: usize = 12;
pub(super) const NPARAM: usize = 13;

pub(super) fn to_vector(p: &TsaiParams) -> Vec<f64> {
    vec![
        p.rx, p.ry, p.rz, p.tx, p.ty, p.tz, p.f, p.kappa1, p.cx, p.cy, p.sx, 0.0, 0.0,
    ]
}

/// The pitch of the world points along `axis`: the smallest gap between distinct coordinates.
pub(super) fn grid_pitch(points: &[Correspondence], axis: usize) -> f64 {
    let mut v: Vec<f64> = points.iter().map(|p| p.world[axis]).collect();
    v.sort_by(f64::total_cmp);
    let span = v.last().copied().unwrap_or(0.0) - v.first().copied().unwrap_or(0.0);
    v.windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 1e-6 * span)
        .fold(f64::INFINITY, f64::min)
}

/// Why world points are not the uniform grid a square target needs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// Every point has the same coordinate along an axis.
    #[error("a square target needs a grid of points, but every {axis} is the same")]
    Flat {
        /// `xw` or `yw`.
        axis: &'static str,
    },
    /// A point is off the pitch of the others.
    #[error(
        "a square target needs the world points on a uniform grid; point {point} has {axis} = \
         {value} off the pitch {pitch} from {min}"
    )]
    OffPitch {
        /// The point, 1-based.
        point: usize,
        /// `xw` or `yw`.
        axis: &'static str,
        /// Its coordinate.
        value: f64,
        /// The pitch along the axis.
        pitch: f64,
        /// The smallest coordinate along the axis.
        min: f64,
    },
}

/// For each point of a uniform grid, whether its column (along `xw`) and its row (along `yw`)
/// are odd, counted from the smallest coordinate; `Err` when the points are not on a uniform
/// grid.
pub fn grid_parity(points: &[Correspondence]) -> Result<Vec<[bool; 2]>, GridError> {
    let mut index = vec![[false, false]; points.len()];
    for axis in 0..2 {
        let pitch = grid_pitch(points, axis);
        let name = ["xw", "yw"][axis];
        if !pitch.is_finite() {
            return Err(GridError::Flat { axis: name });
        }
        let min = points
            .iter()
            .map(|p| p.world[axis])
            .fold(f64::INFINITY, f64::min);
        for (k, p) in points.iter().enumerate() {
            let u = (p.world[axis] - min) / pitch;
            if (u - u.round()).abs() > 1e-3 {
                return Err(GridError::OffPitch {
                    point: k + 1,
                    axis: name,
                    value: p.world[axis],
                    pitch,
                    min,
                });
            }
            index[k][axis] = (u.round() as i64) % 2 == 1;
        }
    }
    Ok(index)
}

pub(super) fn from_vector(v: &[f64], template: &TsaiParams) -> TsaiParams {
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
pub(super) struct ImageResiduals<'a> {
    points: &'a [Correspondence],
    /// Square target: whether each point's column and row are odd (see [`super::Options`]).
    parity: Option<&'a [[bool; 2]]>,
    /// Willson's error measure (see [`super::Refit::sensor_plane_error`]), in pixels of the sensor.
    pub(super) sensor_plane: bool,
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
pub(super) fn problem<'a>(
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
pub(super) fn refine(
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
