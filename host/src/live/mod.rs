//! The live mapping loop (issue 6, item 6): capture, map, show.
//!
//! `freespace live <site.toml>` takes frame groups from the site's V4L2 cameras (grouped by
//! timestamp, [`crate::capture::grouping`]) or from a recording ([`crate::io::recording`]), maps each group
//! with the line-buffered [`StreamKernel`] (a camera that missed the group gives no free
//! evidence: the cells only it sees are unknown, never stale free), and
//!
//! * writes every map frame as `<out>/maps/map_NNNNNN.png` and the latest state as
//!   `<out>/status.json`,
//! * serves a page on loopback (`http://127.0.0.1:<port>/`) showing the latest map, the camera
//!   views, the map rate and each camera's status, refreshing as maps arrive,
//! * optionally records the groups it maps (`--record DIR`), so a session can be replayed
//!   through the same path later (`--replay DIR`): the kernel cannot tell the difference.
//!
//! Backgrounds come from `<camera>_background.png|pgm` in the backgrounds folder (the site's
//! folder by default); when one is missing (or `--take-background` is given) the loop first
//! takes them as the per-pixel median of the first frames ([`crate::capture::background`]), with the
//! floor empty, writes them to `<out>/backgrounds/` and warns when the frames varied.
//!
//! A camera that is lost mid-run (unplugged) is reported and the loop goes on with the others.
//! Stop with Ctrl-C (or `--frames N`): the recording is flushed and a summary printed.

use crate::capture::background;
use crate::capture::grouping::Group;
use crate::io::picture;
use crate::io::recording::{Pacer, RecordedCamera, Recorder, Replay};
use crate::setup::lutgen;
use crate::setup::site::Site;
use anyhow::{bail, Context, Result};
use freespace_core::map::Cell;
use freespace_core::stream::StreamKernel;
use freespace_luts::LutStack;
use image::{imageops, GrayImage, ImageFormat};
use serde::Serialize;
use std::io::Cursor;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Cameras the live loop's kernel holds at most.
pub const MAX_CAMERAS: usize = 16;

/// Where the frame groups come from.
#[derive(Debug, Clone)]
pub enum SourceSpec {
    /// V4L2 devices, one per site camera in site order.
    Devices {
        /// Device path per camera.
        paths: Vec<PathBuf>,
        /// Acceptable pixel formats, most preferred first.
        formats: Vec<crate::io::luma::PixelFormat>,
        /// Frames per second to ask the cameras for.
        fps: u32,
    },
    /// A recording folder.
    Replay {
        /// The folder.
        dir: PathBuf,
        /// As fast as possible instead of at the recorded speed.
        fast: bool,
        /// Start again at the end, until stopped.
        repeat: bool,
    },
}

/// Everything the loop needs.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// The site file.
    pub site: PathBuf,
    /// A LUT from `freespace lutgen` (generated from the site when `None`).
    pub lut: Option<PathBuf>,
    /// The frame source.
    pub source: SourceSpec,
    /// Output folder.
    pub out: PathBuf,
    /// Record the mapped groups into this folder.
    pub record: Option<PathBuf>,
    /// Serve the page on this loopback port (0: any free port); `None`: no page.
    pub port: Option<u16>,
    /// Stop after this many map frames.
    pub frames: Option<u64>,
    /// Folder with `<camera>_background.png|pgm` (default: the site's folder).
    pub backgrounds: Option<PathBuf>,
    /// Take new backgrounds even when files exist.
    pub take_background: bool,
    /// Frames per background.
    pub background_frames: usize,
    /// Keep serving the page after the source ended, until stopped.
    pub hold: bool,
}

/// What a run did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LiveSummary {
    /// Map frames made.
    pub frames: u64,
    /// Of those, frames with every camera.
    pub complete: u64,
    /// Per camera, groups it missed.
    pub missed: Vec<u64>,
    /// Cameras lost mid-run, with the reason.
    pub lost: Vec<(usize, String)>,
    /// Map frames per second over the run.
    pub maps_per_second: f64,
    /// Warnings (bad recording entries, background quality).
    pub warnings: Vec<String>,
    /// Groups skipped because mapping fell behind the cameras (live capture only).
    pub skipped: u64,
    /// Occupied cells in the last map.
    pub occupied: usize,
    /// Free cells in the last map.
    pub free: usize,
    /// The page's address, when served.
    pub address: Option<String>,
}

