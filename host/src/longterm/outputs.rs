//! What the long-term map gives people: obstacles and tracks per frame as JSON lines
//! ([`frame_json`]), pictures of the layers with track ids and heights ([`layers_image`]), the
//! static layer as a ROS `map_server` map ([`write_static_map`]), and the folder of outputs of
//! a sequence (`tracks.jsonl`, `layers.png`, `layers.gif`, `static_map.pgm` + `.yaml`).
//!
//! Uses [`super::pipeline`], `font`, [`crate::io::picture`] and [`crate::io::ros`].

use super::font::draw_text;
use super::pipeline::{plane_luts, Pipeline, PipelineOptions};
use super::scenario::{refs, scene_at};
use super::FPS;
use crate::io::{picture, ros};
use crate::setup::site::Site;
use crate::sim::scene::{CameraView, Scene};
use anyhow::{Context, Result};
use freespace_core::layers::statics::StaticLayer;
use freespace_core::layers::tracking::TrackState;
use freespace_core::map::{Cell, Grid, OccupancyMap};
use image::{Rgb, RgbImage};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn state_name(s: TrackState) -> &'static str {
    match s {
        TrackState::Tentative => "tentative",
        TrackState::Confirmed => "confirmed",
        TrackState::Merged => "merged",
    }
}

/// One JSON line of a frame: what did not fit the obstacle capacities (`dropped`: runs and
/// obstacles), its obstacles (centroid, boxes, area, cells, height, mm) and confirmed tracks
/// (id, state, position mm, velocity mm/s, age and last seen in frames, height mm). The line
/// is [`frame_value`] as text.
pub fn frame_json(p: &Pipeline<'_>) -> String {
    frame_value(p).to_string()
}

/// The record of a frame as [`frame_json`] writes it, as a JSON object (for callers that add
/// fields of their own, such as the fuser's group).
pub fn frame_value(p: &Pipeline<'_>) -> serde_json::Value {
    let obstacles: Vec<serde_json::Value> = p
        .obstacles()
        .iter()
        .map(|o| {
            serde_json::json!({
                "centroid": o.centroid,
                "aabb": o.aabb,
                "obb": {"centre": o.obb.centre, "half": o.obb.half, "angle": o.obb.angle},
                "area_mm2": o.area,
                "cells": o.cells,
                "height_mm": o.height,
            })
        })
        .collect();
    let tracks: Vec<serde_json::Value> = p
        .confirmed()
        .map(|t| {
            serde_json::json!({
                "id": t.id,
                "state": state_name(t.state),
                "position": t.position,
                "velocity_mm_s": [t.velocity[0] as f64 * FPS, t.velocity[1] as f64 * FPS],
                "age": t.age,
                "last_seen": t.last_seen,
                "half": t.half,
                "height_mm": t.height,
            })
        })
        .collect();
    serde_json::json!({
        "frame": p.frame.saturating_sub(1),
        "time_s": p.frame.saturating_sub(1) as f64 / FPS,
        "trusted": p.trusted,
        "static_cells": p.statics.static_count(),
        "dropped": {
            "runs": p.extract.runs_dropped,
            "obstacles": p.extract.obstacles_dropped,
        },
        "obstacles": obstacles,
        "tracks": tracks,
    })
}

/// Colour of track `id` (a fixed palette).
pub fn track_colour(id: u32) -> Rgb<u8> {
    const P: [[u8; 3]; 6] = [
        [220, 50, 47],
        [38, 139, 210],
        [133, 153, 0],
        [211, 54, 130],
        [203, 75, 22],
        [42, 161, 152],
    ];
    Rgb(P[id as usize % P.len()])
}

/// The layers as a picture, `scale` pixels per cell, world y up: free white, unknown
/// blue-grey, active occupied light grey, static dark blue, obstacle cells in their track's
/// colour; each confirmed track's id and height (metres) written beside it.
pub fn layers_image(p: &Pipeline<'_>, scale: u32) -> RgbImage {
    let mut img = picture::map_image(&p.active, scale);
    let (cols, rows) = (p.grid.cols, p.grid.rows);
    let put_cell = |img: &mut RgbImage, i: usize, colour: Rgb<u8>| {
        let (c, r) = ((i % cols as usize) as u32, (i / cols as usize) as u32);
        for dy in 0..scale {
            for dx in 0..scale {
                img.put_pixel(c * scale + dx, (rows - 1 - r) * scale + dy, colour);
            }
        }
    };
    for i in 0..p.grid.cell_count() {
        if p.active.cell(i) == Some(Cell::Occupied) {
            put_cell(&mut img, i, Rgb([170, 170, 170]));
        }
        if p.statics.is_static(i) {
            put_cell(&mut img, i, Rgb([20, 40, 120]));
        }
    }
    for t in p.confirmed() {
        let Some(k) = t.obstacle else { continue };
        for i in p.obstacle_cells(k as usize) {
            put_cell(&mut img, i, track_colour(t.id));
        }
    }
    for t in p.confirmed() {
        let cs = p.grid.cell_size as f32;
        let x =
            ((t.position[0] - p.grid.origin_x as f32) / cs + t.half[0] / cs) * scale as f32 + 2.0;
        let y = (rows as f32 - (t.position[1] - p.grid.origin_y as f32) / cs) * scale as f32 - 6.0;
        let mut label = format!("#{}", t.id);
        if let Some(h) = t.height {
            let _ = write!(label, " {:.1}m", h / 1000.0);
        }
        draw_text(&mut img, x as i64, y as i64, &label, 2, track_colour(t.id));
    }
    img
}

