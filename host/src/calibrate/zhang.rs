//! Zhang's multi-view calibration (Zhang 2000, "A flexible new technique for camera
//! calibration") for the pinhole + Brown-Conrady model, from views of a planar target.
//!
//! 1. Per view, the homography `H` from the target plane to the image by the normalised DLT
//!    (Hartley's normalisation, SVD).
//! 2. Zhang's section 3.1: every `H = [h1 h2 h3]` gives two linear constraints
//!    `h1ᵀ B h2 = 0`, `h1ᵀ B h1 = h2ᵀ B h2` on `B = K⁻ᵀ K⁻¹`; `b` is the null vector of the
//!    stacked system (SVD) and the intrinsics follow in closed form (appendix B; skew set to
//!    zero; with a fixed aspect ratio, `fx = fy` starts at their mean).
//! 3. Per view, `r1 = λ K⁻¹ h1`, `r2 = λ K⁻¹ h2`, `r3 = r1 × r2`, `t = λ K⁻¹ h3`, made a true
//!    rotation by SVD.
//! 4. Section 3.3 / 3.2: Levenberg-Marquardt over the intrinsics, the distortion `k1 k2 p1 p2
//!    k3` (starting at zero) and every view's `rvec`, `tvec`, minimising the reprojection error.
//!
//! The RMS is OpenCV's: `sqrt(Σ |error|² / N)` over all `N` corners.

use freespace_core::camera::{
    rotation_from_rvec, rvec_from_rotation, BrownCamera, BrownParams, CameraModel,
};
use nalgebra::{DMatrix, Matrix3, Point3, Vector3};

use super::checkerboard::View;
use super::lm::{self, Residuals};
use super::CalibrateError;

/// The fewest views Zhang's closed form needs (two constraints per view on five unknowns).
pub const MIN_VIEWS: usize = 3;

/// Choices of the refinement.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Options {
    /// Keep `fx = fy` (OpenCV's `CALIB_FIX_ASPECT_RATIO` with ratio 1).
    pub fix_aspect_ratio: bool,
    /// Hold `k3` at zero.
    pub fix_k3: bool,
    /// Hold `p1 = p2 = 0`.
    pub zero_tangential: bool,
}

/// The outcome of Zhang's method.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Intrinsics and distortion; `rvec`, `tvec` are those of the first view.
    pub intrinsics: BrownParams,
    /// Per view: `(rvec, tvec)` (mm, the target's frame to the camera).
    pub extrinsics: Vec<([f64; 3], [f64; 3])>,
    /// RMS reprojection error over all corners, pixels.
    pub rms: f64,
    /// RMS per view, pixels.
    pub per_view_rms: Vec<f64>,
    /// Residual evaluations of the refinement.
    pub evaluations: usize,
    /// Whether the refinement reported convergence.
    pub converged: bool,
}

impl Calibration {
    /// The full camera of view `k` (intrinsics with that view's pose).
    pub fn camera_for_view(&self, k: usize) -> Option<BrownParams> {
        let (rvec, tvec) = *self.extrinsics.get(k)?;
        Some(BrownParams {
            rvec,
            tvec,
            ..self.intrinsics
        })
    }
}

const METHOD: &str = "Zhang";

fn degenerate(reason: impl Into<String>) -> CalibrateError {
    CalibrateError::Degenerate {
        method: METHOD,
        reason: reason.into(),
    }
}

/// Normalising similarity of 2D points: centroid to the origin, mean distance `sqrt(2)`.
fn normaliser(pts: &[[f64; 2]]) -> Matrix3<f64> {
    let n = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p[0] / n, a.1 + p[1] / n));
    let d = pts
        .iter()
        .map(|p| (p[0] - mx).hypot(p[1] - my))
        .sum::<f64>()
        / n;
    let s = if d > 0.0 { 2f64.sqrt() / d } else { 1.0 };
    Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
}

