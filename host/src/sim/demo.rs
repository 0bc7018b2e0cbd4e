//! The demo: the bundled 4-camera site, a rendered sequence of obstacles moving, a map per
//! frame, scored against ground truth, written as pictures.
//!
//! Prints nothing: progress goes to a [`Progress`], each frame's score to a callback, and the
//! figures come back as a [`DemoSummary`]. May use the rest of [`crate::sim`], [`crate::io`],
//! [`crate::setup`] and [`crate::longterm`].

use crate::io::picture;
use crate::progress::Progress;
use crate::setup::lutgen::{self, LutReport};
use crate::setup::site::Site;
use crate::sim::render::{CameraView, Rendered};
use crate::sim::scene::Scene;
use crate::sim::score::{self, FrameScore, Truth};
use crate::sim::truth::{ground_truth, Coverage};
use anyhow::{Context, Result};
use freespace_core::kernel::{compute, FrameSet, Tally, Variant};
use freespace_core::map::OccupancyMap;
use freespace_luts::{Encoded, Lut};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The bundled demo site file, as a path inside the source tree.
pub fn default_site() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../luts/demo/site.toml")
}

/// What the demo is asked to do.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Site file (default: [`default_site`]).
    pub site: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// Number of frames to render and map.
    pub frames: u32,
    /// Seed of the scene's noise.
    pub seed: u64,
    /// Write pictures (per-frame PNGs, montage, GIF), the summary files and the long-term
    /// outputs; tests switch this off.
    pub pictures: bool,
}

/// Speed of one kernel variant over the demo frames.
#[derive(Debug, Clone, serde::Serialize)]
pub struct VariantSpeed {
    /// Variant name.
    pub variant: &'static str,
    /// Maps per second on one core (kernel only, frames already in memory).
    pub maps_per_second: f64,
}

/// Results of a demo run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DemoSummary {
    /// Site name.
    pub site: String,
    /// Per-frame scores.
    pub frames: Vec<FrameScore>,
    /// Lowest recall over the frames.
    pub min_recall: f64,
    /// Mean recall.
    pub mean_recall: f64,
    /// Mean precision (obstacle, touched or occluded).
    pub mean_precision: f64,
    /// Mean plain precision (obstacle or touched).
    pub mean_precision_plain: f64,
    /// Whether every variant, and the change-driven kernel, gave the same map on every frame.
    pub variants_agree: bool,
    /// Kernel speed per variant.
    pub speed: Vec<VariantSpeed>,
    /// Figures of the LUT.
    pub lut: LutReport,
}

impl DemoSummary {
    /// A human-readable summary.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "site {}: {} frames\nrecall: min {:.4}, mean {:.4} (share of obstacle cells marked occupied)\n\
             precision: mean {:.4} (occupied cells that are obstacle, touched or occluded from all cameras)\n\
             plain precision: mean {:.4} (occupied cells that are obstacle or touched)\n\
             variants agree on every frame: {}\n",
            self.site,
            self.frames.len(),
            self.min_recall,
            self.mean_recall,
            self.mean_precision,
            self.mean_precision_plain,
            self.variants_agree
        );
        for v in &self.speed {
            s += &format!(
                "kernel {}: {:.0} maps/s (one core)\n",
                v.variant, v.maps_per_second
            );
        }
        s += &self.lut.to_text();
        s
    }
}

/// Converts the renderer's coverage to the scoring's truth.
pub fn truth_of(coverage: &[Coverage]) -> Vec<Truth> {
    coverage
        .iter()
        .map(|c| match c {
            Coverage::Empty => Truth::Empty,
            Coverage::Partial => Truth::Partial,
            Coverage::Full => Truth::Full,
        })
        .collect()
}

/// The LUT of the demo site.
///
/// LUT generation for the demo's site, reporting the pixels traced to `progress`.
fn generate_lut(site: &Site, progress: &dyn Progress) -> Result<(Encoded, LutReport)> {
    Ok(lutgen::generate(site, None, progress)?)
}

