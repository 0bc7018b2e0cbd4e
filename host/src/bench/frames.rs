//! The live frames of a configuration: rendered scenes (or uniform noise), repeated with fresh
//! noise into a pool larger than the last-level cache when the configuration asks, and the
//! kernel's frame sets over them.
//!
//! May use [`crate::setup`] and [`crate::sim`].

use super::config::Config;
use crate::setup::site::Site;
use crate::sim::render::CameraView;
use crate::sim::scene::Scene;
use freespace_core::kernel::{self, FrameSet};
use freespace_luts::Lut;

/// Frame sets over borrowed images: one live image per camera of each set, one background
/// per camera, checked against `lut`.
pub(super) fn frame_sets<'a>(
    lut: &'a Lut<'a>,
    sets: &'a [Vec<&'a [u8]>],
    bg: &'a [&'a [u8]],
) -> Result<Vec<FrameSet<'a>>, kernel::FrameError> {
    sets.iter().map(|l| FrameSet::new(lut, l, bg)).collect()
}

/// Borrowed views of frames: backgrounds, and live images per set.
pub(super) fn views(fr: &Frames) -> (Vec<&[u8]>, Vec<Vec<&[u8]>>) {
    let bg = fr.background.iter().map(|b| b.as_slice()).collect();
    let sets = fr
        .live
        .iter()
        .map(|s| s.iter().map(|x| x.as_slice()).collect())
        .collect();
    (bg, sets)
}

/// Live frames of a configuration: rendered frames (or noise), repeated with fresh noise into
/// a pool when asked.
pub(super) struct Frames {
    /// Per camera, the background.
    pub background: Vec<Vec<u8>>,
    /// Per frame set, one live image per camera.
    pub live: Vec<Vec<Vec<u8>>>,
}

/// Bytes of the largest cache (level 3, else 2) of the first core, from sysfs; 32 MiB when
/// it cannot be read.
fn llc_bytes() -> usize {
    let read = |p: &str| std::fs::read_to_string(p).ok();
    for idx in (0..8).rev() {
        let base = format!("/sys/devices/system/cpu/cpu0/cache/index{idx}");
        if let (Some(size), Some(level)) = (
            read(&format!("{base}/size")),
            read(&format!("{base}/level")),
        ) {
            if level.trim() == "3" || level.trim() == "2" {
                let s = size.trim();
                let (num, mult) = match s.strip_suffix('K') {
                    Some(n) => (n, 1024),
                    None => match s.strip_suffix('M') {
                        Some(n) => (n, 1024 * 1024),
                        None => (s, 1),
                    },
                };
                if let Ok(n) = num.parse::<usize>() {
                    return n * mult;
                }
            }
        }
    }
    32 << 20
}

/// The live frames of `cfg`: `distinct` rendered frame sets (frames 0, 37, 74, ... of the
/// scene) or noise, then copies with their noise redrawn up to 1.5 times the last-level cache
/// when `cfg.pool` asks.
pub(super) fn make_frames(cfg: &Config, site: &Site, scene: &Scene, distinct: u32) -> Frames {
    use rayon::prelude::*;
    let views = CameraView::for_site(site, scene);
    let background: Vec<Vec<u8>> = views.iter().map(|v| v.background()).collect();
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut live: Vec<Vec<Vec<u8>>> = if cfg.noise {
        (0..distinct)
            .map(|_| {
                background
                    .iter()
                    .map(|b| (0..b.len()).map(|_| next() as u8).collect())
                    .collect()
            })
            .collect()
    } else {
        (0..distinct)
            .map(|i| {
                views
                    .par_iter()
                    .map(|v| v.render(scene, i * 37).pixels)
                    .collect()
            })
            .collect()
    };
    if cfg.pool {
        let set: usize = background.iter().map(|b| b.len()).sum();
        let want = (llc_bytes() * 3 / 2).min(2 << 30);
        let n = want.div_ceil(set).max(live.len());
        let base = live.clone();
        while live.len() < n {
            let src = &base[live.len() % base.len()];
            let k = live.len() as u64;
            // A copy with its noise redrawn, so no two pool frames share cache lines by value.
            live.push(
                src.iter()
                    .map(|img| {
                        img.iter()
                            .enumerate()
                            .map(|(i, &p)| {
                                let h = (i as u64 ^ k.wrapping_mul(0x9e37_79b9))
                                    .wrapping_mul(0x2545_f491_4f6c_dd1d);
                                p.saturating_add(((h >> 60) & 1) as u8)
                            })
                            .collect()
                    })
                    .collect(),
            );
        }
    }
    Frames { background, live }
}