/// The static layer as ROS grey values on `grid` (the layers' grid), row 0 first: static
/// cells [`ros::OCCUPIED`], cells the active layer has never seen [`ros::UNKNOWN`], the rest
/// [`ros::FREE`].
pub fn static_map_cells<S, A>(
    grid: &Grid,
    statics: &StaticLayer<S>,
    active: &OccupancyMap<A>,
) -> Vec<u8>
where
    S: AsRef<[u16]> + AsMut<[u16]>,
    A: AsRef<[u8]> + AsMut<[u8]>,
{
    (0..grid.cell_count())
        .map(|i| {
            if statics.is_static(i) {
                ros::OCCUPIED
            } else if active.cell(i) == Some(Cell::Unknown) {
                ros::UNKNOWN
            } else {
                ros::FREE
            }
        })
        .collect()
}

/// Writes the static layer as `<path_stem>.pgm` and `<path_stem>.yaml` (the format of ROS's
/// and nav2's `map_server`, [`crate::io::ros::write_map`]): the cells of
/// [`static_map_cells`], at the resolution and origin of `grid` (world millimetres) in metres.
/// Returns the paths (PGM, YAML).
pub fn write_static_map<S, A>(
    path_stem: &Path,
    grid: &Grid,
    statics: &StaticLayer<S>,
    active: &OccupancyMap<A>,
) -> Result<(PathBuf, PathBuf), ros::RosError>
where
    S: AsRef<[u16]> + AsMut<[u16]>,
    A: AsRef<[u8]> + AsMut<[u8]>,
{
    ros::write_map(
        path_stem,
        grid.cols,
        grid.rows,
        &static_map_cells(grid, statics, active),
        grid.cell_size / 1000.0,
        (grid.origin_x / 1000.0, grid.origin_y / 1000.0),
    )
}

/// The per-frame outputs of a sequence, gathered as it runs: one JSON line per frame and a
/// picture of the layers every `every` frames.
pub(crate) struct Sequence {
    jsonl: String,
    pictures: Vec<RgbImage>,
    every: u32,
    scale: u32,
}

impl Sequence {
    /// A picture every `every` frames, `scale` pixels per cell.
    pub(crate) fn new(every: u32, scale: u32) -> Sequence {
        Sequence {
            jsonl: String::new(),
            pictures: Vec::new(),
            every: every.max(1),
            scale,
        }
    }

    /// Adds the frame `p` has just run, number `frame`.
    pub(crate) fn push(&mut self, p: &Pipeline<'_>, frame: u32) {
        self.jsonl += &frame_json(p);
        self.jsonl.push('\n');
        if frame.is_multiple_of(self.every) {
            self.pictures.push(layers_image(p, self.scale));
        }
    }

    /// Writes into `dir` (which exists) `tracks.jsonl`, `layers.gif` (`delay_ms` per picture),
    /// `layers.png` (picture number `still`, when there is one) and the static layer of `p`
    /// as `static_map.pgm` + `static_map.yaml`.
    pub(crate) fn write(
        &self,
        dir: &Path,
        p: &Pipeline<'_>,
        still: usize,
        delay_ms: u32,
    ) -> Result<()> {
        let tracks = dir.join("tracks.jsonl");
        std::fs::write(&tracks, &self.jsonl)
            .with_context(|| format!("{}: cannot write", tracks.display()))?;
        if let Some(m) = self.pictures.get(still) {
            m.save(dir.join("layers.png"))?;
        }
        picture::write_gif(&dir.join("layers.gif"), &self.pictures, delay_ms)?;
        write_static_map(&dir.join("static_map"), &p.grid, &p.statics, &p.active)?;
        Ok(())
    }

    /// Pictures so far.
    pub(crate) fn pictures(&self) -> usize {
        self.pictures.len()
    }
}

