//! Recording and replay of camera frame groups.
//!
//! A recording is a folder:
//!
//! ```text
//! record.toml                 cameras (name, width, height) and the nominal frame rate
//! index.csv                   group,camera,timestamp_us,file   one line per recorded frame
//! frames/g000000_cam0.pgm     8-bit luminance, one binary PGM per camera frame (io::pgm)
//! ```
//!
//! [`Recorder`] writes each frame to a temporary name and renames it into place before its
//! index line is appended and flushed, so a crash or Ctrl-C never leaves an index line
//! pointing at a half-written file, and nothing already recorded is lost. A recorder never
//! writes into a folder that already holds a recording.
//!
//! [`Replay`] reads the groups back in order. A frame whose file is missing, truncated or of
//! the wrong size, or an index line that cannot be parsed, is named in a warning and skipped:
//! that camera misses the group, exactly as a camera that dropped a frame live, and the replay
//! goes on. [`Pacer`] replays at the recorded speed; without it groups come as fast as the
//! caller takes them. Either way the kernel sees the same groups as in the live run.
//!
//! A recording may come from elsewhere, so its index is not trusted: a file named by an
//! absolute path or with a `..` component is refused (with a warning) and never opened, a
//! frame file must be a regular file and is read through a bounded reader of at most
//! [`MAX_PGM_HEADER`] + width x height bytes, and a [`Pacer`] made with [`Pacer::for_fps`]
//! skips a timestamp gap longer than [`MAX_GAP_PERIODS`] frame periods instead of sleeping
//! through it.

use crate::capture::grouping::Group;
use crate::io::pgm;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// One camera of a recording.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordedCamera {
    /// The site camera's name.
    pub name: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl RecordedCamera {
    /// The cameras of `site`, in site order.
    pub fn of_site(site: &crate::setup::site::Site) -> Vec<RecordedCamera> {
        site.cameras
            .iter()
            .map(|c| RecordedCamera {
                name: c.name.clone(),
                width: c.width,
                height: c.height,
            })
            .collect()
    }
}

/// The `record.toml` of a recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordInfo {
    /// Format version, 1.
    pub version: u32,
    /// Nominal frames per second of the cameras.
    pub fps: f64,
    /// The cameras, in site order.
    pub camera: Vec<RecordedCamera>,
}

const INDEX: &str = "index.csv";

/// The most bytes a frame file may have before its pixels: magic, sizes, maximum value and
/// comments of a PGM header.
pub const MAX_PGM_HEADER: u64 = 4096;

/// A gap between two groups' timestamps longer than this many frame periods is skipped by a
/// [`Pacer::for_fps`] (with a warning) rather than slept through.
pub const MAX_GAP_PERIODS: u64 = 5;
const INFO: &str = "record.toml";
const HEADER: &str = "group,camera,timestamp_us,file";

/// Writes frame groups into a recording folder.
pub struct Recorder {
    dir: PathBuf,
    info: RecordInfo,
    index: BufWriter<File>,
    groups: u64,
}

impl Recorder {
    /// Creates the recording folder `dir` (it may exist but must not hold a recording).
    pub fn create(dir: &Path, fps: f64, cameras: Vec<RecordedCamera>) -> Result<Recorder> {
        if dir.join(INDEX).exists() {
            bail!(
                "{}: already holds a recording; choose another folder (nothing was overwritten)",
                dir.display()
            );
        }
        fs::create_dir_all(dir.join("frames"))
            .with_context(|| format!("{}: cannot create folder", dir.display()))?;
        let info = RecordInfo {
            version: 1,
            fps,
            camera: cameras,
        };
        let text = toml::to_string(&info).context("record.toml")?;
        fs::write(dir.join(INFO), text)
            .with_context(|| format!("{}: cannot write", dir.join(INFO).display()))?;
        let f = File::create(dir.join(INDEX))
            .with_context(|| format!("{}: cannot write", dir.join(INDEX).display()))?;
        let mut index = BufWriter::new(f);
        writeln!(index, "{HEADER}")?;
        index.flush()?;
        Ok(Recorder {
            dir: dir.to_path_buf(),
            info,
            index,
            groups: 0,
        })
    }