/// The homography from target-plane points to image points (normalised DLT).
pub fn homography(plane: &[[f64; 2]], image: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = plane.len();
    if n < 4 || image.len() != n {
        return None;
    }
    let (tw, ti) = (normaliser(plane), normaliser(image));
    let mut a = DMatrix::zeros(2 * n, 9);
    for k in 0..n {
        let w = tw * Vector3::new(plane[k][0], plane[k][1], 1.0);
        let i = ti * Vector3::new(image[k][0], image[k][1], 1.0);
        let (x, y) = (w.x / w.z, w.y / w.z);
        let (u, v) = (i.x / i.z, i.y / i.z);
        let r = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let s = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for c in 0..9 {
            a[(2 * k, c)] = r[c];
            a[(2 * k + 1, c)] = s[c];
        }
    }
    // The null vector of A: the eigenvector of AᵀA of the smallest eigenvalue.
    let ata = a.transpose() * &a;
    let eig = ata.symmetric_eigen();
    let (kmin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let h = eig.eigenvectors.column(kmin);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let hm = ti.try_inverse()? * hn * tw;
    let scale = hm[(2, 2)];
    (scale.abs() > 1e-300).then(|| hm / scale)
}

/// Zhang's `v_ij` of a homography (columns `i`, `j`, 0-based).
fn v_ij(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 6] {
    let (hi, hj) = (h.column(i), h.column(j));
    [
        hi[0] * hj[0],
        hi[0] * hj[1] + hi[1] * hj[0],
        hi[1] * hj[1],
        hi[2] * hj[0] + hi[0] * hj[2],
        hi[2] * hj[1] + hi[1] * hj[2],
        hi[2] * hj[2],
    ]
}

/// Closed-form intrinsics `(fx, fy, cx, cy)` from the homographies (Zhang, appendix B).
fn closed_form(hs: &[Matrix3<f64>]) -> Result<(f64, f64, f64, f64), CalibrateError> {
    let mut v = DMatrix::zeros(2 * hs.len(), 6);
    for (k, h) in hs.iter().enumerate() {
        let v12 = v_ij(h, 0, 1);
        let v11 = v_ij(h, 0, 0);
        let v22 = v_ij(h, 1, 1);
        for c in 0..6 {
            v[(2 * k, c)] = v12[c];
            v[(2 * k + 1, c)] = v11[c] - v22[c];
        }
    }
    let eig = (v.transpose() * &v).symmetric_eigen();
    let (kmin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .ok_or_else(|| degenerate("no homographies"))?;
    let b = eig.eigenvectors.column(kmin);
    let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
    let den = b11 * b22 - b12 * b12;
    let v0 = (b12 * b13 - b11 * b23) / den;
    let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
    let alpha2 = lambda / b11;
    let beta2 = lambda * b11 / den;
    if !(alpha2 > 0.0 && beta2 > 0.0 && alpha2.is_finite() && beta2.is_finite()) {
        return Err(degenerate(
            "the views do not determine the intrinsics (the target is seen at too similar \
             orientations, e.g. all parallel to the image plane)",
        ));
    }
    let (alpha, beta) = (alpha2.sqrt(), beta2.sqrt());
    let gamma = -b12 * alpha2 * beta / lambda;
    let u0 = gamma * v0 / beta - b13 * alpha2 / lambda;
    Ok((alpha, beta, u0, v0))
}

/// `rvec`, `tvec` of a view from its homography and the intrinsics (Zhang, section 3.1).
fn pose(h: &Matrix3<f64>, k: &Matrix3<f64>) -> Option<([f64; 3], [f64; 3])> {
    let ki = k.try_inverse()?;
    let (h1, h2, h3) = (h.column(0), h.column(1), h.column(2));
    let mut lambda = 1.0 / (ki * h1).norm();
    let t = ki * h3 * lambda;
    if t.z < 0.0 {
        lambda = -lambda;
    }
    let r1 = ki * h1 * lambda;
    let r2 = ki * h2 * lambda;
    let r3 = r1.cross(&r2);
    let m = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let t = ki * h3 * lambda;
    Some((rvec_from_rotation(&r), [t.x, t.y, t.z]))
}

/// Residual given to a corner behind the camera during the search, pixels.
const PENALTY_PX: f64 = 1e3;

struct Reprojection<'a> {
    views: &'a [View],
    opts: Options,
}

impl Reprojection<'_> {
    fn n_intr(&self) -> usize {
        if self.opts.fix_aspect_ratio {
            8
        } else {
            9
        }
    }

    fn intrinsics(&self, x: &[f64]) -> BrownParams {
        let (fx, fy, rest) = if self.opts.fix_aspect_ratio {
            (x[0], x[0], &x[1..])
        } else {
            (x[0], x[1], &x[2..])
        };
        BrownParams {
            fx,
            fy,
            cx: rest[0],
            cy: rest[1],
            k1: rest[2],
            k2: rest[3],
            p1: if self.opts.zero_tangential {
                0.0
            } else {
                rest[4]
            },
            p2: if self.opts.zero_tangential {
                0.0
            } else {
                rest[5]
            },
            k3: if self.opts.fix_k3 { 0.0 } else { rest[6] },
            rvec: [0.0; 3],
            tvec: [0.0; 3],
        }
    }
}

