//! The benchmark's configurations and the sites built for them: the demo's camera poses,
//! scaled to each configuration's cameras, image size and map, written as site files.
//!
//! May use [`crate::setup`] and [`crate::sim::scene`].

use crate::setup::lutgen::{self, LutReport};
use crate::setup::site::Site;
use crate::sim::scene::{self, DemoCamera, Room, Scene};
use anyhow::{Context, Result};
use freespace_core::camera::{Sensor, TsaiParams};
use freespace_luts::Encoded;
use std::path::Path;

/// One benchmark configuration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Config {
    /// Short name, `a` to `d`, or `noise`.
    pub name: &'static str,
    /// What it stands for.
    pub title: &'static str,
    /// Cameras.
    pub cameras: usize,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Map columns.
    pub cols: u32,
    /// Map rows.
    pub rows: u32,
    /// Live frames drawn from a pool larger than the last-level cache, replaced every map.
    pub pool: bool,
    /// Live frames are uniform noise instead of rendered scenes.
    pub noise: bool,
}

/// The benchmark's configurations: the paper's, a small node, a large site, the paper's with
/// a frame pool beyond the caches, and the paper's with noise frames.
pub fn configs() -> Vec<Config> {
    let c = |name, title, cameras, width, height, cols, rows, pool, noise| Config {
        name,
        title,
        cameras,
        width,
        height,
        cols,
        rows,
        pool,
        noise,
    };
    vec![
        c(
            "a",
            "4 cameras 640x480 -> 640x480 map (the paper's)",
            4,
            640,
            480,
            640,
            480,
            false,
            false,
        ),
        c(
            "b",
            "4 cameras 320x240 -> 160x120 map (small node)",
            4,
            320,
            240,
            160,
            120,
            false,
            false,
        ),
        c(
            "c",
            "8 cameras 1920x1080 -> 1000x640 map (large site)",
            8,
            1920,
            1080,
            1000,
            640,
            false,
            false,
        ),
        c(
            "d",
            "(a) with live frames from a pool larger than the LLC",
            4,
            640,
            480,
            640,
            480,
            true,
            false,
        ),
        c(
            "noise",
            "(a) with uniform noise frames",
            4,
            640,
            480,
            640,
            480,
            false,
            true,
        ),
    ]
}

/// Camera poses of a configuration: the demo's four corners, plus four mid-wall cameras for
/// eight, in a room of the map's aspect.
fn poses(cfg: &Config) -> (Room, Vec<DemoCamera>) {
    let corners = scene::DEMO_CAMERAS;
    if cfg.cameras <= 4 {
        let room = Scene::demo().room;
        return (room, corners[..cfg.cameras].to_vec());
    }
    // A 12.5 x 8 m room: corners scaled from the demo, mid-wall cameras looking across.
    let (w, h) = (12500.0, 8000.0);
    let sx = w / 8000.0;
    let sy = h / 6000.0;
    let mut cams: Vec<DemoCamera> = corners
        .iter()
        .map(|c| DemoCamera {
            eye: [c.eye[0] * sx, c.eye[1] * sy, 3000.0],
            target: [c.target[0] * sx, c.target[1] * sy, 0.0],
            ..*c
        })
        .collect();
    let mid = [
        ("cam4", [w / 2.0, 250.0], [w / 2.0, h * 0.55]),
        ("cam5", [w - 250.0, h / 2.0], [w * 0.45, h / 2.0]),
        ("cam6", [w / 2.0, h - 250.0], [w / 2.0, h * 0.45]),
        ("cam7", [250.0, h / 2.0], [w * 0.55, h / 2.0]),
    ];
    for (name, e, t) in mid {
        cams.push(DemoCamera {
            name,
            eye: [e[0], e[1], 3000.0],
            target: [t[0], t[1], 0.0],
            ..corners[0]
        });
    }
    cams.truncate(cfg.cameras);
    (
        Room {
            min: [0.0, 0.0],
            max: [w, h],
            wall_height: 2500.0,
        },
        cams,
    )
}

/// Writes the site of a configuration into `dir` (camera TOML files and `site.toml`) and loads
/// it: cameras keep the demo's field of view at any resolution.
pub fn make_site(cfg: &Config, dir: &Path) -> Result<(Site, Scene)> {
    let (room, cams) = poses(cfg);
    let pixel_mm = 0.0075 * 640.0 / cfg.width as f64;
    let mut site = format!(
        "name = \"bench-{}\"\n[grid]\norigin_x = {:.1}\norigin_y = {:.1}\ncell_size = {}\ncols = {}\nrows = {}\n",
        cfg.name,
        room.min[0],
        room.min[1],
        (room.max[0] - room.min[0]) / cfg.cols as f64,
        cfg.cols,
        cfg.rows
    );
    for c in &cams {
        let params = TsaiParams::look_at(
            Sensor::square(cfg.width as f64, pixel_mm),
            c.f,
            c.kappa1,
            (cfg.width as f64 - 1.0) / 2.0,
            (cfg.height as f64 - 1.0) / 2.0,
            1.0,
            c.eye,
            c.target,
        );
        let file = dir.join(format!("{}.toml", c.name));
        std::fs::write(&file, toml::to_string(&params)?)
            .with_context(|| format!("{}: cannot write", file.display()))?;
        site += &format!(
            "[[camera]]\nname = \"{0}\"\ncalibration = \"{0}.toml\"\nwidth = {1}\nheight = {2}\n",
            c.name, cfg.width, cfg.height
        );
    }
    let path = dir.join("site.toml");
    std::fs::write(&path, site).with_context(|| format!("{}: cannot write", path.display()))?;
    let mut scene = Scene::demo();
    scene.room = room;
    Ok((Site::load(&path)?, scene))
}

/// The LUT of a configuration's site.
///
/// The one place the benchmark calls LUT generation, so that its progress argument is set in
/// one place; the benchmark does not show LUT generation's progress.
pub(super) fn generate_lut(site: &Site) -> Result<(Encoded, LutReport)> {
    Ok(lutgen::generate(site, None, <dyn crate::Progress>::none())?)
}
