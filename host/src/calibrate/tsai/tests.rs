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