impl Residuals for Reprojection<'_> {
    fn params(&self) -> usize {
        self.n_intr() + 6 * self.views.len()
    }

    fn residuals(&self) -> usize {
        2 * self.views.iter().map(|v| v.corners.len()).sum::<usize>()
    }

    fn eval(&self, x: &[f64], out: &mut [f64]) {
        let k = self.intrinsics(x);
        let mut o = 0;
        for (vi, view) in self.views.iter().enumerate() {
            let e = &x[self.n_intr() + 6 * vi..self.n_intr() + 6 * vi + 6];
            let r = rotation_from_rvec([e[0], e[1], e[2]]);
            let t = Vector3::new(e[3], e[4], e[5]);
            for c in view.correspondences() {
                let pc = r * Vector3::from(c.world) + t;
                if pc.z <= 0.0 {
                    out[o] = PENALTY_PX;
                    out[o + 1] = PENALTY_PX;
                } else {
                    let (xd, yd) = k.distort_polynomial(pc.x / pc.z, pc.y / pc.z);
                    out[o] = k.fx * xd + k.cx - c.image[0];
                    out[o + 1] = k.fy * yd + k.cy - c.image[1];
                }
                o += 2;
            }
        }
    }
}

/// Calibrates from views of a planar target (see the module documentation). `image_size`
/// gives the image centre used as a fallback principal point.
pub fn calibrate(
    views: &[View],
    image_size: (u32, u32),
    opts: &Options,
) -> Result<Calibration, CalibrateError> {
    if views.len() < MIN_VIEWS {
        return Err(degenerate(format!(
            "needs at least {MIN_VIEWS} views of the target, found {}",
            views.len()
        )));
    }
    let hs = views
        .iter()
        .map(view_homography)
        .collect::<Result<Vec<_>, _>>()?;
    let problem = Reprojection { views, opts: *opts };
    let x0 = start(views, &hs, image_size, &problem)?;
    let min_step: Vec<f64> = (0..x0.len())
        .map(|i| {
            if i < problem.n_intr() {
                if i + 5 < problem.n_intr() {
                    1e-6 // focal lengths and principal point, px
                } else {
                    1e-9 // distortion coefficients
                }
            } else if (i - problem.n_intr()) % 6 < 3 {
                1e-9 // rvec
            } else {
                1e-7 // tvec, mm
            }
        })
        .collect();
    let out = lm::minimize(&problem, &x0, &min_step);
    let mut intrinsics = problem.intrinsics(&out.x);
    let extrinsics: Vec<([f64; 3], [f64; 3])> = (0..views.len())
        .map(|vi| {
            let e = &out.x[problem.n_intr() + 6 * vi..problem.n_intr() + 6 * vi + 6];
            ([e[0], e[1], e[2]], [e[3], e[4], e[5]])
        })
        .collect();
    (intrinsics.rvec, intrinsics.tvec) = extrinsics[0];
    let (rms, per_view_rms) = reprojection_rms(views, &intrinsics, &extrinsics)?;
    Ok(Calibration {
        intrinsics,
        extrinsics,
        rms,
        per_view_rms,
        evaluations: out.evaluations,
        converged: out.converged,
    })
}

