//! Change tests on colour pixels: which pixels of a live image still see the background (the
//! floor) and which see something else, written as a change image the kernel consumes.
//!
//! The source paper (A. Hoover and B. D. Olsen, "A real-time occupancy map from multiple video
//! streams", eq. 4) differences grey levels, `|I - B| > tau`, and names colour as future work.
//! Real floors show two things grey levels cannot tell apart from an object: a shadow (the floor
//! darker, its colour kept) and an object of the floor's brightness but another colour. Every
//! test here has the paper's form: a pixel's *difference measure* `d(I, B)` against its
//! background ([`ChangeTest::distance`]), and the pixel changed when `d > tau`
//! ([`ChangeTest::changed`]):
//!
//! - [`ChangeTest::Luminance`], the paper's test and the default: `d = |Y_I - Y_B|`;
//! - [`ChangeTest::Colour`]: luma or chroma, `d = max(|Y_I - Y_B|, w (|U_I - U_B| + |V_I - V_B|))`;
//! - [`ChangeTest::Shadow`]: the luminance test, except that a pixel darker than its background
//!   by a ratio in a band and with its chromaticity kept is floor in shadow (`d = 0`).
//!
//! # Colour space
//!
//! Pixels are [`Yuv`]: luma and two colour-difference samples, one byte each, with the chroma
//! offset by 128. This is what cameras deliver (`YUYV` 4:2:2, `NV12` 4:2:0; see
//! [`yuv_from_yuyv`], [`yuv_from_nv12`]) and what JPEG stores, so a capture path needs no
//! conversion and a decoded RGB image is converted back by the JPEG (JFIF, ITU-R BT.601 full
//! range) rule of [`Yuv::from_rgb`]. The luma is the byte the kernel compares for grey
//! cameras. U and V are linear in R, G and B, so a shadow that scales all three by a factor
//! `r` scales `Y`, `U - 128` and `V - 128` by the same `r` (also after a power-law gamma, which
//! turns `r` into `r^g`): chromaticity `((U - 128) / Y, (V - 128) / Y)` is what a shadow keeps.
//!
//! # The change image and the kernel
//!
//! [`classify_row`] writes one byte per pixel: [`FLOOR`] (0) where the pixel sees its
//! background, [`CHANGED`] (255) where it does not. The kernels ([`crate::kernel`],
//! [`crate::stream`]) take this image as the *live* image of the camera, with a background of
//! zeros (`|0 - 0| = 0`, `|255 - 0| = 255`), unchanged: for any kernel threshold below 255, a
//! pixel of the change image sees the floor in the kernel exactly when the change test said
//! floor. The test carries its own threshold; the kernel's (the LUT's or site's `tau`) then
//! only needs to be below 255. For [`ChangeTest::Luminance`] the map equals the kernel's map
//! of the luma planes with the same threshold (property tested).
//!
//! Contract: nothing here allocates or panics; rows of different lengths are processed over
//! the shorter one.
//!
//! # Example
//!
//! One camera of 4 x 1 pixels over a 4 x 1 map: a car, its shadow, the floor, and an object of
//! the floor's brightness in another colour. The shadow test's change image goes to the kernel
//! as the live image, with a zero background.
//!
//! ```
//! use freespace_core::difference::{classify_row, ChangeTest, ShadowBand, Yuv, CHANGED, FLOOR};
//! use freespace_core::kernel::{compute, FrameSet, Variant};
//! use freespace_core::luts::Lut;
//! use freespace_core::map::{Cell, OccupancyMap};
//! use freespace_luts::{encode, CameraTable};
//!
//! let floor = Yuv::new(160, 120, 132);
//! let background = [floor; 4];
//! let live = [
//!     Yuv::new(60, 140, 110),  // a car: darker, another colour
//!     Yuv::new(80, 124, 130),  // the floor at half brightness, its chromaticity kept
//!     Yuv::new(163, 120, 132), // the floor, with noise
//!     Yuv::new(158, 90, 170),  // the floor's brightness, another colour
//! ];
//! let band = ShadowBand { alpha: 102, beta: 230, chroma: 6 };
//! let mut change = [0u8; 4];
//! classify_row(&ChangeTest::Shadow { tau: 25, band }, &live, &background, &mut change);
//! assert_eq!(change, [CHANGED, FLOOR, FLOOR, FLOOR]);
//! let mut colour = [0u8; 4];
//! classify_row(&ChangeTest::Colour { tau: 25, chroma_weight: 16 }, &live, &background, &mut colour);
//! assert_eq!(colour, [CHANGED, CHANGED, FLOOR, CHANGED]);
//!
//! let cam = CameraTable { width: 4, height: 1, threshold: 25, cells: vec![0, 1, 2, 3], extra: vec![] };
//! let bytes = encode(4, 1, &[cam], None)?.bytes;
//! let lut = Lut::parse(&bytes)?;
//! let (images, zeros): ([&[u8]; 1], [&[u8]; 1]) = ([&change], [&[0; 4]]);
//! let mut map = OccupancyMap::new(4, 1, [0u8; 5])?;
//! compute(&FrameSet::new(&lut, &images, &zeros)?, Variant::Fast, &mut map)?;
//! let cells: Vec<Cell> = map.cells().collect();
//! assert_eq!(cells, [Cell::Occupied, Cell::Free, Cell::Free, Cell::Free]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

