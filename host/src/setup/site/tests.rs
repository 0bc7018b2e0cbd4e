use super::*;
use crate::error_chain;

const CAM0_TOML: &str = "\
f = 4.0
kappa1 = 0.0
cx = 320.0
cy = 240.0
sx = 1.0
tx = 0.0
ty = 0.0
tz = 3000.0
rx = 3.141592653589793
ry = 0.0
rz = 0.0

[sensor]
ncx = 640.0
nfx = 640.0
dx = 0.01
dy = 0.01
dpx = 0.01
dpy = 0.01
";

const VIEW_XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<Camera name="View_001">
	<Geometry width="768" height="576" ncx="7.9500000000e+02" nfx="7.5200000000e+02" dx="4.8500000000e-03" dy="4.6500000000e-03" dpx="5.1273271277e-03" dpy="4.6500000000e-03"/>
	<Intrinsic focal="5.5549183034e+00" kappa1="5.1113043639e-03" cx="3.2422149053e+02" cy="2.8256650051e+02" sx="1.0937855397e+00"/>
	<Extrinsic tx="8.2873214225e+02" ty="-3.1754796051e+03" tz="3.5469298547e+04" rx="2.0405458695e+00" ry="-8.9337703748e-01" rz="-4.3056124791e-01"/>
 </Camera>
"#;

const EXAMPLE: &str = r#"
name = "demo"
[grid]              # core's Grid, world units (mm)
origin_x = 0.0
origin_y = 0.0
cell_size = 50.0
cols = 160
rows = 120

[[camera]]
name = "cam0"
calibration = "cam0.toml"   # path relative to the site file
width = 640
height = 480
threshold = 25
mask = [[[0.0, 200.0], [639.0, 200.0], [639.0, 479.0], [0.0, 479.0]]]

[[camera]]
name = "cam1"
calibration = "View_001.xml"
width = 768
height = 576
mask_image = "cam1_mask.png"

[[camera]]
name = "cam2"
calibration = "cam0.toml"
width = 640
height = 480
threshold = 0
"#;

/// A site directory with the calibration files and a 768x576 mask image (floor where
/// `y >= 300`).
fn site_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("cam0.toml"), CAM0_TOML).expect("write");
    std::fs::write(dir.path().join("View_001.xml"), VIEW_XML).expect("write");
    write_mask(&dir.path().join("cam1_mask.png"), 768, 576);
    dir
}

fn write_mask(path: &Path, w: u32, h: u32) {
    let img = image::GrayImage::from_fn(w, h, |_, y| image::Luma([if y >= 300 { 255 } else { 0 }]));
    img.save(path).expect("save mask");
}

fn parse(dir: &tempfile::TempDir, text: &str) -> Result<Site, SiteError> {
    Site::parse(text, &dir.path().join("site.toml"))
}

/// The error message for `text` with its causes, as the binary prints it; checks that it is
/// one line naming the site file.
fn error(dir: &tempfile::TempDir, text: &str) -> String {
    let path = dir.path().join("site.toml");
    let msg = error_chain(&Site::parse(text, &path).expect_err("should fail"));
    eprintln!("{msg}");
    assert!(!msg.contains('\n'), "one line: {msg}");
    assert!(
        msg.starts_with(&path.display().to_string()),
        "names the site file: {msg}"
    );
    msg
}