/// Runs the demo: LUTs for the site, the demo scene rendered for every camera, a map per
/// frame with every variant (checked equal), scores, and (if asked) pictures in `out`.
///
/// `progress` sees the stages by name (`LUTs`, `frames`, `GIF`, `long-term`), the frames one
/// step each; `on_frame` receives every frame's score as soon as it is known.
pub fn run(
    opts: &DemoOptions,
    progress: &dyn Progress,
    on_frame: &mut dyn FnMut(u32, &FrameScore),
) -> Result<DemoSummary> {
    let site = Site::load(&opts.site)?;
    progress.set_message("LUTs");
    let (encoded, report) = generate_lut(&site, progress)
        .with_context(|| format!("{}: generating LUTs", opts.site.display()))?;
    let lut = Lut::parse(&encoded.bytes).context("generated LUT does not parse")?;

    let mut scene = Scene::demo();
    scene.seed = opts.seed;
    if opts.pictures {
        std::fs::create_dir_all(opts.out.join("maps"))
            .with_context(|| format!("{}: cannot create output folder", opts.out.display()))?;
    }
    progress.set_message("frames");
    progress.set_length(opts.frames as u64);
    let mapped = map_frames(opts, &site, &lut, &scene, progress, on_frame)?;

    let scores = mapped.scores;
    let n = scores.len().max(1) as f64;
    let summary = DemoSummary {
        site: site.name.clone(),
        min_recall: scores.iter().map(|s| s.recall()).fold(1.0, f64::min),
        mean_recall: scores.iter().map(|s| s.recall()).sum::<f64>() / n,
        mean_precision: scores.iter().map(|s| s.precision()).sum::<f64>() / n,
        mean_precision_plain: scores.iter().map(|s| s.precision_plain()).sum::<f64>() / n,
        variants_agree: mapped.agree,
        speed: Variant::ALL
            .iter()
            .map(|v| v.name())
            .chain([CHANGE_DRIVEN])
            .zip(mapped.kernel_time)
            .map(|(variant, t)| VariantSpeed {
                variant,
                maps_per_second: if t > 0.0 { opts.frames as f64 / t } else { 0.0 },
            })
            .collect(),
        frames: scores,
        lut: report,
    };
    if opts.pictures {
        write_pictures(opts, &mapped.montages, &summary, progress)?;
        write_longterm(opts, &site, progress)?;
    }
    Ok(summary)
}

/// What mapping the demo frames gave.
struct Mapped {
    /// Per frame, the score of the first variant's map.
    scores: Vec<FrameScore>,
    /// Per frame, the camera views beside the map with the truth (empty without pictures).
    montages: Vec<image::RgbImage>,
    /// Every variant, and the change-driven kernel, gave the same map on every frame.
    agree: bool,
    /// Seconds in the kernel, per variant of [`Variant::ALL`], then the change-driven kernel's.
    kernel_time: [f64; Variant::ALL.len() + 1],
}

/// The change-driven kernel ([`Tally`]) as the demo's speed table names it.
const CHANGE_DRIVEN: &str = "change-driven";