/// One camera's state on the page.
#[derive(Debug, Clone, Serialize)]
struct CameraStatus {
    name: String,
    /// "ok", "missed" (not in the last group) or "lost".
    state: String,
    detail: String,
    frames: u64,
    missed: u64,
}

/// What the page shows; shared between the loop and the server.
#[derive(Debug, Clone, Serialize)]
struct Status {
    site: String,
    source: String,
    frame: u64,
    maps_per_second: f64,
    free: usize,
    occupied: usize,
    unknown: usize,
    running: bool,
    /// Groups skipped to keep the map current.
    skipped: u64,
    cameras: Vec<CameraStatus>,
    #[serde(skip)]
    map_png: Arc<Vec<u8>>,
    #[serde(skip)]
    view_png: Vec<Arc<Vec<u8>>>,
}

/// One step of a source.
enum Next {
    Group(Group<Vec<u8>>),
    // Only cameras are lost; a replay has none.
    #[cfg_attr(not(feature = "v4l"), allow(dead_code))]
    Lost {
        camera: usize,
        reason: String,
    },
    Warning(String),
    /// Decided groups dropped because mapping fell behind capture.
    #[cfg_attr(not(feature = "v4l"), allow(dead_code))]
    Skipped(u64),
    Idle,
    End,
}

trait Source {
    fn next(&mut self) -> Next;
    fn fps(&self) -> f64;
    fn describe(&self) -> Vec<String>;
}

struct ReplaySource {
    replay: Replay,
    pacer: Option<Pacer>,
    repeat: bool,
    dir: PathBuf,
}

impl Source for ReplaySource {
    fn next(&mut self) -> Next {
        if let Some(w) = self.replay.take_warnings().into_iter().next() {
            return Next::Warning(w);
        }
        match self.replay.next_group() {
            Some(g) => {
                if let Some(p) = &mut self.pacer {
                    p.wait(g.timestamp_us);
                }
                Next::Group(g)
            }
            None if self.repeat && self.replay.group_count() > 0 => {
                self.replay.rewind();
                if let Some(p) = &mut self.pacer {
                    p.reset();
                }
                Next::Idle
            }
            None => Next::End,
        }
    }

    fn fps(&self) -> f64 {
        self.replay.info().fps
    }

    fn describe(&self) -> Vec<String> {
        vec![format!(
            "replay of {} ({} groups, {})",
            self.dir.display(),
            self.replay.group_count(),
            if self.pacer.is_some() {
                "recorded speed"
            } else {
                "as fast as possible"
            }
        )]
    }
}

#[cfg(feature = "v4l")]
struct RigSource {
    rig: crate::capture::v4l2::Rig,
    grouper: crate::capture::grouping::Grouper<Vec<u8>>,
    ready: std::collections::VecDeque<Group<Vec<u8>>>,
    alive: Vec<bool>,
    fps: f64,
}

#[cfg(feature = "v4l")]
impl RigSource {
    /// Hands one event to the grouper; a lost camera is returned.
    fn take(&mut self, ev: crate::capture::v4l2::RigEvent) -> Option<Next> {
        use crate::capture::v4l2::RigEvent;
        match ev {
            RigEvent::Frame(f) => match self.grouper.push(f) {
                Ok(groups) => {
                    self.ready.extend(groups);
                    None
                }
                Err(f) => Some(Next::Warning(format!(
                    "camera {}: frame at {} us arrived out of order, dropped",
                    f.camera, f.timestamp_us
                ))),
            },
            RigEvent::Lost { camera, reason } => {
                if let Some(a) = self.alive.get_mut(camera) {
                    *a = false;
                }
                Some(Next::Lost { camera, reason })
            }
        }
    }
}

#[cfg(feature = "v4l")]
impl Source for RigSource {
    /// The newest decided group. When mapping falls behind the cameras, older decided groups
    /// are skipped (counted in [`Next::Skipped`]) so that the map stays current.
    fn next(&mut self) -> Next {
        // Everything that already arrived, without waiting.
        while let Some(ev) = self.rig.try_next() {
            if let Some(n) = self.take(ev) {
                return n;
            }
        }
        if self.ready.len() > 1 {
            let n = self.ready.len() - 1;
            self.ready.drain(..n);
            return Next::Skipped(n as u64);
        }
        if let Some(g) = self.ready.pop_front() {
            return Next::Group(g);
        }
        if !self.alive.iter().any(|&a| a) {
            self.ready.extend(self.grouper.flush());
            return match self.ready.pop_front() {
                Some(g) => Next::Group(g),
                None => Next::End,
            };
        }
        match self.rig.next(Duration::from_millis(200)) {
            Some(ev) => self.take(ev).unwrap_or(Next::Idle),
            None => Next::Idle,
        }
    }

