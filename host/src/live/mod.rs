//! The live mapping loop: capture, map, show.
//!
//! `freespace live <site.toml>` takes frame groups from the site's V4L2 cameras (grouped by
//! timestamp, [`crate::capture::grouping`]) or from a recording ([`crate::io::recording`]),
//! maps each group with the line-buffered [`StreamKernel`] (a camera that missed the group
//! gives no free evidence: the cells only it sees are unknown, never stale free), and
//!
//! * writes every map frame as `<out>/maps/map_NNNNNN.png`, keeping the last
//!   [`output::DEFAULT_KEEP`] (`--keep N`) or only `<out>/maps/latest.png` (`--latest-only`)
//!   ([`MapFiles`]), and the latest state as `<out>/status.json`; each file is written to a
//!   temporary name and renamed, so readers never see a partial one, and a write that fails
//!   (a full disk) is a warning in the status while mapping goes on,
//! * serves a page on loopback (`http://127.0.0.1:<port>/`) showing the latest map, the camera
//!   views, the map rate and each camera's status, refreshing as maps arrive,
//! * optionally records the groups it maps (`--record DIR`), so a session can be replayed
//!   through the same path later (`--replay DIR`): the kernel cannot tell the difference.
//!
//! Backgrounds come from `<camera>_background.png|pgm` in the backgrounds folder (the site's
//! folder by default); when one is missing (or `--take-background` is given) the loop first
//! takes them as the per-pixel median of the first frames ([`crate::capture::background`]),
//! with the floor empty, writes them to `<out>/backgrounds/` and warns when the frames varied.
//!
//! A camera that is lost mid-run (unplugged) is reported and the loop goes on with the others.
//! Stop with Ctrl-C (or `--frames N`): the recording is flushed and a summary printed.
//!
//! Here: the options, the loop and the backgrounds; the frame sources are in `source.rs`, the
//! page and its server in `page.rs` (with the page's HTML in `page.html`), the files on disk
//! and the bounded warnings in `output.rs`. May use
//! [`crate::capture`], [`crate::io`] and [`crate::setup`].

mod http;
mod output;
pub(crate) mod page;
mod source;

pub use http::get as http_get;
pub use output::{MapFiles, DEFAULT_KEEP, MAX_WARNINGS};

