//! The pinhole camera with Brown-Conrady lens distortion, as OpenCV calibrates it.
//!
//! World to camera: `(X, Y, Z) = R p + t`, `R` from the Rodrigues vector `rvec`. Normalised
//! undistorted coordinates `x = X / Z`, `y = Y / Z`, `r² = x² + y²`; distortion (Brown 1966,
//! Conrady 1919, in OpenCV's parametrisation with `k1 k2 p1 p2 k3`):
//!
//! ```text
//! g  = 1 + k1 r² + k2 r⁴ + k3 r⁶
//! xd = x g + 2 p1 x y + p2 (r² + 2 x²)
//! yd = y g + p1 (r² + 2 y²) + 2 p2 x y
//! u  = fx xd + cx,   v = fy yd + cy            (pixels, no skew)
//! ```
//!
//! **Domain.** The polynomial folds back for large `r` when the coefficients make the radial
//! map `r -> r g(r)` decrease. [`BrownCamera::new`] finds the smallest undistorted radius
//! `r_max` (capped at [`MAX_NORMALISED_RADIUS`], about 84° off axis) where
//! `d(r g(r)) / dr = 1 + 3 k1 r² + 5 k2 r⁴ + 7 k3 r⁶` reaches zero. Only undistorted points with
//! `r < r_max` are in the model's domain: [`project`](CameraModel::project) returns `None`
//! beyond it, and [`undistort`](BrownCamera::undistort) only returns solutions inside it. On
//! that disc the radial map is strictly increasing, so with the (small) tangential terms the
//! forward map is one to one in practice; [`undistort`](BrownCamera::undistort) checks each
//! solution by distorting it again.

use nalgebra::{Matrix3, Point2, Point3, Vector3};

use super::{CameraError, CameraModel, Ray};

/// The largest normalised undistorted radius `r = |(X / Z, Y / Z)|` of the domain, whatever the
/// coefficients (`tan(84.3°)`).
pub const MAX_NORMALISED_RADIUS: f64 = 10.0;

/// The parameters of a pinhole + Brown-Conrady camera (OpenCV's `camera_matrix`,
/// `distortion_coefficients` `k1 k2 p1 p2 k3`, `rvec`, `tvec`).
///
/// Units: `fx fy cx cy` in pixels, distortion coefficients dimensionless (on normalised
/// coordinates), `rvec` in radians (axis times angle), `tvec` in world units (mm in this
/// project).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct BrownParams {
    /// Focal length in x, pixels.
    pub fx: f64,
    /// Focal length in y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Radial coefficient of `r²`.
    pub k1: f64,
    /// Radial coefficient of `r⁴`.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
    /// Radial coefficient of `r⁶`.
    pub k3: f64,
    /// Rotation world to camera as a Rodrigues vector (axis * angle, radians).
    pub rvec: [f64; 3],
    /// Translation world to camera (`R p + t`), world units.
    pub tvec: [f64; 3],
}

impl BrownParams {
    /// The Brown-Conrady polynomial: normalised undistorted `(x, y)` to normalised distorted
    /// coordinates, without the domain check of [`BrownCamera::distort`] (for calibration
    /// code that evaluates many parameter sets).
    pub fn distort_polynomial(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let g = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        (
            x * g + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * g + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }
}

/// Rotation matrix of a Rodrigues vector (axis times angle, radians).
pub fn rotation_from_rvec(rvec: [f64; 3]) -> Matrix3<f64> {
    let v = Vector3::new(rvec[0], rvec[1], rvec[2]);
    let theta = libm::sqrt(v.dot(&v));
    let k = Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0);
    // R = I + a K + b K², with a = sin θ / θ, b = (1 - cos θ) / θ² (series near zero).
    let (a, b) = if theta < 1e-8 {
        (1.0 - theta * theta / 6.0, 0.5 - theta * theta / 24.0)
    } else {
        (
            libm::sin(theta) / theta,
            (1.0 - libm::cos(theta)) / (theta * theta),
        )
    };
    Matrix3::identity() + k * a + k * k * b
}

