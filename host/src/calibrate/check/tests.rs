use super::*;
use crate::calibrate::{checkerboard, opencv, zhang};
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
    // The tolerances, but for f and Tz apart: at 6.6 m with a 0.2 m target the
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
    let cal = tsai::calibrate_with(&pts, &willson_cc_setup(), Method::Coplanar, &square).unwrap();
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
    let text = checkerboard_figures(&dir).unwrap().to_text();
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

/// The verdicts: the documented miss of f and Tz on Willson's set does not fail the check;
/// a figure that meets its target today fails it when it misses.
#[test]
fn verdicts_fail_only_on_figures_that_meet_their_targets() {
    let shared = reference_data::root().join("data");
    let mut f = figures(shared.is_dir().then_some(shared.as_path())).unwrap();
    assert_eq!(f.failures(), Vec::<String>::new(), "{}", f.to_text());
    if let Some(w) = f.willson_coplanar.clone() {
        assert!(!w.tolerances_pass && w.other_tolerances_pass, "{w:?}");
        assert_eq!(f.known_misses().len(), 1, "{:?}", f.known_misses());
        f.willson_coplanar = Some(WillsonFigures {
            other_tolerances_pass: false,
            ..w.clone()
        });
        assert_eq!(f.failures().len(), 1);
        f.willson_coplanar = Some(w);
    }
    if let Some(r) = f.real_coplanar.clone() {
        f.real_coplanar = Some(RealCoplanarFigures {
            under_1px_pass: false,
            ..r.clone()
        });
        assert!(
            f.failures()[0].contains("not under 1 px"),
            "{:?}",
            f.failures()
        );
        f.real_coplanar = Some(r);
    }
    f.noncoplanar[1].tolerances_pass = false;
    assert_eq!(f.failures().len(), 1);
    assert!(f.failures()[0].starts_with(&f.noncoplanar[1].name));
    f.noncoplanar[1].tolerances_pass = true;
    // The speed counts in release builds only.
    f.speed.pass = false;
    f.speed.debug_build = true;
    assert!(f.failures().is_empty());
    f.speed.debug_build = false;
    assert_eq!(f.failures().len(), 1);
    // Every figure is in the JSON document, with both verdict lists.
    let doc: serde_json::Value = serde_json::from_str(&f.to_json().unwrap()).unwrap();
    assert_eq!(doc["noncoplanar"].as_array().unwrap().len(), 3);
    assert_eq!(doc["failures"].as_array().unwrap().len(), 1);
    assert!(doc["speed"]["coplanar_ms"].is_number());
}