#[test]
fn loads_the_example() {
    let dir = site_dir();
    let path = dir.path().join("site.toml");
    std::fs::write(&path, EXAMPLE).expect("write");
    let site = Site::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(site.name, "demo");
    assert_eq!(site.path, path);
    assert_eq!(site.grid.cols, 160);
    assert_eq!(site.grid.rows, 120);
    assert_eq!(site.grid.cell_size, 50.0);
    assert_eq!(site.cameras.len(), 3);

    let c0 = &site.cameras[0];
    assert_eq!(c0.name, "cam0");
    assert_eq!((c0.width, c0.height, c0.threshold), (640, 480, 25));
    let CameraParams::Tsai(p0) = c0.params else {
        panic!("Tsai calibration")
    };
    assert_eq!(p0.f, 4.0);
    assert_eq!(c0.camera.params(), c0.params);
    assert!(matches!(&c0.mask, FloorMask::Polygons(p) if p.len() == 1 && p[0].len() == 4));
    // The polygon through pixel centres includes its boundary rows and columns.
    assert!(c0.mask.contains(0, 200) && c0.mask.contains(639, 479) && c0.mask.contains(300, 300));
    assert!(!c0.mask.contains(300, 199));
    let raster = c0.mask.rasterize(640, 480);
    assert_eq!(raster.iter().filter(|&&f| f).count(), 640 * 280);

    let c1 = &site.cameras[1];
    let CameraParams::Tsai(p1) = c1.params else {
        panic!("Tsai calibration")
    };
    assert_eq!(p1.kappa1, 5.1113043639e-03);
    assert_eq!(c1.threshold, DEFAULT_THRESHOLD);
    assert!(c1.mask.contains(10, 300) && !c1.mask.contains(10, 299));
    assert!(!c1.mask.contains(768, 400), "outside the image");
    let raster = c1.mask.rasterize(768, 576);
    assert_eq!(raster.iter().filter(|&&f| f).count(), 768 * 276);

    let c2 = &site.cameras[2];
    assert_eq!(c2.threshold, 0);
    assert_eq!(c2.mask, FloorMask::All);
    assert!(c2.mask.rasterize(4, 3).iter().all(|&f| f));
}

