//! The accuracy and speed figures of the calibration methods, computed on the reference data:
//! Willson's coplanar set against its truth, synthetic non-coplanar sets against theirs, the
//! real coplanar set's residuals, the OpenCV checkerboard views against OpenCV's own result,
//! and the time to calibrate 300 points, each with its target. `freespace calibrate check`
//! prints them; the tests hold the tolerances.
//!
//! Here live the targets ([`tolerance`]) and the computations of each figure; [`figures`]
//! gathers them all into [`Figures`] (serialisable, with the verdicts) and `text` renders
//! them as the report. May use the rest of [`crate::calibrate`]; nothing here prints.

use std::path::Path;
use std::time::Instant;

use freespace_core::camera::{Camera, Sensor, TsaiCamera, TsaiParams};

use super::points;
use super::synthetic::{self, SyntheticSet};
use super::tsai::{self, Method, Setup};
use super::{report, CalibrateError, Correspondence};

mod figures;
mod text;

pub use figures::*;

/// Targets for a calibration against its truth.
pub mod tolerance {
    /// `f` and `Tz`: relative error.
    pub const F_TZ_REL: f64 = 0.005;
    /// `Tx`, `Ty`: absolute error, mm.
    pub const TXY_MM: f64 = 1.0;
    /// Angles (of the rotation between estimate and truth, and each of Rx Ry Rz), degrees.
    pub const ANGLE_DEG: f64 = 0.05;
    /// `kappa1`: relative error.
    pub const KAPPA_REL: f64 = 0.03;
    /// Non-coplanar: the residual RMS may exceed the truth's by this share.
    pub const RMS_EXCESS: f64 = 0.01;
}

/// An estimate compared with the truth on the same data.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TruthComparison {
    /// `|f / f_true - 1|`.
    pub f_rel: f64,
    /// `|Tz / Tz_true - 1|`.
    pub tz_rel: f64,
    /// `|Tx - Tx_true|`, mm.
    pub tx_mm: f64,
    /// `|Ty - Ty_true|`, mm.
    pub ty_mm: f64,
    /// Largest of `|Rx - Rx_true|`, `|Ry - Ry_true|`, `|Rz - Rz_true|`, degrees.
    pub angle_deg: f64,
    /// `|kappa1 / kappa1_true - 1|`.
    pub kappa_rel: f64,
    /// `|sx - sx_true|`.
    pub sx_abs: f64,
    /// `|Cx - Cx_true|`, `|Cy - Cy_true|` (the larger), pixels.
    pub c_px: f64,
    /// RMS image residual of the estimate, pixels.
    pub rms: f64,
    /// RMS image residual of the true parameters on the same data, pixels.
    pub true_rms: f64,
    /// `|(f / Tz) / (f_true / Tz_true) - 1|`: the magnification, which weak-perspective data
    /// determine far better than `f` and `Tz` apart.
    pub ratio_rel: f64,
    /// Standard error of `f` relative to `f` (from the calibration's covariance), if known.
    pub f_se_rel: Option<f64>,
}

impl TruthComparison {
    /// Compares `est` with `truth` on `points`; `se` are the estimate's standard errors.
    pub fn new(
        est: &TsaiParams,
        se: Option<&TsaiParams>,
        truth: &TsaiParams,
        points: &[Correspondence],
    ) -> Self {
        let ang = |a: f64, b: f64| {
            let d = (a - b).rem_euclid(2.0 * std::f64::consts::PI);
            d.min(2.0 * std::f64::consts::PI - d).to_degrees()
        };
        let rms_of =
            |p: &TsaiParams| TsaiCamera::new(*p).map_or(f64::INFINITY, |c| report::rms(&c, points));
        TruthComparison {
            f_rel: (est.f / truth.f - 1.0).abs(),
            tz_rel: (est.tz / truth.tz - 1.0).abs(),
            tx_mm: (est.tx - truth.tx).abs(),
            ty_mm: (est.ty - truth.ty).abs(),
            angle_deg: ang(est.rx, truth.rx)
                .max(ang(est.ry, truth.ry))
                .max(ang(est.rz, truth.rz)),
            kappa_rel: if truth.kappa1 == 0.0 {
                est.kappa1.abs()
            } else {
                (est.kappa1 / truth.kappa1 - 1.0).abs()
            },
            sx_abs: (est.sx - truth.sx).abs(),
            c_px: (est.cx - truth.cx).abs().max((est.cy - truth.cy).abs()),
            rms: rms_of(est),
            true_rms: rms_of(truth),
            ratio_rel: ((est.f / est.tz) / (truth.f / truth.tz) - 1.0).abs(),
            f_se_rel: se.map(|s| s.f / est.f),
        }
    }

    /// Whether the parameter tolerances hold ([`tolerance`], all but the RMS).
    pub fn parameters_pass(&self) -> bool {
        use tolerance::*;
        self.f_rel <= F_TZ_REL
            && self.tz_rel <= F_TZ_REL
            && self.tx_mm <= TXY_MM
            && self.ty_mm <= TXY_MM
            && self.angle_deg <= ANGLE_DEG
            && self.kappa_rel <= KAPPA_REL
    }

