use super::*;
use crate::error_chain;
use freespace_core::camera::{BrownParams, CameraModel, TsaiCamera};

fn pets_dir() -> Option<PathBuf> {
    crate::reference_data::data_dir("pets2009-tsai-calib")
}

fn pets_files(dir: &Path) -> Vec<PathBuf> {
    (1..=8)
        .map(|i| dir.join(format!("View_{i:03}.xml")))
        .collect()
}

const EXAMPLE_01: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<Camera name="Example_01">
	<Geometry width="768" height="576" ncx="8.0000000000e+02" nfx="7.6800000000e+02" dx="5.0000000000e-03" dy="5.0000000000e-03" dpx="5.2083333333e-03" dpy="5.0000000000e-03"/>
	<Intrinsic focal="4.2000000000e+00" kappa1="6.0000000000e-03" cx="3.8100000000e+02" cy="2.9000000000e+02" sx="1.0500000000e+00"/>
	<Extrinsic tx="5.0000000000e+02" ty="-2.0000000000e+03" tz="2.5000000000e+04" rx="2.1000000000e+00" ry="-7.0000000000e-01" rz="-3.0000000000e-01"/>
 </Camera>
"#;

fn example_01() -> TsaiXml {
    parse_tsai_xml(EXAMPLE_01, Path::new("Example_01.xml")).expect("embedded Example_01 parses")
}

#[test]
fn parses_embedded_example_01() {
    let xml = example_01();
    assert_eq!(xml.name, "Example_01");
    assert_eq!((xml.width, xml.height), (768, 576));
    let p = xml.params;
    assert_eq!(p.sensor.ncx, 800.0);
    assert_eq!(p.sensor.dpx, 5.2083333333e-03);
    assert_eq!(p.f, 4.2);
    assert_eq!(p.kappa1, 6.0000000000e-03);
    assert_eq!(p.sx, 1.05);
    assert_eq!(p.tz, 2.5000000000e+04);
    assert_eq!(p.rz, -3.0000000000e-01);
}

