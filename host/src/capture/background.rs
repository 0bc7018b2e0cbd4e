//! Background acquisition: the per-pixel median of frames taken while the floor is empty.
//!
//! The median ignores anything that crossed a pixel in fewer than half of the frames, so a
//! person walking through the view during acquisition leaves no trace. What it cannot fix is
//! something that stayed: [`Acquired::unstable_share`] counts the pixels whose frames often
//! differ from their median by more than the threshold, and [`Acquired::warning`] says when
//! there are too many of them (something moved or the light changed) so the user takes the
//! background again.

/// Frames taken for a background by default.
pub const DEFAULT_FRAMES: usize = 30;

/// A pixel is unstable when more than this share of its frames differ from its median by
/// more than the threshold.
pub const UNSTABLE_FRAME_SHARE: f64 = 0.2;

/// More unstable pixels than this share of the image gives a warning.
pub const WARN_PIXEL_SHARE: f64 = 0.01;

/// A background and how steady its frames were.
#[derive(Debug, Clone, PartialEq)]
pub struct Acquired {
    /// Per-pixel median, row-major.
    pub pixels: Vec<u8>,
    /// Frames used.
    pub frames: usize,
    /// Share of pixels that were unstable (see [`UNSTABLE_FRAME_SHARE`]).
    pub unstable_share: f64,
}

impl Acquired {
    /// A one-line warning when the frames varied too much, naming the share of pixels.
    pub fn warning(&self) -> Option<String> {
        (self.unstable_share > WARN_PIXEL_SHARE).then(|| {
            format!(
                "{:.1}% of the pixels changed in more than {:.0}% of the {} frames: something moved \
                 or the light changed while the background was taken; take it again with the floor empty",
                100.0 * self.unstable_share,
                100.0 * UNSTABLE_FRAME_SHARE,
                self.frames
            )
        })
    }
}

/// Why frames cannot make a background.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BackgroundError {
    /// No frames were given.
    #[error("no frames to take a background from")]
    NoFrames,
    /// Frame `index` has a different number of pixels than the first.
    #[error("frame {index} has {got} pixels, the first has {expected}")]
    SizeMismatch {
        /// Index of the frame.
        index: usize,
        /// Pixels of the first frame.
        expected: usize,
        /// Pixels of this frame.
        got: usize,
    },
}

/// The per-pixel median of `frames` (all of one camera, same size), and how many pixels were
/// unstable against `threshold` (the site's `tau`).
pub fn median(frames: &[&[u8]], threshold: u8) -> Result<Acquired, BackgroundError> {
    let first = frames.first().ok_or(BackgroundError::NoFrames)?;
    let n = first.len();
    if let Some((index, f)) = frames.iter().enumerate().find(|(_, f)| f.len() != n) {
        return Err(BackgroundError::SizeMismatch {
            index,
            expected: n,
            got: f.len(),
        });
    }
    let mut values = vec![0u8; frames.len()];
    let mut pixels = Vec::with_capacity(n);
    let mut unstable = 0usize;
    let limit = (UNSTABLE_FRAME_SHARE * frames.len() as f64) as usize;
    for p in 0..n {
        for (v, f) in values.iter_mut().zip(frames) {
            *v = f[p];
        }
        let mid = values.len() / 2;
        let m = *values.select_nth_unstable(mid).1;
        let off = values
            .iter()
            .filter(|&&v| v.abs_diff(m) > threshold)
            .count();
        if off > limit {
            unstable += 1;
        }
        pixels.push(m);
    }
    Ok(Acquired {
        pixels,
        frames: frames.len(),
        unstable_share: if n == 0 {
            0.0
        } else {
            unstable as f64 / n as f64
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 30 frames of an 8x8 gradient with noise; a bright block crosses columns 0..8 of row
    /// band `rows` in `moving` of them.
    fn frames(moving: usize, rows: std::ops::Range<usize>) -> Vec<Vec<u8>> {
        (0..30)
            .map(|k| {
                (0..64)
                    .map(|p| {
                        let (x, y) = (p % 8, p / 8);
                        let base = (40 + 10 * x + 5 * y) as u8;
                        let noise = ((p * 7 + k * 13) % 5) as u8;
                        if k < moving && rows.contains(&y) && x == k % 8 {
                            250
                        } else {
                            base + noise
                        }
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn a_passer_by_leaves_no_trace() {
        let f = frames(8, 0..8);
        let refs: Vec<&[u8]> = f.iter().map(|v| v.as_slice()).collect();
        let a = median(&refs, 25).unwrap();
        for (p, &m) in a.pixels.iter().enumerate() {
            let base = (40 + 10 * (p % 8) + 5 * (p / 8)) as u8;
            assert!(m.abs_diff(base) <= 4, "pixel {p}: {m} vs {base}");
        }
        assert_eq!(a.unstable_share, 0.0);
        assert!(a.warning().is_none());
    }

    #[test]
    fn something_that_stays_a_while_is_warned_about() {
        // The top half of the view is covered in 12 of the 30 frames: the median still finds
        // the floor, but 40% of those pixels' frames differ, over the 20% limit.
        let mut f = frames(0, 0..0);
        for fr in f.iter_mut().take(12) {
            fr[..32].fill(250);
        }
        let refs: Vec<&[u8]> = f.iter().map(|v| v.as_slice()).collect();
        let a = median(&refs, 25).unwrap();
        assert!(
            a.pixels[..32].iter().all(|&m| m < 140),
            "the median is the floor"
        );
        assert!(
            (a.unstable_share - 0.5).abs() < 1e-9,
            "{}",
            a.unstable_share
        );
        let w = a.warning().unwrap();
        assert!(
            w.contains("50.0% of the pixels") && w.contains("take it again"),
            "{w}"
        );
    }

    #[test]
    fn bad_input() {
        assert_eq!(median(&[], 25).unwrap_err(), BackgroundError::NoFrames);
        let a = [1u8; 4];
        let b = [1u8; 3];
        assert_eq!(
            median(&[&a, &b], 25).unwrap_err(),
            BackgroundError::SizeMismatch {
                index: 1,
                expected: 4,
                got: 3
            }
        );
    }
}
