//! The live loop on a replayed recording: the maps equal the kernel's, a missing frame is
//! named and handled as a dropped camera, and the page works in a real browser (headless
//! Chromium; skipped with a reason when it is not installed, unless
//! `FREESPACE_REQUIRE_CHROMIUM` is set, as `tests/run.sh` does after installing it).

use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::{Cell, OccupancyMap};
use freespace_host::io::recording::{render_demo, Replay};
use freespace_host::live::{self, LiveOptions, SourceSpec};
use freespace_host::setup::site::Site;
use freespace_host::{io::picture, setup::lutgen, sim::demo};
use freespace_luts::Lut;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

fn options(site: &Path, rec: &Path, out: &Path, lut: &Path) -> LiveOptions {
    LiveOptions {
        site: site.to_path_buf(),
        lut: Some(lut.to_path_buf()),
        source: SourceSpec::Replay {
            dir: rec.to_path_buf(),
            fast: true,
            repeat: false,
        },
        out: out.to_path_buf(),
        record: None,
        port: None,
        frames: None,
        backgrounds: Some(rec.to_path_buf()),
        take_background: false,
        background_frames: 5,
        hold: false,
        maps: live::MapFiles::default(),
    }
}

/// The demo site, its LUT written to `dir`, and a recording of `frames` demo frames.
fn setup(dir: &Path, frames: u32, fps: f64) -> (Site, PathBuf, PathBuf, Vec<u8>) {
    let site = Site::load(&demo::default_site()).unwrap();
    let lut = lutgen::generate(&site, None, <dyn freespace_host::Progress>::none())
        .unwrap()
        .0
        .bytes;
    let lut_path = dir.join("demo.lut");
    std::fs::write(&lut_path, &lut).unwrap();
    let rec = dir.join("rec");
    render_demo(&site, &rec, frames, fps).unwrap();
    (site, lut_path, rec, lut)
}

#[test]
fn replayed_maps_equal_the_kernel_and_a_missing_frame_is_a_dropped_camera() {
    let tmp = tempfile::tempdir().unwrap();
    let (site, lut_path, rec, lut_bytes) = setup(tmp.path(), 4, 10.0);
    // Frame 2 of cam2 is lost on disk.
    let lost = rec.join("frames/g000002_cam2.pgm");
    std::fs::remove_file(&lost).unwrap();
    let out = tmp.path().join("out");
    let mut lines = Vec::new();
    let s = live::run(
        &options(&site.path, &rec, &out, &lut_path),
        Arc::new(AtomicBool::new(false)),
        &mut |_| {},
        &mut |l| lines.push(l.to_string()),
    )
    .unwrap();
    assert_eq!((s.frames, s.complete), (4, 3));
    assert_eq!(s.missed, vec![0, 0, 1, 0]);
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("g000002_cam2.pgm") && w.contains("misses group 2")),
        "{:?}",
        s.warnings
    );

    // Each map equals the plain kernel's on the same frames, as pictures.
    let lut = Lut::parse(&lut_bytes).unwrap();
    let mut replay = Replay::open(&rec).unwrap();
    let bgs: Vec<Vec<u8>> = site
        .cameras
        .iter()
        .map(|c| {
            freespace_host::io::frames::load_gray(
                &rec.join(format!("{}_background.png", c.name)),
                c.width,
                c.height,
            )
            .unwrap()
            .pixels
        })
        .collect();
    let bg_refs: Vec<&[u8]> = bgs.iter().map(|b| b.as_slice()).collect();
    let mut map =
        OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1]).unwrap();
    for n in 0..4 {
        let g = replay.next_group().unwrap();
        let file = out.join(format!("maps/map_{n:06}.png"));
        let got = image::open(&file).unwrap().into_rgb8();
        if g.is_complete() {
            let live: Vec<&[u8]> = g
                .frames
                .iter()
                .map(|f| f.as_ref().unwrap().1.as_slice())
                .collect();
            let fs = FrameSet::new(&lut, &live, &bg_refs).unwrap();
            compute(&fs, Variant::ImageSentinel, &mut map).unwrap();
            let scale = got.width() / lut.cols();
            assert_eq!(got, picture::map_image(&map, scale), "map {n}");
            assert!(
                map.count(Cell::Occupied) > 0,
                "the demo scene has obstacles"
            );
        } else {
            // Without cam2 some cells lose their only free evidence: fewer free cells, and the
            // cells no delivered camera sees are unknown.
            let free = got.pixels().filter(|p| **p == picture::FREE).count();
            let full = image::open(out.join("maps/map_000001.png"))
                .unwrap()
                .into_rgb8();
            let free_full = full.pixels().filter(|p| **p == picture::FREE).count();
            assert!(
                free < free_full,
                "map {n}: {free} free pixels vs {free_full}"
            );
        }
    }
    let status: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("status.json")).unwrap()).unwrap();
    assert_eq!(status["frame"], 3);
    assert_eq!(status["cameras"][2]["missed"], 1);
}

/// The error `live::run` gives for `o`, with its causes.
fn run_err(o: &LiveOptions) -> String {
    let e = live::run(
        o,
        Arc::new(AtomicBool::new(false)),
        &mut |_| {},
        &mut |_| {},
    )
    .expect_err("the run fails");
    format!("{e:#}")
}