/// The change image's value of a pixel that sees its background (the floor).
pub const FLOOR: u8 = 0;
/// The change image's value of a pixel that does not see its background.
pub const CHANGED: u8 = 255;

/// A colour pixel: luma `y` and colour differences `u` (Cb) and `v` (Cr), offset by 128.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Yuv {
    /// Luma.
    pub y: u8,
    /// Blue colour difference (Cb), 128 for grey.
    pub u: u8,
    /// Red colour difference (Cr), 128 for grey.
    pub v: u8,
}

impl Yuv {
    /// The pixel of luma `y`, chroma `u` and `v`.
    pub const fn new(y: u8, u: u8, v: u8) -> Yuv {
        Yuv { y, u, v }
    }

    /// A grey pixel of luma `y` (chroma 128).
    pub const fn grey(y: u8) -> Yuv {
        Yuv { y, u: 128, v: 128 }
    }

    /// The pixel of an RGB colour by the JPEG (JFIF) rule, ITU-R BT.601 full range, in 8-bit
    /// fixed point, rounded: `Y = 0.299 R + 0.587 G + 0.114 B`,
    /// `U = 128 - 0.1687 R - 0.3313 G + 0.5 B`, `V = 128 + 0.5 R - 0.4187 G - 0.0813 B`.
    pub const fn from_rgb(r: u8, g: u8, b: u8) -> Yuv {
        let (r, g, b) = (r as i32, g as i32, b as i32);
        let y = (77 * r + 150 * g + 29 * b + 128) >> 8;
        let u = ((-43 * r - 85 * g + 128 * b + 128) >> 8) + 128;
        let v = ((128 * r - 107 * g - 21 * b + 128) >> 8) + 128;
        Yuv {
            y: clamp_u8(y),
            u: clamp_u8(u),
            v: clamp_u8(v),
        }
    }
}

const fn clamp_u8(x: i32) -> u8 {
    if x < 0 {
        0
    } else if x > 255 {
        255
    } else {
        x as u8
    }
}

/// The shadow band of [`ChangeTest::Shadow`]: a live pixel `I` over background `B` is floor in
/// shadow when `alpha / 256 <= Y_I / Y_B <= beta / 256` and its chroma, scaled back by that
/// ratio, is within `chroma` of the background's (see [`ShadowBand::is_shadow`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ShadowBand {
    /// The darkest shadow, as the ratio `Y_I / Y_B` in 256ths: darker is an object.
    pub alpha: u8,
    /// The lightest shadow, as the ratio `Y_I / Y_B` in 256ths (below 256: a shadow darkens).
    pub beta: u8,
    /// The largest chromaticity change of a shadow: `|dU| + |dV|` in chroma levels at the live
    /// pixel's brightness, where `dU = (U_I - 128) - (Y_I / Y_B)(U_B - 128)` and `dV` alike.
    pub chroma: u8,
}

