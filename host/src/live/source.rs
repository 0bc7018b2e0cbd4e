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
/// A paced replay skips a timestamp gap longer than a few frame periods (with a warning)
/// instead of sleeping through it ([`Pacer::for_fps`]).
struct ReplaySource {
    replay: Replay,
    pacer: Option<Pacer>,
    repeat: bool,
    dir: PathBuf,
    /// A group held back while the warning about the gap before it is told.
    pending: Option<Group<Vec<u8>>>,
}

impl Source for ReplaySource {
    fn next(&mut self) -> Next {
        if let Some(w) = self.replay.take_warnings().into_iter().next() {
            return Next::Warning(w);
        }
        if let Some(g) = self.pending.take() {
            return Next::Group(g);
        }
        match self.replay.next_group() {
            Some(g) => {
                let skipped = self.pacer.as_mut().and_then(|p| p.wait(g.timestamp_us));
                match skipped {
                    Some(gap) => {
                        let ts = g.timestamp_us;
                        self.pending = Some(g);
                        Next::Warning(format!(
                            "{}: the recording jumps {:.3} s before the group at {ts} us, \
                             more than {} frame periods; replaying on without waiting",
                            self.dir.display(),
                            gap.as_secs_f64(),
                            crate::io::recording::MAX_GAP_PERIODS
                        ))
                    }
                    None => Next::Group(g),
                }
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
            let fps = info.fps;
            Ok(Box::new(ReplaySource {
                replay,
                pacer: (!fast).then(|| Pacer::for_fps(fps)),
                repeat: *repeat,
                dir: dir.clone(),
                pending: None,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::recording::{RecordedCamera, Recorder};
    use std::time::{Duration, Instant};

    #[test]
    fn a_paced_replay_warns_about_a_long_gap_and_does_not_sleep_through_it() {
        let dir = tempfile::tempdir().unwrap();
        let cams = vec![RecordedCamera {
            name: "a".into(),
            width: 2,
            height: 2,
        }];
        let mut r = Recorder::create(dir.path(), 10.0, cams).unwrap();
        for t in [0, 100_000, 100_000_100_000, 100_000_200_000] {
            r.write(&Group {
                timestamp_us: t,
                frames: vec![Some((t, vec![7; 4]))],
            })
            .unwrap();
        }
        drop(r);
        let replay = Replay::open(dir.path()).unwrap();
        let mut s = ReplaySource {
            pacer: Some(Pacer::for_fps(replay.info().fps)),
            replay,
            repeat: false,
            dir: dir.path().to_path_buf(),
            pending: None,
        };
        let t = Instant::now();
        let mut seen = Vec::new();
        loop {
            match s.next() {
                Next::Group(g) => seen.push(format!("group {}", g.timestamp_us)),
                Next::Warning(w) => seen.push(w),
                Next::End => break,
                _ => {}
            }
        }
        assert!(t.elapsed() < Duration::from_secs(3), "{:?}", t.elapsed());
        assert_eq!(seen.len(), 5, "{seen:?}");
        assert_eq!(seen[1], "group 100000");
        assert!(seen[2].contains("jumps 100000.000 s"), "{seen:?}");
        assert_eq!(seen[3], "group 100000100000");
    }
}