    fn fps(&self) -> f64 {
        self.fps
    }

    fn describe(&self) -> Vec<String> {
        self.rig.described().to_vec()
    }
}

fn open_source(site: &Site, spec: &SourceSpec) -> Result<Box<dyn Source>> {
    match spec {
        SourceSpec::Replay { dir, fast, repeat } => {
            let replay = Replay::open(dir)?;
            let info = replay.info();
            let want: Vec<(String, u32, u32)> = site
                .cameras
                .iter()
                .map(|c| (c.name.clone(), c.width, c.height))
                .collect();
            let got: Vec<(String, u32, u32)> = info
                .camera
                .iter()
                .map(|c| (c.name.clone(), c.width, c.height))
                .collect();
            if want != got {
                bail!(
                    "{}: recorded cameras {} do not match the site's {}",
                    dir.display(),
                    names(&got),
                    names(&want)
                );
            }
            Ok(Box::new(ReplaySource {
                replay,
                pacer: (!fast).then(Pacer::default),
                repeat: *repeat,
                dir: dir.clone(),
            }))
        }
        #[cfg(feature = "v4l")]
        SourceSpec::Devices {
            paths,
            formats,
            fps,
        } => {
            use crate::capture::v4l2::{Camera, CameraRequest, Rig};
            let mut cams = Vec::new();
            for (cam, path) in site.cameras.iter().zip(paths) {
                let c = Camera::open(&CameraRequest {
                    path: path.clone(),
                    width: cam.width,
                    height: cam.height,
                    fps: *fps,
                    formats: formats.clone(),
                })
                .with_context(|| format!("camera `{}`", cam.name))?;
                cams.push(c);
            }
            let rate = cams
                .iter()
                .map(|c| c.fps())
                .filter(|&f| f > 0.0)
                .fold(f64::INFINITY, f64::min);
            let rate = if rate.is_finite() { rate } else { *fps as f64 };
            let n = cams.len();
            Ok(Box::new(RigSource {
                rig: Rig::start(cams),
                grouper: crate::capture::grouping::Grouper::for_frame_rate(n, rate),
                ready: Default::default(),
                alive: vec![true; n],
                fps: rate,
            }))
        }
        #[cfg(not(feature = "v4l"))]
        SourceSpec::Devices { .. } => {
            let _ = site;
            bail!(
                "this build has no V4L2 capture: rebuild with `--features v4l` (needs libclang-dev), \
                 or replay a recording with --replay DIR"
            )
        }
    }
}

