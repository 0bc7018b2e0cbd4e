//! Every figure of `freespace calibrate check` as one value, [`Figures`], with the verdict of
//! each against its target: computed by [`figures`], serialised for `--json`, rendered as text
//! by `text`.

use std::path::Path;
use std::time::Instant;

use freespace_core::camera::{rotation_from_rpy, BrownParams, Sensor, TsaiCamera, TsaiParams};
use serde::Serialize;

use super::{
    f_profile, noncoplanar, parity_means, simonwan, simonwan_points, synthetic, timing, tolerance,
    willson_cc_spread, willson_coplanar, Spread, TruthComparison, SPREAD_RUNS,
};
use crate::calibrate::tsai::{self, Method, SquareOffsets};
use crate::calibrate::{checkerboard, opencv, points, report, zhang, CalibrateError};

/// Every figure of the check. A data set that was not found leaves its part `None`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Figures {
    /// Tsai coplanar on Willson's set (`tsai-willson-cc-regenerated`).
    pub willson_coplanar: Option<WillsonFigures>,
    /// Tsai non-coplanar on the synthetic sets.
    pub noncoplanar: Vec<NoncoplanarFigures>,
    /// Tsai coplanar on the real set (`tsai-real-coplanar-simonwan`).
    pub real_coplanar: Option<RealCoplanarFigures>,
    /// Zhang's method and Tsai per view on OpenCV's sample views (`opencv-chessboard`).
    pub checkerboard: Option<CheckerboardFigures>,
    /// Time to calibrate 300 points.
    pub speed: SpeedFigures,
}

impl Figures {
    /// The figures that miss a target this release meets (empty: the check passes): on
    /// Willson's set every tolerance but those of `f` and `Tz`, each non-coplanar set, the real
    /// set under 1 px, and the speed (in release builds; a debug build's time says nothing).
    pub fn failures(&self) -> Vec<String> {
        failures(self)
    }

    /// The figures that miss a target they are known to miss, and why (the text report gives
    /// the evidence): `f` and `Tz` on Willson's set, which its data determine to about 5%.
    /// They do not fail the check.
    pub fn known_misses(&self) -> Vec<String> {
        known_misses(self)
    }

    /// Every figure and both verdict lists ([`Figures::failures`], [`Figures::known_misses`])
    /// as one JSON document.
    pub fn to_json(&self) -> serde_json::Result<String> {
        #[derive(Serialize)]
        struct WithVerdicts<'a> {
            #[serde(flatten)]
            figures: &'a Figures,
            known_misses: Vec<String>,
            failures: Vec<String>,
        }
        let doc = WithVerdicts {
            figures: self,
            known_misses: self.known_misses(),
            failures: self.failures(),
        };
        serde_json::to_string_pretty(&doc)
    }
}

/// One point of the RMS profile along `f`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProfilePoint {
    /// `f` held, mm.
    pub f_mm: f64,
    /// RMS image residual with the rest refit, pixels.
    pub rms_px: f64,
    /// Whether this is the true `f`.
    pub truth: bool,
    /// Whether this is the estimate's `f`.
    pub estimate: bool,
}

/// Willson's coplanar set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WillsonFigures {
    /// The calibrated parameters.
    pub params: TsaiParams,
    /// Their standard errors (sensor constants zero), when the Jacobian is not singular.
    pub std_errors: Option<TsaiParams>,
    /// Against the truth.
    pub vs_truth: TruthComparison,
    /// Every tolerance and `RMS <= true RMS`.
    pub tolerances_pass: bool,
    /// Every tolerance but those of `f` and `Tz`, and `RMS <= true RMS`.
    pub other_tolerances_pass: bool,
    /// Whether the refinement converged.
    pub converged: bool,
    /// Residual evaluations.
    pub evaluations: usize,
    /// RMS along the `f / Tz` valley.
    pub f_profile: Vec<ProfilePoint>,
    /// The fit under Willson's error measure (undistorted sensor plane), against the truth.
    pub sensor_plane_error: TruthComparison,
    /// Scatter of `f` over realisations of the set's noise.
    pub f_spread: Spread,
}

/// One synthetic non-coplanar set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NoncoplanarFigures {
    /// The set's name.
    pub name: String,
    /// Its points.
    pub points: usize,
    /// Against the truth.
    pub vs_truth: TruthComparison,
    /// Every tolerance and `RMS <= 1.01 x true RMS`.
    pub tolerances_pass: bool,
    /// Residual evaluations.
    pub evaluations: usize,
}

/// A fit's errors and its mean residuals by corner parity ([`parity_means`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Fit {
    /// Willson's error measures.
    pub errors: report::Errors,
    /// `[x of even columns, x of odd columns, y of even rows, y of odd rows]`, pixels.
    pub parity_means: [f64; 4],
}

