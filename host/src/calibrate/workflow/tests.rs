use super::*;
use crate::calibrate::synthetic;
use crate::progress::Progress;

#[test]
fn points_command_writes_files_that_load() {
    let d = tempfile::tempdir().unwrap();
    let truth = synthetic::willson_cc_truth();
    let pts = synthetic::project_grid(
        &truth,
        &synthetic::plane_grid(10, 10, 20.0, 10.0, 0.0),
        0.05,
        4,
    );
    let file = d.path().join("cc.dat");
    points::write_willson(&file, &pts).unwrap();
    let sensor = Sensor {
        ncx: 576.0,
        nfx: 576.0,
        dx: 0.023,
        dy: 0.023,
        dpx: 0.023,
        dpy: 0.023,
    };
    let opts = PointsOptions {
        input: PointsInput::Willson(file),
        method: None,
        setup: Setup {
            sensor,
            cx: 288.0,
            cy: 192.0,
            sx: 1.0,
        },
        square_target: false,
        image_size: Some((576, 384)),
        out: None,
        name: None,
    };
    calibrate_points(&opts).unwrap();
    let toml = camera_file::load_camera(&d.path().join("cc.toml")).unwrap();
    let xml = camera_file::load_camera(&d.path().join("cc.xml")).unwrap();
    assert_eq!(toml.params, xml.params);
    assert_eq!(xml.image_size, Some((576, 384)));
    assert!(d.path().join("cc.residuals.png").is_file());
    // A bad line stops the command with the file and the line.
    let bad = d.path().join("bad.dat");
    std::fs::write(&bad, "10 10 0 519.1 94.5\n10 30 0 nan 97.4\n").unwrap();
    let e = calibrate_points(&PointsOptions {
        input: PointsInput::Willson(bad.clone()),
        ..opts
    })
    .unwrap_err()
    .to_string();
    assert_eq!(
        e,
        format!(
            "{}:2: field 4: \"nan\" is not a finite number",
            bad.display()
        )
    );
}

/// A checkerboard run goes on past an image without the board when enough views remain,
/// and stops with a clear error when too few do.
#[test]
fn checkerboard_command_skips_images_without_the_board() {
    use crate::calibrate::checkerboard::test_images::{board_view, write_png};
    let d = tempfile::tempdir().unwrap();
    let (w, h) = (320, 240);
    let blank = d.path().join("blank.png");
    write_png(&blank, w, h, vec![128; (w * h) as usize]);
    let mut boards = Vec::new();
    for (k, r) in [
        [0.35, 0.0, 0.0],
        [0.0, 0.4, 0.1],
        [-0.3, 0.25, -0.1],
        [0.2, -0.35, 0.2],
    ]
    .into_iter()
    .enumerate()
    {
        let p = d.path().join(format!("board{k}.png"));
        write_png(&p, w, h, board_view(w, h, 7, 5, r));
        boards.push(p);
    }
    let opts = |images: Vec<PathBuf>| CheckerboardOptions {
        images,
        pattern: Pattern {
            cols: 7,
            rows: 5,
            square: 10.0,
        },
        zhang: zhang::Options {
            fix_aspect_ratio: false,
            fix_k3: true,
            zero_tangential: false,
        },
        tsai_pixel_mm: None,
    };
    let run = |images: Vec<PathBuf>| {
        let cal = calibrate_checkerboard(&opts(images), &mut |_| {})?;
        write_checkerboard(&cal, 0, &d.path().join("cb"))
    };
    let e = run(vec![boards[0].clone(), blank.clone()])
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "checkerboard: 1 of 2 images show the 7x5 board, at least 3 are needed"
    );
    let mut images = boards.clone();
    images.insert(2, blank);
    run(images).unwrap();
    let cam = camera_file::load_camera(&d.path().join("cb.toml")).unwrap();
    let CameraParams::Brown(k) = cam.params else {
        panic!("a Brown camera: {cam:?}")
    };
    // Near the rendering camera (f = 400 px, centre (160, 120), no distortion): four small
    // views of 35 corners determine it to about a percent.
    assert!(
        (k.fx / 400.0 - 1.0).abs() < 0.02 && (k.fy / 400.0 - 1.0).abs() < 0.02,
        "{k:?}"
    );
    assert!(
        (k.cx - 160.0).abs() < 4.0 && (k.cy - 120.0).abs() < 4.0,
        "{k:?}"
    );
}

/// An OpenCV-style camera, saved as native TOML, referenced by a site: LUTs build from it.
#[test]
fn lut_from_an_imported_brown_camera() {
    let d = tempfile::tempdir().unwrap();
    let intr = d.path().join("intr.yml");
    std::fs::write(
        &intr,
        "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 535.9, 0., 342.3, 0., 535.9, 235.6, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n   data: [ -0.266, -0.0386, 0.00178, -0.00028, 0.238 ]\n",
    )
    .unwrap();
    let extr = d.path().join("extr.xml");
    std::fs::write(
        &extr,
        "<?xml version=\"1.0\"?>\n<opencv_storage>\n<rvec>0.1687 0.2757 0.0135</rvec>\n<tvec>-0.0752 -0.1090 0.3997</tvec>\n</opencv_storage>\n",
    )
    .unwrap();
    let cam_path = d.path().join("cv.toml");
    import_calibration(
        &[intr, extr],
        &cam_path,
        &ImportOptions {
            world_unit_mm: 1000.0,
            view: None,
            ..ImportOptions::default()
        },
        None,
    )
    .unwrap();
    let site_path = d.path().join("site.toml");
    std::fs::write(
        &site_path,
        "name = \"cv\"\n[grid]\norigin_x = -50.0\norigin_y = -50.0\ncell_size = 5.0\ncols = 60\nrows = 40\n\n[[camera]]\nname = \"cv\"\ncalibration = \"cv.toml\"\nwidth = 640\nheight = 480\n",
    )
    .unwrap();
    let site = crate::setup::site::Site::load(&site_path).unwrap();
    assert_eq!(site.cameras[0].camera.model_name(), "brown");
    let (enc, report) =
        crate::setup::lutgen::generate(&site, None, <dyn Progress>::none()).unwrap();
    assert!(!enc.bytes.is_empty());
    assert!(report.cameras[0].mapped > 100_000, "{report:?}");
}