fn names(c: &[(String, u32, u32)]) -> String {
    c.iter()
        .map(|(n, w, h)| format!("{n} {w}x{h}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Loads `<name>_background.png|pgm` for every camera from `dir`; `None` if any is missing.
fn load_backgrounds(site: &Site, dir: &Path) -> Result<Option<Vec<Vec<u8>>>> {
    let mut out = Vec::new();
    for cam in &site.cameras {
        let Some(p) = crate::io::frames::background_file(dir, &cam.name) else {
            return Ok(None);
        };
        out.push(crate::io::frames::load_gray(&p, cam.width, cam.height)?.pixels);
    }
    Ok(Some(out))
}

fn png_gray(pixels: &[u8], w: u32, h: u32, max_w: u32) -> Vec<u8> {
    let Some(img) = GrayImage::from_raw(w, h, pixels.to_vec()) else {
        return Vec::new();
    };
    let img = if w > max_w {
        imageops::resize(
            &img,
            max_w,
            (h * max_w / w).max(1),
            imageops::FilterType::Triangle,
        )
    } else {
        img
    };
    let mut buf = Cursor::new(Vec::new());
    let _ = img.write_to(&mut buf, ImageFormat::Png);
    buf.into_inner()
}

/// Runs the loop until the source ends, `opts.frames` map frames are made, or `stop` is set.
/// `on_listen` is called with the page's address once it is served; `log` gets every
/// progress line and warning.
pub fn run(
    opts: &LiveOptions,
    stop: Arc<AtomicBool>,
    on_listen: &mut dyn FnMut(SocketAddr),
    log: &mut dyn FnMut(&str),
) -> Result<LiveSummary> {
    let site = Site::load(&opts.site)?;
    let ncam = site.cameras.len();
    if ncam > MAX_CAMERAS {
        bail!(
            "{}: {ncam} cameras, the live loop handles at most {MAX_CAMERAS}",
            opts.site.display()
        );
    }
    if opts.lut.is_none() {
        log("generating the LUT from the site ...");
    }
    let lut_bytes = lutgen::site_lut(&site, opts.lut.as_deref(), <dyn crate::Progress>::none())?;
    let lut = LutStack::parse(&lut_bytes)
        .context("LUT checked by site_lut")?
        .floor();
    std::fs::create_dir_all(opts.out.join("maps"))
        .with_context(|| format!("{}: cannot create folder", opts.out.display()))?;

    let mut source = open_source(&site, &opts.source)?;
    for line in source.describe() {
        log(&line);
    }
    let mut summary = LiveSummary {
        missed: vec![0; ncam],
        ..Default::default()
    };

    // Backgrounds: from files, or taken now from the first frames.
    let bg_dir = opts
        .backgrounds
        .clone()
        .unwrap_or_else(|| site.dir().to_path_buf());
    let loaded = if opts.take_background {
        None
    } else {
        load_backgrounds(&site, &bg_dir)?
    };
    let backgrounds = match loaded {
        Some(b) => {
            log(&format!("backgrounds from {}", bg_dir.display()));
            b
        }
        None => take_backgrounds(&site, source.as_mut(), opts, &stop, &mut summary, log)?,
    };
    let bg_refs: Vec<&[u8]> = backgrounds.iter().map(|b| b.as_slice()).collect();
    let cells = lut.cell_count();
    let mut kernel: StreamKernel<'_, Vec<u8>, MAX_CAMERAS> =
        StreamKernel::new(&lut, &bg_refs, vec![0; cells + 1], vec![0; cells + 1])
            .map_err(|e| anyhow::anyhow!("LUT: {e}"))?;

    let mut recorder = match &opts.record {
        Some(dir) => Some(Recorder::create(
            dir,
            source.fps(),
            RecordedCamera::of_site(&site),
        )?),
        None => None,
    };

    let scale = (640 / site.grid.cols.max(1)).max(1);
    let status = Arc::new(Mutex::new(Status {
        site: site.name.clone(),
        source: source.describe().join("; "),
        frame: 0,
        maps_per_second: 0.0,
        free: 0,
        occupied: 0,
        unknown: cells,
        running: true,
        skipped: 0,
        cameras: site
            .cameras
            .iter()
            .map(|c| CameraStatus {
                name: c.name.clone(),
                state: "waiting".into(),
                detail: String::new(),
                frames: 0,
                missed: 0,
            })
            .collect(),
        map_png: Arc::new(Vec::new()),
        view_png: (0..ncam).map(|_| Arc::new(Vec::new())).collect(),
    }));
    let server_done = Arc::new(AtomicBool::new(false));
    let server = match opts.port {
        Some(port) => {
            let server = tiny_http::Server::http(("127.0.0.1", port))
                .map_err(|e| anyhow::anyhow!("cannot serve on 127.0.0.1:{port}: {e}"))?;
            let addr = server
                .server_addr()
                .to_ip()
                .context("server has no IP address")?;
            summary.address = Some(format!("http://{addr}/"));
            log(&format!("serving the live page on http://{addr}/"));
            on_listen(addr);
            let st = status.clone();
            let done = server_done.clone();
            Some(std::thread::spawn(move || serve(&server, &st, &done)))
        }
        None => None,
    };

    let t_start = Instant::now();
    let mut last_log = Instant::now();
    let mut last_views = Instant::now() - Duration::from_secs(1);
    let mut lost = vec![false; ncam];
    while !stop.load(Ordering::Relaxed) && opts.frames.is_none_or(|n| summary.frames < n) {
        let group = match source.next() {
            Next::Group(g) => g,
            Next::Lost { camera, reason } => {
                log(&format!(
                    "camera `{}` lost: {reason}; going on with the others",
                    site.cameras[camera].name
                ));
                lost[camera] = true;
                summary.lost.push((camera, reason.clone()));
                let mut st = status.lock().unwrap_or_else(|e| e.into_inner());
                st.cameras[camera].state = "lost".into();
                st.cameras[camera].detail = reason;
                continue;
            }
            Next::Warning(w) => {
                log(&format!("warning: {w}"));
                summary.warnings.push(w);
                continue;
            }
            Next::Skipped(n) => {
                summary.skipped += n;
                status.lock().unwrap_or_else(|e| e.into_inner()).skipped = summary.skipped;
                continue;
            }
            Next::Idle => continue,
            Next::End => break,
        };
        kernel.begin_frame();
        for (c, f) in group.frames.iter().enumerate() {
            let Some((_, px)) = f else { continue };
            let w = site.cameras[c].width as usize;
            for (row, line) in px.chunks_exact(w.max(1)).enumerate() {
                // Sizes were checked by the source; a mismatch would only lose the line.
                let _ = kernel.push_line(c, row, line);
            }
        }
        kernel.finish_frame();
        if let Some(r) = recorder.as_mut() {
            r.write(&group)?;
        }
        let map = kernel.map();
        let n = summary.frames;
        // Encoded once: the same bytes go to the file and to the page.
        let mut buf = Cursor::new(Vec::new());
        picture::map_image(map, scale).write_to(&mut buf, ImageFormat::Png)?;
        let map_path = opts.out.join(format!("maps/map_{n:06}.png"));
        std::fs::write(&map_path, buf.get_ref())
            .with_context(|| format!("{}: cannot write", map_path.display()))?;
        summary.frames += 1;
        if group.is_complete() {
            summary.complete += 1;
        }
        summary.free = map.count(Cell::Free);
        summary.occupied = map.count(Cell::Occupied);
        let elapsed = t_start.elapsed().as_secs_f64().max(1e-9);
        summary.maps_per_second = summary.frames as f64 / elapsed;
        let views = last_views.elapsed() >= Duration::from_millis(400);
        let view_png: Vec<Option<Vec<u8>>> = group
            .frames
            .iter()
            .enumerate()
            .map(|(c, f)| {
                let cam = &site.cameras[c];
                f.as_ref()
                    .filter(|_| views)
                    .map(|(_, px)| png_gray(px, cam.width, cam.height, 320))
            })
            .collect();
        if views {
            last_views = Instant::now();
        }
        {
            let mut st = status.lock().unwrap_or_else(|e| e.into_inner());
            st.frame = n;
            st.maps_per_second = summary.maps_per_second;
            st.free = summary.free;
            st.occupied = summary.occupied;
            st.unknown = map.count(Cell::Unknown);
            st.map_png = Arc::new(buf.into_inner());
            for (c, f) in group.frames.iter().enumerate() {
                let cs = &mut st.cameras[c];
                if lost[c] {
                    continue;
                }
                if f.is_some() {
                    cs.state = "ok".into();
                    cs.detail.clear();
                    cs.frames += 1;
                } else {
                    cs.state = "missed".into();
                    cs.detail = "not in the last group".into();
                    cs.missed += 1;
                    summary.missed[c] += 1;
                }
            }
            for (c, png) in view_png.into_iter().enumerate() {
                if let Some(png) = png {
                    st.view_png[c] = Arc::new(png);
                }
            }
            let json = serde_json::to_string_pretty(&*st)?;
            std::fs::write(opts.out.join("status.json"), json)
                .with_context(|| format!("{}: cannot write", opts.out.display()))?;
        }
        if last_log.elapsed() >= Duration::from_secs(1) {
            last_log = Instant::now();
            let missing: Vec<&str> = group
                .missing()
                .into_iter()
                .map(|c| site.cameras[c].name.as_str())
                .collect();
            log(&format!(
                "frame {n}: {:.1} maps/s, {} occupied cells{}",
                summary.maps_per_second,
                summary.occupied,
                if missing.is_empty() {
                    String::new()
                } else {
                    format!(", missing {}", missing.join(" "))
                }
            ));
        }
    }
    status.lock().unwrap_or_else(|e| e.into_inner()).running = false;
    if opts.hold && server.is_some() {
        log("source ended; still serving the page (Ctrl-C stops)");
        while !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    server_done.store(true, Ordering::Relaxed);
    if let Some(t) = server {
        let _ = t.join();
    }
    if let Some(r) = &recorder {
        log(&format!(
            "recorded {} groups into {}",
            r.groups(),
            opts.record
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string())
        ));
    }
    Ok(summary)
}

/// Takes a background per camera from the first frames of `source` (median of
/// `opts.background_frames`), writes them to `<out>/backgrounds/`.
fn take_backgrounds(
    site: &Site,
    source: &mut dyn Source,
    opts: &LiveOptions,
    stop: &AtomicBool,
    summary: &mut LiveSummary,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<Vec<u8>>> {
    let n = opts.background_frames.max(1);
    log(&format!(
        "taking backgrounds from {n} frames per camera: keep the floor empty"
    ));
    let mut frames: Vec<Vec<Vec<u8>>> = vec![Vec::new(); site.cameras.len()];
    while frames.iter().any(|f| f.len() < n) && !stop.load(Ordering::Relaxed) {
        match source.next() {
            Next::Group(g) => {
                for (c, f) in g.frames.into_iter().enumerate() {
                    if let Some((_, px)) = f {
                        if frames[c].len() < n {
                            frames[c].push(px);
                        }
                    }
                }
            }
            Next::Lost { camera, reason } => bail!(
                "camera `{}` lost while taking backgrounds: {reason}",
                site.cameras[camera].name
            ),
            Next::Warning(w) => {
                log(&format!("warning: {w}"));
                summary.warnings.push(w);
            }
            Next::Skipped(_) | Next::Idle => {}
            Next::End => break,
        }
    }
    let dir = opts.out.join("backgrounds");
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("{}: cannot create folder", dir.display()))?;
    let mut out = Vec::new();
    for (cam, f) in site.cameras.iter().zip(&frames) {
        let refs: Vec<&[u8]> = f.iter().map(|v| v.as_slice()).collect();
        let bg = background::median(&refs, cam.threshold)
            .with_context(|| format!("camera `{}`: no frames for a background", cam.name))?;
        if let Some(w) = bg.warning() {
            let w = format!("camera `{}`: {w}", cam.name);
            log(&format!("warning: {w}"));
            summary.warnings.push(w);
        }
        let p =
            crate::io::frames::save_background(&dir, &cam.name, cam.width, cam.height, &bg.pixels)?;
        log(&format!(
            "{}: background from {} frames, {:.2}% unstable pixels -> {}",
            cam.name,
            bg.frames,
            100.0 * bg.unstable_share,
            p.display()
        ));
        out.push(bg.pixels);
    }
    Ok(out)
}

fn serve(server: &tiny_http::Server, status: &Mutex<Status>, done: &AtomicBool) {
    while !done.load(Ordering::Relaxed) {
        let Ok(Some(req)) = server.recv_timeout(Duration::from_millis(100)) else {
            continue;
        };
        let url = req.url().split('?').next().unwrap_or("/").to_string();
        let st = status.lock().unwrap_or_else(|e| e.into_inner()).clone();
        let (body, kind, code): (Vec<u8>, &str, u16) = match url.as_str() {
            "/" | "/index.html" => (page(&st).into_bytes(), "text/html; charset=utf-8", 200),
            "/status.json" => (
                serde_json::to_vec(&st).unwrap_or_default(),
                "application/json",
                200,
            ),
            "/map.png" => (st.map_png.to_vec(), "image/png", 200),
            u => match u
                .strip_prefix("/camera/")
                .and_then(|s| s.strip_suffix(".png"))
                .and_then(|s| s.parse::<usize>().ok())
                .and_then(|c| st.view_png.get(c))
            {
                Some(png) => (png.to_vec(), "image/png", 200),
                None => (b"not found".to_vec(), "text/plain", 404),
            },
        };
        let header = tiny_http::Header::from_bytes(&b"Content-Type"[..], kind.as_bytes())
            .expect("static header is valid");
        let nocache = tiny_http::Header::from_bytes(&b"Cache-Control"[..], &b"no-store"[..])
            .expect("static header is valid");
        let resp = tiny_http::Response::from_data(body)
            .with_status_code(code)
            .with_header(header)
            .with_header(nocache);
        let _ = req.respond(resp);
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The page: rendered with the current status (so it is complete without script), then kept
/// current by a script polling `/status.json`.
fn page(st: &Status) -> String {
    let rows: String = st
        .cameras
        .iter()
        .enumerate()
        .map(|(c, cam)| {
            format!(
                "<tr id=\"cam-{c}\" data-state=\"{state}\"><td>{name}</td><td class=\"state\">{state}</td>\
                 <td class=\"frames\">{frames}</td><td class=\"missed\">{missed}</td><td class=\"detail\">{detail}</td></tr>",
                name = esc(&cam.name),
                state = esc(&cam.state),
                frames = cam.frames,
                missed = cam.missed,
                detail = esc(&cam.detail)
            )
        })
        .collect();
    let views: String = st
        .cameras
        .iter()
        .enumerate()
        .map(|(c, cam)| {
            format!(
                "<figure><img class=\"view\" id=\"view-{c}\" src=\"/camera/{c}.png?frame={f}\" alt=\"{n}\">\
                 <figcaption>{n}</figcaption></figure>",
                f = st.frame,
                n = esc(&cam.name)
            )
        })
        .collect();
    format!(
        r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>freespace live: {site}</title>
<style>
body {{ font-family: sans-serif; margin: 0; background: #f4f4f4; }}
#map {{ position: absolute; left: 8px; top: 8px; width: 640px; height: 480px;
        image-rendering: pixelated; background: #999; }}
#side {{ margin-left: 664px; padding: 8px; }}
table {{ border-collapse: collapse; }} td, th {{ padding: 2px 8px; border-bottom: 1px solid #ccc; }}
tr[data-state="lost"] td, tr[data-state="missed"] td {{ color: #b00; }}
figure {{ display: inline-block; margin: 4px; }} .view {{ width: 200px; }}
</style></head>
<body data-frame="{frame}" data-running="{running}">
<img id="map" src="/map.png?frame={frame}" alt="occupancy map"
     onload="this.dataset.loaded = this.naturalWidth + 'x' + this.naturalHeight">
<div id="side">
<h1>freespace live: {site}</h1>
<p id="status">frame <span id="frame">{frame}</span> &middot;
<span id="rate">{rate:.1}</span> maps/s &middot; occupied <span id="occupied">{occupied}</span>,
free <span id="free">{free}</span>, unknown <span id="unknown">{unknown}</span> cells &middot;
<span id="skipped">{skipped}</span> groups skipped to keep up</p>
<p id="source">{source}</p>
<table id="cameras"><tr><th>camera</th><th>status</th><th>frames</th><th>missed</th><th></th></tr>
{rows}</table>
<div id="views">{views}</div>
<p>Free cells light, occupied dark, unknown (seen by no camera that delivered) blue.</p>
</div>
<script>
let shown = {frame};
async function poll() {{
  try {{
    const s = await (await fetch('/status.json', {{cache: 'no-store'}})).json();
    if (s.frame !== shown) {{
      shown = s.frame;
      document.body.dataset.frame = s.frame;
      document.getElementById('map').src = '/map.png?frame=' + s.frame;
      s.cameras.forEach((c, i) => {{
        const v = document.getElementById('view-' + i);
        if (v && s.frame % 4 === 0) v.src = '/camera/' + i + '.png?frame=' + s.frame;
      }});
    }}
    document.body.dataset.running = s.running;
    document.getElementById('frame').textContent = s.frame;
    document.getElementById('rate').textContent = s.maps_per_second.toFixed(1);
    document.getElementById('occupied').textContent = s.occupied;
    document.getElementById('free').textContent = s.free;
    document.getElementById('unknown').textContent = s.unknown;
    document.getElementById('skipped').textContent = s.skipped;
    s.cameras.forEach((c, i) => {{
      const r = document.getElementById('cam-' + i);
      if (!r) return;
      r.dataset.state = c.state;
      r.querySelector('.state').textContent = c.state;
      r.querySelector('.frames').textContent = c.frames;
      r.querySelector('.missed').textContent = c.missed;
      r.querySelector('.detail').textContent = c.detail;
    }});
  }} catch (e) {{ document.body.dataset.error = String(e); }}
  setTimeout(poll, 250);
}}
setTimeout(poll, 250);
</script>
</body></html>
"#,
        site = esc(&st.site),
        frame = st.frame,
        running = st.running,
        rate = st.maps_per_second,
        occupied = st.occupied,
        free = st.free,
        unknown = st.unknown,
        skipped = st.skipped,
        source = esc(&st.source),
    )
}

/// Arguments of `freespace live`.
#[derive(Debug, Clone, clap::Args)]
pub struct LiveArgs {
    /// The site file (TOML); its cameras' `device` keys name the V4L2 devices.
    pub site: PathBuf,
    /// A camera's device, overriding the site: NAME=PATH (repeatable).
    #[arg(long = "device", value_name = "NAME=PATH")]
    pub devices: Vec<String>,
    /// Replay a recording instead of capturing.
    #[arg(long, value_name = "DIR", conflicts_with = "devices")]
    pub replay: Option<PathBuf>,
    /// Replay as fast as possible instead of at the recorded speed.
    #[arg(long, requires = "replay")]
    pub fast: bool,
    /// Replay again from the start at the end, until Ctrl-C.
    #[arg(long, requires = "replay")]
    pub repeat: bool,
    /// Record the mapped frame groups into DIR (a new folder).
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// A LUT from `freespace lutgen` [default: generated from the site].
    #[arg(long)]
    pub lut: Option<PathBuf>,
    /// Output folder (maps/, status.json, backgrounds/).
    #[arg(short, long, default_value = "out/live")]
    pub out: PathBuf,
    /// Loopback port of the live page (0: any free port).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Do not serve the page.
    #[arg(long)]
    pub no_serve: bool,
    /// Stop after N map frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// Frames per second to ask the cameras for.
    #[arg(long, default_value_t = 10)]
    pub fps: u32,
    /// Pixel formats to accept, most preferred first (GREY, NV12, YUYV).
    #[arg(long, value_delimiter = ',', default_value = "GREY,NV12,YUYV")]
    pub formats: Vec<String>,
    /// Folder with `<camera>_background.png|pgm` [default: the site's folder].
    #[arg(long)]
    pub backgrounds: Option<PathBuf>,
    /// Take new backgrounds from the first frames even when files exist.
    #[arg(long)]
    pub take_background: bool,
    /// Frames per background.
    #[arg(long, default_value_t = background::DEFAULT_FRAMES)]
    pub background_frames: usize,
    /// Keep serving the page after a replay ended, until Ctrl-C.
    #[arg(long)]
    pub hold: bool,
}

impl LiveArgs {
    /// The options these arguments describe, with device paths resolved against the site.
    pub fn options(&self) -> Result<LiveOptions> {
        let source = match &self.replay {
            Some(dir) => SourceSpec::Replay {
                dir: dir.clone(),
                fast: self.fast,
                repeat: self.repeat,
            },
            None => {
                let site = Site::load(&self.site)?;
                let mut paths: Vec<Option<PathBuf>> =
                    site.cameras.iter().map(|c| c.device.clone()).collect();
                for d in &self.devices {
                    let Some((name, path)) = d.split_once('=') else {
                        bail!("--device {d}: expected NAME=PATH, e.g. cam0=/dev/video0");
                    };
                    let Some(i) = site.cameras.iter().position(|c| c.name == name) else {
                        bail!(
                            "--device {d}: the site has no camera `{name}` (it has {})",
                            site.cameras
                                .iter()
                                .map(|c| c.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        );
                    };
                    paths[i] = Some(PathBuf::from(path));
                }
                let missing: Vec<&str> = site
                    .cameras
                    .iter()
                    .zip(&paths)
                    .filter(|(_, p)| p.is_none())
                    .map(|(c, _)| c.name.as_str())
                    .collect();
                if !missing.is_empty() {
                    bail!(
                        "no device for camera {}: give `device = \"/dev/videoN\"` in {} or --device NAME=PATH",
                        missing.join(", "),
                        self.site.display()
                    );
                }
                let formats = self
                    .formats
                    .iter()
                    .map(|f| {
                        crate::io::luma::PixelFormat::parse(f).with_context(|| {
                            format!("--formats: unknown pixel format `{f}` (GREY, NV12, YUYV)")
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                SourceSpec::Devices {
                    paths: paths.into_iter().flatten().collect(),
                    formats,
                    fps: self.fps,
                }
            }
        };
        Ok(LiveOptions {
            site: self.site.clone(),
            lut: self.lut.clone(),
            source,
            out: self.out.clone(),
            record: self.record.clone(),
            port: (!self.no_serve).then_some(self.port),
            frames: self.frames,
            backgrounds: self.backgrounds.clone(),
            take_background: self.take_background,
            background_frames: self.background_frames,
            hold: self.hold,
        })
    }
}
