//! Backgrounds that adapt: the continuous background monitoring the source paper proposes as
//! future work (section 6: "the background images could also adjust for variable lighting",
//! and "as new objects take up permanent residence ... the background images could adjust for
//! their presence"). The paper's background is one image per camera taken while the floor is
//! empty (section 3).
//!
//! - **Slow change** (selective running average): a pixel that shows no difference against
//!   the background (eq. 4, `|live - background| <= tau`) is blended in,
//!   `b += (live - b) / 2^rate_shift`, in 8.8 fixed point so slow drifts are not rounded
//!   away. Pixels that differ (objects) are left alone, so objects are not learned. To keep
//!   the cost a fraction of the kernel's, one band of [`BAND`] rows in `period` is updated per
//!   frame (rows `r` with `(r / BAND) % period == frame % period`): every row once in
//!   `period` frames, in stretches of memory the cache fetches ahead.
//!   At rate 1 (`rate_shift` 0, the default) the blend is a copy and needs no fraction: give
//!   empty accumulator storage and only the `u8` image is kept, a byte per pixel less to
//!   read and write.
//! - **Sudden global change** (lights switched): when more than `switch_percent` % of the
//!   rows updated in a frame differ, the camera re-learns for `relearn_frames` frames and is
//!   not trusted meanwhile ([`AdaptiveBackground::trusted`]; give the kernel
//!   [`fill_distrusted`] as its background so it says "free" nowhere). Each re-learning frame
//!   rescales the background by the median ratio `live / background` over every 16th pixel
//!   (a global change moves all pixels alike; objects are a minority, so they do not move
//!   the median), then blends the pixels that agree with
//!   the rescaled background at rate 1/2.
//! - **Absorbing objects** ([`AdaptiveBackground::absorb`]): only when the user asks, pixels
//!   chosen by the caller (those viewing static cells) take the live value.

/// Rows are adapted in bands of this many consecutive rows (fewer in images of fewer than
/// `period * BAND` rows), one band in `period` per frame.
pub const BAND: usize = 8;

/// The median brightness ratio of a re-learning frame is taken over every `RATIO_STEP`-th
/// pixel: a global change moves all of them alike.
const RATIO_STEP: usize = 16;

/// Why a background cannot be built or updated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BackgroundError {
    /// `period` is zero, `rate_shift` above 8, `switch_percent` above 100 or
    /// `relearn_frames` zero.
    BadParams,
    /// An image or storage has the wrong number of pixels.
    Size {
        /// Pixels expected (`width * height`).
        expected: usize,
        /// Pixels given.
        got: usize,
    },
}

impl core::fmt::Display for BackgroundError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            BackgroundError::BadParams => write!(
                f,
                "background parameters out of range (period >= 1, rate_shift <= 8, switch_percent <= 100, relearn_frames >= 1)"
            ),
            BackgroundError::Size { expected, got } => {
                write!(f, "background has {expected} pixels, {got} given")
            }
        }
    }
}

impl core::error::Error for BackgroundError {}

/// Parameters of background adaptation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BackgroundParams {
    /// Blend rate `1 / 2^rate_shift` per update of a row.
    pub rate_shift: u8,
    /// One band of [`BAND`] rows in `period` is updated per frame.
    pub period: u8,
    /// Share of differing pixels (percent) in a frame's updated rows that means a sudden
    /// global change.
    pub switch_percent: u8,
    /// Frames a camera re-learns (and is not trusted) after a sudden change.
    pub relearn_frames: u16,
}

impl BackgroundParams {
    /// The time constant of the adaptation, frames: each pixel is blended every `period`
    /// frames at rate `1 / 2^rate_shift`, so a drift is followed with a lag of about
    /// `period * 2^rate_shift` frames. Fewer rows per frame (a longer period) at a faster rate
    /// keeps the time constant while costing less per frame.
    pub fn time_constant_frames(&self) -> u32 {
        (self.period as u32) << self.rate_shift.min(8)
    }
}

impl Default for BackgroundParams {
    /// One band in 32 per frame at rate 1 (a pixel that agrees with the background takes the
    /// live value, no accumulator needed): a time constant of 32 frames (3.2 s at 10 frames
    /// a second), the same as one band in 16 at rate 1/2 at half the cost per frame; switch
    /// at 60% of pixels differing, 10 frames of re-learning.
    fn default() -> Self {
        BackgroundParams {
            rate_shift: 0,
            period: 32,
            switch_percent: 60,
            relearn_frames: 10,
        }
    }
}