    /// Appends one group (frames in luminance, each its camera's size). Returns the group's
    /// number.
    pub fn write(&mut self, group: &Group<Vec<u8>>) -> Result<u64> {
        let g = self.groups;
        for (c, frame) in group.frames.iter().enumerate() {
            let (Some((ts, pixels)), Some(cam)) = (frame, self.info.camera.get(c)) else {
                continue;
            };
            if pixels.len() != cam.width as usize * cam.height as usize {
                bail!(
                    "camera `{}`: frame of {} bytes, expected {}x{}",
                    cam.name,
                    pixels.len(),
                    cam.width,
                    cam.height
                );
            }
            let name = format!("frames/g{g:06}_{}.pgm", cam.name);
            let path = self.dir.join(&name);
            let tmp = self.dir.join(format!("{name}.part"));
            pgm::write(&tmp, cam.width, cam.height, pixels)?;
            fs::rename(&tmp, &path).with_context(|| format!("{}: cannot write", path.display()))?;
            writeln!(self.index, "{g},{c},{ts},{name}")?;
        }
        self.index
            .flush()
            .with_context(|| format!("{}: cannot write", self.dir.join(INDEX).display()))?;
        self.groups += 1;
        Ok(g)
    }

    /// Groups written so far.
    pub fn groups(&self) -> u64 {
        self.groups
    }
}

/// Why a recorded frame cannot be replayed.
#[derive(Debug, thiserror::Error)]
enum FrameFault {
    /// The file cannot be read or is not a PGM.
    #[error(transparent)]
    Pgm(#[from] pgm::PgmError),
    /// The file cannot be opened or read, or is not a regular file.
    #[error("{}: cannot read the file", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file holds more bytes than a frame of its camera's size.
    #[error("{}: more than the {limit} bytes of a {width}x{height} frame", path.display())]
    TooLong {
        path: PathBuf,
        limit: u64,
        width: u32,
        height: u32,
    },
    /// The frame is not its camera's size.
    #[error("{}: is {width}x{height}, the recording says {want_width}x{want_height}", path.display())]
    Size {
        path: PathBuf,
        width: u32,
        height: u32,
        want_width: u32,
        want_height: u32,
    },
}

impl FrameFault {
    /// The fault and its causes, for a warning.
    fn text(&self) -> String {
        let mut s = self.to_string();
        let mut cause = std::error::Error::source(self);
        while let Some(c) = cause {
            s += ": ";
            s += &c.to_string();
            cause = c.source();
        }
        s
    }
}

/// Reads the frame at `path` of a camera `w x h`: a regular file of at most
/// [`MAX_PGM_HEADER`] + `w * h` bytes, read through a bounded reader.
fn read_frame(path: &Path, w: u32, h: u32) -> std::result::Result<Vec<u8>, FrameFault> {
    use std::io::Read;
    let read_error = |source| FrameFault::Read {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(read_error)?;
    if !file.metadata().map_err(read_error)?.is_file() {
        return Err(read_error(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file",
        )));
    }
    let limit = MAX_PGM_HEADER + u64::from(w) * u64::from(h);
    let mut bytes = Vec::new();
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(read_error)?;
    if bytes.len() as u64 > limit {
        return Err(FrameFault::TooLong {
            path: path.to_path_buf(),
            limit,
            width: w,
            height: h,
        });
    }
    let frame = pgm::decode(&bytes).map_err(|source| pgm::PgmError::Format {
        path: path.to_path_buf(),
        source,
    })?;
    if (frame.width, frame.height) != (w, h) {
        return Err(FrameFault::Size {
            path: path.to_path_buf(),
            width: frame.width,
            height: frame.height,
            want_width: w,
            want_height: h,
        });
    }
    Ok(frame.pixels)
}

/// One index line.
#[derive(Debug, Clone)]
struct Entry {
    group: u64,
    camera: usize,
    timestamp_us: u64,
    file: String,
}

/// The lines of an `index.csv`, checked: each names a camera of the recording and a file
/// inside it; the others are warnings.
#[derive(Debug, Clone)]
pub struct Index {
    entries: Vec<Entry>,
    /// One line per refused or unparsable index line, naming the file and the line.
    pub warnings: Vec<String>,
}

impl Index {
    /// Parses the text of the index `path` of a recording of `cameras` cameras; the entries
    /// are sorted by group, then camera.
    pub fn parse(text: &str, path: &Path, cameras: usize) -> Index {
        let mut entries = Vec::new();
        let mut warnings = Vec::new();
        for (n, line) in text.lines().enumerate() {
            if n == 0 && line.trim() == HEADER || line.trim().is_empty() {
                continue;
            }
            match parse_entry(line, cameras) {
                Some(e) if !inside_recording(&e.file) => warnings.push(format!(
                    "{}:{}: file \"{}\" is outside the recording (an absolute path or \
                     `..`), refused",
                    path.display(),
                    n + 1,
                    e.file
                )),
                Some(e) => entries.push(e),
                None => warnings.push(format!(
                    "{}:{}: cannot parse \"{line}\", skipped",
                    path.display(),
                    n + 1
                )),
            }
        }
        entries.sort_by_key(|e| (e.group, e.camera));
        Index { entries, warnings }
    }

