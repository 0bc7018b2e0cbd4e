//! The `freespace` binary against hostile or oversized input: each case ends with a clear
//! error naming the limit (or a quiet exit), quickly, instead of an abort or a panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn freespace(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_freespace"))
        .args(args)
        .output()
        .expect("run freespace")
}

fn demo_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../luts/demo")
}

/// A copy of the demo site in `dir` with `edit` applied to its text; returns the site file.
fn demo_site_with(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    for e in std::fs::read_dir(demo_dir()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.join(e.file_name())).unwrap();
    }
    let site = dir.join("site.toml");
    let text = std::fs::read_to_string(&site).unwrap();
    std::fs::write(&site, edit(text)).unwrap();
    site
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).trim().to_string()
}

#[test]
fn lutgen_on_a_huge_grid_names_the_lut_size_limit_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let site = demo_site_with(dir.path(), |t| {
        t.replace("cols = 160\nrows = 120", "cols = 46000\nrows = 46000")
    });
    let t = Instant::now();
    let o = freespace(&["lutgen", site.to_str().unwrap()]);
    assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(e.contains("cannot generate the LUT"), "{e}");
    assert!(e.contains("46000x46000"), "{e}");
    assert!(e.contains("4 GiB"), "{e}");
    // A K given on the command line counts: 20000 x 20000 cells with 49 slots each.
    let site = demo_site_with(dir.path(), |t| {
        t.replace("cols = 160\nrows = 120", "cols = 20000\nrows = 20000")
    });
    let o = freespace(&["lutgen", site.to_str().unwrap(), "--k", "49"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("K = 49"), "{}", stderr(&o));
}

#[test]
fn a_camera_of_ten_billion_pixels_is_refused_when_the_site_loads() {
    let dir = tempfile::tempdir().unwrap();
    let site = demo_site_with(dir.path(), |t| {
        t.replacen(
            "width = 640\nheight = 480",
            "width = 100000\nheight = 100000",
            1,
        )
    });
    let t = Instant::now();
    let o = freespace(&["lutgen", site.to_str().unwrap()]);
    assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("cameras too large"), "{e}");
    assert!(
        e.contains("camera \"cam0\" has 100000x100000 = 10000000000 pixels"),
        "{e}"
    );
}

/// Renders frames `frames` of the demo scene and the backgrounds as image files in `dir`.
fn demo_frames(dir: &Path, frames: &[u32]) {
    use freespace_host::setup::site::Site;
    use freespace_host::sim::scene::{CameraView, Scene};
    let site = Site::load(&demo_dir().join("site.toml")).unwrap();
    let scene = Scene::demo();
    for c in &site.cameras {
        let v = CameraView::new(&c.camera, c.width, c.height, &scene);
        let save = |name: String, px: Vec<u8>| {
            image::GrayImage::from_raw(c.width, c.height, px)
                .unwrap()
                .save(dir.join(name))
                .unwrap()
        };
        save(format!("{}_background.pgm", c.name), v.background());
        for &f in frames {
            save(format!("{}_{f:04}.png", c.name), v.render(&scene, f).pixels);
        }
    }
}

#[test]
fn map_into_a_pipe_closed_after_the_first_line_exits_quietly() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    demo_frames(dir.path(), &[3, 4, 5]);
    let site = demo_dir().join("site.toml");
    // `freespace map ... | head -1`: one line read, then the pipe closed.
    let mut child = Command::new(env!("CARGO_BIN_EXE_freespace"))
        .args(["map", site.to_str().unwrap(), "--frames"])
        .arg(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(first.starts_with("frame 3: "), "{first}");
    let o = child.wait_with_output().unwrap();
    let e = stderr(&o);
    assert!(!e.contains("panicked"), "{e}");
    assert_eq!(o.status.code(), Some(0), "{e}");
    assert_eq!(e, "");
    // A pipe closed before anything is written: `lutgen` prints its figures at the end.
    let mut child = Command::new(env!("CARGO_BIN_EXE_freespace"))
        .args(["lutgen", site.to_str().unwrap(), "-o"])
        .arg(dir.path().join("demo.lut"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
}
