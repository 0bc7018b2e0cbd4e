use super::*;

const INTR_XML: &str = r#"<?xml version="1.0"?>
<opencv_storage>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
1.7433e+03 0. 9.3418e+02 0. 1.7361e+03 4.4455e+02 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
-0.0665 0.0213 0.0012 -0.0004 0.</data></distortion_coefficients>
</opencv_storage>
"#;

const EXTR_XML: &str = r#"<?xml version="1.0"?>
<opencv_storage>
<rvec>1.759 0.467 -0.331</rvec>
<tvec>-525.89 45.41 986.72</tvec>
</opencv_storage>
"#;

#[test]
fn yaml_of_opencv_sample_parses() {
    let Some(dir) = crate::reference_data::data_dir("opencv-chessboard") else {
        return;
    };
    let s = read_file(&dir.join("left_intrinsics.yml")).unwrap();
    let k = s.matrix("camera_matrix").unwrap();
    assert_eq!((k.rows, k.cols), (3, 3));
    assert!((k.data[0] - 535.915_733_961_632).abs() < 1e-9);
    assert_eq!(s.matrix("extrinsic_parameters").unwrap().rows, 13);
    assert_eq!(s.number("image_width"), Some(640.0));
    let l = read_file(&dir.join("calibration.yml")).unwrap();
    assert_eq!(l.strings("images").len(), 13);
    let imp = import(
        &[dir.join("left_intrinsics.yml")],
        &ImportOptions {
            world_unit_mm: 1000.0,
            view: Some(0),
            ..ImportOptions::default()
        },
    )
    .unwrap();
    assert_eq!(imp.image_size, Some((640, 480)));
    assert!((imp.params.tvec[2] - 399.702_069_499).abs() < 1e-6);
    let e = import(
        &[dir.join("left_intrinsics.yml")],
        &ImportOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no extrinsics"), "{e}");
}

#[test]
fn separate_xml_files_import() {
    let d = tempfile::tempdir().unwrap();
    let (i, e) = (d.path().join("intr.xml"), d.path().join("extr.xml"));
    std::fs::write(&i, INTR_XML).unwrap();
    std::fs::write(&e, EXTR_XML).unwrap();
    let imp = import(
        &[i.clone(), e.clone()],
        &ImportOptions {
            world_unit_mm: 10.0,
            view: None,
            ..ImportOptions::default()
        },
    )
    .unwrap();
    assert_eq!(imp.params.fx, 1743.3);
    assert_eq!(imp.params.k1, -0.0665);
    assert_eq!(imp.params.rvec, [1.759, 0.467, -0.331]);
    assert!((imp.params.tvec[2] - 9867.2).abs() < 1e-9);
    // Missing extrinsics, bad matrices: errors naming file and line.
    let msg = import(std::slice::from_ref(&i), &ImportOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("intr.xml") && msg.contains("no extrinsics"),
        "{msg}"
    );
    std::fs::write(&i, INTR_XML.replace("<rows>3</rows>", "<rows>2</rows>")).unwrap();
    let msg = import(&[i.clone(), e.clone()], &ImportOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("intr.xml:3:") && msg.contains("is 2x3 but has 9 values"),
        "{msg}"
    );
    std::fs::write(&i, INTR_XML.replace("0.0213", "abc")).unwrap();
    let msg = import(&[i, e], &ImportOptions::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("\"abc\" is not a number"), "{msg}");
}

#[test]
fn yaml_errors_name_the_line() {
    let f = Path::new("c.yml");
    let good = "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 500., 0., 320., 0.,\n       500., 240., 0., 0., 1. ]\nrvec: [0.1, 0.2, 0.3]\n";
    let s = parse(good, f).unwrap();
    assert_eq!(s.matrix("camera_matrix").unwrap().data[4], 500.0);
    assert_eq!(s.matrix("rvec").unwrap().data, vec![0.1, 0.2, 0.3]);
    let e = parse(&good.replace("rows: 3", "rows: 4"), f)
        .unwrap_err()
        .to_string();
    assert_eq!(e, "c.yml:3: opencv-matrix is 4x3 but has 9 values");
    let e = parse(&good.replace("1. ]", "1."), f)
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("c.yml:7: unterminated sequence"), "{e}");
    let e = parse("a: 1\nb 2\n", f).unwrap_err().to_string();
    assert!(e.starts_with("c.yml:2: expected \"key: value\""), "{e}");
    let e = parse(&good.replace("500., 240.", "500., x"), f)
        .unwrap_err()
        .to_string();
    assert!(e.contains("c.yml:3:") && e.contains("not a number"), "{e}");
}

#[test]
fn matrix_sizes_that_overflow_or_disagree_with_the_data_are_errors() {
    let f = Path::new("c.yml");
    let m = |rows: &str, cols: &str, data: &str| {
        format!("%YAML:1.0\n---\nm: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {data} ]\n")
    };
    let e = parse(&m("1", "1e300", "1."), f).unwrap_err().to_string();
    assert!(e.contains("opencv-matrix cols: expected a count"), "{e}");
    // 2^32 x 2^32 with no data (the product wraps to 0 in 64 bits).
    let e = parse(&m("4294967296", "4294967296", ""), f)
        .unwrap_err()
        .to_string();
    assert!(e.contains("opencv-matrix rows: expected a count"), "{e}");
    // The largest counts: their product overflows 32 bits, and the data does not match.
    let e = parse(&m("4294967295", "4294967295", "1."), f)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("is 4294967295x4294967295 but has 1 values"),
        "{e}"
    );
    let e = parse(&m("0", "5", ""), f);
    assert!(e.is_ok(), "{e:?}");
    let xml = "<?xml version=\"1.0\"?>\n<opencv_storage>\n<m type_id=\"opencv-matrix\"><rows>2</rows><cols>1e300</cols><dt>d</dt><data>1. 2.</data></m>\n</opencv_storage>\n";
    let e = parse(xml, Path::new("c.xml")).unwrap_err().to_string();
    assert!(e.contains("expected a count"), "{e}");
}
