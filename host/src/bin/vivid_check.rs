//! `vivid-check`: the capture test on a real V4L2 driver, the kernel's `vivid`.
//! `tests/vivid/run.sh` boots a VM with `vivid n_devs=4` and runs this, with the host's C
//! libraries, as the VM's only program. It checks, on four virtual cameras:
//!
//! 1. format negotiation: GREY, YUYV and NV12 at 640x480, and clear errors for a missing
//!    device, a size the camera cannot give and a camera that is busy;
//! 2. backgrounds: with the test pattern still, the median of a few frames is steady and
//!    later frames match it;
//! 3. detection: with the pattern moving, every camera shows changed pixels;
//! 4. grouping: frames of the four cameras are grouped by timestamp within the tolerance;
//! 5. the live loop (`freespace live` on the bundled demo site): maps are made and written,
//!    the page is served on loopback, and an unchanged scene maps with no occupied cell;
//! 6. a camera unplugged mid-run (vivid's "Disconnect") is reported lost and the groups go on
//!    with the other three.
//!
//! Every check prints one line; the last line is `VIVID-CHECK PASS` or `VIVID-CHECK FAIL`.

use freespace_host::capture::background;
use freespace_host::capture::grouping::{Group, Grouper};
use freespace_host::capture::v4l2::{
    set_control, Camera, CameraRequest, CaptureError, Rig, RigEvent,
};
use freespace_host::io::luma::PixelFormat;
use freespace_host::live::{self, LiveOptions, SourceSpec};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const W: u32 = 640;
const H: u32 = 480;
/// vivid's default rate at 640x480; four cameras at 25 fps outrun a software-emulated VM.
const FPS: u32 = 5;
/// The site's background-difference threshold.
const TAU: u8 = 25;

struct Check {
    failed: Vec<String>,
}

impl Check {
    fn that(&mut self, name: &str, ok: bool, detail: String) {
        println!(
            "vivid-check: {name}: {} ({detail})",
            if ok { "ok" } else { "FAIL" }
        );
        if !ok {
            self.failed.push(name.to_string());
        }
    }
}

fn request(path: &Path, formats: &[PixelFormat]) -> CameraRequest {
    CameraRequest {
        path: path.to_path_buf(),
        width: W,
        height: H,
        fps: FPS,
        formats: formats.to_vec(),
    }
}

/// Cameras reported lost, with the reason.
type Lost = Vec<(usize, String)>;

/// Collects `n` groups from the rig (or until `timeout`), with any lost cameras.
fn collect(
    rig: &Rig,
    grouper: &mut Grouper<Vec<u8>>,
    n: usize,
    timeout: Duration,
) -> (Vec<Group<Vec<u8>>>, Lost) {
    let t = Instant::now();
    let mut groups = Vec::new();
    let mut lost = Vec::new();
    while groups.len() < n && t.elapsed() < timeout {
        match rig.next(Duration::from_millis(500)) {
            Some(RigEvent::Frame(f)) => {
                if let Ok(g) = grouper.push(f) {
                    groups.extend(g);
                }
            }
            Some(RigEvent::Lost { camera, reason }) => lost.push((camera, reason)),
            None => {}
        }
    }
    groups.truncate(n);
    (groups, lost)
}

/// Drops the frames already waiting in the rig's queue; returns the camera losses among them.
fn drain(rig: &Rig) -> Lost {
    let mut lost = Vec::new();
    while let Some(event) = rig.try_next() {
        if let RigEvent::Lost { camera, reason } = event {
            lost.push((camera, reason));
        }
    }
    lost
}

/// Share of pixels differing from `bg` by more than the threshold.
fn changed(frame: &[u8], bg: &[u8]) -> f64 {
    let n = frame
        .iter()
        .zip(bg)
        .filter(|(&a, &b)| a.abs_diff(b) > TAU)
        .count();
    n as f64 / frame.len().max(1) as f64
}

/// The body of `path` when the page answers it with 200 OK; empty otherwise.
fn http_get(addr: std::net::SocketAddr, path: &str) -> String {
    match freespace_host::live::http_get(&addr.to_string(), path) {
        Ok((200, body)) => String::from_utf8_lossy(&body).into_owned(),
        _ => String::new(),
    }
}