/// Renders every frame for every camera, maps it with every variant, scores it and (if asked)
/// writes its map picture.
fn map_frames(
    opts: &DemoOptions,
    site: &Site,
    lut: &Lut<'_>,
    scene: &Scene,
    progress: &dyn Progress,
    on_frame: &mut dyn FnMut(u32, &FrameScore),
) -> Result<Mapped> {
    let views = CameraView::for_site(site, scene);
    let backgrounds: Vec<Vec<u8>> = views.iter().map(|v| v.background()).collect();
    let bg_refs: Vec<&[u8]> = backgrounds.iter().map(|b| b.as_slice()).collect();
    let mut out = Mapped {
        scores: Vec::new(),
        montages: Vec::new(),
        agree: true,
        kernel_time: [0f64; Variant::ALL.len() + 1],
    };
    let cells = lut.cell_count();
    let mut maps: Vec<OccupancyMap<Vec<u8>>> = (0..=Variant::ALL.len())
        .map(|_| OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; cells + 1]))
        .collect::<Result<_, _>>()?;
    let mut tally = Tally::new(lut, vec![0u8; Tally::<Vec<u8>>::storage_len(lut)])?;
    for frame in 0..opts.frames {
        let rendered: Vec<Rendered> = views.par_iter().map(|v| v.render(scene, frame)).collect();
        let live: Vec<&[u8]> = rendered.iter().map(|r| r.pixels.as_slice()).collect();
        let frames = FrameSet::new(lut, &live, &bg_refs)?;
        for (i, v) in Variant::ALL.into_iter().enumerate() {
            let t = Instant::now();
            compute(&frames, v, &mut maps[i])?;
            out.kernel_time[i] += t.elapsed().as_secs_f64();
        }
        let t = Instant::now();
        tally.compute(&frames, &mut maps[Variant::ALL.len()])?;
        out.kernel_time[Variant::ALL.len()] += t.elapsed().as_secs_f64();
        out.agree &= maps.iter().all(|m| *m == maps[0]);
        let truth = truth_of(&ground_truth(&site.grid, scene, frame).coverage);
        let floor: Vec<&[bool]> = rendered.iter().map(|r| r.sees_floor.as_slice()).collect();
        let seen = score::floor_seen(lut, &floor);
        let s = score::score(&maps[0], &truth, &seen);
        on_frame(frame, &s);
        out.scores.push(s);
        if opts.pictures {
            let map_img = picture::map_image(&maps[0], 4);
            let p = opts.out.join("maps").join(format!("map_{frame:04}.png"));
            map_img
                .save(&p)
                .with_context(|| format!("{}: cannot write", p.display()))?;
            let truth_img = picture::map_truth_image(&maps[0], &truth, 4);
            let cams: Vec<image::GrayImage> = rendered
                .iter()
                .zip(&site.cameras)
                .filter_map(|(r, c)| picture::gray_image(&r.pixels, c.width, c.height))
                .collect();
            out.montages.push(picture::montage(&cams, &truth_img, 320));
        }
        progress.advance(1);
    }
    Ok(out)
}

/// The long-term map of the same sequence, with an object placed and left on the floor:
/// `longterm/layers.gif`, `layers.png`, `tracks.jsonl` and the static layer as a ROS map.
fn write_longterm(opts: &DemoOptions, site: &Site, progress: &dyn Progress) -> Result<()> {
    progress.set_message("long-term");
    progress.set_length(1);
    crate::longterm::demo_outputs(site, opts.seed, opts.frames, &opts.out)?;
    progress.advance(1);
    Ok(())
}

/// The middle frame's montage, the montage of every frame as a GIF, and the summary as JSON
/// and text.
fn write_pictures(
    opts: &DemoOptions,
    montages: &[image::RgbImage],
    summary: &DemoSummary,
    progress: &dyn Progress,
) -> Result<()> {
    let out = &opts.out;
    if let Some(m) = montages.get(montages.len() / 2) {
        let p = out.join("montage.png");
        m.save(&p)
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    progress.set_message("GIF");
    progress.set_length(1);
    let small: Vec<image::RgbImage> = montages
        .iter()
        .map(|m| {
            image::imageops::resize(
                m,
                m.width() / 2,
                m.height() / 2,
                image::imageops::FilterType::Triangle,
            )
        })
        .collect();
    let p = out.join("montage.gif");
    picture::write_gif(&p, &small, 100)
        .with_context(|| format!("{}: cannot write", p.display()))?;
    progress.advance(1);
    let p = out.join("summary.json");
    std::fs::write(&p, serde_json::to_string_pretty(summary)?)
        .with_context(|| format!("{}: cannot write", p.display()))?;
    let p = out.join("summary.txt");
    std::fs::write(&p, summary.to_text())
        .with_context(|| format!("{}: cannot write", p.display()))?;
    Ok(())
}