#[test]
fn parses_all_pets_files() {
    let Some(dir) = pets_dir() else { return };
    for path in pets_files(&dir) {
        let xml = read_tsai_xml(&path).unwrap_or_else(|e| panic!("{e}"));
        let stem = file_stem(&path);
        assert_eq!(xml.name, stem);
        assert!(
            xml.width == 768 || xml.width == 720,
            "{stem}: width {}",
            xml.width
        );
        assert_eq!(xml.height, 576);
        // The files are consistent with dpx = dx Ncx / Nfx.
        let s = xml.params.sensor;
        assert!((s.dpx - s.dx * s.ncx / s.nfx).abs() < 1e-12, "{stem}");
        let loaded = load_camera(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(loaded.params, CameraParams::Tsai(xml.params));
        assert_eq!(loaded.image_size, Some((xml.width, xml.height)));
    }
}

/// Every pixel of every PETS view that sees the floor projects back onto itself.
#[test]
fn pets_pixel_floor_round_trip() {
    let Some(dir) = pets_dir() else { return };
    for path in pets_files(&dir) {
        let xml = read_tsai_xml(&path).unwrap_or_else(|e| panic!("{e}"));
        let cam = TsaiCamera::new(xml.params).expect("validated");
        let (mut checked, mut above_horizon, mut outside_lens) = (0u64, 0u64, 0u64);
        let mut max_err = 0.0f64;
        let mut worst = (0, 0);
        for y in 0..xml.height {
            for x in 0..xml.width {
                let (qx, qy) = (f64::from(x), f64::from(y));
                let Some(ray) = cam.back_project([qx, qy].into()) else {
                    outside_lens += 1;
                    continue;
                };
                let Some(p) = ray.intersect_plane_z(0.0) else {
                    above_horizon += 1;
                    continue;
                };
                // The two steps above are pixel_to_plane's.
                assert_eq!(cam.pixel_to_plane([qx, qy].into(), 0.0), Some(p));
                let back = cam.project(p).unwrap_or_else(|| {
                    panic!(
                        "{}: pixel ({x}, {y}) -> floor {p:?} does not project",
                        xml.name
                    )
                });
                let err = (back.x - qx).hypot(back.y - qy);
                if err > max_err || err.is_nan() {
                    max_err = err;
                    worst = (x, y);
                }
                checked += 1;
            }
        }
        eprintln!(
            "{}: {}x{} px, kappa1 {:e}: {checked} checked, {above_horizon} above the horizon, \
             {outside_lens} outside the lens model's domain, max error {max_err:.3e} px at {worst:?}",
            xml.name, xml.width, xml.height, xml.params.kappa1
        );
        assert!(
            max_err <= 1e-6,
            "{}: round trip error {max_err:e} px at pixel {worst:?}",
            xml.name
        );
        assert_eq!(
            checked + above_horizon + outside_lens,
            u64::from(xml.width) * u64::from(xml.height)
        );
    }
}

#[test]
fn xml_toml_xml_round_trip_is_exact() {
    let Some(dir) = pets_dir() else { return };
    let tmp = tempfile::tempdir().expect("tempdir");
    for path in pets_files(&dir) {
        let xml = read_tsai_xml(&path).unwrap_or_else(|e| panic!("{e}"));
        let toml_path = tmp.path().join(format!("{}.toml", xml.name));
        write_toml(&toml_path, &xml.params.into(), Some(&xml.name)).expect("write toml");
        let text = std::fs::read_to_string(&toml_path).expect("read back");
        assert!(text.starts_with("# freespace camera calibration"));
        assert!(text.contains("radians") && text.contains("mm"));
        let loaded = load_camera(&toml_path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(loaded.params, CameraParams::Tsai(xml.params));
        assert_eq!(loaded.name, xml.name);
        assert_eq!(loaded.image_size, None);
        let xml_path = tmp.path().join(format!("{}.xml", xml.name));
        let CameraParams::Tsai(params) = loaded.params else {
            panic!("a Tsai file loads as Tsai");
        };
        let again = TsaiXml {
            name: loaded.name,
            params,
            width: xml.width,
            height: xml.height,
        };
        write_tsai_xml(&xml_path, &again).expect("write xml");
        let back = read_tsai_xml(&xml_path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, xml);
    }
}

#[test]
fn toml_form_is_the_serde_form() {
    let params = CameraParams::Tsai(example_01().params);
    let text = toml_string(&params, None);
    let table: toml::Table = toml::from_str(&text).expect("valid toml");
    let mut keys: Vec<&str> = table.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        ["cx", "cy", "f", "kappa1", "model", "rx", "ry", "rz", "sensor", "sx", "tx", "ty", "tz"]
    );
    assert_eq!(table["model"].as_str(), Some("tsai"));
    let sensor = table["sensor"].as_table().expect("[sensor] table");
    let mut skeys: Vec<&str> = sensor.keys().map(String::as_str).collect();
    skeys.sort_unstable();
    assert_eq!(skeys, ["dpx", "dpy", "dx", "dy", "ncx", "nfx"]);
    assert_eq!(
        parse_toml(&text, Path::new("x.toml")).expect("parses"),
        params
    );
}

fn brown_example() -> BrownParams {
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
fn brown_toml_round_trip_is_exact() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let params = CameraParams::Brown(brown_example());
    let path = tmp.path().join("left.toml");
    write_toml(&path, &params, Some("left")).expect("write");
    let text = std::fs::read_to_string(&path).expect("read back");
    assert!(text.contains("model = \"brown\""), "{text}");
    let loaded = load_camera(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(loaded.params, params);
    assert_eq!(loaded.camera.model_name(), "brown");
    assert_eq!(loaded.camera.params(), params);
    // The loaded camera is usable through the one interface.
    let q = loaded
        .camera
        .project([50.0, 25.0, 0.0].into())
        .expect("in view");
    let p = loaded
        .camera
        .pixel_to_plane(q, 0.0)
        .expect("sees the plane");
    assert!((p - nalgebra::Point3::new(50.0, 25.0, 0.0)).norm() < 1e-6);
}

#[test]
fn model_key_errors() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();
    let good = toml_string(&CameraParams::Brown(brown_example()), None);
    let msg = load_err(d, "m.toml", &good.replace("\"brown\"", "\"fisheye\""));
    assert!(
        msg.contains("unknown camera model \"fisheye\"") && msg.contains("line "),
        "{msg}"
    );
    let msg = load_err(d, "k.toml", &good.replace("\nk2 = ", "\nkappa2 = "));
    assert!(msg.contains("kappa2"), "{msg}");
    let msg = load_err(d, "f.toml", &good.replace("\nfx = ", "\nfx = -3.0 #"));
    assert!(
        msg.ends_with("camera parameter `fx` must be greater than zero"),
        "{msg}"
    );
    // A Tsai file without the model key (the first form) still loads.
    let tsai = toml_string(&example_01().params.into(), None).replace("model = \"tsai\"\n", "");
    let path = write(d, "old.toml", &tsai);
    assert_eq!(
        load_camera(&path).expect("loads").params,
        CameraParams::Tsai(example_01().params)
    );
}

#[test]
fn xml_name_is_escaped_and_read_back() {
    let mut xml = example_01();
    xml.name = "a \"b\" <c> & d".to_string();
    let back = parse_tsai_xml(&tsai_xml_string(&xml), Path::new("n.xml")).expect("parses");
    assert_eq!(back, xml);
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write test file");
    path
}

fn load_err(dir: &Path, name: &str, text: &str) -> String {
    let path = write(dir, name, text);
    let e = load_camera(&path).expect_err("should fail");
    let msg = error_chain(&e);
    eprintln!("{msg}");
    assert!(!msg.contains('\n'), "one line: {msg}");
    assert!(
        msg.starts_with(&path.display().to_string()),
        "names the file: {msg}"
    );
    msg
}

#[test]
fn xml_value_errors() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();

    let msg = load_err(d, "bad.xml", &EXAMPLE_01.replace("6.0000000000e-03", "abc"));
    assert!(
        msg.ends_with(
            "bad.xml: <Intrinsic> attribute \"kappa1\": expected a number, found \"abc\""
        ),
        "{msg}"
    );

    let msg = load_err(d, "inf.xml", &EXAMPLE_01.replace("3.8100000000e+02", "inf"));
    assert!(
        msg.contains("<Intrinsic> attribute \"cx\": expected a finite number, found \"inf\""),
        "{msg}"
    );
    let msg = load_err(d, "nan.xml", &EXAMPLE_01.replace("5.0000000000e+02", "NaN"));
    assert!(
        msg.contains("<Extrinsic> attribute \"tx\": expected a finite number"),
        "{msg}"
    );

    let msg = load_err(
        d,
        "noattr.xml",
        &EXAMPLE_01.replace(" sx=\"1.0500000000e+00\"", ""),
    );
    assert!(
        msg.contains("<Intrinsic> attribute \"sx\": missing"),
        "{msg}"
    );
}