/// The homography from the target plane to the image of one view.
fn view_homography(v: &View) -> Result<Matrix3<f64>, CalibrateError> {
    let c = v.correspondences();
    let plane: Vec<[f64; 2]> = c.iter().map(|p| [p.world[0], p.world[1]]).collect();
    let image: Vec<[f64; 2]> = c.iter().map(|p| p.image).collect();
    homography(&plane, &image).ok_or_else(|| {
        degenerate(format!(
            "{}: no homography from the target to the image",
            v.name
        ))
    })
}

/// The refinement's start: the closed-form intrinsics (principal point at the image centre
/// when implausible), no distortion, and each view's pose from its homography.
fn start(
    views: &[View],
    hs: &[Matrix3<f64>],
    image_size: (u32, u32),
    problem: &Reprojection<'_>,
) -> Result<Vec<f64>, CalibrateError> {
    let (mut fx, mut fy, mut cx, mut cy) = closed_form(hs)?;
    let (w, h) = (f64::from(image_size.0), f64::from(image_size.1));
    if !(cx > 0.0 && cx < w && cy > 0.0 && cy < h) {
        // An implausible principal point from nearly degenerate views: start at the centre.
        (cx, cy) = (w / 2.0, h / 2.0);
    }
    if problem.opts.fix_aspect_ratio {
        let f = 0.5 * (fx + fy);
        (fx, fy) = (f, f);
    }
    let kmat = Matrix3::new(fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0);
    let mut x0 = if problem.opts.fix_aspect_ratio {
        vec![fx, cx, cy]
    } else {
        vec![fx, fy, cx, cy]
    };
    x0.extend([0.0; 5]);
    for (v, h) in views.iter().zip(hs) {
        let (r, t) = pose(h, &kmat)
            .ok_or_else(|| degenerate(format!("{}: cannot recover the view's pose", v.name)))?;
        x0.extend(r);
        x0.extend(t);
    }
    Ok(x0)
}

