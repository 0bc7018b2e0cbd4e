//! The figures of issue 3 ("Accuracy and speed to reach"), computed on the reference data:
//! Willson's coplanar set against its truth, synthetic non-coplanar sets against theirs, the
//! real coplanar set's residuals, the OpenCV checkerboard views against OpenCV's own result,
//! and the time to calibrate 300 points. `freespace calibrate check` prints them; the tests
//! hold the tolerances.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use freespace_core::camera::{rotation_from_rpy, Camera, Sensor, TsaiCamera, TsaiParams};

use super::opencv;
use super::points;
use super::synthetic::{self, SyntheticSet};
use super::tsai::{self, Method, Setup};
use super::zhang;
use super::{checkerboard, report, CalibrateError, Correspondence};

/// Tolerances of the issue for a calibration against its truth.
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

    /// Whether the parameter tolerances of the issue hold.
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
#[derive(Debug, Clone, Copy, PartialEq)]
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

/// Runs every check and returns the text `freespace calibrate check` prints. `shared` is the
/// folder of the shared data sets (`None`: those figures are skipped and say so).
pub fn run(shared: Option<&Path>) -> Result<String, CalibrateError> {
    let mut s = String::new();
    let _ = writeln!(s, "== Tsai coplanar: Willson's set (tsai-willson-cc-regenerated), 100 points, truth from csyn.c");
    match shared
        .map(|d| d.join("tsai-willson-cc-regenerated"))
        .filter(|d| d.is_dir())
    {
        Some(dir) => {
            let fig = willson_coplanar(&dir)?;
            s += &report::tsai_text(&fig.calibration.params);
            let _ = writeln!(s, "  vs truth: {}", fig.comparison.line());
            let _ = writeln!(
                s,
                "  tolerances (f, Tz 0.5%, Tx, Ty 1 mm, angles 0.05 deg, kappa1 3%, RMS <= true): {}",
                pass(fig.comparison.parameters_pass() && fig.comparison.rms <= fig.comparison.true_rms)
            );
            let c = &fig.comparison;
            let cal = &fig.calibration;
            let _ = writeln!(
                s,
                "  refinement: converged {}, {} residual evaluations",
                if cal.converged { "yes" } else { "NO" },
                cal.evaluations
            );
            let pts = points::read_willson(&dir.join("cc_cd_regenerated.dat"))?;
            let truth = synthetic::willson_cc_truth();
            let mut fs: Vec<f64> = [0.94, 0.97, 1.0, 1.03, 1.06]
                .iter()
                .map(|k| k * truth.f)
                .chain([cal.params.f])
                .collect();
            fs.sort_by(f64::total_cmp);
            let profile: Vec<String> = f_profile(&pts, cal, &fs)
                .iter()
                .map(|(f, rms)| {
                    let tag = if *f == truth.f {
                        " (truth)"
                    } else if *f == cal.params.f {
                        " (estimate)"
                    } else {
                        ""
                    };
                    format!("f {f:.1}{tag}: {rms:.5}")
                })
                .collect();
            let _ = writeln!(
                s,
                "  RMS px along the f/Tz valley (f held, the rest refit):\n    {}",
                profile.join(", ")
            );
            let (pw, _) = tsai::refit(
                &pts,
                &cal.params,
                Method::Coplanar,
                tsai::Refit {
                    sensor_plane_error: true,
                    ..tsai::Refit::default()
                },
            );
            let cw = TruthComparison::new(&pw, None, &truth, &pts);
            let _ = writeln!(
                s,
                "  with Willson's error measure (undistorted sensor plane, cc_full_optimization) instead:\n    {}",
                cw.line()
            );
            let spread = willson_cc_spread(SPREAD_RUNS, 1);
            let _ = writeln!(
                s,
                "  f over {} realisations of csyn.c's noise (0.04 mm target, 0.02 px image), same truth: \
                 mean {:+.2}%, std {:.2}%, within 0.5%: {} ({} refused)",
                spread.runs,
                100.0 * spread.mean_rel,
                100.0 * spread.std_rel,
                spread.within,
                spread.failed
            );
            if c.f_rel > tolerance::F_TZ_REL {
                let _ = writeln!(
                    s,
                    "  f and Tz: the data determine them to {:.1}% (standard error) or {:.1}% (scatter over realisations)\n  \
                     only: a 0.2 m target at 6.6 m is nearly orthographic. The truth's f costs more RMS than the \
                     estimate's,\n  so 0.5% is out of reach of a least-squares fit on this set; f/Tz is right to {:.3}%, \
                     and the other\n  tolerances and the RMS hold: {}",
                    100.0 * c.f_se_rel.unwrap_or(f64::NAN),
                    100.0 * spread.std_rel,
                    100.0 * c.ratio_rel,
                    pass(
                        c.tx_mm <= tolerance::TXY_MM
                            && c.ty_mm <= tolerance::TXY_MM
                            && c.angle_deg <= tolerance::ANGLE_DEG
                            && c.kappa_rel <= tolerance::KAPPA_REL
                            && c.rms <= c.true_rms
                    )
                );
            }
        }
        None => s += "  skipped: data set not found\n",
    }

    let _ = writeln!(
        s,
        "\n== Tsai non-coplanar: synthetic sets, 0.02 px noise, known truth"
    );
    for (set, cal, cmp) in noncoplanar()? {
        let _ = writeln!(s, "  {} ({} points):", set.name, set.points.len());
        let _ = writeln!(s, "    vs truth: {}", cmp.line());
        let _ = writeln!(
            s,
            "    tolerances (as coplanar, RMS <= 1.01 x true): {}  [evaluations {}]",
            pass(cmp.parameters_pass() && cmp.rms <= cmp.true_rms * (1.0 + tolerance::RMS_EXCESS)),
            cal.evaluations
        );
    }

    let _ = writeln!(
        s,
        "\n== Tsai coplanar: real set (tsai-real-coplanar-simonwan), 468 points, 1 px quantisation"
    );
    match shared
        .map(|d| d.join("tsai-real-coplanar-simonwan"))
        .filter(|d| d.is_dir())
    {
        Some(dir) => {
            let pts = simonwan_points(&dir)?;
            let (cal0, e0) = simonwan(&dir, &tsai::Options::default())?;
            let m0 = parity_means(&cal0, &pts);
            let _ = writeln!(
                s,
                "  world file as published (corners on one uniform pitch of 14.985 mm): RMS {:.4} px, max {:.4} px\n  \
                 mean residual x: even columns {:+.3} px, odd {:+.3} px; y: even rows {:+.3} px, odd {:+.3} px",
                e0.distorted.rms, e0.distorted.max, m0[0], m0[1], m0[2], m0[3]
            );
            let _ = writeln!(
                s,
                "  The residuals alternate from corner to corner: the image spacing alternates too (61, 68, 60, 65 px\n  \
                 along the first row), as the two edges of separate squares narrower than their gaps do. The target\n  \
                 as a grid of separate squares, the odd corners' offsets estimated with the camera:"
            );
            let (cal, e) = simonwan(
                &dir,
                &tsai::Options {
                    square_target: true,
                },
            )?;
            s += &report::tsai_text(&cal.params);
            if let Some(o) = cal.square_offsets {
                let se = o.std_errors.unwrap_or([f64::NAN; 2]);
                let _ = writeln!(
                    s,
                    "  odd corners moved by dx = {:.3} mm (+-{:.3}), dy = {:.3} mm (+-{:.3}): squares {:.3} x {:.3} mm at a \
                     {:.3} x {:.3} mm pitch",
                    o.dx,
                    se[0],
                    o.dy,
                    se[1],
                    o.pitch[0] + o.dx,
                    o.pitch[1] + o.dy,
                    2.0 * o.pitch[0],
                    2.0 * o.pitch[1]
                );
            }
            s += &report::errors_text(&e);
            let m = parity_means(&cal, &pts);
            let _ = writeln!(
                s,
                "  mean residual x: even columns {:+.3} px, odd {:+.3} px; y: even rows {:+.3} px, odd {:+.3} px",
                m[0], m[1], m[2], m[3]
            );
            let _ = writeln!(
                s,
                "  RMS {:.4} px, max {:.4} px (quantisation alone about 0.41 px RMS; under 1 px: {}), converged {}",
                e.distorted.rms,
                e.distorted.max,
                pass(e.distorted.rms < 1.0),
                if cal.converged { "yes" } else { "NO" }
            );
            let modelled = cal.modelled(&pts);
            let (p_sx, _) = tsai::refit(
                &modelled,
                &cal.params,
                Method::Coplanar,
                tsai::Refit {
                    refine_sx: true,
                    ..tsai::Refit::default()
                },
            );
            let rms_sx =
                TsaiCamera::new(p_sx).map_or(f64::INFINITY, |c| report::rms(&c, &modelled));
            let _ = writeln!(
                s,
                "  what is left is the model's: with sx refined too (Willson's coplanar method holds it) the RMS is\n  \
                 {rms_sx:.4} px, but with sx = {:.4}, f = {:.3} mm, Cx = {:.1}, Cy = {:.1} px: one view of a plane does not\n  \
                 pin the intrinsics, and square pixels with the distortion centred on the principal point fit to {:.2} px",
                p_sx.sx,
                p_sx.f,
                p_sx.cx,
                p_sx.cy,
                e.distorted.rms
            );
        }
        None => s += "  skipped: data set not found\n",
    }

    let _ = writeln!(s, "\n== Checkerboard: OpenCV sample views (opencv-chessboard), 9x6 inner corners, 25 mm squares");
    match shared
        .map(|d| d.join("opencv-chessboard"))
        .filter(|d| d.is_dir())
    {
        Some(dir) => s += &checkerboard_figures(&dir)?,
        None => s += "  skipped: data set not found\n",
    }

    let _ = writeln!(s, "\n== Speed: 300 points, one core, median of 21 runs");
    let (cc, ncc) = timing(21)?;
    let _ = writeln!(
        s,
        "  coplanar {cc:.2} ms, non-coplanar {ncc:.2} ms (target under 50 ms: {}){}",
        pass(cc < 50.0 && ncc < 50.0),
        if cfg!(debug_assertions) {
            "  [debug build: use --release for the figure]"
        } else {
            ""
        }
    );
    Ok(s)
}

