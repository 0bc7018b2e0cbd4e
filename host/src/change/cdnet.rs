//! A CDnet ("changedetection.net", Goyette et al. 2012, Wang et al. 2014) sequence folder
//! read into memory: its background-learning frames reduced to one background, and its
//! hand-labelled frames with their labels.
//!
//! The folder holds `input/inNNNNNN.jpg` (colour frames), `groundtruth/gtNNNNNN.png` (one
//! label per pixel, [`label`]) and `temporalROI.txt` (`first last`: the frames that are
//! scored; the frames before `first` are for a method to learn its background). Frames are
//! read with the `image` crate and converted to [`Yuv`] by the JPEG rule
//! ([`Yuv::from_rgb`]). May use core's `difference` and `image`.

use crate::progress::Progress;
use freespace_core::difference::Yuv;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// The label codes of CDnet's ground truth, one byte per pixel.
pub mod label {
    /// Static: the background, seen as it is.
    pub const STATIC: u8 = 0;
    /// Hard shadow cast by a moving object: background, darker.
    pub const SHADOW: u8 = 50;
    /// Outside the region of interest: not scored.
    pub const OUTSIDE: u8 = 85;
    /// Unknown (object boundaries, motion blur): not scored.
    pub const UNKNOWN: u8 = 170;
    /// Moving object.
    pub const MOVING: u8 = 255;
}

/// Why a sequence folder cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum CdnetError {
    /// The folder or one of its parts is missing.
    #[error("{path}: not found (a CDnet sequence has input/, groundtruth/ and temporalROI.txt)")]
    Missing {
        /// The missing path.
        path: PathBuf,
    },
    /// A folder could not be listed.
    #[error("{path}: cannot list the folder")]
    List {
        /// The folder.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// `temporalROI.txt` could not be read or is not two frame numbers.
    #[error("{path}: not two frame numbers `first last`")]
    TemporalRoi {
        /// The file.
        path: PathBuf,
    },
    /// An image could not be read.
    #[error("{path}: cannot read the image")]
    Image {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: image::ImageError,
    },
    /// An image's size differs from the first frame's.
    #[error("{path}: {got:?} pixels, the sequence's frames are {want:?}")]
    Size {
        /// The file.
        path: PathBuf,
        /// Its width and height.
        got: (u32, u32),
        /// The first frame's.
        want: (u32, u32),
    },
    /// A labelled frame has a label outside CDnet's five codes.
    #[error("{path}: label {value} is none of CDnet's 0, 50, 85, 170, 255")]
    Label {
        /// The file.
        path: PathBuf,
        /// The value found.
        value: u8,
    },
    /// No frame of the kind needed was found.
    #[error("{path}: no {what} frames")]
    NoFrames {
        /// The folder.
        path: PathBuf,
        /// Background or labelled.
        what: &'static str,
    },
}

/// One hand-labelled frame.
#[derive(Debug, Clone)]
pub struct LabelledFrame {
    /// The frame number.
    pub number: u32,
    /// Its pixels, row by row.
    pub pixels: Vec<Yuv>,
    /// Its labels ([`label`]), row by row.
    pub labels: Vec<u8>,
}

/// A sequence in memory: the background and the labelled frames, all of one size.
#[derive(Debug, Clone)]
pub struct Sequence {
    /// The folder read.
    pub dir: PathBuf,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// The frames the background was made of.
    pub background_frames: Vec<u32>,
    /// The background: the per-pixel, per-channel median of `background_frames`.
    pub background: Vec<Yuv>,
    /// The labelled frames within the temporal region of interest, in order.
    pub frames: Vec<LabelledFrame>,
}

/// The numbers `n` of the files `<prefix>NNNNNN.<ext>` in `dir`, increasing.
fn numbered(dir: &Path, prefix: &str, ext: &str) -> Result<Vec<u32>, CdnetError> {
    if !dir.is_dir() {
        return Err(CdnetError::Missing { path: dir.into() });
    }
    let list = |source| CdnetError::List {
        path: dir.into(),
        source,
    };
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).map_err(list)? {
        let name = e.map_err(list)?.file_name();
        let name = name.to_string_lossy();
        let number = name
            .strip_prefix(prefix)
            .and_then(|r| r.strip_suffix(ext))
            .and_then(|n| n.strip_suffix('.'))
            .and_then(|n| n.parse::<u32>().ok());
        out.extend(number);
    }
    out.sort_unstable();
    Ok(out)
}

/// The frames that are scored, `first..=last`, from `temporalROI.txt`.
fn temporal_roi(dir: &Path) -> Result<(u32, u32), CdnetError> {
    let path = dir.join("temporalROI.txt");
    let bad = || CdnetError::TemporalRoi { path: path.clone() };
    let text = std::fs::read_to_string(&path).map_err(|_| bad())?;
    let mut it = text.split_whitespace().map(|w| w.parse::<u32>());
    match (it.next(), it.next()) {
        (Some(Ok(a)), Some(Ok(b))) if a <= b => Ok((a, b)),
        _ => Err(bad()),
    }
}