#[test]
fn xml_structure_errors() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();

    let no_extrinsic: String = EXAMPLE_01
        .lines()
        .filter(|l| !l.contains("<Extrinsic"))
        .collect::<Vec<_>>()
        .join("\n");
    let msg = load_err(d, "noelem.xml", &no_extrinsic);
    assert!(
        msg.contains("missing element <Extrinsic> inside <Camera>"),
        "{msg}"
    );

    let twice = EXAMPLE_01.replace("</Camera>", "<Extrinsic tx=\"1\"/></Camera>");
    let msg = load_err(d, "dup.xml", &twice);
    assert!(msg.contains("<Extrinsic> appears 2 times"), "{msg}");

    let msg = load_err(
        d,
        "root.xml",
        &EXAMPLE_01
            .replace("<Camera name", "<Cam name")
            .replace("</Camera>", "</Cam>"),
    );
    assert!(
        msg.contains("root element is <Cam>, expected <Camera>"),
        "{msg}"
    );

    let msg = load_err(d, "broken.xml", &EXAMPLE_01.replace("</Camera>", ""));
    assert!(msg.contains("not well-formed XML"), "{msg}");

    let msg = load_err(
        d,
        "width.xml",
        &EXAMPLE_01.replace("width=\"768\"", "width=\"-3\""),
    );
    assert!(
        msg.contains("<Geometry> attribute \"width\": expected a positive integer, found \"-3\""),
        "{msg}"
    );
    let msg = load_err(
        d,
        "height.xml",
        &EXAMPLE_01.replace("height=\"576\"", "height=\"57.5\""),
    );
    assert!(
        msg.contains("attribute \"height\": expected a positive integer"),
        "{msg}"
    );

    // Well-formed numbers that do not make a camera: TsaiCamera::new's error, with the file.
    let msg = load_err(
        d,
        "focal.xml",
        &EXAMPLE_01.replace("4.2000000000e+00", "-1"),
    );
    assert!(
        msg.contains("camera parameter `f` must be greater than zero"),
        "{msg}"
    );
}