/// What an update found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BackgroundEvent {
    /// Normal adaptation.
    Adapted,
    /// A sudden global change was detected; re-learning started.
    Switched,
    /// Still re-learning; frames left after this one.
    Relearning(u16),
    /// Re-learning finished: the camera is trusted again.
    Relearned,
}

/// One camera's background over caller storage: a `u16` accumulator (8.8 fixed point) and the
/// `u8` image the kernel reads, one of each per pixel.
#[derive(Debug, Clone)]
pub struct AdaptiveBackground<A, B> {
    width: usize,
    params: BackgroundParams,
    acc: A,
    image: B,
    relearn_left: u16,
    frame: u32,
}

/// Writes `live ^ 0x80` into `out`: as a camera's background for the kernel, every pixel
/// differs from `live` by 128, more than any threshold below 128, so the camera gives no free
/// evidence. Copies `min(live.len(), out.len())` pixels.
pub fn fill_distrusted(live: &[u8], out: &mut [u8]) {
    for (o, &l) in out.iter_mut().zip(live) {
        *o = l ^ 0x80;
    }
}

impl<A: AsRef<[u16]> + AsMut<[u16]>, B: AsRef<[u8]> + AsMut<[u8]>> AdaptiveBackground<A, B> {
    /// A background of `width x height` pixels starting from `initial`, over `acc` and
    /// `image` (each `width * height` long; `acc` may be empty when `rate_shift` is 0).
    pub fn new(
        width: u32,
        height: u32,
        params: BackgroundParams,
        initial: &[u8],
        mut acc: A,
        mut image: B,
    ) -> Result<Self, BackgroundError> {
        if params.period == 0
            || params.rate_shift > 8
            || params.switch_percent > 100
            || params.relearn_frames == 0
        {
            return Err(BackgroundError::BadParams);
        }
        let expected = width as usize * height as usize;
        let acc_len = match acc.as_ref().len() {
            0 if params.rate_shift == 0 => expected,
            n => n,
        };
        for got in [initial.len(), acc_len, image.as_ref().len()] {
            if got != expected {
                return Err(BackgroundError::Size { expected, got });
            }
        }
        for (i, &v) in image.as_mut().iter_mut().zip(initial) {
            *i = v;
        }
        for (a, &v) in acc.as_mut().iter_mut().zip(initial) {
            *a = (v as u16) << 8;
        }
        Ok(AdaptiveBackground {
            width: width as usize,
            params,
            acc,
            image,
            relearn_left: 0,
            frame: 0,
        })
    }

    /// The background image, what the kernel compares against.
    pub fn image(&self) -> &[u8] {
        self.image.as_ref()
    }

    /// Whether the camera's free evidence can be trusted (it is not re-learning).
    pub fn trusted(&self) -> bool {
        self.relearn_left == 0
    }

    /// Adapts to the live image `live` with threshold `tau`; see the module documentation.
    pub fn update(&mut self, live: &[u8], tau: u8) -> Result<BackgroundEvent, BackgroundError> {
        let n = self.image.as_ref().len();
        if live.len() != n {
            return Err(BackgroundError::Size {
                expected: n,
                got: live.len(),
            });
        }
        let frame = self.frame;
        self.frame = self.frame.wrapping_add(1);
        if self.relearn_left > 0 {
            return Ok(self.relearn_step(live, tau));
        }
        let p = self.params;
        let period = p.period as usize;
        let w = self.width.max(1);
        let (mut sampled, mut differ) = (0usize, 0usize);
        let first = frame as usize % period;
        let acc = self.acc.as_mut();
        let img = self.image.as_mut();
        // Bands `first`, `first + period`, ... of `band` rows each: one stretch of memory per
        // band, which the cache fetches ahead. Bands are narrower than BAND when the image has
        // fewer than `period * BAND` rows, so that every frame has one (a switch is seen in
        // the frame it happens).
        let band = (n.div_ceil(w) / period).clamp(1, BAND);
        let mut start = first * band;
        while start * w < n {
            let (a, b) = (start * w, ((start + band) * w).min(n));
            if let (Some(acc), Some(img), Some(live)) =
                (acc.get_mut(a..b), img.get_mut(a..b), live.get(a..b))
            {
                sampled += live.len();
                differ += blend(acc, img, live, tau, p.rate_shift);
            } else if let (Some(img), Some(live)) = (img.get_mut(a..b), live.get(a..b)) {
                sampled += live.len();
                differ += blend_image(img, live, tau, p.rate_shift);
            }
            start += period * band;
        }
        if differ * 100 > p.switch_percent as usize * sampled.max(1) {
            self.relearn_left = p.relearn_frames;
            let _ = self.relearn_step(live, tau);
            return Ok(BackgroundEvent::Switched);
        }
        Ok(BackgroundEvent::Adapted)
    }