/// The demo's long-term outputs (layers GIF and PNG, JSON lines, ROS map) for `frames` frames
/// of the demo scene with the placed object, on `site`, into `out/longterm`.
pub fn demo_outputs(site: &Site, seed: u64, frames: u32, out: &Path) -> Result<()> {
    let luts = plane_luts(site, true)?;
    let mut scene = Scene::demo();
    scene.seed = seed;
    let views = CameraView::for_site(site, &scene);
    let backgrounds: Vec<Vec<u8>> = views.iter().map(|v| v.background()).collect();
    let opts = PipelineOptions {
        static_frames: (5.0 * FPS) as u16,
        ..PipelineOptions::default()
    };
    let mut p = Pipeline::new(site, &luts, &backgrounds, opts)?;
    let dir = out.join("longterm");
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let mut sequence = Sequence::new(1, (640 / site.grid.cols).max(2));
    for f in 0..frames {
        let s = scene_at(&scene, f, true);
        let live: Vec<Vec<u8>> = views.par_iter().map(|v| v.render(&s, f).pixels).collect();
        p.step(&refs(&live))?;
        sequence.push(&p, f);
    }
    sequence.write(&dir, &p, sequence.pictures() / 2, 100)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::pgm;
    use crate::longterm::scenario::Rig;

    #[test]
    fn static_map_parses_back() {
        let dir = tempfile::tempdir().unwrap();
        let grid = Grid {
            origin_x: -1500.0,
            origin_y: 250.0,
            cell_size: 50.0,
            cols: 7,
            rows: 4,
        };
        let n = grid.cell_count();
        let mut statics = StaticLayer::new(7, 4, 1, 1, vec![0u16; n]).unwrap();
        let mut cells = vec![0u8; n + 1];
        cells[n] = 2;
        cells[3] = 1; // row 0, col 3: static
        cells[7 * 3 + 6] = 1; // row 3, col 6: static
        cells[7 + 1] = 2; // row 1, col 1: unknown
        let active = OccupancyMap::from_storage(7, 4, cells).unwrap();
        statics.update(&active).unwrap();
        let (pgm_path, yaml) =
            write_static_map(&dir.path().join("m"), &grid, &statics, &active).unwrap();
        let meta = ros::parse_yaml(&std::fs::read_to_string(&yaml).unwrap()).unwrap();
        assert_eq!(meta.image, "m.pgm");
        assert_eq!(pgm_path, dir.path().join("m.pgm"));
        assert_eq!(meta.resolution, 0.05);
        assert_eq!(meta.origin, [-1.5, 0.25, 0.0]);
        assert_eq!((meta.negate, meta.mode.as_str()), (0, "trinary"));
        assert_eq!((meta.occupied_thresh, meta.free_thresh), (0.65, 0.196));
        let img = pgm::read(&dir.path().join(&meta.image)).unwrap();
        assert_eq!((img.width, img.height), (7, 4));
        let px = img.pixels;
        // Image row 0 is map row 3.
        let at = |c: usize, r: usize| px[(3 - r) * 7 + c];
        assert_eq!(at(3, 0), ros::OCCUPIED);
        assert_eq!(at(6, 3), ros::OCCUPIED);
        assert_eq!(at(1, 1), ros::UNKNOWN);
        assert_eq!(at(0, 0), ros::FREE);
        assert_eq!(px.iter().filter(|&&v| v == ros::OCCUPIED).count(), 2);
        // map_server's trinary reading: p = (255 - v) / 255 against the thresholds.
        let class = |v: u8| {
            let p = (255.0 - v as f64) / 255.0;
            if p > meta.occupied_thresh {
                100
            } else if p < meta.free_thresh {
                0
            } else {
                -1
            }
        };
        assert_eq!(
            (class(ros::OCCUPIED), class(ros::FREE), class(ros::UNKNOWN)),
            (100, 0, -1)
        );
        // The image crate's own decoder agrees.
        let other = image::open(dir.path().join("m.pgm")).unwrap().to_luma8();
        assert_eq!(other.as_raw(), &px);
    }

    #[test]
    fn json_lines_and_pictures() {
        let dir = tempfile::tempdir().unwrap();
        let rig = Rig::new(160, 80, 1, dir.path()).unwrap();
        let luts = plane_luts(&rig.site, true).unwrap();
        let mut p = Pipeline::new(
            &rig.site,
            &luts,
            &rig.backgrounds,
            PipelineOptions::default(),
        )
        .unwrap();
        let mut line = String::new();
        for f in 0..8 {
            let live = rig.render(&rig.scene, f, 1.0);
            p.step(&refs(&live)).unwrap();
            line = frame_json(&p);
        }
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["frame"], 7);
        let tracks = v["tracks"].as_array().unwrap();
        assert!(tracks.len() >= 3, "{line}");
        assert!(tracks
            .iter()
            .all(|t| t["id"].as_u64().unwrap() >= 1 && t["height_mm"].is_number()));
        assert!(!v["obstacles"].as_array().unwrap().is_empty());
        // Nothing overflowed the obstacle capacities, and the line says so.
        assert_eq!(v["dropped"], serde_json::json!({"runs": 0, "obstacles": 0}));
        assert_eq!(p.slot_overflow, Default::default());
        let img = layers_image(&p, 4);
        assert_eq!((img.width(), img.height()), (320, 240));
        let id = tracks[0]["id"].as_u64().unwrap() as u32;
        assert!(img.pixels().any(|&px| px == track_colour(id)));
    }
}