    /// Frames the index names.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the index names no frame.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The files the index names, relative to the recording (each checked to stay inside).
    pub fn files(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|e| e.file.as_str())
    }
}

/// Reads a recording's groups in order (see the module documentation).
pub struct Replay {
    dir: PathBuf,
    info: RecordInfo,
    entries: Vec<Entry>,
    next: usize,
    warnings: Vec<String>,
}

impl Replay {
    /// Opens the recording in `dir`. Unparsable index lines become warnings.
    pub fn open(dir: &Path) -> Result<Replay> {
        let info_path = dir.join(INFO);
        let text = fs::read_to_string(&info_path).with_context(|| {
            format!(
                "{}: cannot read (is {} a folder written by `freespace live --record`?)",
                info_path.display(),
                dir.display()
            )
        })?;
        let info: RecordInfo = toml::from_str(&text)
            .map_err(|e| anyhow::anyhow!("{}: {}", info_path.display(), e.message()))?;
        if info.version != 1 {
            bail!(
                "{}: recording version {}, this build reads version 1",
                info_path.display(),
                info.version
            );
        }
        let index_path = dir.join(INDEX);
        let text = fs::read_to_string(&index_path)
            .with_context(|| format!("{}: cannot read", index_path.display()))?;
        let Index { entries, warnings } = Index::parse(&text, &index_path, info.camera.len());
        Ok(Replay {
            dir: dir.to_path_buf(),
            info,
            entries,
            next: 0,
            warnings,
        })
    }

    /// The recording's `record.toml`.
    pub fn info(&self) -> &RecordInfo {
        &self.info
    }

    /// Groups in the index.
    pub fn group_count(&self) -> usize {
        let mut n = 0;
        let mut last = None;
        for e in &self.entries {
            if last != Some(e.group) {
                n += 1;
                last = Some(e.group);
            }
        }
        n
    }

    /// Warnings since the last call (bad index lines, missing or truncated frames).
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    /// Starts again from the first group.
    pub fn rewind(&mut self) {
        self.next = 0;
    }

    /// The next group, `None` at the end. A camera whose frame cannot be read misses the
    /// group (with a warning).
    pub fn next_group(&mut self) -> Option<Group<Vec<u8>>> {
        let first = self.entries.get(self.next)?;
        let g = first.group;
        let mut frames: Vec<Option<(u64, Vec<u8>)>> = vec![None; self.info.camera.len()];
        while let Some(e) = self.entries.get(self.next).filter(|e| e.group == g) {
            self.next += 1;
            let cam = &self.info.camera[e.camera];
            let path = self.dir.join(&e.file);
            match read_frame(&path, cam.width, cam.height) {
                Ok(px) => frames[e.camera] = Some((e.timestamp_us, px)),
                Err(why) => self.warnings.push(format!(
                    "{}; camera `{}` misses group {g}",
                    why.text(),
                    cam.name
                )),
            }
        }
        let timestamp_us = self
            .entries
            .iter()
            .filter(|e| e.group == g)
            .map(|e| e.timestamp_us)
            .min()
            .unwrap_or(0);
        Some(Group {
            timestamp_us,
            frames,
        })
    }
}