impl ShadowBand {
    /// Whether `live` looks like `background` in shadow: darker by a ratio within
    /// `[alpha, beta] / 256`, with its chromaticity kept within `chroma`.
    ///
    /// In integers, without division: `alpha Y_B <= 256 Y_I <= beta Y_B` and
    /// `|Y_B (U_I - 128) - Y_I (U_B - 128)| + |Y_B (V_I - 128) - Y_I (V_B - 128)|
    /// <= chroma Y_B`. A black background (`Y_B = 0`) has no shadow.
    pub const fn is_shadow(&self, live: Yuv, background: Yuv) -> bool {
        let (yi, yb) = (live.y as i32, background.y as i32);
        if yb == 0 || 256 * yi < self.alpha as i32 * yb || 256 * yi > self.beta as i32 * yb {
            return false;
        }
        let du = yb * (live.u as i32 - 128) - yi * (background.u as i32 - 128);
        let dv = yb * (live.v as i32 - 128) - yi * (background.v as i32 - 128);
        du.abs() + dv.abs() <= self.chroma as i32 * yb
    }
}

/// A change test: a pixel's difference measure against its background and a threshold `tau`;
/// the pixel is changed (does not see the floor) when the measure exceeds `tau`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ChangeTest {
    /// The paper's test (eq. 4), and the default: changed when `|Y_I - Y_B| > tau`.
    Luminance {
        /// The threshold on the luma difference.
        tau: u8,
    },
    /// Luma or colour: changed when `|Y_I - Y_B| > tau` or
    /// `chroma_weight / 16 * (|U_I - U_B| + |V_I - V_B|) > tau`. It finds objects of the floor's
    /// brightness but another colour, which the luminance test misses; the colour difference in
    /// YCbCr as the colour-space comparison of Kumar, Sengupta and Lee ("A comparative study
    /// of different color spaces for foreground and shadow detection for traffic monitoring
    /// system", IEEE ITSC 2002) uses it.
    Colour {
        /// The threshold on the measure.
        tau: u8,
        /// The weight of the chroma difference against the luma difference, in 16ths.
        chroma_weight: u8,
    },
    /// The luminance test with shadows taken out: changed when `|Y_I - Y_B| > tau`, unless the
    /// pixel is floor in shadow by `band` ([`ShadowBand::is_shadow`]). The rule is the
    /// shadow test of Cucchiara, Grana, Piccardi and Prati ("Detecting moving objects, ghosts,
    /// and shadows in video streams", IEEE PAMI 25(10), 2003: a value ratio in a band, hue and
    /// saturation kept), with the chromaticity kept in YCbCr as the normalised-chromaticity
    /// distortion of Horprasert, Harwood and Davis ("A statistical approach for real-time
    /// robust background subtraction and shadow detection", ICCV FRAME-RATE workshop, 1999).
    Shadow {
        /// The threshold on the luma difference.
        tau: u8,
        /// Which darker pixels are floor in shadow.
        band: ShadowBand,
    },
}

impl Default for ChangeTest {
    /// The paper's luminance test with a site file's default threshold, 25.
    fn default() -> Self {
        ChangeTest::Luminance { tau: 25 }
    }
}