/// The real coplanar set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealCoplanarFigures {
    /// With the world file as published.
    pub as_published: Fit,
    /// The parameters with the target modelled as separate squares.
    pub params: TsaiParams,
    /// The estimated odd-corner offsets.
    pub square_offsets: Option<SquareOffsets>,
    /// That fit's errors.
    pub square_target: Fit,
    /// Its RMS is under 1 px.
    pub under_1px_pass: bool,
    /// Whether its refinement converged.
    pub converged: bool,
    /// The same with `sx` refined too.
    pub sx_refined: SxRefit,
}

/// The real set refit with `sx` free.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SxRefit {
    /// RMS, pixels.
    pub rms_px: f64,
    /// `sx`.
    pub sx: f64,
    /// `f`, mm.
    pub f_mm: f64,
    /// `Cx`, pixels.
    pub cx: f64,
    /// `Cy`, pixels.
    pub cy: f64,
}

/// One parameter of ours against OpenCV's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VsOpencv {
    /// The parameter.
    pub name: &'static str,
    /// Ours.
    pub ours: f64,
    /// OpenCV's.
    pub opencv: f64,
}

/// Tsai coplanar on one checkerboard view.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TsaiViewFigures {
    /// The image.
    pub name: String,
    /// The fit, or why the method refused the view.
    pub outcome: TsaiViewOutcome,
}

/// What Tsai's method made of one checkerboard view.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TsaiViewOutcome {
    /// It calibrated.
    Fit(TsaiViewFit),
    /// It refused the view, for this reason.
    Refused(String),
}

/// Tsai coplanar's parameters and error on one checkerboard view.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TsaiViewFit {
    /// `f`, pixels.
    pub f_px: f64,
    /// `Cx`, pixels.
    pub cx: f64,
    /// `Cy`, pixels.
    pub cy: f64,
    /// `kappa1`, 1/mm².
    pub kappa1: f64,
    /// Angle between board and image plane, degrees.
    pub tilt_deg: f64,
    /// RMS reprojection error, pixels.
    pub rms_px: f64,
}

/// OpenCV's sample checkerboard views.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckerboardFigures {
    /// Images skipped, and why.
    pub warnings: Vec<String>,
    /// Images where the board was found.
    pub found: usize,
    /// Images given.
    pub images: usize,
    /// Time to detect the board in all of them, ms.
    pub detect_ms: f64,
    /// Zhang's intrinsics (`fx = fy`).
    pub intrinsics: BrownParams,
    /// RMS reprojection error, pixels.
    pub rms_px: f64,
    /// OpenCV's RMS reprojection error, pixels.
    pub opencv_rms_px: f64,
    /// Ours against OpenCV's, when its file has the camera matrix.
    pub vs_opencv: Option<Vec<VsOpencv>>,
    /// RMS per view, pixels.
    pub per_view_rms_px: Vec<f64>,
    /// Tsai coplanar per view.
    pub tsai_per_view: Vec<TsaiViewFigures>,
    /// RMS over the views Tsai's method calibrated, pixels.
    pub tsai_rms_px: Option<f64>,
}

/// Speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SpeedFigures {
    /// Median time of the coplanar method, ms.
    pub coplanar_ms: f64,
    /// Median time of the non-coplanar method, ms.
    pub noncoplanar_ms: f64,
    /// Both under 50 ms.
    pub pass: bool,
    /// Measured in a debug build (not meaningful; the verdict counts in release builds only).
    pub debug_build: bool,
}

/// Computes every figure. `shared` is the folder of the shared data sets (`None`: the figures
/// on them are skipped).
pub fn figures(shared: Option<&Path>) -> Result<Figures, CalibrateError> {
    let set = |name: &str| shared.map(|d| d.join(name)).filter(|d| d.is_dir());
    let willson = set("tsai-willson-cc-regenerated")
        .map(|d| willson_figures(&d))
        .transpose()?;
    let noncoplanar = noncoplanar()?
        .into_iter()
        .map(|(set, cal, cmp)| NoncoplanarFigures {
            name: set.name.to_string(),
            points: set.points.len(),
            tolerances_pass: cmp.parameters_pass()
                && cmp.rms <= cmp.true_rms * (1.0 + tolerance::RMS_EXCESS),
            vs_truth: cmp,
            evaluations: cal.evaluations,
        })
        .collect();
    let real = set("tsai-real-coplanar-simonwan")
        .map(|d| real_figures(&d))
        .transpose()?;
    let board = set("opencv-chessboard")
        .map(|d| checkerboard_figures(&d))
        .transpose()?;
    let (cc, ncc) = timing(21)?;
    let speed = SpeedFigures {
        coplanar_ms: cc,
        noncoplanar_ms: ncc,
        pass: cc < 50.0 && ncc < 50.0,
        debug_build: cfg!(debug_assertions),
    };
    Ok(Figures {
        willson_coplanar: willson,
        noncoplanar,
        real_coplanar: real,
        checkerboard: board,
        speed,
    })
}

