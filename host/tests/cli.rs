//! The `freespace` binary: subcommands on the bundled site, and bad input giving one clear
//! line and a non-zero exit code.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn freespace(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_freespace"))
        .args(args)
        .output()
        .expect("run freespace")
}

fn demo_site() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../luts/demo/site.toml")
}

fn stderr_line(o: &Output) -> String {
    let s = String::from_utf8_lossy(&o.stderr).trim().to_string();
    assert_eq!(s.lines().count(), 1, "one line expected, got:\n{s}");
    s
}

#[test]
fn help_lists_subcommands() {
    let o = freespace(&["--help"]);
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    for sub in ["lutgen", "map", "demo"] {
        assert!(s.contains(sub), "{sub} missing from --help:\n{s}");
    }
}

#[test]
fn lutgen_writes_lut_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo.lut");
    let o = freespace(&[
        "lutgen",
        demo_site().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("K = "), "{s}");
    assert!(s.contains("cells seen by no camera: 0"), "{s}");
    let bytes = std::fs::read(&out).unwrap();
    let lut = freespace_luts::Lut::parse(&bytes).unwrap();
    assert_eq!((lut.cols(), lut.rows(), lut.camera_count()), (160, 120, 4));
    assert!(dir.path().join("demo.coverage.png").exists());
}

#[test]
fn missing_site_is_one_line_naming_it() {
    let o = freespace(&["lutgen", "/nonexistent/site.toml"]);
    assert!(!o.status.success());
    let e = stderr_line(&o);
    assert!(e.contains("/nonexistent/site.toml"), "{e}");
}