impl ChangeTest {
    /// The test's short name, as the evaluation prints it.
    pub const fn name(&self) -> &'static str {
        match self {
            ChangeTest::Luminance { .. } => "luminance",
            ChangeTest::Colour { .. } => "colour",
            ChangeTest::Shadow { .. } => "shadow",
        }
    }

    /// The threshold `tau`.
    pub const fn tau(&self) -> u8 {
        match *self {
            ChangeTest::Luminance { tau }
            | ChangeTest::Colour { tau, .. }
            | ChangeTest::Shadow { tau, .. } => tau,
        }
    }

    /// The same test with threshold `tau`.
    pub const fn with_tau(self, tau: u8) -> ChangeTest {
        match self {
            ChangeTest::Luminance { .. } => ChangeTest::Luminance { tau },
            ChangeTest::Colour { chroma_weight, .. } => ChangeTest::Colour { tau, chroma_weight },
            ChangeTest::Shadow { band, .. } => ChangeTest::Shadow { tau, band },
        }
    }

    /// The difference measure `d(I, B)` of `live` against `background`, independent of `tau`
    /// (see the variants); the pixel is changed when it exceeds `tau`. Up to 8128 for
    /// [`ChangeTest::Colour`], up to 255 for the others.
    pub const fn distance(&self, live: Yuv, background: Yuv) -> u16 {
        let dy = live.y.abs_diff(background.y) as u16;
        match self {
            ChangeTest::Luminance { .. } => dy,
            ChangeTest::Colour { chroma_weight, .. } => {
                let dc =
                    live.u.abs_diff(background.u) as u32 + live.v.abs_diff(background.v) as u32;
                let dc = (dc * *chroma_weight as u32 / 16) as u16;
                if dc > dy {
                    dc
                } else {
                    dy
                }
            }
            ChangeTest::Shadow { band, .. } => {
                if band.is_shadow(live, background) {
                    0
                } else {
                    dy
                }
            }
        }
    }

    /// Whether `live` does not see its `background`: its measure exceeds `tau`.
    pub const fn changed(&self, live: Yuv, background: Yuv) -> bool {
        self.distance(live, background) > self.tau() as u16
    }
}

/// Classifies a row of live pixels against their background row into a change image row:
/// [`CHANGED`] where `test` says changed, [`FLOOR`] elsewhere. Processes
/// `min(live.len(), background.len(), out.len())` pixels and returns that count; the bytes of
/// `out` beyond it are left as they were.
///
/// The kernels consume the change image as a camera's live image with a zero background and
/// any threshold below 255 (see the module documentation).
pub fn classify_row(test: &ChangeTest, live: &[Yuv], background: &[Yuv], out: &mut [u8]) -> usize {
    let mut n = 0;
    for ((o, &l), &b) in out.iter_mut().zip(live).zip(background) {
        *o = if test.changed(l, b) { CHANGED } else { FLOOR };
        n += 1;
    }
    n
}

/// Unpacks one line of packed 4:2:2 `Y0 U Y1 V` (`YUYV`) into pixels, each pair sharing its
/// chroma. Writes `min(line.len() / 2, out.len())` pixels (a trailing odd pixel of a line
/// whose last group is cut takes grey chroma) and returns that count.
pub fn yuv_from_yuyv(line: &[u8], out: &mut [Yuv]) -> usize {
    let mut n = 0;
    for (group, pair) in line.chunks(4).zip(out.chunks_mut(2)) {
        let (u, v) = match group {
            [_, u, _, v] => (*u, *v),
            _ => (128, 128),
        };
        for (k, px) in pair.iter_mut().enumerate() {
            let Some(&y) = group.get(2 * k) else {
                return n;
            };
            *px = Yuv { y, u, v };
            n += 1;
        }
    }
    n
}

/// Builds one line of pixels from planar 4:2:0 (`NV12`): the line's Y samples and the
/// interleaved `U V` chroma line that serves it (chroma line `row / 2` of the second plane),
/// each `U V` pair shared by two pixels. Writes `min(y_line.len(), out.len())` pixels (those
/// without chroma take grey) and returns that count.
pub fn yuv_from_nv12(y_line: &[u8], uv_line: &[u8], out: &mut [Yuv]) -> usize {
    let mut n = 0;
    for (k, (px, &y)) in out.iter_mut().zip(y_line).enumerate() {
        let c = 2 * (k / 2);
        let u = uv_line.get(c).copied().unwrap_or(128);
        let v = uv_line.get(c + 1).copied().unwrap_or(128);
        *px = Yuv { y, u, v };
        n += 1;
    }
    n
}

/// Converts packed 8-bit RGB (`R G B` per pixel) into pixels by [`Yuv::from_rgb`]. Writes
/// `min(rgb.len() / 3, out.len())` pixels and returns that count.
pub fn yuv_from_rgb(rgb: &[u8], out: &mut [Yuv]) -> usize {
    let mut n = 0;
    for (px, c) in out.iter_mut().zip(rgb.chunks_exact(3)) {
        if let [r, g, b] = *c {
            *px = Yuv::from_rgb(r, g, b);
            n += 1;
        }
    }
    n
}

#[cfg(test)]
mod tests;
