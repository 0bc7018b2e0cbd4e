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
    // Every kernel variant writes the same map, as PNG, ROS map_server and wire frames.
    let mut streams = Vec::new();
    for variant in ["image-sentinel", "image-masked", "map-based", "fast"] {
        let out = dir.path().join(variant);
        let o = freespace(&[
            "map",
            demo_site().to_str().unwrap(),
            "--frames",
            dir.path().to_str().unwrap(),
            "--variant",
            variant,
            "--format",
            "png,ros,wire",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(out.join("map_0007.png").exists());
        streams.push(std::fs::read(out.join("maps.bin")).unwrap());
        let yaml = std::fs::read_to_string(out.join("map_0007.yaml")).unwrap();
        let meta = freespace_host::io::ros::parse_yaml(&yaml).unwrap();
        assert_eq!(meta.image, "map_0007.pgm");
        assert!((meta.resolution - site.grid.cell_size / 1000.0).abs() < 1e-12);
        let pgm = freespace_host::io::pgm::read(&out.join("map_0007.pgm")).unwrap();
        assert_eq!((pgm.width, pgm.height), (site.grid.cols, site.grid.rows));
        let occupied = pgm.pixels.iter().filter(|&&p| p == 0).count();
        // The PNG draws each cell as 4 x 4 pixels.
        assert_eq!(occupied * 16, dark, "{variant}");
    }
    assert!(streams.windows(2).all(|w| w[0] == w[1]));
    // One frame, delimited by its trailing zero.
    let mut bytes = streams[0].clone();
    assert_eq!(bytes.iter().filter(|&&b| b == 0).count(), 1);
    let end = bytes.len() - 1;
    let frame = freespace_core::wire::MapFrame::decode(&mut bytes[..end]).expect("a wire frame");
    assert_eq!(frame.header().meta.seq, 7);
    assert_eq!(
        frame
            .cells()
            .filter(|&c| c == freespace_core::map::Cell::Occupied)
            .count()
            * 16,
        dark
    );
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

/// With a LUT of plane records, `map` also writes the obstacle map: orange cells over the map,
/// and their count per frame; without planes, no obstacle map.
#[test]
fn map_writes_the_obstacle_map_with_plane_records() {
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
    let lut = dir.path().join("planes.lut");
    let o = freespace(&[
        "lutgen",
        demo_site().to_str().unwrap(),
        "--planes",
        "500,1000",
        "-o",
        lut.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.path().join("with_planes");
    let o = freespace(&[
        "map",
        demo_site().to_str().unwrap(),
        "--frames",
        dir.path().to_str().unwrap(),
        "--lut",
        lut.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let cells: usize = text
        .lines()
        .find(|l| l.starts_with("frame 7: "))
        .and_then(|l| {
            l.split(", ")
                .find_map(|p| p.strip_suffix(" obstacle cells"))
        })
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no obstacle count in {text}"));
    assert!(cells > 0, "{text}");
    let img = image::open(out.join("obstacles_0007.png"))
        .unwrap()
        .into_rgb8();
    let orange = img.pixels().filter(|p| p.0 == [255, 140, 0]).count();
    // Each cell is 4 x 4 pixels.
    assert_eq!(orange, cells * 16);
    // The floor map is the same as without planes.
    let plain = dir.path().join("plain");
    let o = freespace(&[
        "map",
        demo_site().to_str().unwrap(),
        "--frames",
        dir.path().to_str().unwrap(),
        "-o",
        plain.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stdout).contains("obstacle cells"));
    assert!(!plain.join("obstacles_0007.png").exists());
    assert_eq!(
        std::fs::read(plain.join("map_0007.png")).unwrap(),
        std::fs::read(out.join("map_0007.png")).unwrap()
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
fn longterm_json_is_one_document_and_missed_targets_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lt");
    // 20 frames are too few for the placed object to become static: a target is missed.
    let o = freespace(&[
        "longterm",
        "-o",
        out.to_str().unwrap(),
        "--frames",
        "20",
        "--width",
        "160",
        "--cols",
        "80",
        "--no-cost",
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON document");
    assert_eq!(v["run"], "evaluation");
    assert_eq!(v["figures"]["frames"], 20);
    let missed = v["missed"].as_array().unwrap();
    assert!(missed.iter().any(|m| m == "static latency"), "{v}");
    // The prose went to stderr, the failed check last.
    assert!(stderr.contains("track continuity:"), "{stderr}");
    let last = stderr.trim_end().lines().last().unwrap_or("");
    assert!(
        last.starts_with("error: ") && last.contains("static latency"),
        "{stderr}"
    );
    for f in [
        "figures.json",
        "tracks.jsonl",
        "static_map.pgm",
        "static_map.yaml",
        "layers.gif",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
}

#[test]
fn demo_json_is_the_summary_on_stdout_and_a_low_recall_fails_the_check() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let o = freespace(&[
        "demo",
        "--frames",
        "2",
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON document");
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary, file);
    assert!(summary["min_recall"].as_f64().unwrap() >= 0.99, "{summary}");
    assert!(stderr.contains("frame   1: recall"), "{stderr}");
    assert!(
        stderr.contains("variants agree on every frame: true"),
        "{stderr}"
    );

    // A threshold above every obstacle's contrast: nothing is occupied, the check fails (1)
    // and the summary is still the one document on stdout.
    let site_dir = dir.path().join("site");
    std::fs::create_dir(&site_dir).unwrap();
    let demo_dir = demo_site().parent().unwrap().to_path_buf();
    for cam in ["cam0", "cam1", "cam2", "cam3"] {
        let name = format!("{cam}.toml");
        std::fs::copy(demo_dir.join(&name), site_dir.join(&name)).unwrap();
    }
    let text = std::fs::read_to_string(demo_site()).unwrap();
    assert!(text.contains("threshold = 25"));
    std::fs::write(
        site_dir.join("site.toml"),
        text.replace("threshold = 25", "threshold = 250"),
    )
    .unwrap();
    let site = site_dir.join("site.toml");
    let o = freespace(&[
        "demo",
        "--frames",
        "1",
        "--site",
        site.to_str().unwrap(),
        "-o",
        dir.path().join("blind").to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON document");
    assert!(summary["min_recall"].as_f64().unwrap() < 0.99, "{summary}");
    let stderr = String::from_utf8_lossy(&o.stderr);
    let last = stderr.trim().lines().last().unwrap_or_default();
    assert!(
        last.starts_with("error: recall") && last.contains("below 0.99"),
        "{stderr}"
    );
}

#[test]
fn bench_json_is_the_report_on_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let o = freespace(&[
        "bench",
        "--only",
        "b",
        "--budget-ms",
        "5",
        "--no-sweep",
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON document");
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    assert_eq!(report, file);
    let configs = report["configs"].as_array().unwrap();
    assert_eq!(configs.len(), 1);
    assert_eq!(configs[0]["config"]["name"], "b");
    // The merge of a worker's map was timed: a map of 160 x 120 cells takes some time.
    let merge = configs[0]["merge_s"].as_f64().unwrap();
    assert!(merge > 0.0 && merge < 1.0, "merge_s {merge}");
    assert!(report["tau_sweep"].is_null());
    assert!(stderr.contains("(b) 4 cameras 320x240"), "{stderr}");
    assert!(
        stderr.contains("LUT generation for (a) on one core"),
        "{stderr}"
    );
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

/// A copy of the demo site in `dir`, with `edit` applied to its site file.
fn edited_demo_site(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let src = demo_site().parent().unwrap().to_path_buf();
    for e in std::fs::read_dir(&src).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, dir.join(p.file_name().unwrap())).unwrap();
    }
    let site = dir.join("site.toml");
    let text = std::fs::read_to_string(&site).unwrap();
    std::fs::write(&site, edit(text)).unwrap();
    site
}

#[test]
fn a_lut_of_other_thresholds_or_camera_sizes_is_refused_naming_the_lut() {
    let dir = tempfile::tempdir().unwrap();
    let lut = dir.path().join("demo.lut");
    let o = freespace(&[
        "lutgen",
        demo_site().to_str().unwrap(),
        "-o",
        lut.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let frames = tempfile::tempdir().unwrap();

    // The site's threshold changed after the LUT was made: the site's is the one that counts.
    let tau = tempfile::tempdir().unwrap();
    let site = edited_demo_site(tau.path(), |t| {
        t.replacen("threshold = 25", "threshold = 31", 1)
    });
    let args = |site: &Path| {
        let v: Vec<String> = vec![
            "map".into(),
            site.display().to_string(),
            "--frames".into(),
            frames.path().display().to_string(),
            "--lut".into(),
            lut.display().to_string(),
        ];
        v
    };
    let a = args(&site);
    let o = freespace(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(o.status.code(), Some(2));
    let e = stderr_line(&o);
    assert!(
        e.contains("demo.lut: camera cam0 has threshold 25 in the LUT and 31 in the site file"),
        "{e}"
    );

    // A LUT for 640x480 cameras given to a site of 320x240 ones: the LUT is named, not the frames.
    let small = tempfile::tempdir().unwrap();
    let site = edited_demo_site(small.path(), |t| {
        t.replacen("width = 640\nheight = 480", "width = 320\nheight = 240", 1)
    });
    let a = args(&site);
    let o = freespace(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(o.status.code(), Some(2));
    let e = stderr_line(&o);
    assert!(
        e.contains("demo.lut: the LUT is for camera cam0 at 640x480 pixels, the site says 320x240"),
        "{e}"
    );
}

#[test]
fn lutgen_fails_naming_a_camera_that_maps_no_pixel() {
    let dir = tempfile::tempdir().unwrap();
    // The grid moved far away from where the cameras look.
    let site = edited_demo_site(dir.path(), |t| {
        t.replacen("origin_x = 0.0", "origin_x = 900000.0", 1)
    });
    let o = freespace(&[
        "lutgen",
        site.to_str().unwrap(),
        "-o",
        dir.path().join("x.lut").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr_line(&o);
    assert!(e.contains("camera cam0: no pixel maps to the map"), "{e}");
    assert!(
        e.contains("the grid does not cover the floor this camera sees"),
        "{e}"
    );
    assert!(!dir.path().join("x.lut").exists());
}