    fn relearn_step(&mut self, live: &[u8], tau: u8) -> BackgroundEvent {
        // Median of live / background in 1/64 steps, over every RATIO_STEP-th pixel with a
        // usable background.
        let mut hist = [0u32; 256];
        let mut total = 0u32;
        for (&l, &b) in live.iter().zip(self.image.as_ref()).step_by(RATIO_STEP) {
            if b >= 16 {
                let q = ((l as u32) << 6) / b as u32;
                if let Some(h) = hist.get_mut(q.min(255) as usize) {
                    *h += 1;
                }
                total += 1;
            }
        }
        let mut median = 64u32;
        let mut seen = 0u32;
        for (q, &h) in hist.iter().enumerate() {
            seen += h;
            if 2 * seen >= total && total > 0 {
                median = q as u32;
                break;
            }
        }
        let acc = self.acc.as_mut();
        let img = self.image.as_mut();
        if acc.is_empty() {
            for i in img.iter_mut() {
                *i = ((*i as u32 * median + 32) >> 6).min(255) as u8;
            }
            blend_image(img, live, tau, 1);
        } else {
            for (a, i) in acc.iter_mut().zip(img.iter_mut()) {
                let v = ((*a as u32 * median) >> 6).min(255 << 8);
                *a = v as u16;
                *i = ((v + 128) >> 8).min(255) as u8;
            }
            blend(acc, img, live, tau, 1);
        }
        self.relearn_left = self.relearn_left.saturating_sub(1);
        if self.relearn_left == 0 {
            BackgroundEvent::Relearned
        } else {
            BackgroundEvent::Relearning(self.relearn_left)
        }
    }

    /// Sets the background to `live` at every pixel `i` for which `select(i)` is true (the
    /// pixels viewing static cells, say): what the user asks for when a static object should
    /// become part of the background. Returns the pixels changed; nothing when sizes differ.
    pub fn absorb(&mut self, live: &[u8], select: impl Fn(usize) -> bool) -> u32 {
        if live.len() != self.image.as_ref().len() {
            return 0;
        }
        let mut changed = 0;
        let acc = self.acc.as_mut();
        let img = self.image.as_mut();
        for (k, (i, &l)) in img.iter_mut().zip(live).enumerate() {
            if select(k) {
                if let Some(a) = acc.get_mut(k) {
                    *a = (l as u16) << 8;
                }
                *i = l;
                changed += 1;
            }
        }
        changed
    }
}

/// [`blend`] without the accumulator: `b += (live - b) / 2^shift` rounded to the nearest
/// level (at shift 0 a copy, 64 pixels counted in a byte; the loops are vectorised).
#[inline]
fn blend_image(img: &mut [u8], live: &[u8], tau: u8, shift: u8) -> usize {
    let mut differ = 0usize;
    if shift == 0 {
        for (i64, l64) in img.chunks_mut(64).zip(live.chunks(64)) {
            let mut d = 0u8;
            for (i, &l) in i64.iter_mut().zip(l64) {
                let same = l.abs_diff(*i) <= tau;
                d += !same as u8;
                *i = if same { l } else { *i };
            }
            differ += d as usize;
        }
        return differ;
    }
    let shift = shift.min(8) as u32;
    let keep = (1u16 << shift) - 1;
    let round = (1u16 << shift) >> 1;
    for (i, &l) in img.iter_mut().zip(live) {
        let same = l.abs_diff(*i) <= tau;
        differ += !same as usize;
        // b * (2^s - 1) + live + 2^(s-1) <= 255 * 255 + 255 + 128 fits in u16.
        let next = ((*i as u16 * keep + l as u16 + round) >> shift) as u8;
        *i = if same { next } else { *i };
    }
    differ
}

