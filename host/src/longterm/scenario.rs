//! The rendered sequences the long-term map is judged on: the evaluation site (the demo's
//! cameras at any resolution), the object placed and left, global brightness changes applied
//! to the rendered pixels, and the rig that renders a scene for every camera.
//!
//! Uses [`crate::sim::scene`] (rendering) and [`crate::bench`] (the evaluation site).

use super::FPS;
use crate::bench::{self, Config};
use crate::setup::site::Site;
use crate::sim::scene::{CameraView, Obstacle as SynthObstacle, Scene};
use anyhow::Result;
use rayon::prelude::*;
use std::path::Path;

/// When the placed object appears, seconds.
pub const PLACED_AT: f64 = 2.0;

/// The object placed and left in the static scenario: a 600 x 500 x 800 mm box in the room's
/// corner away from the demo's paths, appearing at [`PLACED_AT`] (in seconds).
pub fn placed_object() -> SynthObstacle {
    SynthObstacle {
        name: "placed box".into(),
        size: [600.0, 500.0, 800.0],
        shade: 30,
        path: vec![[7000.0, 900.0]],
        speed: 0.0,
        start: 0.0,
    }
}

/// The scene at `frame`: the demo's moving obstacles, and the placed object from
/// [`PLACED_AT`] on when `placed`.
pub fn scene_at(base: &Scene, frame: u32, placed: bool) -> Scene {
    let mut s = base.clone();
    if placed && frame as f64 >= PLACED_AT * FPS {
        s.obstacles.push(placed_object());
    }
    s
}

/// Scales pixel values by `gain` (a global brightness change applied after rendering).
pub fn brighten(pixels: &[u8], gain: f64) -> Vec<u8> {
    pixels
        .iter()
        .map(|&v| (v as f64 * gain).round().clamp(0.0, 255.0) as u8)
        .collect()
}

/// A site of the demo's cameras at `width` pixels and `cols` map columns (in `dir`).
pub fn eval_site(width: u32, cols: u32, dir: &Path) -> Result<(Site, Scene)> {
    let cfg = Config {
        name: "longterm",
        title: "long-term map evaluation",
        cameras: 4,
        width,
        height: width * 3 / 4,
        cols,
        rows: cols * 3 / 4,
        pool: false,
        noise: false,
    };
    bench::make_site(&cfg, dir)
}

/// The evaluation site with its scene, camera views and empty-room backgrounds.
pub(crate) struct Rig {
    /// The site.
    pub(crate) site: Site,
    /// The demo scene, with the rig's noise seed.
    pub(crate) scene: Scene,
    /// One view per camera.
    pub(crate) views: Vec<CameraView>,
    /// Each camera's empty room.
    pub(crate) backgrounds: Vec<Vec<u8>>,
}

impl Rig {
    /// The evaluation site of `width`-pixel cameras and `cols` map columns (written into
    /// `dir`), with image noise seeded by `seed`.
    pub(crate) fn new(width: u32, cols: u32, seed: u64, dir: &Path) -> Result<Rig> {
        let (site, mut scene) = eval_site(width, cols, dir)?;
        scene.seed = seed;
        let views = CameraView::for_site(&site, &scene);
        let backgrounds = views.iter().map(|v| v.background()).collect();
        Ok(Rig {
            site,
            scene,
            views,
            backgrounds,
        })
    }

    /// Every camera's picture of `scene` at `frame`, brightened by `gain`.
    pub(crate) fn render(&self, scene: &Scene, frame: u32, gain: f64) -> Vec<Vec<u8>> {
        self.views
            .par_iter()
            .map(|v| {
                let r = v.render(scene, frame);
                if gain == 1.0 {
                    r.pixels
                } else {
                    brighten(&r.pixels, gain)
                }
            })
            .collect()
    }
}

/// The images as slices, the pipeline's input.
pub(crate) fn refs(v: &[Vec<u8>]) -> Vec<&[u8]> {
    v.iter().map(|x| x.as_slice()).collect()
}