fn set_all(ck: &mut Check, paths: &[PathBuf], name: &str, value: i64) {
    let ok = paths
        .iter()
        .all(|p| matches!(set_control(p, name, Some(value)), Ok(true)));
    ck.that(
        &format!("control \"{name}\" = {value}"),
        ok,
        format!("{} cameras", paths.len()),
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let site = PathBuf::from(args.get(1).map_or("/site/site.toml", |s| s.as_str()));
    let lut = PathBuf::from(args.get(2).map_or("/site/demo.lut", |s| s.as_str()));
    let out = PathBuf::from(args.get(3).map_or("/tmp/vivid", |s| s.as_str()));
    let paths: Vec<PathBuf> = (0..4)
        .map(|i| PathBuf::from(format!("/dev/video{i}")))
        .collect();
    let mut ck = Check { failed: Vec::new() };

    // 1. Negotiation and bad input.
    let formats = [
        PixelFormat::Grey,
        PixelFormat::Yuyv,
        PixelFormat::Nv12,
        PixelFormat::Yuyv,
    ];
    let mut cams = Vec::new();
    for (p, f) in paths.iter().zip(formats) {
        match Camera::open(&request(p, &[f])) {
            Ok(c) => {
                ck.that("negotiate", c.format() == f, c.describe());
                cams.push(c);
            }
            Err(e) => ck.that("negotiate", false, e.to_string()),
        }
    }
    if cams.len() != 4 {
        println!("VIVID-CHECK FAIL: cameras did not open");
        return;
    }
    let missing = Camera::open(&request(Path::new("/dev/video9"), &PixelFormat::ALL));
    ck.that(
        "missing camera is named",
        matches!(&missing, Err(CaptureError::NotFound(p)) if p.ends_with("video9")),
        missing.err().map_or("opened?".into(), |e| e.to_string()),
    );
    let mut odd = request(&paths[0], &[PixelFormat::Grey]);
    odd.width = 641;
    odd.height = 479;
    let size = Camera::open(&odd);
    let msg = size
        .as_ref()
        .err()
        .map_or("opened?".into(), |e| e.to_string());
    ck.that(
        "unavailable size lists the offers",
        matches!(size, Err(CaptureError::Size { .. })) && msg.contains("640x480"),
        msg,
    );

    // 2. Still pattern: backgrounds, then frames that match them.
    set_all(&mut ck, &paths, "OSD Text Mode", 2);
    set_all(&mut ck, &paths, "Horizontal Movement", 3);
    set_all(&mut ck, &paths, "Vertical Movement", 3);
    let rig = Rig::start(cams);
    let mut grouper = Grouper::for_frame_rate(4, FPS as f64);
    let (mut groups, lost) = collect(&rig, &mut grouper, 16, Duration::from_secs(30));
    ck.that(
        "capture",
        groups.len() == 16 && lost.is_empty(),
        format!("{} groups, lost {lost:?}", groups.len()),
    );
    if groups.len() < 16 {
        println!("VIVID-CHECK FAIL: no frames");
        return;
    }
    // Streaming now: a second program cannot take the camera.
    let busy = Camera::open(&request(&paths[0], &[PixelFormat::Grey]));
    ck.that(
        "busy camera is named",
        matches!(busy, Err(CaptureError::Busy(_))),
        busy.err().map_or("opened?".into(), |e| e.to_string()),
    );
    let mut all_groups: Vec<Group<Vec<u8>>> = Vec::new();
    let settle: Vec<_> = groups.drain(..2).collect();
    all_groups.extend(settle);
    let mut backgrounds = Vec::new();
    for c in 0..4 {
        let frames: Vec<&[u8]> = groups[..10]
            .iter()
            .filter_map(|g| g.frames[c].as_ref().map(|f| f.1.as_slice()))
            .collect();
        match background::median(&frames, TAU) {
            Ok(bg) => {
                ck.that(
                    "background steady",
                    bg.warning().is_none() && bg.frames >= 8,
                    format!(
                        "camera {c}: {} frames, {:.3}% unstable",
                        bg.frames,
                        100.0 * bg.unstable_share
                    ),
                );
                backgrounds.push(bg.pixels);
            }
            Err(e) => {
                ck.that("background steady", false, e.to_string());
                backgrounds.push(vec![0; (W * H) as usize]);
            }
        }
    }
    for (c, bg) in backgrounds.iter().enumerate() {
        let shares: Vec<f64> = groups[10..]
            .iter()
            .filter_map(|g| g.frames[c].as_ref())
            .map(|f| changed(&f.1, bg))
            .collect();
        let worst = shares.iter().copied().fold(0.0, f64::max);
        ck.that(
            "still pattern matches background",
            shares.len() >= 3 && worst < 0.001,
            format!(
                "camera {c}: {} frames, at most {:.3}% pixels changed",
                shares.len(),
                100.0 * worst
            ),
        );
    }
    all_groups.append(&mut groups);

    // 3. Moving pattern: changed pixels detected on every camera.
    set_all(&mut ck, &paths, "Horizontal Movement", 5);
    // Frames captured before the change wait in the rig's queue (up to 64 when this slow VM
    // falls behind the cameras): drop them, then the groups the driver's own buffers held.
    let stale = drain(&rig);
    let (_, _) = collect(&rig, &mut grouper, 4, Duration::from_secs(20));
    let (mut moving, lost) = collect(&rig, &mut grouper, 6, Duration::from_secs(20));
    for (c, bg) in backgrounds.iter().enumerate() {
        let shares: Vec<f64> = moving
            .iter()
            .filter_map(|g| g.frames[c].as_ref())
            .map(|f| changed(&f.1, bg))
            .collect();
        let least = shares.iter().copied().fold(1.0, f64::min);
        ck.that(
            "moving pattern detected",
            shares.len() >= 5 && least > 0.01 && lost.is_empty() && stale.is_empty(),
            format!(
                "camera {c}: {} frames, at least {:.2}% pixels changed",
                shares.len(),
                100.0 * least
            ),
        );
    }
    all_groups.append(&mut moving);

    // 4. Grouping.
    let tolerance = 1_000_000 / FPS as u64 / 2;
    let complete = all_groups.iter().filter(|g| g.is_complete()).count();
    let spread = all_groups
        .iter()
        .map(|g| {
            let ts: Vec<u64> = g.frames.iter().flatten().map(|f| f.0).collect();
            ts.iter().max().unwrap_or(&0) - ts.iter().min().unwrap_or(&0)
        })
        .max()
        .unwrap_or(0);
    ck.that(
        "frame grouping",
        complete * 10 >= all_groups.len() * 9 && spread < 2 * tolerance,
        format!(
            "{complete} of {} groups complete, widest group {spread} us (window {} us)",
            all_groups.len(),
            2 * tolerance
        ),
    );
    drop(rig);

    // 5. The live loop on the demo site, with the page on loopback.
    set_all(&mut ck, &paths, "Horizontal Movement", 3);
    let opts = LiveOptions {
        site,
        lut: Some(lut),
        source: SourceSpec::Devices {
            paths: paths.clone(),
            formats: PixelFormat::ALL.to_vec(),
            fps: FPS,
        },
        out: out.join("live"),
        record: Some(out.join("record")),
        port: Some(0),
        frames: Some(15),
        backgrounds: None,
        take_background: true,
        background_frames: 5,
        hold: false,
        maps: freespace_host::live::MapFiles::default(),
    };
    let fetched = Arc::new(Mutex::new((String::new(), String::new())));
    let f2 = fetched.clone();
    let mut fetcher = None;
    let result = live::run(
        &opts,
        Arc::new(AtomicBool::new(false)),
        &mut |addr| {
            let f = f2.clone();
            fetcher = Some(std::thread::spawn(move || {
                // Wait until a few maps were made, then load the page as a browser would.
                let t = Instant::now();
                while t.elapsed() < Duration::from_secs(20) {
                    let s = http_get(addr, "/status.json");
                    if s.contains("\"frame\":") && !s.contains("\"frame\":0,") {
                        let page = http_get(addr, "/");
                        *f.lock().unwrap() = (page, s);
                        return;
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
            }));
        },
        &mut |l| println!("live: {l}"),
    );
    if let Some(t) = fetcher {
        let _ = t.join();
    }
    match result {
        Ok(s) => {
            let maps = std::fs::read_dir(out.join("live/maps")).map_or(0, |d| d.count());
            ck.that(
                "live loop",
                s.frames == 15 && maps == 15 && s.complete >= 13,
                format!(
                    "{} map frames ({} complete), {maps} map files, {:.1} maps/s, {} groups skipped",
                    s.frames, s.complete, s.maps_per_second, s.skipped
                ),
            );
            ck.that(
                "unchanged scene maps free",
                s.occupied == 0 && s.free > 0,
                format!("{} occupied, {} free cells", s.occupied, s.free),
            );
        }
        Err(e) => ck.that("live loop", false, format!("{e:#}")),
    }
    let (page, status) = fetched.lock().unwrap().clone();
    ck.that(
        "live page served on loopback",
        // A body at all means 200 OK.
        page.contains("freespace live") && page.contains("cam3"),
        format!("page {} B, status {} B", page.len(), status.len()),
    );
    let replay = freespace_host::io::recording::Replay::open(&out.join("record"));
    ck.that(
        "recording",
        replay.as_ref().is_ok_and(|r| r.group_count() == 15),
        replay.map_or_else(|e| e.to_string(), |r| format!("{} groups", r.group_count())),
    );

    // 6. Unplug camera 3 mid-run.
    let mut cams = Vec::new();
    for (p, f) in paths.iter().zip(formats) {
        match Camera::open(&request(p, &[f])) {
            Ok(c) => cams.push(c),
            Err(e) => ck.that("reopen", false, e.to_string()),
        }
    }
    if cams.len() == 4 {
        let rig = Rig::start(cams);
        let mut grouper = Grouper::for_frame_rate(4, FPS as f64);
        let (before, _) = collect(&rig, &mut grouper, 5, Duration::from_secs(20));
        let pressed = set_control(&paths[3], "Disconnect", None);
        ck.that(
            "disconnect camera 3",
            matches!(pressed, Ok(true)),
            format!("{pressed:?}"),
        );
        let (after, lost) = collect(&rig, &mut grouper, 12, Duration::from_secs(30));
        let tail = &after[after.len().saturating_sub(5)..];
        let goes_on = tail.len() == 5
            && tail
                .iter()
                .all(|g| g.missing() == vec![3] && g.frames[..3].iter().all(|f| f.is_some()));
        ck.that(
            "lost camera reported, the others go on",
            before.len() == 5 && lost.iter().any(|(c, _)| *c == 3) && goes_on,
            format!(
                "lost {lost:?}; last groups missing {:?}",
                tail.iter().map(|g| g.missing()).collect::<Vec<_>>()
            ),
        );
    }

    if ck.failed.is_empty() {
        println!("VIVID-CHECK PASS");
    } else {
        println!("VIVID-CHECK FAIL: {}", ck.failed.join(", "));
    }
}