/// The Rodrigues vector of a rotation matrix; inverse of [`rotation_from_rvec`] (angle in
/// `[0, π]`).
pub fn rvec_from_rotation(r: &Matrix3<f64>) -> [f64; 3] {
    let w = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    let s = 0.5 * libm::sqrt(w.dot(&w));
    let c = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let theta = libm::atan2(s, c);
    if s > 1e-6 {
        let axis = w / (2.0 * s);
        let v = axis * theta;
        return [v.x, v.y, v.z];
    }
    if c > 0.0 {
        // Near identity: w = 2 sin θ axis ≈ 2 θ axis.
        let v = w * 0.5;
        return [v.x, v.y, v.z];
    }
    // Near a half turn: R ≈ 2 a aᵀ - I; take the largest column of R + I.
    let m = r + Matrix3::identity();
    let mut best = 0;
    for j in 1..3 {
        if m[(j, j)] > m[(best, best)] {
            best = j;
        }
    }
    let col = m.column(best);
    let n = libm::sqrt(col.dot(&col));
    let mut axis = col / n;
    // Fix the sign with the small antisymmetric part, when there is one.
    if axis.dot(&w) < 0.0 {
        axis = -axis;
    }
    let v = axis * theta;
    [v.x, v.y, v.z]
}

/// A pinhole + Brown-Conrady camera, ready to project: parameters plus derived rotation,
/// centre and domain radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrownCamera {
    params: BrownParams,
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    centre: Point3<f64>,
    max_r2: f64,
}

impl BrownCamera {
    /// Checks a parameter set (finite values, `fx, fy > 0`) and derives rotation, optical
    /// centre and the domain radius (see the module documentation).
    pub fn new(params: BrownParams) -> Result<Self, CameraError> {
        let p = &params;
        let named = [
            ("fx", p.fx),
            ("fy", p.fy),
            ("cx", p.cx),
            ("cy", p.cy),
            ("k1", p.k1),
            ("k2", p.k2),
            ("p1", p.p1),
            ("p2", p.p2),
            ("k3", p.k3),
            ("rvec", p.rvec[0]),
            ("rvec", p.rvec[1]),
            ("rvec", p.rvec[2]),
            ("tvec", p.tvec[0]),
            ("tvec", p.tvec[1]),
            ("tvec", p.tvec[2]),
        ];
        for (name, v) in named {
            if !v.is_finite() {
                return Err(CameraError::NotFinite(name));
            }
        }
        for (name, v) in [("fx", p.fx), ("fy", p.fy)] {
            if v <= 0.0 {
                return Err(CameraError::NotPositive(name));
            }
        }
        let rotation = rotation_from_rvec(p.rvec);
        let translation = Vector3::new(p.tvec[0], p.tvec[1], p.tvec[2]);
        let centre = Point3::from(-(rotation.transpose() * translation));
        Ok(BrownCamera {
            params,
            rotation,
            translation,
            centre,
            max_r2: domain_r2(p.k1, p.k2, p.k3),
        })
    }

    /// The parameters this camera was built from.
    pub fn params(&self) -> &BrownParams {
        &self.params
    }

    /// The rotation matrix `R` (world to camera).
    pub fn rotation(&self) -> &Matrix3<f64> {
        &self.rotation
    }

    /// World to camera coordinates: `R p + t`.
    pub fn world_to_camera(&self, world: Point3<f64>) -> Vector3<f64> {
        self.rotation * world.coords + self.translation
    }

    /// The radius `r_max` of the domain in normalised undistorted coordinates.
    pub fn max_radius(&self) -> f64 {
        libm::sqrt(self.max_r2)
    }

    /// Normalised undistorted to normalised distorted coordinates (the Brown-Conrady
    /// polynomial), or `None` outside the domain `r < r_max`.
    pub fn distort(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let r2 = x * x + y * y;
        if r2.is_nan() || r2 >= self.max_r2 {
            return None;
        }
        Some(self.distort_unchecked(x, y))
    }

    fn distort_unchecked(&self, x: f64, y: f64) -> (f64, f64) {
        self.params.distort_polynomial(x, y)
    }

    /// Jacobian of [`distort`](Self::distort) at `(x, y)`: `[[dxd/dx, dxd/dy], [dyd/dx, dyd/dy]]`.
    fn distort_jacobian(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        let p = &self.params;
        let r2 = x * x + y * y;
        let g = 1.0 + r2 * (p.k1 + r2 * (p.k2 + r2 * p.k3));
        // dg/d(r²)
        let dg = p.k1 + r2 * (2.0 * p.k2 + 3.0 * r2 * p.k3);
        [
            [
                g + 2.0 * x * x * dg + 2.0 * p.p1 * y + 6.0 * p.p2 * x,
                2.0 * x * y * dg + 2.0 * p.p1 * x + 2.0 * p.p2 * y,
            ],
            [
                2.0 * x * y * dg + 2.0 * p.p1 * x + 2.0 * p.p2 * y,
                g + 2.0 * y * y * dg + 6.0 * p.p1 * y + 2.0 * p.p2 * x,
            ],
        ]
    }

