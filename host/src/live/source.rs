//! Where the live loop's frame groups come from: a recording replayed at its recorded speed
//! (or as fast as possible), or the site's V4L2 cameras grouped by timestamp (feature `v4l`).
//! Both are a [`Source`], so the loop cannot tell them apart.
//!
//! May use [`crate::capture`], [`crate::io::recording`] and [`crate::setup::site`].

use super::SourceSpec;
use crate::capture::grouping::Group;
use crate::io::recording::{Pacer, Replay};
use crate::setup::site::Site;
use anyhow::{bail, Result};
use std::path::PathBuf;
#[cfg(feature = "v4l")]
use std::time::Duration;

/// One step of a source.
pub(super) enum Next {
    /// A group of frames to map (a camera that missed it has `None`).
    Group(Group<Vec<u8>>),
    /// A camera stopped delivering; the source goes on with the others.
    // Only cameras are lost; a replay has none.
    #[cfg_attr(not(feature = "v4l"), allow(dead_code))]
    Lost {
        /// The camera's index in the site.
        camera: usize,
        /// Why, in the driver's words.
        reason: String,
    },
    /// Something to tell the user (a bad recording entry, a frame out of order).
    Warning(String),
    /// Decided groups dropped because mapping fell behind capture.
    #[cfg_attr(not(feature = "v4l"), allow(dead_code))]
    Skipped(u64),
    /// Nothing yet; ask again.
    Idle,
    /// The source has no more groups.
    End,
}

/// A source of frame groups.
pub(super) trait Source {
    /// The next step; may wait a little (at most a frame period or so).
    fn next(&mut self) -> Next;
    /// The frame rate of the groups.
    fn fps(&self) -> f64;
    /// Lines describing the source, for the log and the page.
    fn describe(&self) -> Vec<String>;
}

/// A recording, paced or as fast as possible, optionally repeated.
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

/// The site's cameras, their frames grouped by timestamp.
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

/// Opens the source `spec` describes for `site`: a recording must have the site's cameras
/// (names and sizes, in order); devices are opened one per site camera.
pub(super) fn open(site: &Site, spec: &SourceSpec) -> Result<Box<dyn Source>> {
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
        } => open_devices(site, paths, formats, *fps),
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

/// Opens one V4L2 camera per site camera and starts them; groups at the slowest camera's rate.
#[cfg(feature = "v4l")]
fn open_devices(
    site: &Site,
    paths: &[PathBuf],
    formats: &[crate::io::luma::PixelFormat],
    fps: u32,
) -> Result<Box<dyn Source>> {
    use crate::capture::v4l2::{Camera, CameraRequest, Rig};
    use anyhow::Context as _;
    let mut cams = Vec::new();
    for (cam, path) in site.cameras.iter().zip(paths) {
        let c = Camera::open(&CameraRequest {
            path: path.clone(),
            width: cam.width,
            height: cam.height,
            fps,
            formats: formats.to_vec(),
        })
        .with_context(|| format!("camera `{}`", cam.name))?;
        cams.push(c);
    }
    let rate = cams
        .iter()
        .map(|c| c.fps())
        .filter(|&f| f > 0.0)
        .fold(f64::INFINITY, f64::min);
    let rate = if rate.is_finite() { rate } else { fps as f64 };
    let n = cams.len();
    Ok(Box::new(RigSource {
        rig: Rig::start(cams),
        grouper: crate::capture::grouping::Grouper::for_frame_rate(n, rate),
        ready: Default::default(),
        alive: vec![true; n],
        fps: rate,
    }))
}

/// `name WxH, ...` of a camera list.
fn names(c: &[(String, u32, u32)]) -> String {
    c.iter()
        .map(|(n, w, h)| format!("{n} {w}x{h}"))
        .collect::<Vec<_>>()
        .join(", ")
}