/// The RMS reprojection error over all corners and per view, with the camera model itself
/// (its domain checked).
fn reprojection_rms(
    views: &[View],
    intrinsics: &BrownParams,
    extrinsics: &[([f64; 3], [f64; 3])],
) -> Result<(f64, Vec<f64>), CalibrateError> {
    let mut per_view_rms = Vec::with_capacity(views.len());
    let (mut ss, mut n) = (0.0, 0usize);
    for (v, (r, t)) in views.iter().zip(extrinsics) {
        let cam = BrownCamera::new(BrownParams {
            rvec: *r,
            tvec: *t,
            ..*intrinsics
        })
        .map_err(|e| CalibrateError::Failed {
            method: METHOD,
            reason: e.to_string(),
        })?;
        let mut vs = 0.0;
        for c in v.correspondences() {
            let q = cam
                .project(Point3::from(c.world))
                .ok_or_else(|| CalibrateError::Failed {
                    method: METHOD,
                    reason: format!(
                        "{}: a corner falls outside the lens model's domain or behind the camera",
                        v.name
                    ),
                })?;
            vs += (q.x - c.image[0]).powi(2) + (q.y - c.image[1]).powi(2);
        }
        per_view_rms.push((vs / v.corners.len() as f64).sqrt());
        ss += vs;
        n += v.corners.len();
    }
    Ok(((ss / n.max(1) as f64).sqrt(), per_view_rms))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::checkerboard::Pattern;

    fn truth() -> BrownParams {
        BrownParams {
            fx: 540.0,
            fy: 536.0,
            cx: 330.0,
            cy: 245.0,
            k1: -0.25,
            k2: 0.08,
            p1: 0.001,
            p2: -0.0005,
            k3: 0.0,
            rvec: [0.0; 3],
            tvec: [0.0; 3],
        }
    }

    /// Synthetic views of a 9x6 board (25 mm) from several poses, exact corners.
    fn views(k: &BrownParams) -> Vec<View> {
        let pattern = Pattern {
            cols: 9,
            rows: 6,
            square: 25.0,
        };
        let poses = [
            ([0.3, 0.2, 0.05], [-100.0, -60.0, 420.0]),
            ([-0.25, 0.35, -0.1], [-90.0, -70.0, 450.0]),
            ([0.1, -0.4, 0.2], [-80.0, -50.0, 400.0]),
            ([0.45, 0.05, -0.3], [-110.0, -40.0, 480.0]),
            ([-0.1, -0.2, 1.4], [20.0, -120.0, 430.0]),
        ];
        poses
            .iter()
            .enumerate()
            .map(|(i, (r, t))| {
                let cam = BrownCamera::new(BrownParams {
                    rvec: *r,
                    tvec: *t,
                    ..*k
                })
                .unwrap();
                let corners = (0..54)
                    .map(|c| {
                        let q = cam
                            .project(Point3::new(
                                (c % 9) as f64 * 25.0,
                                (c / 9) as f64 * 25.0,
                                0.0,
                            ))
                            .unwrap();
                        [q.x, q.y]
                    })
                    .collect();
                View {
                    name: format!("v{i}"),
                    image_size: (640, 480),
                    corners,
                    pattern,
                }
            })
            .collect()
    }

    #[test]
    fn recovers_a_known_camera() {
        let k = truth();
        let cal = calibrate(&views(&k), (640, 480), &Options::default()).unwrap();
        let c = cal.intrinsics;
        assert!(cal.rms < 1e-6, "{cal:?}");
        assert!(
            (c.fx - k.fx).abs() < 1e-4 && (c.fy - k.fy).abs() < 1e-4,
            "{c:?}"
        );
        assert!(
            (c.cx - k.cx).abs() < 1e-4 && (c.cy - k.cy).abs() < 1e-4,
            "{c:?}"
        );
        assert!(
            (c.k1 - k.k1).abs() < 1e-6 && (c.p2 - k.p2).abs() < 1e-7,
            "{c:?}"
        );
        let back = cal.camera_for_view(1).unwrap();
        assert!((back.tvec[2] - 450.0).abs() < 1e-4);
    }

    #[test]
    fn too_few_or_parallel_views_are_refused() {
        let v = views(&truth());
        let e = calibrate(&v[..2], (640, 480), &Options::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "Zhang: needs at least 3 views of the target, found 2"
        );
        // Three views of the target parallel to the image plane, only shifted.
        let k = truth();
        let mut flat = Vec::new();
        for (i, t) in [
            [-100.0, -60.0, 420.0],
            [-80.0, -50.0, 450.0],
            [-120.0, -70.0, 400.0],
        ]
        .iter()
        .enumerate()
        {
            let mut vv = views(&k).remove(0);
            let cam = BrownCamera::new(BrownParams {
                rvec: [0.0, 0.0, 0.0],
                tvec: *t,
                ..k
            })
            .unwrap();
            vv.corners = (0..54)
                .map(|c| {
                    let q = cam
                        .project(Point3::new(
                            (c % 9) as f64 * 25.0,
                            (c / 9) as f64 * 25.0,
                            0.0,
                        ))
                        .unwrap();
                    [q.x, q.y]
                })
                .collect();
            vv.name = format!("flat{i}");
            flat.push(vv);
        }
        let e = calibrate(&flat, (640, 480), &Options::default());
        assert!(e.is_err(), "{e:?}");
    }
}
