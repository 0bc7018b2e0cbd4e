//! The six-camera MultiviewX site set up from its OpenCV files as a user would, then scored by
//! `freespace eval`. Skips with a printed reason when the reference data is not beside the
//! checkout.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn freespace(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_freespace"))
        .args(args)
        .output()
        .expect("run freespace")
}

fn data() -> Option<PathBuf> {
    freespace_host::reference_data::data_dir("multiviewx-dev")
}

/// Imports the six calibrations into `dir` (with `axes`, or none) and writes the site file.
fn set_up(dir: &Path, data: &Path, axes: Option<&str>) -> Vec<Output> {
    let mut outs = Vec::new();
    let mut site = String::from(
        "name = \"multiviewx\"\n\n[grid]\norigin_x = 0.0\norigin_y = -16000.0\ncell_size = 25.0\ncols = 1000\nrows = 640\n",
    );
    for k in 1..=6 {
        let intr = data.join(format!("calibrations/intrinsic/intr_Camera{k}.xml"));
        let extr = data.join(format!("calibrations/extrinsic/extr_Camera{k}.xml"));
        let out = dir.join(format!("C{k}.toml"));
        let mut args = vec![
            "import-calib".to_string(),
            intr.display().to_string(),
            extr.display().to_string(),
            "--world-unit-mm".into(),
            "1000".into(),
            "-o".into(),
            out.display().to_string(),
        ];
        if let Some(a) = axes {
            args.push("--world-axes".into());
            args.push(a.into());
        }
        outs.push(freespace(
            &args.iter().map(String::as_str).collect::<Vec<_>>(),
        ));
        site += &format!(
            "\n[[camera]]\nname = \"C{k}\"\ncalibration = \"C{k}.toml\"\nwidth = 1920\nheight = 1080\n"
        );
    }
    std::fs::write(dir.join("site.toml"), site).unwrap();
    outs
}

#[test]
fn multiviewx_from_its_opencv_files_to_a_detection_score() {
    let Some(data) = data() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // As shipped, every camera puts the floor behind it: each import fails naming the camera
    // and the option that fixes it.
    for (k, o) in set_up(dir.path(), &data, None).iter().enumerate() {
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains(&format!(
                "camera C{}: the floor (z = 0) is behind the camera",
                k + 1
            )) && e.contains("--world-axes x,-y,z"),
            "{e}"
        );
    }
    // Converted from the data set's left-handed world, all six import and map pixels.
    for o in set_up(dir.path(), &data, Some("x,-y,z")) {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let site = dir.path().join("site.toml");
    let lut = dir.path().join("mvx.lut");
    let o = freespace(&[
        "lutgen",
        site.to_str().unwrap(),
        "--planes",
        "500,1000",
        "-o",
        lut.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let figures: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for cam in figures["cameras"].as_array().unwrap() {
        // Every camera sees a large part of the playground.
        assert!(cam["mapped"].as_u64().unwrap() > 500_000, "{cam}");
    }

    let out = dir.path().join("eval");
    let o = freespace(&[
        "eval",
        site.to_str().unwrap(),
        "--frames",
        data.join("Image_subsets").to_str().unwrap(),
        "--annotations",
        data.join("annotations_positions").to_str().unwrap(),
        "--annotation-offset",
        "1",
        "--world-axes",
        "x,-y,z",
        "--lut",
        lut.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    eprintln!("{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["frames"], 5);
    // 20 people in the first annotated instant, 22 in the four others.
    assert_eq!(r["total"]["gt"], 108);
    let (tp, fp, fn_) = (
        r["total"]["tp"].as_u64().unwrap(),
        r["total"]["fp"].as_u64().unwrap(),
        r["total"]["fn_"].as_u64().unwrap(),
    );
    assert_eq!(tp + fn_, 108);
    let moda = r["moda"].as_f64().unwrap();
    assert!((moda - (1.0 - (fp + fn_) as f64 / 108.0)).abs() < 1e-9);
    assert!(r["median"]["floor_ms"].as_f64().unwrap() > 0.0);
    assert!(r["median"]["verify_ms"].as_f64().unwrap() > 0.0);
    // The verification in the cameras removes the obstacle map's phantoms: MODA at least 60%
    // (the detection target), well above the obstacle map's components taken as detections.
    let c = &r["components_total"];
    let components_moda = 1.0
        - (c["fp"].as_u64().unwrap() + c["fn_"].as_u64().unwrap()) as f64
            / c["gt"].as_u64().unwrap() as f64;
    assert!(moda >= 0.60, "MODA {moda}");
    assert!(
        moda > components_moda + 0.2,
        "MODA {moda}, components {components_moda}"
    );
    let lines = std::fs::read_to_string(out.join("detections.jsonl")).unwrap();
    assert_eq!(lines.lines().count() as u64, tp + fp);
    for n in 0..5 {
        assert!(out.join(format!("eval_{n:04}.png")).is_file());
    }
}
