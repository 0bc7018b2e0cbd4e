//! What the live loop leaves on disk, bounded and never half-written: the map pictures as a
//! ring of the last N files (or the latest only), `status.json`, and the bounded list of
//! warnings that the summary and the status carry.
//!
//! Every file is written to a temporary name in its own folder (`.<name>.tmp`) and renamed
//! into place, so a reader sees the old file or the new one, never an empty or partial one.
//! A write that fails is returned to the loop, which turns it into a warning and goes on
//! mapping ([`WriteHealth`] says it once per run of failures, not once per frame).
//!
//! Uses only `std`.

use std::collections::VecDeque;
use std::io;
use std::path::{Path, PathBuf};

/// Map files kept by default: the last this many.
pub const DEFAULT_KEEP: usize = 100;

/// Warnings the summary keeps: the last this many, with a count of those dropped.
pub const MAX_WARNINGS: usize = 100;

/// Which map pictures the live loop keeps in `<out>/maps/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapFiles {
    /// `map_NNNNNN.png` for the last `n` map frames (at least 1); older ones are deleted.
    Last(usize),
    /// Only `latest.png`, replaced at every map frame.
    LatestOnly,
}

impl Default for MapFiles {
    fn default() -> Self {
        MapFiles::Last(DEFAULT_KEEP)
    }
}

impl MapFiles {
    /// The file of map frame `n` in `dir`.
    pub fn path(&self, dir: &Path, n: u64) -> PathBuf {
        match self {
            MapFiles::Last(_) => dir.join(format!("map_{n:06}.png")),
            MapFiles::LatestOnly => dir.join("latest.png"),
        }
    }

    /// Writes map frame `n` (`png`) into `dir` and deletes the file that left the ring.
    pub fn write(&self, dir: &Path, n: u64, png: &[u8]) -> Result<(), WriteError> {
        let path = self.path(dir, n);
        write_replacing(&path, png)?;
        if let MapFiles::Last(keep) = *self {
            if let Some(old) = n.checked_sub(keep.max(1) as u64) {
                let old = self.path(dir, old);
                match std::fs::remove_file(&old) {
                    Err(e) if e.kind() != io::ErrorKind::NotFound => {
                        return Err(WriteError {
                            path: old,
                            source: e,
                        })
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    }
}

/// A file of the live loop's output that could not be written (or an old map file that could
/// not be deleted).
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot write", path.display())]
pub struct WriteError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    #[source]
    pub source: io::Error,
}

impl WriteError {
    /// The error and its cause on one line, for a warning.
    pub fn text(&self) -> String {
        format!("{self}: {}", self.source)
    }
}

/// Writes `bytes` to `path` through a temporary file in the same folder, renamed into place:
/// readers see the old content or the new, never a partial file.
pub fn write_replacing(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let err = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    if let Err(e) = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(err(e));
    }
    Ok(())
}

/// The last [`MAX_WARNINGS`] warnings and how many older ones were dropped.
#[derive(Debug, Clone, Default)]
pub struct Warnings {
    last: VecDeque<String>,
    dropped: u64,
}

impl Warnings {
    /// Adds a warning, dropping the oldest beyond [`MAX_WARNINGS`].
    pub fn push(&mut self, w: String) {
        if self.last.len() == MAX_WARNINGS {
            self.last.pop_front();
            self.dropped += 1;
        }
        self.last.push_back(w);
    }

    /// The kept warnings, oldest first.
    pub fn to_vec(&self) -> Vec<String> {
        self.last.iter().cloned().collect()
    }

    /// Warnings dropped to keep the list bounded.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// Whether the loop's writes of one kind (map files, `status.json`) succeed: a failure is
/// reported when it starts, and again when writing works again, not at every frame.
#[derive(Debug, Clone, Default)]
pub struct WriteHealth {
    failing: bool,
    /// Failed writes over the run.
    pub failures: u64,
}

impl WriteHealth {
    /// Records the outcome of one write; returns the line to warn with, when the state
    /// changed.
    pub fn record(&mut self, what: &str, r: Result<(), WriteError>) -> Option<String> {
        match r {
            Ok(()) if self.failing => {
                self.failing = false;
                Some(format!("{what}: writing again"))
            }
            Ok(()) => None,
            Err(e) => {
                self.failures += 1;
                let first = !self.failing;
                self.failing = true;
                first.then(|| {
                    format!(
                        "{what}: {}; mapping goes on without it (said once until it works again)",
                        e.text()
                    )
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ring_keeps_the_last_n_and_latest_only_one_file() {
        let dir = tempfile::tempdir().unwrap();
        let ring = MapFiles::Last(3);
        for n in 0..10 {
            ring.write(dir.path(), n, &[n as u8]).unwrap();
        }
        let mut names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names,
            ["map_000007.png", "map_000008.png", "map_000009.png"]
        );
        assert_eq!(
            std::fs::read(dir.path().join("map_000009.png")).unwrap(),
            [9]
        );
        let dir = tempfile::tempdir().unwrap();
        for n in 0..5 {
            MapFiles::LatestOnly
                .write(dir.path(), n, &[n as u8])
                .unwrap();
        }
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
        assert_eq!(std::fs::read(dir.path().join("latest.png")).unwrap(), [4]);
    }

    #[test]
    fn warnings_are_bounded_and_count_the_dropped() {
        let mut w = Warnings::default();
        for i in 0..250 {
            w.push(format!("w{i}"));
        }
        let v = w.to_vec();
        assert_eq!(v.len(), MAX_WARNINGS);
        assert_eq!(v[0], "w150");
        assert_eq!(w.dropped(), 150);
    }

    #[test]
    fn a_failing_write_is_said_once_until_it_works_again() {
        let mut h = WriteHealth::default();
        let fail = || {
            Err(WriteError {
                path: "x".into(),
                source: io::Error::other("disk full"),
            })
        };
        assert!(h.record("map files", fail()).unwrap().contains("disk full"));
        assert_eq!(h.record("map files", fail()), None);
        assert_eq!(
            h.record("map files", Ok(())).unwrap(),
            "map files: writing again"
        );
        assert_eq!(h.record("map files", Ok(())), None);
        assert_eq!(h.failures, 2);
    }
}