    /// Normalised distorted to normalised undistorted coordinates: solves the Brown-Conrady
    /// polynomial by Newton's method with a 2x2 Jacobian, halving steps that do not reduce the
    /// residual and keeping iterates inside the domain. Returns `None` when no solution with
    /// `r < r_max` is found to a residual of `1e-12` (relative), which is the case for distorted
    /// points beyond the image of the domain.
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        if !(xd.is_finite() && yd.is_finite()) {
            return None;
        }
        let tol = 1e-12 * (1.0 + libm::sqrt(xd * xd + yd * yd));
        let residual = |x: f64, y: f64| {
            let (a, b) = self.distort_unchecked(x, y);
            (a - xd, b - yd)
        };
        // Start on the axis through the distorted point, at a radius inside the domain.
        let (mut x, mut y) = (xd, yd);
        let limit = 0.999 * self.max_r2;
        let r2 = x * x + y * y;
        if r2 >= limit {
            let s = libm::sqrt(limit / r2) * 0.9;
            x *= s;
            y *= s;
        }
        let (mut ex, mut ey) = residual(x, y);
        let mut err = libm::sqrt(ex * ex + ey * ey);
        for _ in 0..100 {
            if err <= tol {
                return Some((x, y));
            }
            let j = self.distort_jacobian(x, y);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if !(det.is_finite() && det.abs() > 1e-300) {
                return None;
            }
            let dx = (j[1][1] * ex - j[0][1] * ey) / det;
            let dy = (j[0][0] * ey - j[1][0] * ex) / det;
            let mut step = 1.0;
            let mut improved = false;
            for _ in 0..40 {
                let (nx, ny) = (x - step * dx, y - step * dy);
                if nx * nx + ny * ny < limit {
                    let (fx, fy) = residual(nx, ny);
                    let e = libm::sqrt(fx * fx + fy * fy);
                    if e < err {
                        x = nx;
                        y = ny;
                        ex = fx;
                        ey = fy;
                        err = e;
                        improved = true;
                        break;
                    }
                }
                step *= 0.5;
            }
            if !improved {
                break;
            }
        }
        (err <= tol).then_some((x, y))
    }
}

/// `r_max²` for radial coefficients `k1 k2 k3`: the smallest `s = r²` in
/// `(0, MAX_NORMALISED_RADIUS²]` where `1 + 3 k1 s + 5 k2 s² + 7 k3 s³` reaches zero, or the
/// cap when it stays positive.
fn domain_r2(k1: f64, k2: f64, k3: f64) -> f64 {
    let h = |s: f64| 1.0 + s * (3.0 * k1 + s * (5.0 * k2 + s * 7.0 * k3));
    let cap = MAX_NORMALISED_RADIUS * MAX_NORMALISED_RADIUS;
    // Scan finely (a cubic has at most three roots), then bisect the first sign change.
    const STEPS: u32 = 4000;
    let mut lo = 0.0;
    for i in 1..=STEPS {
        let s = cap * f64::from(i) / f64::from(STEPS);
        if h(s) <= 0.0 {
            let mut hi = s;
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if h(mid) > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return lo;
        }
        lo = s;
    }
    cap
}

impl CameraModel for BrownCamera {
    fn project(&self, world: Point3<f64>) -> Option<Point2<f64>> {
        let c = self.world_to_camera(world);
        if c.z <= 0.0 {
            return None;
        }
        let (xd, yd) = self.distort(c.x / c.z, c.y / c.z)?;
        let p = &self.params;
        Some(Point2::new(p.fx * xd + p.cx, p.fy * yd + p.cy))
    }

    fn back_project(&self, pixel: Point2<f64>) -> Option<Ray> {
        let p = &self.params;
        let (x, y) = self.undistort((pixel.x - p.cx) / p.fx, (pixel.y - p.cy) / p.fy)?;
        Some(Ray {
            origin: self.centre,
            direction: self.rotation.transpose() * Vector3::new(x, y, 1.0),
        })
    }