/// Blends the pixels of one stretch that agree with the background; returns how many differ.
/// `b += (live - b) / 2^shift` in 8.8 fixed point, written `b - b / 2^shift + live * 2^(8 -
/// shift)` so that every step stays in `u16` lanes (no overflow: `b <= 255 * 256`), and
/// counted 64 pixels at a time in a byte: the loop is vectorised.
#[inline]
fn blend(acc: &mut [u16], img: &mut [u8], live: &[u8], tau: u8, shift: u8) -> usize {
    let shift = shift.min(8) as u32;
    let up = 8 - shift;
    let mut differ = 0usize;
    for ((a64, i64), l64) in acc
        .chunks_mut(64)
        .zip(img.chunks_mut(64))
        .zip(live.chunks(64))
    {
        let mut d = 0u8;
        for ((a, i), &l) in a64.iter_mut().zip(i64.iter_mut()).zip(l64) {
            let same = l.abs_diff(*i) <= tau;
            d += !same as u8;
            let cur = *a;
            let next = cur - (cur >> shift) + ((l as u16) << up);
            let v = if same { next } else { cur };
            *a = v;
            *i = (v.saturating_add(128) >> 8) as u8;
        }
        differ += d as usize;
    }
    differ
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::vec;
    use std::vec::Vec;

    fn bg(
        initial: &[u8],
        w: u32,
        params: BackgroundParams,
    ) -> AdaptiveBackground<Vec<u16>, Vec<u8>> {
        let n = initial.len();
        AdaptiveBackground::new(w, (n as u32) / w, params, initial, vec![0; n], vec![0; n]).unwrap()
    }

    #[test]
    fn slow_drift_is_followed_objects_are_not() {
        let (w, h) = (16u32, 16u32);
        let n = (w * h) as usize;
        let mut b = bg(&vec![100; n], w, BackgroundParams::default());
        // Brightness rises by 20 over 100 frames; pixel 0 is covered by a dark object.
        for f in 0..100u32 {
            let v = 100 + (20 * f / 100) as u8;
            let mut live = vec![v; n];
            live[0] = 20;
            assert_eq!(b.update(&live, 25).unwrap(), BackgroundEvent::Adapted);
            assert!(b.trusted());
        }
        // Followed with a lag of at most one time constant (0.2 a frame), rounding aside.
        let lag = (20 * BackgroundParams::default().time_constant_frames()).div_ceil(100) as u8;
        let low = 119 - lag - 1;
        assert!(
            b.image()[1..].iter().all(|&x| (low..=120).contains(&x)),
            "{:?}",
            &b.image()[..20]
        );
        assert_eq!(b.image()[0], 100, "an object is not blended in");
    }

    #[test]
    fn sudden_switch_relearns() {
        let (w, h) = (32u32, 8u32);
        let n = (w * h) as usize;
        let initial: Vec<u8> = (0..n).map(|i| 80 + (i % 90) as u8).collect();
        let p = BackgroundParams {
            period: 1,
            ..BackgroundParams::default()
        };
        let mut b = bg(&initial, w, p);
        // Lights dimmed to 60%, with an object on a few pixels.
        let live: Vec<u8> = initial
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                if i < 20 {
                    10
                } else {
                    (v as u32 * 6 / 10) as u8
                }
            })
            .collect();
        assert_eq!(b.update(&live, 25).unwrap(), BackgroundEvent::Switched);
        assert!(!b.trusted());
        let mut events = vec![];
        for _ in 0..p.relearn_frames - 1 {
            events.push(b.update(&live, 25).unwrap());
        }
        assert_eq!(events.last(), Some(&BackgroundEvent::Relearned));
        assert!(b.trusted());
        for (i, (&v, &l)) in b.image().iter().zip(&live).enumerate().skip(20) {
            assert!(v.abs_diff(l) <= 2, "pixel {i}");
        }
        assert!(
            b.image()[..20].iter().all(|&v| v > 40),
            "the object is not learned"
        );
        let mut out = vec![0u8; n];
        fill_distrusted(&live, &mut out);
        assert!(out.iter().zip(&live).all(|(&o, &l)| o.abs_diff(l) == 128));
    }

    #[test]
    fn fewer_rows_at_a_faster_rate_keep_the_time_constant() {
        let d = BackgroundParams::default();
        let half = BackgroundParams {
            period: 16,
            rate_shift: 1,
            ..d
        };
        assert_eq!(d.time_constant_frames(), 32);
        assert_eq!(half.time_constant_frames(), d.time_constant_frames());
        // Both follow the same step change within their time constant, objects aside.
        for p in [d, half] {
            let (w, h) = (8u32, 32u32);
            let n = (w * h) as usize;
            let mut b = bg(&vec![100; n], w, p);
            for _ in 0..p.time_constant_frames() {
                b.update(&vec![110; n], 25).unwrap();
            }
            assert!(b.image().iter().all(|&v| v >= 108), "{p:?}");
        }
    }

    #[test]
    fn without_accumulator_at_rate_one() {
        // The same images as with the accumulator, drift, objects and a switch included
        // (the re-learning rescale rounds once instead of in 8.8: within one level).
        let (w, h) = (16u32, 24u32);
        let n = (w * h) as usize;
        let initial: Vec<u8> = (0..n).map(|i| 60 + (i * 7 % 120) as u8).collect();
        let p = BackgroundParams {
            period: 3,
            ..BackgroundParams::default()
        };
        let mut with = bg(&initial, w, p);
        let mut without =
            AdaptiveBackground::new(w, h, p, &initial, Vec::<u16>::new(), vec![0u8; n]).unwrap();
        for f in 0..60u32 {
            let gain = if f >= 30 { 0.6 } else { 1.0 + f as f32 / 300.0 };
            let live: Vec<u8> = initial
                .iter()
                .enumerate()
                .map(|(i, &v)| {
                    if (i + f as usize) % 50 < 5 {
                        5
                    } else {
                        (v as f32 * gain) as u8
                    }
                })
                .collect();
            let (a, b) = (
                with.update(&live, 20).unwrap(),
                without.update(&live, 20).unwrap(),
            );
            assert_eq!(a, b, "frame {f}");
            let worst = with
                .image()
                .iter()
                .zip(without.image())
                .map(|(x, y)| x.abs_diff(*y))
                .max();
            let bound = if f < 30 { 0 } else { 1 };
            assert!(worst <= Some(bound), "frame {f}: {worst:?}");
        }
        assert_eq!(without.absorb(&vec![7; n], |i| i == 3), 1);
        assert_eq!(without.image()[3], 7);
        // The accumulator can only be left out at rate 1.
        let slow = BackgroundParams {
            rate_shift: 2,
            ..BackgroundParams::default()
        };
        assert_eq!(
            AdaptiveBackground::new(w, h, slow, &initial, Vec::<u16>::new(), vec![0u8; n])
                .unwrap_err(),
            BackgroundError::Size {
                expected: n,
                got: 0
            }
        );
    }

    #[test]
    fn every_row_once_a_period_in_bands() {
        let (w, h) = (3u32, 5 * BAND as u32 + 3);
        let n = (w * h) as usize;
        let p = BackgroundParams {
            period: 4,
            ..BackgroundParams::default()
        };
        let mut b = bg(&vec![100; n], w, p);
        let mut updates = vec![0u32; h as usize];
        for f in 0..8u8 {
            let before = b.image().to_vec();
            b.update(&vec![101 + f; n], 25).unwrap();
            for (r, u) in updates.iter_mut().enumerate() {
                let row = r * w as usize..(r + 1) * w as usize;
                if b.image()[row.clone()] != before[row] {
                    *u += 1;
                    assert_eq!((r / BAND) % 4, f as usize % 4, "row {r} in frame {f}");
                }
            }
        }
        assert!(updates.iter().all(|&u| u == 2), "{updates:?}");
    }

    #[test]
    fn a_switch_is_seen_in_its_frame_whatever_the_phase() {
        // 240 rows at the default period of 32: bands of 7 rows, one or more every frame.
        let (w, h) = (4u32, 240u32);
        let n = (w * h) as usize;
        for phase in 0..BackgroundParams::default().period as usize {
            let mut b = bg(&vec![100; n], w, BackgroundParams::default());
            for _ in 0..phase {
                b.update(&vec![100; n], 25).unwrap();
            }
            assert_eq!(
                b.update(&vec![40; n], 25).unwrap(),
                BackgroundEvent::Switched,
                "phase {phase}"
            );
        }
    }

    #[test]
    fn absorb_and_errors() {
        let mut b = bg(&[100; 4], 2, BackgroundParams::default());
        assert_eq!(b.absorb(&[10, 20, 30, 40], |i| i % 2 == 0), 2);
        assert_eq!(b.image(), &[10, 100, 30, 100]);
        assert_eq!(
            b.update(&[0; 3], 25),
            Err(BackgroundError::Size {
                expected: 4,
                got: 3
            })
        );
        let p = BackgroundParams {
            period: 0,
            ..BackgroundParams::default()
        };
        assert_eq!(
            AdaptiveBackground::new(2, 2, p, &[0; 4], vec![0u16; 4], vec![0u8; 4]).unwrap_err(),
            BackgroundError::BadParams
        );
    }
}