fn pass(ok: bool) -> &'static str {
    if ok {
        "PASS"
    } else {
        "FAIL"
    }
}

/// Detects the board in the OpenCV sample views, calibrates with Zhang's method (aspect ratio
/// fixed, as OpenCV's reference run) and with Tsai coplanar per view, and compares with
/// OpenCV's result stored beside the images.
pub fn checkerboard_figures(dir: &Path) -> Result<String, CalibrateError> {
    let mut s = String::new();
    let reference = opencv::read_file(&dir.join("left_intrinsics.yml"))?;
    let images: Vec<_> = opencv::read_file(&dir.join("calibration.yml"))?
        .strings("images")
        .into_iter()
        .map(|n| dir.join(n))
        .collect();
    let pattern = checkerboard::Pattern {
        cols: 9,
        rows: 6,
        square: 25.0,
    };
    let t = Instant::now();
    let views = checkerboard::detect_all(&images, &pattern, &mut |w| {
        let _ = writeln!(s, "  warning: {w}");
    })?;
    let detect_ms = t.elapsed().as_secs_f64() * 1e3;
    let _ = writeln!(
        s,
        "  board found in {} of {} images ({:.0} ms)",
        views.len(),
        images.len(),
        detect_ms
    );
    let opts = zhang::Options {
        fix_aspect_ratio: true,
        ..zhang::Options::default()
    };
    let size = views.first().map_or((640, 480), |v| v.image_size);
    let cal = zhang::calibrate(&views, size, &opts)?;
    let k = &cal.intrinsics;
    let _ = writeln!(
        s,
        "  Zhang + Brown-Conrady (fx = fy, as OpenCV's flags = 2):"
    );
    let _ = writeln!(
        s,
        "    fx = {:.4}, fy = {:.4}, cx = {:.4}, cy = {:.4}, k1 = {:.5}, k2 = {:.5}, p1 = {:.6}, p2 = {:.6}, k3 = {:.5}",
        k.fx, k.fy, k.cx, k.cy, k.k1, k.k2, k.p1, k.p2, k.k3
    );
    let _ = writeln!(
        s,
        "    RMS reprojection {:.4} px (OpenCV: {:.4} px)",
        cal.rms,
        reference
            .number("avg_reprojection_error")
            .unwrap_or(f64::NAN)
    );
    if let Some(m) = reference.matrix("camera_matrix") {
        let d = reference.matrix("distortion_coefficients");
        let cv = |i: usize| {
            d.as_ref()
                .and_then(|d| d.data.get(i).copied())
                .unwrap_or(f64::NAN)
        };
        let rows = [
            ("fx", k.fx, m.data[0]),
            ("fy", k.fy, m.data[4]),
            ("cx", k.cx, m.data[2]),
            ("cy", k.cy, m.data[5]),
            ("k1", k.k1, cv(0)),
            ("k2", k.k2, cv(1)),
            ("p1", k.p1, cv(2)),
            ("p2", k.p2, cv(3)),
            ("k3", k.k3, cv(4)),
        ];
        let _ = writeln!(s, "    difference to OpenCV (ours - OpenCV):");
        for (name, ours, theirs) in rows {
            let _ = writeln!(
                s,
                "      {name}: {ours:>12.6} - {theirs:>12.6} = {:+.6}{}",
                ours - theirs,
                if theirs.abs() > 1.0 {
                    format!(" ({:+.3}%)", 100.0 * (ours / theirs - 1.0))
                } else {
                    String::new()
                }
            );
        }
    }
    let per_view: Vec<String> = cal.per_view_rms.iter().map(|r| format!("{r:.3}")).collect();
    let _ = writeln!(s, "    per-view RMS: {}", per_view.join(" "));

    let _ = writeln!(s, "  Tsai coplanar per view (Ncx = Nfx = 640, dx = dy = 1/fx_opencv mm: f in mm = f in px / fx_opencv):");
    let sensor = Sensor::square(f64::from(size.0), 1.0 / 535.915_733_961_632);
    let setup = Setup {
        sensor,
        cx: f64::from(size.0) / 2.0,
        cy: f64::from(size.1) / 2.0,
        sx: 1.0,
    };
    let mut all = Vec::new();
    for v in &views {
        match tsai::calibrate(&v.correspondences(), &setup, Method::Coplanar) {
            Ok(c) => {
                let cam = TsaiCamera::new(c.params).map_err(|e| CalibrateError::Failed {
                    method: "Tsai coplanar",
                    reason: e.to_string(),
                })?;
                let r = report::rms(&cam, &v.correspondences());
                let tilt = rotation_from_rpy(c.params.rx, c.params.ry, c.params.rz)[(2, 2)]
                    .abs()
                    .acos()
                    .to_degrees();
                let _ = writeln!(
                    s,
                    "    {}: f = {:.1} px, Cx = {:.1}, Cy = {:.1}, kappa1 = {:.4e}, tilt {:.0} deg, RMS {:.3} px",
                    v.name,
                    c.params.f / sensor.dpy,
                    c.params.cx,
                    c.params.cy,
                    c.params.kappa1,
                    tilt,
                    r
                );
                all.push(r);
            }
            Err(e) => {
                let _ = writeln!(s, "    {}: {e}", v.name);
            }
        }
    }
    if !all.is_empty() {
        let rms = (all.iter().map(|r| r * r).sum::<f64>() / all.len() as f64).sqrt();
        let _ = writeln!(
            s,
            "    RMS over the views {rms:.3} px (one kappa1 per view, no tangential terms)"
        );
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference_data;

    #[test]
    fn willson_coplanar_meets_the_tolerances() {
        let Some(dir) = reference_data::data_dir("tsai-willson-cc-regenerated") else {
            return;
        };
        let fig = willson_coplanar(&dir).unwrap();
        let c = fig.comparison;
        eprintln!("{}", report::tsai_text(&fig.calibration.params));
        eprintln!("{}", c.line());
        // The tolerances of the issue, but for f and Tz apart: at 6.6 m with a 0.2 m target the
        // data determine them to about 5% only (standard error, printed), so the check is that
        // the error is within two standard errors and that f / Tz is right.
        use tolerance::*;
        assert!(c.tx_mm <= TXY_MM && c.ty_mm <= TXY_MM, "{}", c.line());
        assert!(c.angle_deg <= ANGLE_DEG, "{}", c.line());
        assert!(c.kappa_rel <= KAPPA_REL, "{}", c.line());
        assert!(c.rms <= c.true_rms, "{}", c.line());
        let se = c.f_se_rel.expect("standard errors");
        assert!(c.f_rel <= 2.0 * se && c.tz_rel <= 2.0 * se, "{}", c.line());
        assert!(c.ratio_rel <= 0.001, "{}", c.line());
    }

    /// Why `f` and `Tz` miss 0.5% on Willson's set: the refinement converged, every start
    /// reaches the same minimum, the truth's `f` costs more on this data than the estimate's,
    /// and over realisations of the same noise `f` scatters by about 5%.
    #[test]
    fn willson_coplanar_f_is_placed_by_the_data() {
        let Some(dir) = reference_data::data_dir("tsai-willson-cc-regenerated") else {
            return;
        };
        let fig = willson_coplanar(&dir).unwrap();
        let cal = &fig.calibration;
        assert!(cal.converged, "{cal:?}");
        let pts = points::read_willson(&dir.join("cc_cd_regenerated.dat")).unwrap();
        let truth = synthetic::willson_cc_truth();
        let f = cal.params.f;

        // The same minimum from the truth, and from other initial principal points
        // (Photometrics' nominal centre and csyn.c's true one).
        let (from_truth, ok) = tsai::refit(&pts, &truth, Method::Coplanar, tsai::Refit::default());
        assert!(
            ok && (from_truth.f / f - 1.0).abs() < 1e-4,
            "{from_truth:?}"
        );
        for (cx, cy) in [(258.0, 204.0), (262.0, 212.0)] {
            let setup = Setup {
                cx,
                cy,
                ..willson_cc_setup()
            };
            let c = tsai::calibrate(&pts, &setup, Method::Coplanar).unwrap();
            assert!((c.params.f / f - 1.0).abs() < 1e-4, "{:?}", c.params);
        }

        // Along the valley the estimate is the bottom; the truth's f is higher.
        let fs = [0.97 * f, f, 1.03 * f, truth.f];
        let prof = f_profile(&pts, cal, &fs);
        eprintln!("{prof:?}");
        let at = |k: usize| prof[k].1;
        assert!(at(1) <= at(0) && at(1) <= at(2), "{prof:?}");
        assert!(at(3) > at(1), "{prof:?}");

        // Willson's own error measure misses 0.5% on this set as well.
        let (pw, ok) = tsai::refit(
            &pts,
            &cal.params,
            Method::Coplanar,
            tsai::Refit {
                sensor_plane_error: true,
                ..tsai::Refit::default()
            },
        );
        assert!(
            ok && (pw.f / truth.f - 1.0).abs() > 2.0 * tolerance::F_TZ_REL,
            "{pw:?}"
        );

        // Over realisations of the noise, f scatters far more than 0.5%; this set's error is
        // an ordinary draw.
        let spread = willson_cc_spread(60, 1);
        eprintln!("{spread:?}");
        assert_eq!(spread.failed, 0);
        assert!(spread.std_rel > 4.0 * tolerance::F_TZ_REL, "{spread:?}");
        assert!(spread.mean_rel.abs() < 0.5 * spread.std_rel, "{spread:?}");
        assert!(fig.comparison.f_rel < 2.0 * spread.std_rel, "{spread:?}");
    }

    #[test]
    fn noncoplanar_synthetic_meet_the_tolerances() {
        for (set, _, c) in noncoplanar().unwrap() {
            eprintln!("{}: {}", set.name, c.line());
            assert!(c.parameters_pass(), "{}: {}", set.name, c.line());
            assert!(c.sx_abs < 1e-4, "{}: {}", set.name, c.line());
            assert!(
                c.rms <= c.true_rms * (1.0 + tolerance::RMS_EXCESS),
                "{}: {}",
                set.name,
                c.line()
            );
        }
    }

    /// The real set: with the world file's uniform pitch the residuals alternate by the
    /// parity of the corner (the cause of the 2.3 px); with the target modelled as separate
    /// squares the RMS falls under 1 px and the alternation is gone.
    #[test]
    fn real_coplanar_set_residuals() {
        let Some(dir) = reference_data::data_dir("tsai-real-coplanar-simonwan") else {
            return;
        };
        let pts = simonwan_points(&dir).unwrap();
        assert_eq!(pts.len(), 468);
        let (cal0, e0) = simonwan(&dir, &tsai::Options::default()).unwrap();
        let m0 = parity_means(&cal0, &pts);
        eprintln!("as published: {}{m0:?}", report::errors_text(&e0));
        assert!(e0.distorted.rms > 2.0, "{e0:?}");
        assert!(m0[1] - m0[0] > 2.5 && m0[3] - m0[2] > 2.5, "{m0:?}");

        let square = tsai::Options {
            square_target: true,
        };
        let (cal, e) = simonwan(&dir, &square).unwrap();
        let m = parity_means(&cal, &pts);
        eprintln!(
            "{}{}{:?}\n{m:?}",
            report::tsai_text(&cal.params),
            report::errors_text(&e),
            cal.square_offsets
        );
        assert!(cal.converged);
        assert_eq!(e.distorted.n, 468);
        assert!(e.distorted.rms < 1.0, "{e:?}");
        assert!(
            e.distorted.rms > 0.35,
            "1 px quantised data cannot fit better: {e:?}"
        );
        assert!(m.iter().all(|v| v.abs() < 0.05), "{m:?}");
        let o = cal.square_offsets.unwrap();
        let se = o.std_errors.unwrap();
        // Squares about 14.2 mm wide at a 29.97 mm pitch, to a few hundredths of a mm.
        assert!(
            (o.dx + 0.82).abs() < 0.05 && (o.dy + 0.80).abs() < 0.05,
            "{o:?}"
        );
        assert!(se[0] < 0.05 && se[1] < 0.05, "{o:?}");
    }

    /// A square target on synthetic data: known odd-corner offsets are recovered and the
    /// camera with them; points off a uniform grid and non-coplanar data are refused.
    #[test]
    fn square_target_recovers_known_offsets() {
        let truth = synthetic::willson_cc_truth();
        let grid = synthetic::plane_grid(10, 10, 10.0, 10.0, 0.0);
        let (dx, dy) = (-1.5, 0.7);
        let moved: Vec<[f64; 3]> = grid
            .iter()
            .map(|w| {
                let (i, j) = (
                    ((w[0] - 10.0) / 10.0).round() as i64,
                    ((w[1] - 10.0) / 10.0).round() as i64,
                );
                [
                    w[0] + if i % 2 == 1 { dx } else { 0.0 },
                    w[1] + if j % 2 == 1 { dy } else { 0.0 },
                    0.0,
                ]
            })
            .collect();
        let mut pts = synthetic::project_grid(&truth, &moved, 0.0, 1);
        for (p, w) in pts.iter_mut().zip(&grid) {
            p.world = *w;
        }
        let square = tsai::Options {
            square_target: true,
        };
        let cal =
            tsai::calibrate_with(&pts, &willson_cc_setup(), Method::Coplanar, &square).unwrap();
        let o = cal.square_offsets.unwrap();
        assert!(
            (o.dx - dx).abs() < 1e-4 && (o.dy - dy).abs() < 1e-4,
            "{o:?}"
        );
        assert_eq!(o.pitch, [10.0, 10.0]);
        assert!(
            (cal.params.f / truth.f - 1.0).abs() < 1e-4,
            "{:?}",
            cal.params
        );
        let cam = TsaiCamera::new(cal.params).unwrap();
        assert!(report::rms(&cam, &cal.modelled(&pts)) < 1e-4);
        // Without the square model the same data fit far worse.
        let plain = tsai::calibrate(&pts, &willson_cc_setup(), Method::Coplanar).unwrap();
        let cam = TsaiCamera::new(plain.params).unwrap();
        assert!(report::rms(&cam, &pts) > 0.1);

        let mut off = pts.clone();
        off[3].world[0] += 3.3;
        let e = tsai::calibrate_with(&off, &willson_cc_setup(), Method::Coplanar, &square)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("uniform grid; point") && e.contains("has xw"),
            "{e}"
        );
        let ncc = synthetic::noncoplanar_sets(0.0, 1).remove(0);
        let e = tsai::calibrate_with(&ncc.points, &ncc.setup, Method::NonCoplanar, &square)
            .unwrap_err()
            .to_string();
        assert!(e.contains("square target is a coplanar target"), "{e}");
    }

    #[test]
    fn checkerboard_views_against_opencv() {
        let Some(dir) = reference_data::data_dir("opencv-chessboard") else {
            return;
        };
        let text = checkerboard_figures(&dir).unwrap();
        eprintln!("{text}");
        assert!(text.contains("board found in 13 of 13 images"), "{text}");
        let images: Vec<_> = opencv::read_file(&dir.join("calibration.yml"))
            .unwrap()
            .strings("images")
            .into_iter()
            .map(|n| dir.join(n))
            .collect();
        let pattern = checkerboard::Pattern {
            cols: 9,
            rows: 6,
            square: 25.0,
        };
        let views = checkerboard::detect_all(&images, &pattern, &mut |_| {}).unwrap();
        let opts = zhang::Options {
            fix_aspect_ratio: true,
            ..zhang::Options::default()
        };
        let cal = zhang::calibrate(&views, (640, 480), &opts).unwrap();
        let k = cal.intrinsics;
        // OpenCV: fx = fy = 535.9, cx = 342.3, cy = 235.6, RMS 0.39 px.
        assert!(cal.rms < 0.39, "{cal:?}");
        assert!((k.fx / 535.915_733_961_632 - 1.0).abs() < 0.01, "{k:?}");
        assert!(
            (k.cx - 342.283).abs() < 3.0 && (k.cy - 235.571).abs() < 3.0,
            "{k:?}"
        );
        assert!((k.k1 + 0.266).abs() < 0.03, "{k:?}");
    }
}