#[test]
fn bad_sources_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let site = demo::default_site();
    let mut o = options(
        &site,
        tmp.path(),
        &tmp.path().join("out"),
        Path::new("none.lut"),
    );
    o.lut = None;
    let e = run_err(&o);
    assert!(e.contains("record.toml"), "{e}");
    #[cfg(not(feature = "v4l"))]
    {
        o.source = SourceSpec::Devices {
            paths: vec![PathBuf::from("/dev/video0"); 4],
            formats: vec![],
            fps: 10,
        };
        let e = run_err(&o);
        assert!(e.contains("--features v4l"), "{e}");
    }
    #[cfg(feature = "v4l")]
    {
        o.source = SourceSpec::Devices {
            paths: vec![PathBuf::from("/dev/freespace-no-such-camera"); 4],
            formats: freespace_host::io::luma::PixelFormat::ALL.to_vec(),
            fps: 10,
        };
        let e = run_err(&o);
        let msg = e;
        assert!(
            msg.contains("freespace-no-such-camera") && msg.contains("no such camera"),
            "{msg}"
        );
    }
}

/// The body of `path`, empty when the page does not answer.
fn http_get(addr: SocketAddr, path: &str) -> String {
    live::http_get(&addr.to_string(), path)
        .map(|(_, body)| String::from_utf8_lossy(&body).into_owned())
        .unwrap_or_default()
}

fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .find_map(|c| {
            std::env::var_os("PATH")?
                .to_str()?
                .split(':')
                .map(|d| Path::new(d).join(c))
                .find(|p| p.is_file())
        })
}

fn headless(browser: &Path, args: &[&str]) -> std::process::Output {
    let profile = tempfile::tempdir().unwrap();
    Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--hide-scrollbars",
            "--window-size=1280,900",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(args)
        .output()
        .expect("chromium runs")
}

fn attr<'a>(dom: &'a str, tag_start: &str, name: &str) -> Option<&'a str> {
    let i = dom.find(tag_start)?;
    let tag = &dom[i..i + dom[i..].find('>')?];
    let key = format!("{name}=\"");
    let j = tag.find(&key)? + key.len();
    Some(&tag[j..j + tag[j..].find('"')?])
}