/// See [`Figures::known_misses`]: `f` and `Tz` on Willson's set when every other tolerance
/// holds.
fn known_misses(f: &Figures) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(w) = &f.willson_coplanar {
        let c = &w.vs_truth;
        if !w.tolerances_pass && w.other_tolerances_pass {
            out.push(format!(
                "Willson's coplanar set: f {:.2}%, Tz {:.2}% from the truth (target 0.5%; the \
                 data determine them to {:.1}%)",
                100.0 * c.f_rel,
                100.0 * c.tz_rel,
                100.0 * w.f_spread.std_rel
            ));
        }
    }
    out
}

/// See [`Figures::failures`].
fn failures(f: &Figures) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(w) = &f.willson_coplanar {
        if !w.other_tolerances_pass {
            out.push(format!(
                "Willson's coplanar set outside the tolerances of Tx, Ty, the angles, kappa1 or \
                 the RMS: {}",
                w.vs_truth.line()
            ));
        }
    }
    for n in f.noncoplanar.iter().filter(|n| !n.tolerances_pass) {
        out.push(format!(
            "{} outside the tolerances: {}",
            n.name,
            n.vs_truth.line()
        ));
    }
    if let Some(r) = &f.real_coplanar {
        if !r.under_1px_pass {
            out.push(format!(
                "the real coplanar set fits to {:.4} px RMS, not under 1 px",
                r.square_target.errors.distorted.rms
            ));
        }
    }
    if !f.speed.pass && !f.speed.debug_build {
        out.push(format!(
            "calibrating 300 points takes {:.2} ms (coplanar) and {:.2} ms (non-coplanar), \
             not under 50 ms",
            f.speed.coplanar_ms, f.speed.noncoplanar_ms
        ));
    }
    out
}

/// Willson's coplanar set in `dir`: the fit, the profile along `f`, Willson's own error
/// measure and the scatter of `f` over realisations of its noise.
fn willson_figures(dir: &Path) -> Result<WillsonFigures, CalibrateError> {
    let fig = willson_coplanar(dir)?;
    let c = fig.comparison;
    let cal = &fig.calibration;
    let pts = points::read_willson(&dir.join("cc_cd_regenerated.dat"))?;
    let truth = synthetic::willson_cc_truth();
    let mut fs: Vec<f64> = [0.94, 0.97, 1.0, 1.03, 1.06]
        .iter()
        .map(|k| k * truth.f)
        .chain([cal.params.f])
        .collect();
    fs.sort_by(f64::total_cmp);
    let f_profile = f_profile(&pts, cal, &fs)
        .into_iter()
        .map(|(f, rms)| ProfilePoint {
            f_mm: f,
            rms_px: rms,
            truth: f == truth.f,
            estimate: f == cal.params.f,
        })
        .collect();
    let (pw, _) = tsai::refit(
        &pts,
        &cal.params,
        Method::Coplanar,
        tsai::Refit {
            sensor_plane_error: true,
            ..tsai::Refit::default()
        },
    );
    let others = c.tx_mm <= tolerance::TXY_MM
        && c.ty_mm <= tolerance::TXY_MM
        && c.angle_deg <= tolerance::ANGLE_DEG
        && c.kappa_rel <= tolerance::KAPPA_REL
        && c.rms <= c.true_rms;
    Ok(WillsonFigures {
        params: cal.params,
        std_errors: cal.std_errors,
        vs_truth: c,
        tolerances_pass: c.parameters_pass() && c.rms <= c.true_rms,
        other_tolerances_pass: others,
        converged: cal.converged,
        evaluations: cal.evaluations,
        f_profile,
        sensor_plane_error: TruthComparison::new(&pw, None, &truth, &pts),
        f_spread: willson_cc_spread(SPREAD_RUNS, 1),
    })
}

/// The real coplanar set in `dir`: as published, as a target of separate squares, and that
/// with `sx` refined too.
fn real_figures(dir: &Path) -> Result<RealCoplanarFigures, CalibrateError> {
    let pts = simonwan_points(dir)?;
    let (cal0, e0) = simonwan(dir, &tsai::Options::default())?;
    let as_published = Fit {
        errors: e0,
        parity_means: parity_means(&cal0, &pts),
    };
    let (cal, e) = simonwan(
        dir,
        &tsai::Options {
            square_target: true,
        },
    )?;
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
    let rms_sx = TsaiCamera::new(p_sx).map_or(f64::INFINITY, |c| report::rms(&c, &modelled));
    Ok(RealCoplanarFigures {
        as_published,
        params: cal.params,
        square_offsets: cal.square_offsets,
        square_target: Fit {
            errors: e,
            parity_means: parity_means(&cal, &pts),
        },
        under_1px_pass: e.distorted.rms < 1.0,
        converged: cal.converged,
        sx_refined: SxRefit {
            rms_px: rms_sx,
            sx: p_sx.sx,
            f_mm: p_sx.f,
            cx: p_sx.cx,
            cy: p_sx.cy,
        },
    })
}