fn parse_entry(line: &str, cameras: usize) -> Option<Entry> {
    let mut it = line.split(',');
    let group = it.next()?.trim().parse().ok()?;
    let camera: usize = it.next()?.trim().parse().ok()?;
    let timestamp_us = it.next()?.trim().parse().ok()?;
    let file = it.next()?.trim().to_string();
    if it.next().is_some() || camera >= cameras || file.is_empty() {
        return None;
    }
    Some(Entry {
        group,
        camera,
        timestamp_us,
        file,
    })
}

/// Whether an index's file name stays inside the recording folder: relative, no `..`
/// component (nor `..` anywhere in the name), no root or drive prefix.
fn inside_recording(file: &str) -> bool {
    use std::path::Component;
    !file.contains("..")
        && Path::new(file)
            .components()
            .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
}

/// Paces groups at their recorded speed: [`Pacer::wait`] sleeps until a group's time, relative
/// to the first group, has come on the wall clock.
#[derive(Debug, Default)]
pub struct Pacer {
    start: Option<(Instant, u64)>,
    last_us: Option<u64>,
    max_gap_us: Option<u64>,
}

impl Pacer {
    /// A pacer for groups at `fps` that skips a gap longer than [`MAX_GAP_PERIODS`] frame
    /// periods: the group after it is due at once and the pace goes on from there.
    pub fn for_fps(fps: f64) -> Pacer {
        let period_us = if fps.is_finite() && fps > 0.0 {
            (1e6 / fps).ceil().min(1e12) as u64
        } else {
            1_000_000
        };
        Pacer {
            max_gap_us: Some(period_us.max(1) * MAX_GAP_PERIODS),
            ..Pacer::default()
        }
    }

    /// Sleeps until the group stamped `timestamp_us` is due. Returns the gap skipped, when
    /// the group came more than the pacer's longest gap after the one before.
    pub fn wait(&mut self, timestamp_us: u64) -> Option<Duration> {
        let last = self.last_us.replace(timestamp_us);
        let gap = last.map(|l| timestamp_us.saturating_sub(l));
        let skipped = match (gap, self.max_gap_us) {
            (Some(gap), Some(max)) if gap > max => {
                // Start again from this group: it is due now.
                self.start = Some((Instant::now(), timestamp_us));
                Some(Duration::from_micros(gap))
            }
            _ => None,
        };
        let (t0, ts0) = *self.start.get_or_insert((Instant::now(), timestamp_us));
        let due = t0.checked_add(Duration::from_micros(timestamp_us.saturating_sub(ts0)));
        let now = Instant::now();
        if let Some(due) = due.filter(|&d| d > now) {
            std::thread::sleep(due - now);
        }
        skipped
    }

    /// Forgets the start (after a rewind).
    pub fn reset(&mut self) {
        self.start = None;
        self.last_us = None;
    }
}