    fn centre(&self) -> Point3<f64> {
        self.centre
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// OpenCV's calibration of its own `left*.jpg` sample views (first view's extrinsics, mm).
    fn opencv_left() -> BrownParams {
        BrownParams {
            fx: 535.915_733_961_632,
            fy: 535.915_733_961_632,
            cx: 342.283_154_733_083_73,
            cy: 235.570_829_097_881_73,
            k1: -0.266_372_609_096_606_8,
            k2: -0.038_588_898_922_304_65,
            p1: 0.001_783_194_704_285_296_4,
            p2: -0.000_281_221_004_411_154_7,
            k3: 0.238_391_530_808_784_86,
            rvec: [0.168_666_730_977, 0.275_671_953_837, 0.013_463_666_678],
            tvec: [-75.217_911_266_9, -108.959_439_26, 399.702_069_499],
        }
    }

    #[test]
    fn rodrigues_round_trip() {
        for v in [
            [0.0, 0.0, 0.0],
            [1e-9, -2e-9, 0.0],
            [0.3, -0.2, 1.1],
            [2.0, 1.0, -0.5],
            [0.0, 3.1, 0.0],
            [1.8, 1.8, 0.1],
        ] {
            let r = rotation_from_rvec(v);
            assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            let back = rvec_from_rotation(&r);
            assert!((rotation_from_rvec(back) - r).norm() < 1e-9, "{v:?}");
        }
    }

    #[test]
    fn pixel_plane_round_trip_over_the_image() {
        let cam = BrownCamera::new(opencv_left()).unwrap();
        let mut max_err = 0.0f64;
        for j in (0..480).step_by(7) {
            for i in (0..640).step_by(7) {
                let q = Point2::new(i as f64, j as f64);
                let p = cam
                    .pixel_to_plane(q, 0.0)
                    .expect("every pixel sees the board plane");
                let back = cam.project(p).unwrap();
                max_err = max_err.max((back - q).norm());
            }
        }
        assert!(max_err < 1e-6, "max error {max_err:e} px");
    }

    #[test]
    fn undistort_inverts_distort_and_respects_domain() {
        let mut p = opencv_left();
        // Strong barrel that folds: 1 + 3 k1 s = 0 at s = 1/1.5.
        p.k1 = -0.5;
        p.k2 = 0.0;
        p.k3 = 0.0;
        let cam = BrownCamera::new(p).unwrap();
        let rmax = cam.max_radius();
        assert!((rmax * rmax - 1.0 / 1.5).abs() < 1e-9, "{rmax}");
        for k in 0..100 {
            let r = rmax * (k as f64) / 100.0;
            let (x, y) = (r * 0.6, r * 0.8);
            let (xd, yd) = cam.distort(x, y).unwrap();
            let (x2, y2) = cam.undistort(xd, yd).unwrap();
            assert!((x2 - x).abs() < 1e-9 && (y2 - y).abs() < 1e-9, "r = {r}");
        }
        assert!(cam.distort(rmax * 1.01, 0.0).is_none());
        // Beyond the largest distorted radius nothing maps there.
        assert!(cam.undistort(rmax, 0.0).is_none());
        assert!(cam.undistort(f64::NAN, 0.0).is_none());
    }

    #[test]
    fn rejects_bad_parameters() {
        let mut p = opencv_left();
        p.fx = -1.0;
        assert_eq!(BrownCamera::new(p), Err(CameraError::NotPositive("fx")));
        let mut p = opencv_left();
        p.tvec[2] = f64::INFINITY;
        assert_eq!(BrownCamera::new(p), Err(CameraError::NotFinite("tvec")));
    }

    #[test]
    fn no_distortion_is_a_pinhole() {
        let mut p = opencv_left();
        (p.k1, p.k2, p.p1, p.p2, p.k3) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let cam = BrownCamera::new(p).unwrap();
        assert_eq!(cam.max_radius(), MAX_NORMALISED_RADIUS);
        let c = cam.world_to_camera(Point3::new(25.0, 50.0, 0.0));
        let q = cam.project(Point3::new(25.0, 50.0, 0.0)).unwrap();
        assert!((q.x - (p.fx * c.x / c.z + p.cx)).abs() < 1e-12);
        assert!((q.y - (p.fy * c.y / c.z + p.cy)).abs() < 1e-12);
    }
}