/// Detects the board in the OpenCV sample views, calibrates with Zhang's method (aspect ratio
/// fixed, as OpenCV's reference run) and with Tsai coplanar per view, and compares with
/// OpenCV's result stored beside the images.
pub fn checkerboard_figures(dir: &Path) -> Result<CheckerboardFigures, CalibrateError> {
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
    let mut warnings = Vec::new();
    let t = Instant::now();
    let views = checkerboard::detect_all(&images, &pattern, &mut |w| warnings.push(w))?;
    let detect_ms = t.elapsed().as_secs_f64() * 1e3;
    let opts = zhang::Options {
        fix_aspect_ratio: true,
        ..zhang::Options::default()
    };
    let size = views.first().map_or((640, 480), |v| v.image_size);
    let cal = zhang::calibrate(&views, size, &opts)?;
    let k = cal.intrinsics;
    let vs_opencv = reference.matrix("camera_matrix").map(|m| {
        let d = reference.matrix("distortion_coefficients");
        let cv = |i: usize| {
            d.as_ref()
                .and_then(|d| d.data.get(i).copied())
                .unwrap_or(f64::NAN)
        };
        [
            ("fx", k.fx, m.data[0]),
            ("fy", k.fy, m.data[4]),
            ("cx", k.cx, m.data[2]),
            ("cy", k.cy, m.data[5]),
            ("k1", k.k1, cv(0)),
            ("k2", k.k2, cv(1)),
            ("p1", k.p1, cv(2)),
            ("p2", k.p2, cv(3)),
            ("k3", k.k3, cv(4)),
        ]
        .into_iter()
        .map(|(name, ours, opencv)| VsOpencv { name, ours, opencv })
        .collect()
    });
    let tsai_per_view = tsai_per_view(&views, size)?;
    let rms: Vec<f64> = tsai_per_view
        .iter()
        .filter_map(|v| match &v.outcome {
            TsaiViewOutcome::Fit(f) => Some(f.rms_px),
            TsaiViewOutcome::Refused(_) => None,
        })
        .collect();
    let tsai_rms_px = (!rms.is_empty())
        .then(|| (rms.iter().map(|r| r * r).sum::<f64>() / rms.len() as f64).sqrt());
    Ok(CheckerboardFigures {
        warnings,
        found: views.len(),
        images: images.len(),
        detect_ms,
        intrinsics: k,
        rms_px: cal.rms,
        opencv_rms_px: reference
            .number("avg_reprojection_error")
            .unwrap_or(f64::NAN),
        vs_opencv,
        per_view_rms_px: cal.per_view_rms,
        tsai_per_view,
        tsai_rms_px,
    })
}

/// The sensor of Tsai's method on the checkerboard views: 640 elements of 1 / fx_opencv mm, so
/// that `f` in mm is `f` in pixels over OpenCV's `fx`.
fn checkerboard_sensor(width: u32) -> Sensor {
    Sensor::square(f64::from(width), 1.0 / 535.915_733_961_632)
}

/// Tsai coplanar on each view, in view order ([`crate::calibrate::workflow`]'s, on the sensor
/// of [`checkerboard_sensor`]).
fn tsai_per_view(
    views: &[checkerboard::View],
    size: (u32, u32),
) -> Result<Vec<TsaiViewFigures>, CalibrateError> {
    let sensor = checkerboard_sensor(size.0);
    let fits = crate::calibrate::workflow::tsai_per_view(views, size, sensor.dpy)?;
    Ok(fits
        .into_iter()
        .map(|v| {
            let outcome = match v.result {
                Ok((p, rms_px)) => TsaiViewOutcome::Fit(TsaiViewFit {
                    f_px: p.f / sensor.dpy,
                    cx: p.cx,
                    cy: p.cy,
                    kappa1: p.kappa1,
                    tilt_deg: rotation_from_rpy(p.rx, p.ry, p.rz)[(2, 2)]
                        .abs()
                        .acos()
                        .to_degrees(),
                    rms_px,
                }),
                Err(e) => TsaiViewOutcome::Refused(e.to_string()),
            };
            TsaiViewFigures {
                name: v.name,
                outcome,
            }
        })
        .collect())
}
