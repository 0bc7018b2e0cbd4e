//! The demo: the bundled 4-camera site, a rendered sequence of obstacles moving, a map per
//! frame, scored against ground truth, written as pictures.

use crate::io::picture;
use crate::setup::lutgen::{self, LutReport};
use crate::setup::site::Site;
use crate::sim::scene::{self, CameraView, Coverage, Scene};
use crate::sim::score::{self, FrameScore, Truth};
use anyhow::{Context, Result};
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::OccupancyMap;
use freespace_luts::Lut;
use indicatif::{ProgressBar, ProgressStyle};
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
    /// Write pictures (per-frame PNGs, montage, GIF); tests switch this off.
    pub pictures: bool,
    /// Show progress bars.
    pub progress: bool,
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
    /// Whether every variant gave the same map on every frame.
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

fn bar(len: u64, msg: &str, show: bool) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(msg.to_string());
    pb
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

/// Runs the demo: LUTs for the site, the demo scene rendered for every camera, a map per
/// frame with every variant (checked equal), scores, and (if asked) pictures in `out`.
pub fn run(opts: &DemoOptions) -> Result<DemoSummary> {
    let site = Site::load(&opts.site)?;
    let pb = bar(0, "LUTs", opts.progress);
    let (encoded, report) = lutgen::generate(&site, None, <dyn crate::Progress>::none())
        .with_context(|| format!("{}: generating LUTs", opts.site.display()))?;
    pb.finish_and_clear();
    let lut = Lut::parse(&encoded.bytes).context("generated LUT does not parse")?;

    let mut scene = Scene::demo();
    scene.seed = opts.seed;
    let views = CameraView::for_site(&site, &scene);
    let backgrounds: Vec<Vec<u8>> = views.iter().map(|v| v.background()).collect();
    let bg_refs: Vec<&[u8]> = backgrounds.iter().map(|b| b.as_slice()).collect();

    if opts.pictures {
        std::fs::create_dir_all(opts.out.join("maps"))
            .with_context(|| format!("{}: cannot create output folder", opts.out.display()))?;
    }
    let pb = bar(opts.frames as u64, "frames", opts.progress);
    let mut scores = Vec::new();
    let mut montages = Vec::new();
    let mut agree = true;
    let mut kernel_time = [0f64; Variant::ALL.len()];
    let cells = lut.cell_count();
    let mut maps: Vec<OccupancyMap<Vec<u8>>> = Variant::ALL
        .iter()
        .map(|_| OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; cells + 1]))
        .collect::<Result<_, _>>()?;
    for frame in 0..opts.frames {
        let rendered: Vec<scene::Rendered> =
            views.par_iter().map(|v| v.render(&scene, frame)).collect();
        let live: Vec<&[u8]> = rendered.iter().map(|r| r.pixels.as_slice()).collect();
        let frames = FrameSet::new(&lut, &live, &bg_refs)?;
        for (i, v) in Variant::ALL.into_iter().enumerate() {
            let t = Instant::now();
            compute(&frames, v, &mut maps[i])?;
            kernel_time[i] += t.elapsed().as_secs_f64();
        }
        agree &= maps.iter().all(|m| *m == maps[0]);
        let truth = truth_of(&scene::ground_truth(&site.grid, &scene, frame).coverage);
        let floor: Vec<&[bool]> = rendered.iter().map(|r| r.sees_floor.as_slice()).collect();
        let seen = score::floor_seen(&lut, &floor);
        let s = score::score(&maps[0], &truth, &seen);
        if opts.progress {
            // Printed above the bar, and also when output is not a terminal (no bar then).
            pb.suspend(|| {
                println!(
                    "frame {frame:3}: recall {:.4}  precision {:.4}  plain precision {:.4}  ({} obstacle cells, {} occupied)",
                    s.recall(),
                    s.precision(),
                    s.precision_plain(),
                    s.obstacle_cells,
                    s.occupied
                )
            });
        }
        scores.push(s);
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
            montages.push(picture::montage(&cams, &truth_img, 320));
        }
        pb.inc(1);
    }
    pb.finish_and_clear();

    let n = scores.len().max(1) as f64;
    let summary = DemoSummary {
        site: site.name.clone(),
        min_recall: scores.iter().map(|s| s.recall()).fold(1.0, f64::min),
        mean_recall: scores.iter().map(|s| s.recall()).sum::<f64>() / n,
        mean_precision: scores.iter().map(|s| s.precision()).sum::<f64>() / n,
        mean_precision_plain: scores.iter().map(|s| s.precision_plain()).sum::<f64>() / n,
        variants_agree: agree,
        speed: Variant::ALL
            .iter()
            .zip(kernel_time)
            .map(|(v, t)| VariantSpeed {
                variant: v.name(),
                maps_per_second: if t > 0.0 { opts.frames as f64 / t } else { 0.0 },
            })
            .collect(),
        frames: scores,
        lut: report,
    };
    if opts.pictures {
        write_pictures(opts, &montages, &summary)?;
        write_longterm(opts, &site)?;
    }
    Ok(summary)
}

/// The long-term map of the same sequence, with an object placed and left (issue 7):
/// `longterm/layers.gif`, `layers.png`, `tracks.jsonl` and the static layer as a ROS map.
fn write_longterm(opts: &DemoOptions, site: &Site) -> Result<()> {
    let pb = bar(1, "long-term", opts.progress);
    crate::longterm::demo_outputs(site, opts.seed, opts.frames, &opts.out)?;
    pb.finish_and_clear();
    Ok(())
}

fn write_pictures(
    opts: &DemoOptions,
    montages: &[image::RgbImage],
    summary: &DemoSummary,
) -> Result<()> {
    let out = &opts.out;
    if let Some(m) = montages.get(montages.len() / 2) {
        let p = out.join("montage.png");
        m.save(&p)
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    let pb = bar(1, "GIF", opts.progress);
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
    pb.finish_and_clear();
    let p = out.join("summary.json");
    std::fs::write(&p, serde_json::to_string_pretty(summary)?)
        .with_context(|| format!("{}: cannot write", p.display()))?;
    let p = out.join("summary.txt");
    std::fs::write(&p, summary.to_text())
        .with_context(|| format!("{}: cannot write", p.display()))?;
    Ok(())
}