/// Renders `frames` frames of the demo scene ([`crate::sim::scene::Scene::demo`]) as seen by the
/// cameras of `site` into a new recording in `dir`, stamped at `fps`, and writes each camera's
/// empty-room background beside it as `<camera>_background.png`. This gives `freespace live
/// --replay` something to show on a machine without cameras.
pub fn render_demo(
    site: &crate::setup::site::Site,
    dir: &Path,
    frames: u32,
    fps: f64,
) -> Result<()> {
    use crate::sim::scene::{CameraView, Scene};
    use rayon::prelude::*;
    let scene = Scene::demo();
    let views = CameraView::for_site(site, &scene);
    let mut rec = Recorder::create(dir, fps, RecordedCamera::of_site(site))?;
    for (cam, v) in site.cameras.iter().zip(&views) {
        crate::io::frames::save_background(dir, &cam.name, cam.width, cam.height, &v.background())?;
    }
    let period = (1e6 / fps.max(1e-3)) as u64;
    for f in 0..frames {
        let t = f as u64 * period;
        let frames: Vec<Option<(u64, Vec<u8>)>> = views
            .par_iter()
            .map(|v| Some((t, v.render(&scene, f).pixels)))
            .collect();
        rec.write(&Group {
            timestamp_us: t,
            frames,
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cams() -> Vec<RecordedCamera> {
        vec![
            RecordedCamera {
                name: "a".into(),
                width: 4,
                height: 3,
            },
            RecordedCamera {
                name: "b".into(),
                width: 2,
                height: 2,
            },
        ]
    }

    /// A group at `t` (camera b 5 us later); its time is its earliest frame's, as the
    /// grouper makes it.
    fn group(t: u64, a: Option<u8>, b: Option<u8>) -> Group<Vec<u8>> {
        Group {
            timestamp_us: if a.is_some() { t } else { t + 5 },
            frames: vec![a.map(|v| (t, vec![v; 12])), b.map(|v| (t + 5, vec![v; 4]))],
        }
    }

    #[test]
    fn record_then_replay_gives_the_same_groups() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), 10.0, cams()).unwrap();
        let groups = vec![
            group(1_000, Some(1), Some(2)),
            group(101_000, Some(3), None),
            group(201_000, None, Some(4)),
        ];
        for g in &groups {
            r.write(g).unwrap();
        }
        assert_eq!(r.groups(), 3);
        drop(r);
        let mut p = Replay::open(dir.path()).unwrap();
        assert_eq!(p.group_count(), 3);
        assert_eq!(p.info().fps, 10.0);
        let back: Vec<_> = std::iter::from_fn(|| p.next_group()).collect();
        assert_eq!(back, groups);
        assert!(p.take_warnings().is_empty());
        p.rewind();
        assert_eq!(p.next_group().as_ref(), groups.first());
    }

    #[test]
    fn refuses_to_overwrite_a_recording() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), 10.0, cams()).unwrap();
        r.write(&group(0, Some(1), Some(1))).unwrap();
        drop(r);
        let e = Recorder::create(dir.path(), 10.0, cams()).err().unwrap();
        assert!(e.to_string().contains("already holds a recording"), "{e}");
        assert_eq!(Replay::open(dir.path()).unwrap().group_count(), 1);
    }

    #[test]
    fn missing_and_truncated_frames_are_named_and_skipped() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), 10.0, cams()).unwrap();
        for t in 0..3 {
            r.write(&group(t * 100_000, Some(t as u8), Some(9)))
                .unwrap();
        }
        drop(r);
        fs::remove_file(dir.path().join("frames/g000000_b.pgm")).unwrap();
        let trunc = dir.path().join("frames/g000001_a.pgm");
        let bytes = fs::read(&trunc).unwrap();
        fs::write(&trunc, &bytes[..bytes.len() - 3]).unwrap();
        let mut idx = fs::read_to_string(dir.path().join(INDEX)).unwrap();
        idx.push_str("7,not-a-camera,5,x.pgm\n");
        fs::write(dir.path().join(INDEX), idx).unwrap();

        let mut p = Replay::open(dir.path()).unwrap();
        let w = p.take_warnings();
        assert_eq!(w.len(), 1);
        assert!(
            w[0].contains("index.csv:8") && w[0].contains("cannot parse"),
            "{w:?}"
        );
        let g0 = p.next_group().unwrap();
        assert!(g0.frames[0].is_some() && g0.frames[1].is_none());
        let w = p.take_warnings();
        assert!(
            w[0].contains("g000000_b.pgm") && w[0].contains("cannot read"),
            "{w:?}"
        );
        let g1 = p.next_group().unwrap();
        assert!(g1.frames[0].is_none() && g1.frames[1].is_some());
        let w = p.take_warnings();
        assert!(
            w[0].contains("g000001_a.pgm") && w[0].contains("truncated"),
            "{w:?}"
        );
        let g2 = p.next_group().unwrap();
        assert!(g2.is_complete());
        assert!(p.next_group().is_none());
    }

    #[test]
    fn a_folder_without_recording_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let e = Replay::open(dir.path()).err().unwrap();
        assert!(format!("{e:#}").contains("record.toml"), "{e:#}");
    }

    #[test]
    fn index_paths_outside_the_recording_are_refused_unopened() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), 10.0, cams()).unwrap();
        r.write(&group(0, Some(1), Some(2))).unwrap();
        drop(r);
        let mut idx = fs::read_to_string(dir.path().join(INDEX)).unwrap();
        idx.push_str("1,0,100000,/etc/passwd\n");
        idx.push_str("2,0,200000,frames/../../secret.pgm\n");
        idx.push_str("3,1,300000,./frames/g000000_b.pgm\n");
        fs::write(dir.path().join(INDEX), idx).unwrap();
        let mut p = Replay::open(dir.path()).unwrap();
        let w = p.take_warnings();
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(
            w[0].contains("index.csv:4") && w[0].contains("/etc/passwd"),
            "{w:?}"
        );
        assert!(
            w.iter().all(|w| w.contains("outside the recording")),
            "{w:?}"
        );
        // The groups left: the recorded one and the one through `./`.
        assert_eq!(p.group_count(), 2);
        assert!(p.next_group().unwrap().is_complete());
        assert!(p.next_group().unwrap().frames[1].is_some());
        assert!(p.take_warnings().is_empty());
    }

    #[test]
    fn frames_are_read_with_a_bound_and_only_from_regular_files() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), 10.0, cams()).unwrap();
        for t in 0..2 {
            r.write(&group(t * 100_000, Some(1), Some(2))).unwrap();
        }
        drop(r);
        // Group 0's frame of camera a is endless zeros; group 1's is 8 GiB (sparse).
        let zero = dir.path().join("frames/g000000_a.pgm");
        fs::remove_file(&zero).unwrap();
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        let big = dir.path().join("frames/g000001_a.pgm");
        File::create(&big).unwrap().set_len(8 << 30).unwrap();
        let t = Instant::now();
        let mut p = Replay::open(dir.path()).unwrap();
        let g0 = p.next_group().unwrap();
        let g1 = p.next_group().unwrap();
        assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
        assert!(g0.frames[0].is_none() && g0.frames[1].is_some());
        assert!(g1.frames[0].is_none() && g1.frames[1].is_some());
        let w = p.take_warnings();
        assert!(w[0].contains("not a regular file"), "{w:?}");
        assert!(
            w[1].contains(&format!("more than the {} bytes", MAX_PGM_HEADER + 12)),
            "{w:?}"
        );
    }

    #[test]
    fn a_pacer_for_a_frame_rate_skips_long_gaps() {
        let mut p = Pacer::for_fps(10.0);
        let t = Instant::now();
        assert_eq!(p.wait(0), None);
        assert_eq!(p.wait(100_000), None);
        // A jump of 1e5 s: skipped, not slept.
        let jump = 100_000 + 100_000_000_000;
        assert_eq!(p.wait(jump), Some(Duration::from_secs(100_000)));
        assert_eq!(p.wait(jump + 100_000), None);
        let e = t.elapsed();
        assert!(e >= Duration::from_millis(200), "{e:?}");
        assert!(e < Duration::from_secs(2), "{e:?}");
        // Five periods is not a gap to skip, and the default pacer skips nothing.
        assert_eq!(p.wait(jump + 600_000), None);
        let mut d = Pacer::default();
        assert_eq!(d.wait(0), None);
        assert_eq!(d.wait(1), None);
    }

    #[test]
    fn pacer_follows_recorded_time() {
        let mut p = Pacer::default();
        let t = Instant::now();
        p.wait(1_000_000);
        p.wait(1_050_000);
        assert!(t.elapsed() >= Duration::from_millis(50));
    }
}