#[test]
fn corrupt_lut_is_refused_with_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let lut = dir.path().join("bad.lut");
    std::fs::write(&lut, b"FSLT\x01\x00garbage that is not a LUT at all").unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    let o = freespace(&[
        "map",
        demo_site().to_str().unwrap(),
        "--frames",
        frames.to_str().unwrap(),
        "--lut",
        lut.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let e = stderr_line(&o);
    assert!(e.contains("bad.lut") && e.contains("LUT"), "{e}");
}

#[test]
fn map_from_image_files() {
    use freespace_host::setup::site::Site;
    use freespace_host::sim::scene::{CameraView, Scene};
    let site = Site::load(&demo_site()).unwrap();
    let scene = Scene::demo();
    let dir = tempfile::tempdir().unwrap();
    for c in &site.cameras {
        let v = CameraView::new(&c.camera, c.width, c.height, &scene);
        let save = |name: String, px: Vec<u8>| {
            image::GrayImage::from_raw(c.width, c.height, px)
                .unwrap()
                .save(dir.path().join(name))
                .unwrap()
        };
        save(format!("{}_background.pgm", c.name), v.background());
        save(format!("{}_0007.png", c.name), v.render(&scene, 7).pixels);
    }
    let o = freespace(&[
        "map",
        demo_site().to_str().unwrap(),
        "--frames",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Per-frame figures reach a pipe too (no progress bar is drawn there).
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("frame 7: ") && out.contains(" occupied"),
        "{out}"
    );
    let map = image::open(dir.path().join("maps/map_0007.png"))
        .unwrap()
        .into_rgb8();
    // Some cells free (white) and some occupied (dark): the obstacles of frame 7 are on it.
    let dark = map
        .pixels()
        .filter(|p| p.0 == freespace_host::io::picture::OCCUPIED.0)
        .count();
    let free = map
        .pixels()
        .filter(|p| p.0 == freespace_host::io::picture::FREE.0)
        .count();
    assert!(dark > 0 && free > dark, "dark {dark}, free {free}");
    // A missing camera image is named.
    std::fs::remove_file(
        dir.path()
            .join(format!("{}_0007.png", site.cameras[2].name)),
    )
    .unwrap();
    let o = freespace(&[
        "map",
        demo_site().to_str().unwrap(),
        "--frames",
        dir.path().to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let e = stderr_line(&o);
    assert!(
        e.contains(&format!("no image of camera `{}`", site.cameras[2].name)),
        "{e}"
    );
}

#[test]
fn background_from_frames_with_people_walking_through() {
    use freespace_host::setup::site::Site;
    use freespace_host::sim::scene::{CameraView, Scene};
    let site = Site::load(&demo_site()).unwrap();
    let scene = Scene::demo();
    let dir = tempfile::tempdir().unwrap();
    let views: Vec<CameraView> = site
        .cameras
        .iter()
        .map(|c| CameraView::new(&c.camera, c.width, c.height, &scene))
        .collect();
    // Eleven frames 30 apart, with the obstacles moving through; per pixel, how many of them
    // show an obstacle.
    let mut covered: Vec<Vec<u32>> = Vec::new();
    for (c, v) in site.cameras.iter().zip(&views) {
        let mut cov = vec![0u32; (c.width * c.height) as usize];
        for k in 0..11u32 {
            let r = v.render(&scene, k * 30);
            for (n, &o) in cov.iter_mut().zip(&r.obstacle) {
                *n += (o != 0) as u32;
            }
            image::GrayImage::from_raw(c.width, c.height, r.pixels)
                .unwrap()
                .save(dir.path().join(format!("{}_{k:04}.pgm", c.name)))
                .unwrap();
        }
        covered.push(cov);
    }
    let out = dir.path().join("bg");
    let o = freespace(&[
        "background",
        demo_site().to_str().unwrap(),
        "--frames",
        dir.path().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (c, v) in site.cameras.iter().zip(&views) {
        let got = image::open(out.join(format!("{}_background.png", c.name)))
            .unwrap()
            .into_luma8()
            .into_raw();
        let want = v.background();
        // Every pixel an obstacle covered in fewer than half of the frames is the empty room
        // within the renderer's noise bound (3.5 sigma of 3 levels: when 5 of 11 frames are an
        // obstacle, the median is an extreme of the 6 noisy floor samples); the others cannot
        // be, and are few.
        let cov = &covered[site.cameras.iter().position(|x| x.name == c.name).unwrap()];
        let mostly_free: Vec<usize> = (0..want.len()).filter(|&p| cov[p] < 6).collect();
        let wrong = mostly_free
            .iter()
            .filter(|&&p| got[p].abs_diff(want[p]) > 11)
            .count();
        assert_eq!(
            wrong, 0,
            "{}: pixels free in most frames but not the floor",
            c.name
        );
        let share = mostly_free.len() as f64 / want.len() as f64;
        assert!(
            share >= 0.9,
            "{}: only {share:.3} of the pixels free in most frames",
            c.name
        );
    }
    // No frames at all is one clear line.
    let empty = tempfile::tempdir().unwrap();
    let o = freespace(&[
        "background",
        demo_site().to_str().unwrap(),
        "--frames",
        empty.path().to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr_line(&o).contains("no frames found"));
}

#[test]
fn record_demo_then_live_replay_and_preview() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let site = demo_site();
    let o = freespace(&["record-demo", rec.to_str().unwrap(), "--frames", "3"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Recording into the same folder again is refused, and nothing is overwritten.
    let again = freespace(&["record-demo", rec.to_str().unwrap(), "--frames", "1"]);
    assert!(!again.status.success());
    assert!(stderr_line(&again).contains("already holds a recording"));

    let out = dir.path().join("live");
    let o = freespace(&[
        "live",
        site.to_str().unwrap(),
        "--replay",
        rec.to_str().unwrap(),
        "--backgrounds",
        rec.to_str().unwrap(),
        "--fast",
        "--no-serve",
        "-o",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("3 map frames (3 with every camera)"),
        "{stdout}"
    );
    for n in 0..3 {
        assert!(out.join(format!("maps/map_{n:06}.png")).is_file());
    }

    let prev = dir.path().join("preview");
    let o = freespace(&[
        "preview",
        site.to_str().unwrap(),
        "--backgrounds",
        rec.to_str().unwrap(),
        "-o",
        prev.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in ["cam0_preview.png", "cam3_preview.png", "coverage.png"] {
        let img = image::open(prev.join(name)).unwrap().into_rgb8();
        assert!(img.width() > 0, "{name}");
    }
    // The background shows through the overlay: not the mid grey used without one.
    let p = image::open(prev.join("cam0_preview.png"))
        .unwrap()
        .into_rgb8();
    assert!(p.pixels().any(|px| px[0] != px[1] || px[0] != 128));
}

#[test]
fn live_without_devices_or_with_a_bad_device_flag_says_what_to_do() {
    let site = demo_site();
    let o = freespace(&["live", site.to_str().unwrap(), "--no-serve"]);
    assert!(!o.status.success());
    let e = stderr_line(&o);
    assert!(
        e.contains("no device for camera cam0") && e.contains("--device"),
        "{e}"
    );
    let o = freespace(&[
        "live",
        site.to_str().unwrap(),
        "--device",
        "camX=/dev/video0",
    ]);
    assert!(!o.status.success());
    let e = stderr_line(&o);
    assert!(e.contains("no camera `camX`") && e.contains("cam0"), "{e}");
}

#[test]
fn lutgen_writes_planes_into_the_one_lut_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo.lut");
    let site = demo_site();
    let o = freespace(&[
        "lutgen",
        site.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--planes",
        "500,1000",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("plane z = 500 mm") && stdout.contains("plane z = 1000 mm"),
        "{stdout}"
    );
    let bytes = std::fs::read(&out).unwrap();
    let stack = freespace_luts::LutStack::parse(&bytes).unwrap();
    assert_eq!(stack.plane_count(), 2);
    // Every tool that reads a LUT file takes its floor.
    let prev = dir.path().join("preview");
    let o = freespace(&[
        "preview",
        site.to_str().unwrap(),
        "--lut",
        out.to_str().unwrap(),
        "-o",
        prev.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bad = freespace(&["lutgen", site.to_str().unwrap(), "--planes", "1000,500"]);
    assert!(!bad.status.success());
    assert!(stderr_line(&bad).contains("increasing"));
}

#[test]
fn missing_site_says_the_cause_once_and_exits_with_2() {
    let o = freespace(&["lutgen", "/nope.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr_line(&o);
    assert_eq!(e.matches("No such file or directory").count(), 1, "{e}");
}

#[test]
fn lutgen_json_is_one_document_on_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo.lut");
    let o = freespace(&[
        "lutgen",
        demo_site().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--planes",
        "500",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["cameras"].as_array().unwrap().len(), 4);
    assert!(doc["k"].as_u64().unwrap() > 0);
    assert_eq!(doc["planes"][0]["z_mm"], 500);
    assert_eq!(doc["lut"], out.to_str().unwrap());
    assert!(String::from_utf8_lossy(&o.stderr).contains("cells seen by no camera: 0"));
}

#[test]
fn calibrate_check_json_is_one_document_on_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let o = freespace(&[
        "calibrate",
        "check",
        "--data",
        dir.path().join("absent").to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(doc["noncoplanar"].as_array().unwrap().len(), 3);
    assert!(doc["willson_coplanar"].is_null());
    assert_eq!(doc["failures"], serde_json::json!([]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("not found") && err.contains("== Speed"),
        "{err}"
    );
}