    /// One line: every difference and both RMS.
    pub fn line(&self) -> String {
        format!(
            "f {:.4}%{}, Tz {:.4}%, f/Tz {:.4}%, Tx {:.4} mm, Ty {:.4} mm, angles {:.5} deg, \
             kappa1 {:.3}%, sx {:.2e}, Cx/Cy {:.3} px; RMS {:.5} px vs true {:.5} px ({:+.3}%)",
            100.0 * self.f_rel,
            self.f_se_rel.map_or_else(String::new, |s| format!(
                " (standard error {:.2}%)",
                100.0 * s
            )),
            100.0 * self.tz_rel,
            100.0 * self.ratio_rel,
            self.tx_mm,
            self.ty_mm,
            self.angle_deg,
            100.0 * self.kappa_rel,
            self.sx_abs,
            self.c_px,
            self.rms,
            self.true_rms,
            100.0 * (self.rms / self.true_rms - 1.0)
        )
    }
}

/// Setup of Willson's coplanar set: Photometrics Star I constants, initial principal point at
/// the centre of its 576 x 384 image.
pub fn willson_cc_setup() -> Setup {
    Setup {
        sensor: Sensor::square(576.0, 0.023),
        cx: 288.0,
        cy: 192.0,
        sx: 1.0,
    }
}

/// Setup of the real coplanar set (its `testData.m`): `Ncx = Nfx = 1`, `dx = dy = 0.0044708`
/// mm, `sx = 1`, principal point `(785.835, 642.75)` from a separate calibration.
pub fn simonwan_setup() -> Setup {
    Setup {
        sensor: Sensor {
            ncx: 1.0,
            nfx: 1.0,
            dx: 0.0044708,
            dy: 0.0044708,
            dpx: 0.0044708,
            dpy: 0.0044708,
        },
        cx: 785.835,
        cy: 642.75,
        sx: 1.0,
    }
}

/// Result of Willson's coplanar set.
#[derive(Debug, Clone)]
pub struct CoplanarFigures {
    /// The calibration.
    pub calibration: tsai::Calibration,
    /// Against the truth.
    pub comparison: TruthComparison,
}

/// Calibrates Willson's coplanar set (`cc_cd_regenerated.dat` in `dir`) and compares with its
/// truth.
pub fn willson_coplanar(dir: &Path) -> Result<CoplanarFigures, CalibrateError> {
    let pts = points::read_willson(&dir.join("cc_cd_regenerated.dat"))?;
    let calibration = tsai::calibrate(&pts, &willson_cc_setup(), Method::Coplanar)?;
    let comparison = TruthComparison::new(
        &calibration.params,
        calibration.std_errors.as_ref(),
        &synthetic::willson_cc_truth(),
        &pts,
    );
    Ok(CoplanarFigures {
        calibration,
        comparison,
    })
}

/// The RMS image residual (pixels) along the `f / Tz` valley of a coplanar calibration: for
/// each `f` in `fs` every other parameter is refit with `f` held ([`tsai::refit`]). A flat
/// profile whose bottom is away from the truth says the data, not the solver, place `f`.
pub fn f_profile(
    points: &[Correspondence],
    cal: &tsai::Calibration,
    fs: &[f64],
) -> Vec<(f64, f64)> {
    fs.iter()
        .map(|&f| {
            let how = tsai::Refit {
                fixed_f: Some(f),
                ..tsai::Refit::default()
            };
            let (p, _) = tsai::refit(points, &cal.params, cal.method, how);
            let rms = TsaiCamera::new(p).map_or(f64::INFINITY, |c| report::rms(&c, points));
            (f, rms)
        })
        .collect()
}

/// How the coplanar estimate of `f` scatters over realisations of the noise of Willson's
/// coplanar set ([`synthetic::willson_cc_like`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Spread {
    /// Realisations calibrated.
    pub runs: usize,
    /// Realisations the calibration refused or failed.
    pub failed: usize,
    /// Mean of `f / f_true - 1`.
    pub mean_rel: f64,
    /// Standard deviation of `f / f_true - 1`.
    pub std_rel: f64,
    /// Realisations with `|f / f_true - 1|` within [`tolerance::F_TZ_REL`].
    pub within: usize,
}