#[test]
fn the_live_page_in_headless_chromium() {
    let Some(browser) = chromium() else {
        if std::env::var_os("FREESPACE_REQUIRE_CHROMIUM").is_some() {
            panic!("FREESPACE_REQUIRE_CHROMIUM is set but no chromium is on PATH");
        }
        println!("skipped: no chromium on PATH (apt-get install chromium)");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (site, lut_path, rec, _) = setup(tmp.path(), 20, 5.0);
    let mut o = options(&site.path, &rec, &tmp.path().join("out"), &lut_path);
    o.source = SourceSpec::Replay {
        dir: rec.clone(),
        fast: false,
        repeat: true,
    };
    o.port = Some(0);
    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = mpsc::channel();
    let st = stop.clone();
    let runner = std::thread::spawn(move || {
        live::run(&o, st, &mut |a| tx.send(a).unwrap(), &mut |_| {}).unwrap()
    });
    let addr = rx.recv_timeout(Duration::from_secs(120)).unwrap();
    let url = format!("http://{addr}/");
    // Wait for the first maps.
    let t = Instant::now();
    while !http_get(addr, "/status.json").contains("\"frame\":2")
        && t.elapsed() < Duration::from_secs(60)
    {
        std::thread::sleep(Duration::from_millis(100));
    }

    let dom1 =
        String::from_utf8_lossy(&headless(&browser, &["--dump-dom", &url]).stdout).into_owned();
    let shot1 = tmp.path().join("a.png");
    headless(
        &browser,
        &[&format!("--screenshot={}", shot1.display()), &url],
    );
    std::thread::sleep(Duration::from_millis(1500));
    let shot2 = tmp.path().join("b.png");
    headless(
        &browser,
        &[&format!("--screenshot={}", shot2.display()), &url],
    );
    let dom2 =
        String::from_utf8_lossy(&headless(&browser, &["--dump-dom", &url]).stdout).into_owned();
    stop.store(true, Ordering::Relaxed);
    let summary = runner.join().unwrap();
    assert!(summary.frames >= 4, "{} frames", summary.frames);

    // It loads, with the map image decoded at its full size and every camera's status.
    assert!(dom1.contains("freespace live: demo"), "{dom1}");
    assert_eq!(
        attr(&dom1, "<img id=\"map\"", "data-loaded"),
        Some("640x480"),
        "{dom1}"
    );
    for c in 0..4 {
        assert_eq!(
            attr(&dom1, &format!("<tr id=\"cam-{c}\""), "data-state"),
            Some("ok"),
            "camera {c}: {dom1}"
        );
    }
    assert!(dom1.contains("maps/s"));
    let f1: u64 = attr(&dom1, "<body", "data-frame").unwrap().parse().unwrap();
    let f2: u64 = attr(&dom2, "<body", "data-frame").unwrap().parse().unwrap();
    assert_ne!(f1, f2, "the page shows a newer map frame");

    // The map region of the two screenshots differs (the obstacles moved) and shows a map.
    let a = image::open(&shot1).unwrap().into_rgb8();
    let b = image::open(&shot2).unwrap().into_rgb8();
    let region = |img: &image::RgbImage| -> Vec<image::Rgb<u8>> {
        (8..488)
            .flat_map(|y| (8..648).map(move |x| (x, y)))
            .map(|(x, y)| *img.get_pixel(x, y))
            .collect()
    };
    let (ra, rb) = (region(&a), region(&b));
    let free = ra.iter().filter(|p| **p == picture::FREE).count();
    assert!(free > ra.len() / 2, "{free} free pixels in the map region");
    let differ = ra.iter().zip(&rb).filter(|(x, y)| x != y).count();
    assert!(
        differ > 100,
        "{differ} map pixels changed between the captures"
    );
}

/// Replays the recording of `setup` as fast as it goes, repeated, for `frames` map frames.
fn fast_repeat(site: &Site, rec: &Path, out: &Path, lut: &Path, frames: u64) -> LiveOptions {
    let mut o = options(&site.path, rec, out, lut);
    o.source = SourceSpec::Replay {
        dir: rec.to_path_buf(),
        fast: true,
        repeat: true,
    };
    o.frames = Some(frames);
    o
}

#[test]
fn a_polling_reader_never_sees_a_partial_status_and_the_map_files_stay_bounded() {
    let tmp = tempfile::tempdir().unwrap();
    let (site, lut_path, rec, _) = setup(tmp.path(), 3, 10.0);
    let out = tmp.path().join("out");
    let mut o = fast_repeat(&site, &rec, &out, &lut_path, 60);
    o.maps = live::MapFiles::Last(5);
    let done = Arc::new(AtomicBool::new(false));
    let (d, status) = (done.clone(), out.join("status.json"));
    let reader = std::thread::spawn(move || {
        let (mut reads, mut bad) = (0u64, Vec::new());
        while !d.load(Ordering::Relaxed) {
            match std::fs::read_to_string(&status) {
                Ok(text) => {
                    reads += 1;
                    if serde_json::from_str::<serde_json::Value>(&text).is_err() {
                        bad.push(text.len());
                    }
                }
                Err(e) => assert_eq!(e.kind(), std::io::ErrorKind::NotFound, "{e}"),
            }
        }
        (reads, bad)
    });
    let s = live::run(
        &o,
        Arc::new(AtomicBool::new(false)),
        &mut |_| {},
        &mut |_| {},
    )
    .unwrap();
    done.store(true, Ordering::Relaxed);
    let (reads, bad) = reader.join().unwrap();
    assert_eq!(s.frames, 60);
    assert!(reads > 100, "only {reads} reads");
    assert!(
        bad.is_empty(),
        "{} of {reads} reads were partial: {bad:?}",
        bad.len()
    );
    let mut maps: Vec<String> = std::fs::read_dir(out.join("maps"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    maps.sort();
    assert_eq!(
        maps,
        (55..60)
            .map(|n| format!("map_{n:06}.png"))
            .collect::<Vec<_>>()
    );
    // Only the latest.
    let out2 = tmp.path().join("out2");
    let mut o = fast_repeat(&site, &rec, &out2, &lut_path, 4);
    o.maps = live::MapFiles::LatestOnly;
    live::run(
        &o,
        Arc::new(AtomicBool::new(false)),
        &mut |_| {},
        &mut |_| {},
    )
    .unwrap();
    let maps: Vec<_> = std::fs::read_dir(out2.join("maps")).unwrap().collect();
    assert_eq!(maps.len(), 1);
    assert!(out2.join("maps/latest.png").is_file());
}

#[test]
fn an_unwritable_map_folder_is_a_warning_and_mapping_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    let (site, lut_path, rec, _) = setup(tmp.path(), 3, 10.0);
    let out = tmp.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    // A folder nobody can create files in, root included: a process folder of /proc.
    std::os::unix::fs::symlink("/proc/self", out.join("maps")).unwrap();
    let o = fast_repeat(&site, &rec, &out, &lut_path, 20);
    let mut lines = Vec::new();
    let s = live::run(
        &o,
        Arc::new(AtomicBool::new(false)),
        &mut |_| {},
        &mut |l| lines.push(l.to_string()),
    )
    .unwrap();
    assert_eq!(s.frames, 20);
    assert_eq!(s.write_failures, 20);
    // Said once, not at every frame, in the summary and in status.json.
    let said: Vec<_> = s
        .warnings
        .iter()
        .filter(|w| w.contains("map files"))
        .collect();
    assert_eq!(said.len(), 1, "{:?}", s.warnings);
    assert!(said[0].contains("cannot write"), "{said:?}");
    let status: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("status.json")).unwrap()).unwrap();
    assert_eq!(status["frame"], 19);
    assert!(status["write_failures"].as_u64().unwrap() >= 19);
    assert!(
        status["warnings"].to_string().contains("map files"),
        "{status}"
    );
}