use crate::capture::background;
use crate::capture::grouping::Group;
use crate::io::picture;
use crate::io::recording::{RecordedCamera, Recorder};
use crate::setup::lutgen;
use crate::setup::site::Site;
use anyhow::{bail, Context, Result};
use freespace_core::map::Cell;
use freespace_core::stream::StreamKernel;
use freespace_luts::LutStack;
use image::ImageFormat;
use page::Status;
use serde::Serialize;
use source::{Next, Source};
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
    /// Which map pictures stay in `<out>/maps/`.
    pub maps: MapFiles,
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
    /// Warnings (bad recording entries, background quality, failed writes): the last
    /// [`MAX_WARNINGS`].
    pub warnings: Vec<String>,
    /// Older warnings dropped to keep the list bounded.
    pub warnings_dropped: u64,
    /// Writes of map files or `status.json` that failed.
    pub write_failures: u64,
    /// Groups skipped because mapping fell behind the cameras (live capture only).
    pub skipped: u64,
    /// Occupied cells in the last map.
    pub occupied: usize,
    /// Free cells in the last map.
    pub free: usize,
    /// The page's address, when served.
    pub address: Option<String>,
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

    let mut source = source::open(&site, &opts.source)?;
    for line in source.describe() {
        log(&line);
    }
    let mut summary = LiveSummary {
        missed: vec![0; ncam],
        ..Default::default()
    };
    let backgrounds = backgrounds(&site, source.as_mut(), opts, &stop, &mut summary, log)?;
    let bg_refs: Vec<&[u8]> = backgrounds.iter().map(|b| b.as_slice()).collect();
    let cells = lut.cell_count();
    let kernel =
        StreamKernel::new(&lut, &bg_refs, vec![0; cells + 1], vec![0; cells + 1]).context("LUT")?;
    let recorder = match &opts.record {
        Some(dir) => Some(Recorder::create(
            dir,
            source.fps(),
            RecordedCamera::of_site(&site),
        )?),
        None => None,
    };
    let status = Arc::new(Mutex::new(Status::new(
        &site,
        source.describe().join("; "),
        cells,
    )));
    let server = match opts.port {
        Some(port) => {
            let server = page::Server::start(port, status.clone())?;
            let addr = server.addr();
            summary.address = Some(format!("http://{addr}/"));
            log(&format!("serving the live page on http://{addr}/"));
            on_listen(addr);
            Some(server)
        }
        None => None,
    };

    let mut warnings = output::Warnings::default();
    for w in std::mem::take(&mut summary.warnings) {
        warnings.push(w);
    }
    let mut mapper = Mapper {
        site: &site,
        out: &opts.out,
        maps: opts.maps,
        warnings,
        map_health: Default::default(),
        status_health: Default::default(),
        kernel,
        recorder,
        status: &status,
        summary,
        lost: vec![false; ncam],
        scale: (640 / site.grid.cols.max(1)).max(1),
        started: Instant::now(),
        last_log: Instant::now(),
        last_views: Instant::now() - Duration::from_secs(1),
    };
    while !stop.load(Ordering::Relaxed) && opts.frames.is_none_or(|n| mapper.summary.frames < n) {
        match source.next() {
            Next::Group(g) => mapper.map(&g, log)?,
            Next::End => break,
            other => mapper.note(other, log),
        }
    }
    let Mapper {
        mut summary,
        recorder,
        warnings,
        map_health,
        status_health,
        ..
    } = mapper;
    summary.warnings = warnings.to_vec();
    summary.warnings_dropped = warnings.dropped();
    summary.write_failures = map_health.failures + status_health.failures;
    status.lock().unwrap_or_else(|e| e.into_inner()).running = false;
    if opts.hold && server.is_some() {
        log("source ended; still serving the page (Ctrl-C stops)");
        while !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    if let Some(s) = server {
        s.stop();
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

/// The loop's state between groups: the kernel, the recording, the page's status and the
/// summary so far.
struct Mapper<'a> {
    site: &'a Site,
    out: &'a Path,
    maps: MapFiles,
    /// Every warning of the run, bounded; copied into the summary at the end.
    warnings: output::Warnings,
    map_health: output::WriteHealth,
    status_health: output::WriteHealth,
    kernel: StreamKernel<'a, Vec<u8>, MAX_CAMERAS>,
    recorder: Option<Recorder>,
    status: &'a Mutex<Status>,
    summary: LiveSummary,
    /// Cameras reported lost (their status stays "lost").
    lost: Vec<bool>,
    /// Map pixels per cell in the map pictures.
    scale: u32,
    started: Instant,
    last_log: Instant,
    last_views: Instant,
}

impl Mapper<'_> {
    /// Takes a step of the source that is not a group: a lost camera, a warning, skipped
    /// groups; nothing for the rest.
    fn note(&mut self, next: Next, log: &mut dyn FnMut(&str)) {
        match next {
            Next::Lost { camera, reason } => {
                log(&format!(
                    "camera `{}` lost: {reason}; going on with the others",
                    self.site.cameras[camera].name
                ));
                self.lost[camera] = true;
                self.summary.lost.push((camera, reason.clone()));
                let mut st = self.status.lock().unwrap_or_else(|e| e.into_inner());
                st.cameras[camera].state = "lost".into();
                st.cameras[camera].detail = reason;
            }
            Next::Warning(w) => self.warn(w, log),
            Next::Skipped(n) => {
                self.summary.skipped += n;
                self.status
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .skipped = self.summary.skipped;
            }
            Next::Group(_) | Next::Idle | Next::End => {}
        }
    }

    /// Logs a warning and keeps it (bounded) in the summary and the page's status.
    fn warn(&mut self, w: String, log: &mut dyn FnMut(&str)) {
        log(&format!("warning: {w}"));
        self.warnings.push(w);
        let mut st = self.status.lock().unwrap_or_else(|e| e.into_inner());
        st.warnings = self.warnings.to_vec();
        st.warnings_dropped = self.warnings.dropped();
    }

    /// Maps one group: records it, writes the map picture, updates the summary, the page's
    /// status and `status.json`, and logs the rate once a second. A map file or
    /// `status.json` that cannot be written is a warning; mapping goes on.
    fn map(&mut self, group: &Group<Vec<u8>>, log: &mut dyn FnMut(&str)) -> Result<()> {
        let site = self.site;
        self.kernel.begin_frame();
        for (c, f) in group.frames.iter().enumerate() {
            let Some((_, px)) = f else { continue };
            let w = site.cameras[c].width as usize;
            for (row, line) in px.chunks_exact(w.max(1)).enumerate() {
                // Sizes were checked by the source; a mismatch would only lose the line.
                let _ = self.kernel.push_line(c, row, line);
            }
        }
        self.kernel.finish_frame();
        if let Some(r) = self.recorder.as_mut() {
            r.write(group)?;
        }
        let map = self.kernel.map();
        let summary = &mut self.summary;
        let n = summary.frames;
        // Encoded once: the same bytes go to the file and to the page.
        let mut buf = Cursor::new(Vec::new());
        picture::map_image(map, self.scale).write_to(&mut buf, ImageFormat::Png)?;
        let written = self.maps.write(&self.out.join("maps"), n, buf.get_ref());
        summary.frames += 1;
        if group.is_complete() {
            summary.complete += 1;
        }
        summary.free = map.count(Cell::Free);
        summary.occupied = map.count(Cell::Occupied);
        let elapsed = self.started.elapsed().as_secs_f64().max(1e-9);
        summary.maps_per_second = summary.frames as f64 / elapsed;
        let views = self.last_views.elapsed() >= Duration::from_millis(400);
        for (c, f) in group.frames.iter().enumerate() {
            if f.is_none() && !self.lost[c] {
                summary.missed[c] += 1;
            }
        }
        let unknown = map.count(Cell::Unknown);
        if let Some(w) = self.map_health.record("map files", written) {
            self.warn(w, log);
        }
        let json = self.publish(group, n, unknown, buf.into_inner(), views)?;
        let written = output::write_replacing(&self.out.join("status.json"), json.as_bytes());
        if let Some(w) = self.status_health.record("status.json", written) {
            self.warn(w, log);
        }
        if views {
            self.last_views = Instant::now();
        }
        if self.last_log.elapsed() >= Duration::from_secs(1) {
            self.last_log = Instant::now();
            let missing: Vec<&str> = group
                .missing()
                .into_iter()
                .map(|c| site.cameras[c].name.as_str())
                .collect();
            log(&format!(
                "frame {n}: {:.1} maps/s, {} occupied cells{}",
                self.summary.maps_per_second,
                self.summary.occupied,
                if missing.is_empty() {
                    String::new()
                } else {
                    format!(", missing {}", missing.join(" "))
                }
            ));
        }
        Ok(())
    }

    /// Puts map frame `n` of `group` on the page (with the camera views when `views`);
    /// returns the status as `status.json` holds it.
    fn publish(
        &self,
        group: &Group<Vec<u8>>,
        n: u64,
        unknown: usize,
        map_png: Vec<u8>,
        views: bool,
    ) -> Result<String> {
        let view_png: Vec<Option<Vec<u8>>> = group
            .frames
            .iter()
            .enumerate()
            .map(|(c, f)| {
                let cam = &self.site.cameras[c];
                f.as_ref()
                    .filter(|_| views)
                    .map(|(_, px)| page::png_gray(px, cam.width, cam.height, 320))
            })
            .collect();
        let mut st = self.status.lock().unwrap_or_else(|e| e.into_inner());
        st.frame = n;
        st.maps_per_second = self.summary.maps_per_second;
        st.free = self.summary.free;
        st.occupied = self.summary.occupied;
        st.unknown = unknown;
        st.map_png = Arc::new(map_png);
        st.write_failures = self.map_health.failures + self.status_health.failures;
        for (c, f) in group.frames.iter().enumerate() {
            let cs = &mut st.cameras[c];
            if self.lost[c] {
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
            }
        }
        for (c, png) in view_png.into_iter().enumerate() {
            if let Some(png) = png {
                st.view_png[c] = Arc::new(png);
            }
        }
        Ok(serde_json::to_string_pretty(&*st)?)
    }
}

/// The backgrounds of every camera: from the files in the backgrounds folder, or, when one is
/// missing or `opts.take_background` is set, taken now from the first frames of `source`.
fn backgrounds(
    site: &Site,
    source: &mut dyn Source,
    opts: &LiveOptions,
    stop: &AtomicBool,
    summary: &mut LiveSummary,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<Vec<u8>>> {
    let dir = opts
        .backgrounds
        .clone()
        .unwrap_or_else(|| site.dir().to_path_buf());
    let loaded = if opts.take_background {
        None
    } else {
        load_backgrounds(site, &dir)?
    };
    match loaded {
        Some(b) => {
            log(&format!("backgrounds from {}", dir.display()));
            Ok(b)
        }
        None => take_backgrounds(site, source, opts, stop, summary, log),
    }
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