#[test]
fn xml_float_sizes_and_missing_name() {
    let text = EXAMPLE_01
        .replace("width=\"768\"", "width=\"7.68e+02\"")
        .replace("<Camera name=\"Example_01\">", "<Camera>");
    let xml = parse_tsai_xml(&text, Path::new("dir/terrace-c0.xml")).expect("parses");
    assert_eq!(xml.width, 768);
    assert_eq!(xml.name, "terrace-c0");
}

#[test]
fn toml_errors() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();
    let good = toml_string(&example_01().params.into(), None);

    let missing: String = good
        .lines()
        .filter(|l| !l.starts_with("kappa1"))
        .map(|l| format!("{l}\n"))
        .collect();
    let msg = load_err(d, "cam0.toml", &missing);
    assert!(
        msg.contains("cam0.toml: ") && msg.contains("missing field `kappa1`"),
        "{msg}"
    );

    let wrong_type = good.replacen("cx = ", "cx = \"abc\" #", 1);
    let msg = load_err(d, "type.toml", &wrong_type);
    assert!(
        msg.contains("line 11, column 6 (key \"cx\"): invalid type: string \"abc\", expected f64"),
        "{msg}"
    );

    let unknown = format!("kapa2 = 1.0\n{good}");
    let msg = load_err(d, "unknown.toml", &unknown);
    assert!(msg.contains("line 1") && msg.contains("kapa2"), "{msg}");

    let msg = load_err(d, "syntax.toml", &format!("{good}\nf = = 3\n"));
    assert!(msg.contains("line "), "{msg}");

    let no_sensor = good
        .split("[sensor]")
        .next()
        .unwrap_or_default()
        .to_string();
    let msg = load_err(d, "nosensor.toml", &no_sensor);
    assert!(msg.contains("missing field `sensor`"), "{msg}");

    let nan = good.replacen("kappa1 = ", "kappa1 = nan #", 1);
    let msg = load_err(d, "nan.toml", &nan);
    assert!(
        msg.ends_with("camera parameter `kappa1` is not a finite number"),
        "{msg}"
    );

    let zero_f = good.replacen("\nf = ", "\nf = 0.0 #", 1);
    let msg = load_err(d, "f.toml", &zero_f);
    assert!(
        msg.ends_with("camera parameter `f` must be greater than zero"),
        "{msg}"
    );
}

#[test]
fn load_errors() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let d = tmp.path();
    let msg = load_err(d, "cam.json", "{}");
    assert!(
        msg.contains("unknown calibration format \".json\""),
        "{msg}"
    );
    let msg = load_err(d, "cam", "");
    assert!(msg.contains("(no extension)"), "{msg}");

    let absent = d.join("absent.toml");
    let msg = error_chain(&load_camera(&absent).expect_err("absent"));
    assert!(msg.starts_with(&absent.display().to_string()), "{msg}");
    assert!(msg.contains("cannot read the file"), "{msg}");
    // The OS's reason is said once, after the file's message.
    let io = std::fs::read(&absent).expect_err("absent").to_string();
    assert_eq!(msg.matches(&io).count(), 1, "{msg}");
    let msg = read_tsai_xml(&d.join("absent.xml"))
        .expect_err("absent")
        .to_string();
    assert!(msg.contains("absent.xml: cannot read the file"), "{msg}");

    // Upper-case extensions are accepted.
    let path = write(d, "UP.XML", EXAMPLE_01);
    assert_eq!(load_camera(&path).expect("loads").name, "Example_01");

    let msg = write_toml(
        &d.join("no/such/dir/x.toml"),
        &example_01().params.into(),
        None,
    )
    .expect_err("cannot write")
    .to_string();
    assert!(msg.contains("cannot write the file"), "{msg}");
}