/// Calibrates `runs` realisations of Willson's coplanar set (seeds `seed..seed + runs`) and
/// returns the scatter of `f`: the accuracy any estimator of this kind can promise on such data.
pub fn willson_cc_spread(runs: usize, seed: u64) -> Spread {
    let truth = synthetic::willson_cc_truth();
    let rel: Vec<f64> = (0..runs as u64)
        .filter_map(|k| {
            let pts = synthetic::willson_cc_like(seed + k);
            tsai::calibrate(&pts, &willson_cc_setup(), Method::Coplanar)
                .ok()
                .map(|c| c.params.f / truth.f - 1.0)
        })
        .collect();
    let n = rel.len().max(1) as f64;
    let mean_rel = rel.iter().sum::<f64>() / n;
    let std_rel =
        (rel.iter().map(|r| (r - mean_rel).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    Spread {
        runs,
        failed: runs - rel.len(),
        mean_rel,
        std_rel,
        within: rel
            .iter()
            .filter(|r| r.abs() <= tolerance::F_TZ_REL)
            .count(),
    }
}

/// One synthetic non-coplanar set, its calibration and the comparison with its truth.
pub type NoncoplanarFigure = (SyntheticSet, tsai::Calibration, TruthComparison);

/// Calibrates each synthetic non-coplanar set (0.02 px noise) and compares with its truth.
pub fn noncoplanar() -> Result<Vec<NoncoplanarFigure>, CalibrateError> {
    synthetic::noncoplanar_sets(0.02, 7)
        .into_iter()
        .map(|set| {
            let cal = tsai::calibrate(&set.points, &set.setup, Method::NonCoplanar)?;
            let cmp = TruthComparison::new(
                &cal.params,
                cal.std_errors.as_ref(),
                &set.truth,
                &set.points,
            );
            Ok((set, cal, cmp))
        })
        .collect()
}

/// The correspondences of the real coplanar set in `dir` (its world and image files, paired
/// line by line).
pub fn simonwan_points(dir: &Path) -> Result<Vec<Correspondence>, CalibrateError> {
    points::read_split(
        &dir.join("world_points_M.txt"),
        &dir.join("image_points_DSCFL3.txt"),
    )
}

/// The real coplanar set calibrated with `options` and its errors (measured on the world
/// points as the calibration models them, [`tsai::Calibration::modelled`]).
pub fn simonwan(
    dir: &Path,
    options: &tsai::Options,
) -> Result<(tsai::Calibration, report::Errors), CalibrateError> {
    let pts = simonwan_points(dir)?;
    let cal = tsai::calibrate_with(&pts, &simonwan_setup(), Method::Coplanar, options)?;
    let cam = Camera::Tsai(
        TsaiCamera::new(cal.params).map_err(|e| CalibrateError::Failed {
            method: "Tsai coplanar",
            reason: e.to_string(),
        })?,
    );
    let e = report::errors(&cam, &cal.modelled(&pts));
    Ok((cal, e))
}

/// Mean residuals (pixels, model minus image) of a calibration on a grid target by the parity
/// of the corner: `[x of even columns, x of odd columns, y of even rows, y of odd rows]`. A
/// target modelled right has them all near zero; corners off a uniform pitch show as two
/// means of opposite sign.
pub fn parity_means(cal: &tsai::Calibration, points: &[Correspondence]) -> [f64; 4] {
    let modelled = cal.modelled(points);
    let Ok(parity) = tsai::grid_parity(points) else {
        return [f64::NAN; 4];
    };
    let Ok(cam) = TsaiCamera::new(cal.params) else {
        return [f64::NAN; 4];
    };
    let res = report::residuals(&Camera::Tsai(cam), &modelled);
    let mut sum = [0.0; 4];
    let mut n = [0usize; 4];
    for (r, [ox, oy]) in res.iter().zip(&parity) {
        let Some(r) = r else { continue };
        let (kx, ky) = (usize::from(*ox), 2 + usize::from(*oy));
        sum[kx] += r[0];
        n[kx] += 1;
        sum[ky] += r[1];
        n[ky] += 1;
    }
    std::array::from_fn(|k| sum[k] / n[k].max(1) as f64)
}

/// Realisations of Willson's coplanar noise that `freespace calibrate check` calibrates.
pub const SPREAD_RUNS: usize = 200;

/// Median time (ms) of `runs` calibrations of a 300-point set of each method.
pub fn timing(runs: usize) -> Result<(f64, f64), CalibrateError> {
    let truth = synthetic::willson_cc_truth();
    let grid = synthetic::plane_grid(20, 15, 10.0, 5.0, 0.0);
    let cc = synthetic::project_grid(&truth, &grid, 0.1, 3);
    let ncc_set = synthetic::noncoplanar_sets(0.02, 9).remove(0);
    let ncc = &ncc_set.points[..300.min(ncc_set.points.len())];
    let median =
        |pts: &[Correspondence], setup: &Setup, m: Method| -> Result<f64, CalibrateError> {
            let mut times = Vec::with_capacity(runs);
            for _ in 0..runs {
                let t = Instant::now();
                tsai::calibrate(pts, setup, m)?;
                times.push(t.elapsed().as_secs_f64() * 1e3);
            }
            times.sort_by(f64::total_cmp);
            Ok(times[times.len() / 2])
        };
    Ok((
        median(&cc, &willson_cc_setup(), Method::Coplanar)?,
        median(ncc, &ncc_set.setup, Method::NonCoplanar)?,
    ))
}

#[cfg(test)]
mod tests;