/// A colour frame as pixels, with its size.
fn read_frame(path: &Path) -> Result<((u32, u32), Vec<Yuv>), CdnetError> {
    let img = image::open(path)
        .map_err(|source| CdnetError::Image {
            path: path.into(),
            source,
        })?
        .into_rgb8();
    let size = img.dimensions();
    let pixels = img
        .pixels()
        .map(|p| Yuv::from_rgb(p.0[0], p.0[1], p.0[2]))
        .collect();
    Ok((size, pixels))
}

/// A label image as bytes, checked to hold CDnet's codes only. The labels are grey levels
/// (stored grey or as a grey palette), read as the image crate's 8-bit luma.
fn read_labels(path: &Path) -> Result<((u32, u32), Vec<u8>), CdnetError> {
    let img = image::open(path)
        .map_err(|source| CdnetError::Image {
            path: path.into(),
            source,
        })?
        .into_luma8();
    let size = img.dimensions();
    let labels = img.into_raw();
    use label::*;
    if let Some(&value) = labels
        .iter()
        .find(|&&v| ![STATIC, SHADOW, OUTSIDE, UNKNOWN, MOVING].contains(&v))
    {
        return Err(CdnetError::Label {
            path: path.into(),
            value,
        });
    }
    Ok((size, labels))
}

/// The per-pixel, per-channel median of `frames` (all of `n` pixels; the lower median of an
/// even count).
fn median(frames: &[Vec<Yuv>], n: usize) -> Vec<Yuv> {
    (0..n)
        .into_par_iter()
        .map_init(
            || Vec::with_capacity(frames.len()),
            |buf: &mut Vec<u8>, i| {
                let mut channel = |pick: fn(&Yuv) -> u8| {
                    buf.clear();
                    buf.extend(frames.iter().filter_map(|f| f.get(i)).map(pick));
                    let mid = buf.len().saturating_sub(1) / 2;
                    buf.select_nth_unstable(mid).1.to_owned()
                };
                let y = channel(|p| p.y);
                let u = channel(|p| p.u);
                let v = channel(|p| p.v);
                Yuv { y, u, v }
            },
        )
        .collect()
}

impl Sequence {
    /// Reads the sequence in `dir`: the background from the first `background_count` frames
    /// before the temporal region of interest (all of them when `None`), and every labelled
    /// frame within it. `progress` counts the images read.
    pub fn load(
        dir: &Path,
        background_count: Option<usize>,
        progress: &dyn Progress,
    ) -> Result<Sequence, CdnetError> {
        if !dir.is_dir() {
            return Err(CdnetError::Missing { path: dir.into() });
        }
        let (first, last) = temporal_roi(dir)?;
        let inputs = numbered(&dir.join("input"), "in", "jpg")?;
        let truths = numbered(&dir.join("groundtruth"), "gt", "png")?;
        let mut background_frames: Vec<u32> =
            inputs.iter().copied().filter(|&n| n < first).collect();
        if let Some(k) = background_count {
            background_frames.truncate(k);
        }
        let labelled: Vec<u32> = truths
            .iter()
            .copied()
            .filter(|&n| (first..=last).contains(&n) && inputs.binary_search(&n).is_ok())
            .collect();
        for (list, what) in [(&background_frames, "background"), (&labelled, "labelled")] {
            if list.is_empty() {
                return Err(CdnetError::NoFrames {
                    path: dir.into(),
                    what,
                });
            }
        }
        progress.set_length((background_frames.len() + 2 * labelled.len()) as u64);
        let input = |n: u32| dir.join("input").join(format!("in{n:06}.jpg"));
        let read = |n: u32| {
            let r = read_frame(&input(n));
            progress.advance(1);
            r
        };
        let bg: Vec<((u32, u32), Vec<Yuv>)> = background_frames
            .par_iter()
            .map(|&n| read(n))
            .collect::<Result<_, _>>()?;
        let want = bg[0].0;
        let check = |path: PathBuf, got: (u32, u32)| {
            if got == want {
                Ok(())
            } else {
                Err(CdnetError::Size { path, got, want })
            }
        };
        for (&n, (size, _)) in background_frames.iter().zip(&bg) {
            check(input(n), *size)?;
        }
        let n_pixels = (want.0 * want.1) as usize;
        let planes: Vec<Vec<Yuv>> = bg.into_iter().map(|(_, p)| p).collect();
        let background = median(&planes, n_pixels);
        drop(planes);
        let frames = labelled
            .par_iter()
            .map(|&n| {
                let (size, pixels) = read(n)?;
                check(input(n), size)?;
                let gt = dir.join("groundtruth").join(format!("gt{n:06}.png"));
                let (size, labels) = read_labels(&gt)?;
                progress.advance(1);
                check(gt, size)?;
                Ok(LabelledFrame {
                    number: n,
                    pixels,
                    labels,
                })
            })
            .collect::<Result<Vec<_>, CdnetError>>()?;
        Ok(Sequence {
            dir: dir.into(),
            width: want.0,
            height: want.1,
            background_frames,
            background,
            frames,
        })
    }
}
