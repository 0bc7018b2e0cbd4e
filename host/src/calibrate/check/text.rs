//! The text report of [`Figures`]: a section per data set with every figure, its target and
//! PASS or FAIL, and the evidence behind the figures known to miss their targets.

use std::fmt::Write as _;

use super::figures::{
    CheckerboardFigures, Figures, RealCoplanarFigures, SpeedFigures, TsaiViewOutcome,
    WillsonFigures,
};
use super::tolerance;
use crate::calibrate::report;

fn pass(ok: bool) -> &'static str {
    if ok {
        "PASS"
    } else {
        "FAIL"
    }
}

const SKIPPED: &str = "  skipped: data set not found\n";

impl Figures {
    /// The report `freespace calibrate check` prints.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "== Tsai coplanar: Willson's set (tsai-willson-cc-regenerated), 100 points, truth from csyn.c");
        match &self.willson_coplanar {
            Some(w) => s += &willson_text(w),
            None => s += SKIPPED,
        }
        let _ = writeln!(
            s,
            "\n== Tsai non-coplanar: synthetic sets, 0.02 px noise, known truth"
        );
        for n in &self.noncoplanar {
            let _ = writeln!(s, "  {} ({} points):", n.name, n.points);
            let _ = writeln!(s, "    vs truth: {}", n.vs_truth.line());
            let _ = writeln!(
                s,
                "    tolerances (as coplanar, RMS <= 1.01 x true): {}  [evaluations {}]",
                pass(n.tolerances_pass),
                n.evaluations
            );
        }
        let _ = writeln!(
            s,
            "\n== Tsai coplanar: real set (tsai-real-coplanar-simonwan), 468 points, 1 px quantisation"
        );
        match &self.real_coplanar {
            Some(r) => s += &real_text(r),
            None => s += SKIPPED,
        }
        let _ = writeln!(s, "\n== Checkerboard: OpenCV sample views (opencv-chessboard), 9x6 inner corners, 25 mm squares");
        match &self.checkerboard {
            Some(c) => s += &c.to_text(),
            None => s += SKIPPED,
        }
        s += &speed_text(&self.speed);
        s
    }
}

/// Willson's coplanar set: the fit, and why `f` and `Tz` miss 0.5% when they do.
fn willson_text(w: &WillsonFigures) -> String {
    let mut s = report::tsai_text(&w.params);
    let c = &w.vs_truth;
    let _ = writeln!(s, "  vs truth: {}", c.line());
    let _ = writeln!(
        s,
        "  tolerances (f, Tz 0.5%, Tx, Ty 1 mm, angles 0.05 deg, kappa1 3%, RMS <= true): {}",
        pass(w.tolerances_pass)
    );
    let _ = writeln!(
        s,
        "  refinement: converged {}, {} residual evaluations",
        if w.converged { "yes" } else { "NO" },
        w.evaluations
    );
    let profile: Vec<String> = w
        .f_profile
        .iter()
        .map(|p| {
            let tag = if p.truth {
                " (truth)"
            } else if p.estimate {
                " (estimate)"
            } else {
                ""
            };
            format!("f {:.1}{tag}: {:.5}", p.f_mm, p.rms_px)
        })
        .collect();
    let _ = writeln!(
        s,
        "  RMS px along the f/Tz valley (f held, the rest refit):\n    {}",
        profile.join(", ")
    );
    let _ = writeln!(
        s,
        "  with Willson's error measure (undistorted sensor plane, cc_full_optimization) instead:\n    {}",
        w.sensor_plane_error.line()
    );
    let spread = &w.f_spread;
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
            pass(w.other_tolerances_pass)
        );
    }
    s
}

/// The real coplanar set: the parity signature of the published world file, the fit as a
/// target of separate squares, and what freeing `sx` would gain.
fn real_text(r: &RealCoplanarFigures) -> String {
    let mut s = String::new();
    let (e0, m0) = (&r.as_published.errors, r.as_published.parity_means);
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
    s += &report::tsai_text(&r.params);
    if let Some(o) = r.square_offsets {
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
    let (e, m) = (&r.square_target.errors, r.square_target.parity_means);
    s += &report::errors_text(e);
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
        pass(r.under_1px_pass),
        if r.converged { "yes" } else { "NO" }
    );
    let x = &r.sx_refined;
    let _ = writeln!(
        s,
        "  what is left is the model's: with sx refined too (Willson's coplanar method holds it) the RMS is\n  \
         {:.4} px, but with sx = {:.4}, f = {:.3} mm, Cx = {:.1}, Cy = {:.1} px: one view of a plane does not\n  \
         pin the intrinsics, and square pixels with the distortion centred on the principal point fit to {:.2} px",
        x.rms_px,
        x.sx,
        x.f_mm,
        x.cx,
        x.cy,
        e.distorted.rms
    );
    s
}

impl CheckerboardFigures {
    /// The checkerboard section of the report: detection, Zhang's fit against OpenCV's, and
    /// Tsai coplanar per view.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        for w in &self.warnings {
            let _ = writeln!(s, "  warning: {w}");
        }
        let _ = writeln!(
            s,
            "  board found in {} of {} images ({:.0} ms)",
            self.found, self.images, self.detect_ms
        );
        let k = &self.intrinsics;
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
            self.rms_px, self.opencv_rms_px
        );
        if let Some(rows) = &self.vs_opencv {
            let _ = writeln!(s, "    difference to OpenCV (ours - OpenCV):");
            for r in rows {
                let _ = writeln!(
                    s,
                    "      {}: {:>12.6} - {:>12.6} = {:+.6}{}",
                    r.name,
                    r.ours,
                    r.opencv,
                    r.ours - r.opencv,
                    if r.opencv.abs() > 1.0 {
                        format!(" ({:+.3}%)", 100.0 * (r.ours / r.opencv - 1.0))
                    } else {
                        String::new()
                    }
                );
            }
        }
        let per_view: Vec<String> = self
            .per_view_rms_px
            .iter()
            .map(|r| format!("{r:.3}"))
            .collect();
        let _ = writeln!(s, "    per-view RMS: {}", per_view.join(" "));
        s += &self.tsai_text();
        s
    }

    fn tsai_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "  Tsai coplanar per view (Ncx = Nfx = 640, dx = dy = 1/fx_opencv mm: f in mm = f in px / fx_opencv):");
        for v in &self.tsai_per_view {
            match &v.outcome {
                TsaiViewOutcome::Fit(f) => {
                    let _ = writeln!(
                        s,
                        "    {}: f = {:.1} px, Cx = {:.1}, Cy = {:.1}, kappa1 = {:.4e}, tilt {:.0} deg, RMS {:.3} px",
                        v.name, f.f_px, f.cx, f.cy, f.kappa1, f.tilt_deg, f.rms_px
                    );
                }
                TsaiViewOutcome::Refused(e) => {
                    let _ = writeln!(s, "    {}: {e}", v.name);
                }
            }
        }
        if let Some(rms) = self.tsai_rms_px {
            let _ = writeln!(
                s,
                "    RMS over the views {rms:.3} px (one kappa1 per view, no tangential terms)"
            );
        }
        s
    }
}

fn speed_text(t: &SpeedFigures) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\n== Speed: 300 points, one core, median of 21 runs");
    let _ = writeln!(
        s,
        "  coplanar {:.2} ms, non-coplanar {:.2} ms (target under 50 ms: {}){}",
        t.coplanar_ms,
        t.noncoplanar_ms,
        pass(t.pass),
        if t.debug_build {
            "  [debug build: use --release for the figure]"
        } else {
            ""
        }
    );
    s
}