#[test]
fn module_doc_example_parses() {
    // The example of the module documentation, with its files present.
    let dir = site_dir();
    write_mask(&dir.path().join("cam1_mask.png"), 768, 576);
    let doc = include_str!("mod.rs");
    let start = doc.find("//! ```toml").expect("doc example");
    let text: String = doc[start..]
        .lines()
        .skip(1)
        .take_while(|l| !l.starts_with("//! ```"))
        .map(|l| format!("{}\n", l.trim_start_matches("//!").trim_start()))
        .collect();
    let site = parse(&dir, &text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(site.cameras.len(), 2);
}

#[test]
fn absolute_and_nested_paths() {
    let dir = site_dir();
    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).expect("mkdir");
    let abs = dir.path().join("cam0.toml");
    let text = format!(
        "name = \"x\"\n[grid]\norigin_x = 0.0\norigin_y = 0.0\ncell_size = 1.0\ncols = 1\nrows = 1\n\
         [[camera]]\nname = \"a\"\ncalibration = {:?}\nwidth = 640\nheight = 480\n\
         [[camera]]\nname = \"b\"\ncalibration = \"../cam0.toml\"\nwidth = 640\nheight = 480\n",
        abs.display().to_string()
    );
    let site = Site::parse(&text, &sub.join("site.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(site.cameras[0].params, site.cameras[1].params);
}

#[test]
fn polygon_rules() {
    // A concave polygon (an L) and a self-intersecting bow tie; boundary points are inside.
    let l = vec![
        [0.0, 0.0],
        [4.0, 0.0],
        [4.0, 1.0],
        [1.0, 1.0],
        [1.0, 4.0],
        [0.0, 4.0],
    ];
    let m = FloorMask::Polygons(vec![l]);
    assert!(m.contains(0, 0) && m.contains(4, 0) && m.contains(4, 1) && m.contains(0, 4));
    assert!(m.contains(1, 3) && m.contains(3, 1));
    assert!(!m.contains(2, 2) && !m.contains(5, 0) && !m.contains(3, 3));
    // Two overlapping squares: the union, not the even-odd of both.
    let a = vec![[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]];
    let b = vec![[2.0, 2.0], [6.0, 2.0], [6.0, 6.0], [2.0, 6.0]];
    let m = FloorMask::Polygons(vec![a, b]);
    assert!(m.contains(3, 3) && m.contains(1, 1) && m.contains(5, 5));
    assert!(!m.contains(5, 1));
    // A pentagram drawn in one stroke: its centre is outside by the even-odd rule.
    let star: Vec<[f64; 2]> = (0..5)
        .map(|k| {
            let a = std::f64::consts::FRAC_PI_2 + (k * 2) as f64 * std::f64::consts::TAU / 5.0;
            [50.0 + 40.0 * a.cos(), 50.0 - 40.0 * a.sin()]
        })
        .collect();
    let m = FloorMask::Polygons(vec![star]);
    assert!(!m.contains(50, 50));
    assert!(m.contains(50, 15));
    // A diagonal edge through pixel centres.
    let tri = FloorMask::Polygons(vec![vec![[0.0, 0.0], [10.0, 10.0], [0.0, 10.0]]]);
    assert!(tri.contains(3, 3) && tri.contains(7, 7) && !tri.contains(4, 3));
    let raster = tri.rasterize(11, 11);
    assert_eq!(raster.iter().filter(|&&f| f).count(), 66);
}

fn site_with_camera(camera: &str) -> String {
    format!(
        "name = \"t\"\n[grid]\norigin_x = 0.0\norigin_y = 0.0\ncell_size = 50.0\ncols = 10\nrows = 10\n\n[[camera]]\n{camera}"
    )
}

fn site_with_grid(grid: &str) -> String {
    format!(
        "name = \"t\"\n[grid]\n{grid}\n[[camera]]\nname = \"cam0\"\ncalibration = \"cam0.toml\"\nwidth = 640\nheight = 480\n"
    )
}

const CAM0: &str = "name = \"cam0\"\ncalibration = \"cam0.toml\"\nwidth = 640\nheight = 480\n";

#[test]
fn grid_errors() {
    let dir = site_dir();
    let base = "origin_x = 0.0\norigin_y = 0.0\ncell_size = 50.0\ncols = 10\nrows = 10\n";
    assert!(parse(&dir, &site_with_grid(base)).is_ok());
    let cases = [
        (
            "cols = 10",
            "cols = 0",
            "[grid] cols: must be greater than 0, found 0",
        ),
        (
            "rows = 10",
            "rows = 0",
            "[grid] rows: must be greater than 0, found 0",
        ),
        (
            "cell_size = 50.0",
            "cell_size = 0.0",
            "[grid] cell_size: must be a finite number greater than 0, found 0",
        ),
        ("cell_size = 50.0", "cell_size = -2.5", "found -2.5"),
        (
            "cell_size = 50.0",
            "cell_size = inf",
            "[grid] cell_size: must be a finite number greater than 0, found inf",
        ),
        ("cell_size = 50.0", "cell_size = nan", "[grid] cell_size"),
        (
            "origin_x = 0.0",
            "origin_x = nan",
            "[grid] origin_x: must be a finite number",
        ),
        (
            "cols = 10\nrows = 10",
            "cols = 65536\nrows = 32768",
            "[grid] cols * rows: must be less than 2^31 cells, found 2147483648",
        ),
    ];
    for (from, to, expected) in cases {
        let msg = error(&dir, &site_with_grid(&base.replace(from, to)));
        assert!(msg.contains(expected), "{to}: {msg}");
    }
    // Just under the limit is fine.
    let ok = base.replace("cols = 10\nrows = 10", "cols = 65535\nrows = 32768");
    assert!(parse(&dir, &site_with_grid(&ok)).is_ok());
    // toml's messages name the key and the line.
    let msg = error(
        &dir,
        &site_with_grid(&base.replace("cols = 10", "cols = -1")),
    );
    assert!(msg.contains("line 6") && msg.contains("cols"), "{msg}");
    let msg = error(
        &dir,
        &site_with_grid(&base.replace("cell_size", "cel_size")),
    );
    assert!(msg.contains("cel_size"), "{msg}");
    let msg = error(&dir, &site_with_grid(&base.replace("rows = 10\n", "")));
    assert!(msg.contains("missing field `rows`"), "{msg}");
}

#[test]
fn camera_count_and_name_errors() {
    let dir = site_dir();
    let msg = error(
        &dir,
        "name = \"t\"\n[grid]\norigin_x = 0.0\norigin_y = 0.0\ncell_size = 50.0\ncols = 10\nrows = 10\n",
    );
    assert!(
        msg.contains("[[camera]]: at least one camera is required"),
        "{msg}"
    );

    let many: String = (0..256)
        .map(|i| format!("[[camera]]\nname = \"c{i}\"\ncalibration = \"cam0.toml\"\nwidth = 640\nheight = 480\n"))
        .collect();
    let msg = error(
        &dir,
        &site_with_camera(&many.replacen("[[camera]]\n", "", 1)),
    );
    assert!(
        msg.contains("at most 255 cameras are supported, found 256"),
        "{msg}"
    );
    let ok: String = many
        .split("[[camera]]")
        .skip(2)
        .map(|c| format!("[[camera]]{c}"))
        .collect();
    assert_eq!(
        parse(&dir, &site_with_camera(&ok.replacen("[[camera]]\n", "", 1)))
            .map(|s| s.cameras.len())
            .ok(),
        Some(255)
    );

    let msg = error(
        &dir,
        &site_with_camera(&format!("{CAM0}[[camera]]\n{CAM0}")),
    );
    assert!(
        msg.contains("camera \"cam0\" name: duplicate camera name (camera #2 repeats camera #1)"),
        "{msg}"
    );

    let msg = error(
        &dir,
        &site_with_camera(&CAM0.replace("\"cam0\"\n", "\"\"\n")),
    );
    assert!(msg.contains("camera #1 name: must not be empty"), "{msg}");

    let msg = error(
        &dir,
        &site_with_camera(&CAM0.replace("name = \"cam0\"\n", "")),
    );
    assert!(msg.contains("missing field `name`"), "{msg}");
}

#[test]
fn camera_field_errors() {
    let dir = site_dir();
    let cases = [
        (
            CAM0.replace("width = 640", "width = 0"),
            "camera \"cam0\" width: must be greater than 0, found 0",
        ),
        (
            CAM0.replace("height = 480", "height = 0"),
            "camera \"cam0\" height: must be greater than 0",
        ),
        (
            format!("{CAM0}threshold = 256\n"),
            "camera \"cam0\" threshold: must be in 0..=255, found 256",
        ),
        (
            format!("{CAM0}threshold = -1\n"),
            "camera \"cam0\" threshold: must be in 0..=255, found -1",
        ),
        (
            format!("{CAM0}mask = [[[0.0, 0.0], [1.0, 1.0]]]\n"),
            "camera \"cam0\" mask polygon #1: must have at least 3 points, found 2",
        ),
        (
            format!("{CAM0}mask = [[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], []]\n"),
            "mask polygon #2: must have at least 3 points, found 0",
        ),
        (
            format!("{CAM0}mask = [[[0.0, 0.0], [1.0, nan], [1.0, 1.0]]]\n"),
            "camera \"cam0\" mask polygon #1 point #2: expected finite numbers, found [1, NaN]",
        ),
        (
            format!(
                "{CAM0}mask = [[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]]\nmask_image = \"m.png\"\n"
            ),
            "camera \"cam0\" mask, mask_image: give one or the other, not both",
        ),
    ];
    for (camera, expected) in cases {
        let msg = error(&dir, &site_with_camera(&camera));
        assert!(msg.contains(expected), "{camera}: {msg}");
    }
    // Typos and wrong types: toml's message with key and line.
    let msg = error(&dir, &site_with_camera(&format!("{CAM0}treshold = 20\n")));
    assert!(msg.contains("line 14") && msg.contains("treshold"), "{msg}");
    let msg = error(
        &dir,
        &site_with_camera(&format!(
            "{CAM0}mask = [[[0.0, 0.0], [1.0, 0.0, 1.0], [1.0, 1.0]]]\n"
        )),
    );
    assert!(
        msg.contains("camera \"cam0\" mask polygon #1 point #2: expected [x, y], found 3 numbers"),
        "{msg}"
    );
    let msg = error(
        &dir,
        &site_with_camera(&format!("{CAM0}mask = [[0.0, 0.0]]\n")),
    );
    assert!(msg.contains("line 14"), "{msg}");
    let msg = error(
        &dir,
        &site_with_camera(&CAM0.replace("width = 640", "width = \"640\"")),
    );
    assert!(msg.contains("line 12"), "{msg}");
    let msg = error(&dir, "name = \"t\"\n[grid\n");
    assert!(msg.contains("line 2"), "{msg}");
    let msg = error(
        &dir,
        &site_with_camera(CAM0).replace("name = \"t\"\n", "nam = \"t\"\n"),
    );
    assert!(msg.contains("nam"), "{msg}");
}

#[test]
fn mask_image_errors() {
    let dir = site_dir();
    write_mask(&dir.path().join("small.png"), 320, 240);
    let msg = error(
        &dir,
        &site_with_camera(&format!("{CAM0}mask_image = \"small.png\"\n")),
    );
    assert!(
        msg.contains("camera \"cam0\" mask_image: ")
            && msg.contains("small.png is 320x240 pixels, expected the camera's 640x480"),
        "{msg}"
    );

    let msg = error(
        &dir,
        &site_with_camera(&format!("{CAM0}mask_image = \"absent.png\"\n")),
    );
    assert!(
        msg.contains("camera \"cam0\" mask_image: ")
            && msg.contains("absent.png: cannot read the file"),
        "{msg}"
    );

    std::fs::write(dir.path().join("junk.png"), b"not a png").expect("write");
    let msg = error(
        &dir,
        &site_with_camera(&format!("{CAM0}mask_image = \"junk.png\"\n")),
    );
    assert!(msg.contains("junk.png: cannot decode the image"), "{msg}");

    // A PGM mask of the right size loads.
    let pgm = dir.path().join("m.pgm");
    let mut bytes = b"P5\n640 480\n255\n".to_vec();
    bytes.extend((0..640 * 480).map(|i| u8::from(i % 640 < 10)));
    std::fs::write(&pgm, bytes).expect("write");
    let site = parse(
        &dir,
        &site_with_camera(&format!("{CAM0}mask_image = \"m.pgm\"\n")),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mask = &site.cameras[0].mask;
    assert!(mask.contains(9, 100) && !mask.contains(10, 100));
    assert_eq!(
        mask.rasterize(640, 480).iter().filter(|&&f| f).count(),
        10 * 480
    );
}

#[test]
fn calibration_errors() {
    let dir = site_dir();
    let msg = error(
        &dir,
        &site_with_camera(&CAM0.replace("cam0.toml", "absent.toml")),
    );
    assert!(
        msg.contains("camera \"cam0\" calibration: ")
            && msg.contains("absent.toml: cannot read the file"),
        "{msg}"
    );

    std::fs::write(
        dir.path().join("bad.toml"),
        CAM0_TOML.replace("kappa1 = 0.0\n", ""),
    )
    .expect("write");
    let msg = error(
        &dir,
        &site_with_camera(&CAM0.replace("cam0.toml", "bad.toml")),
    );
    assert!(
        msg.contains("camera \"cam0\" calibration: ")
            && msg.contains("bad.toml: missing field `kappa1`"),
        "{msg}"
    );

    std::fs::write(
        dir.path().join("zero.toml"),
        CAM0_TOML.replace("f = 4.0", "f = 0.0"),
    )
    .expect("write");
    let msg = error(
        &dir,
        &site_with_camera(&CAM0.replace("cam0.toml", "zero.toml")),
    );
    assert!(
        msg.contains("zero.toml: camera parameter `f` must be greater than zero"),
        "{msg}"
    );

    let msg = error(
        &dir,
        &site_with_camera(&CAM0.replace("cam0.toml", "cam0.yaml")),
    );
    assert!(
        msg.contains("unknown calibration format \".yaml\""),
        "{msg}"
    );

    // XML Geometry must match the site's image size.
    let msg = error(
        &dir,
        &site_with_camera(&CAM0.replace("cam0.toml", "View_001.xml")),
    );
    assert!(
        msg.contains(
            "camera \"cam0\" width, height: 640x480 differs from the image size 768x576 in "
        ) && msg.contains("View_001.xml"),
        "{msg}"
    );
}

#[test]
fn load_reports_unreadable_site() {
    let dir = site_dir();
    let path = dir.path().join("absent.toml");
    let e = Site::load(&path).expect_err("absent");
    let msg = error_chain(&e);
    assert!(
        msg.starts_with(&path.display().to_string()) && msg.contains("cannot read the file"),
        "{msg}"
    );
}

/// A wrapped cause is printed once: after the site file's message, not inside it too.
#[test]
fn causes_are_said_once() {
    let dir = site_dir();
    let path = dir.path().join("absent.toml");
    let e = Site::load(&path).expect_err("absent");
    let io = std::fs::read_to_string(&path)
        .expect_err("absent")
        .to_string();
    assert!(!e.to_string().contains(&io), "{e}");
    assert_eq!(
        error_chain(&e).matches(&io).count(),
        1,
        "{}",
        error_chain(&e)
    );
    let msg = error(
        &dir,
        &site_with_camera(&CAM0.replace("cam0.toml", "absent.toml")),
    );
    assert_eq!(msg.matches(&io).count(), 1, "{msg}");
    let msg = error(
        &dir,
        &site_with_camera(&format!("{CAM0}mask_image = \"absent.png\"\n")),
    );
    assert_eq!(msg.matches(&io).count(), 1, "{msg}");
}

#[test]
fn zones_are_read_checked_and_named_in_errors() {
    let dir = site_dir();
    let with = |zones: &str| format!("{}\n{zones}", site_with_camera(CAM0));
    let site = parse(
        &dir,
        &with(
            "[[zone]]\nname = \"door\"\npolygon = [[0, 0], [100, 0], [100, 100]]\n\
             [[zone]]\nname = \"desk\"\npolygon = [[0, 0], [10, 0], [0, 10]]\nmin_area_m2 = 0.1\noff_delay_s = 0\n",
        ),
    )
    .unwrap();
    assert_eq!(site.zones.len(), 2);
    assert_eq!(site.zones[0].name, "door");
    assert_eq!(
        site.zones[0].polygon,
        vec![[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]
    );
    assert_eq!(site.zones[0].off_delay_s, DEFAULT_OFF_DELAY_S);
    assert_eq!(
        (site.zones[1].min_area_m2, site.zones[1].off_delay_s),
        (0.1, 0.0)
    );
    // A site without zones has none.
    assert!(parse(&dir, &site_with_camera(CAM0))
        .unwrap()
        .zones
        .is_empty());
    let msg = error(
        &dir,
        &with("[[zone]]\nname = \"a/b\"\npolygon = [[0, 0], [1, 0], [0, 1]]\n"),
    );
    assert!(
        msg.contains("zone \"a/b\" name") && msg.contains("'/' is not allowed"),
        "{msg}"
    );
    let msg = error(
        &dir,
        &with("[[zone]]\nname = \"a\"\npolygon = [[0, 0], [1, 0]]\n"),
    );
    assert!(msg.contains("at least 3 corners"), "{msg}");
    let msg = error(
        &dir,
        &with("[[zone]]\nname = \"a\"\npolygon = [[0, 0], [1, 0], [0, 1]]\ncolour = 3\n"),
    );
    assert!(msg.contains("colour"), "{msg}");
}
