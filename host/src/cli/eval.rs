//! `freespace eval`: the detection score and the safety figure on an annotated data set.

use std::path::PathBuf;

use super::progress::bar;
use anyhow::{Context, Result};
use freespace_host::calibrate::orientation::WorldAxes;
use freespace_host::eval::annotations::PositionGrid;
use freespace_host::eval::{self, EvalOptions};
use freespace_host::setup::{lutgen, site::Site};
use freespace_host::CheckFailed;

/// Arguments of `freespace eval`.
#[derive(clap::Args)]
pub struct Args {
    /// The site file (TOML).
    site: PathBuf,
    /// Folder of the frames: `<camera>_<number>.<ext>` or `<camera>/<number>.<ext>`, any image
    /// type (JPEG, PNG, PGM, ...), colour or grey.
    #[arg(long)]
    frames: PathBuf,
    /// Folder of the annotation files (`NNNNN.json`: people with positionID, MultiviewX and
    /// Wildtrack layout).
    #[arg(long)]
    annotations: PathBuf,
    /// A LUT stack from `freespace lutgen --planes` [default: generated from the site with
    /// the planes of --planes].
    #[arg(long)]
    lut: Option<PathBuf>,
    /// Plane heights above the floor for the obstacle map, mm, when the LUT is generated.
    #[arg(long, value_delimiter = ',', default_value = "500,1000")]
    planes: Vec<i32>,
    /// Frame n pairs with annotation file n + OFFSET.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    annotation_offset: i64,
    /// Columns of the annotations' ground grid (positionID = row * COLS + col).
    #[arg(long, default_value_t = 1000)]
    position_cols: u32,
    /// Cell of the annotations' ground grid, mm.
    #[arg(long, default_value_t = 25.0)]
    position_cell_mm: f64,
    /// Origin of the annotations' ground grid in the data set's world, mm.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0,0",
        allow_negative_numbers = true
    )]
    position_origin_mm: Vec<f64>,
    /// The data set's world axes, as given to `freespace import-calib --world-axes`.
    #[arg(long, default_value = "x,y,z", value_name = "AXES")]
    world_axes: WorldAxes,
    /// Use `<camera>_background.<ext>` from the frames folder instead of the median of the
    /// evaluated frames.
    #[arg(long)]
    background_files: bool,
    /// Dilate each camera's changed pixels by this many pixels before mapping (0: the paper's
    /// per-pixel test alone).
    #[arg(long, default_value_t = 3)]
    fill_px: u32,
    /// Obstacle cells need every plane seen by at least this many cameras there.
    #[arg(long, default_value_t = eval::MIN_CAMERAS)]
    min_cameras: u8,
    /// A plane counts as occupied at a cell when it is occupied this close, mm.
    #[arg(long, default_value_t = eval::PLANE_RADIUS_MM)]
    plane_radius_mm: f64,
    /// Obstacle cells this close are one obstacle, mm.
    #[arg(long, default_value_t = eval::MERGE_MM)]
    merge_mm: f64,
    /// Smallest obstacle, m² (of the cells that met the rule, before joining).
    #[arg(long, default_value_t = 0.01)]
    min_area_m2: f64,
    /// The floor must be occupied this close to an obstacle cell, mm.
    #[arg(long, default_value_t = eval::FLOOR_RADIUS_MM)]
    floor_radius_mm: f64,
    /// The change test: the paper's luminance test, or luma or colour
    /// (`|U_I - U_B| + |V_I - V_B|` weighted by --chroma-weight) with the same threshold.
    #[arg(long, value_enum, default_value_t = Change::Luminance)]
    change: Change,
    /// The colour test's weight of the chroma difference against the luma difference.
    #[arg(long, default_value_t = 1.0)]
    chroma_weight: f64,
    /// A candidate person is kept while their silhouettes cover at least this share of the
    /// changed pixels that the people kept before do not (mean over the cameras that see them
    /// whole); 0 keeps every candidate of the obstacle map.
    #[arg(long, default_value_t = 0.10)]
    min_explained: f64,
    /// Map the obstacle rule's floor and planes with the change-driven kernel instead of the
    /// fast one: the same maps (the scores do not change), in another time per stage.
    #[arg(long)]
    change_driven: bool,
    /// Output folder for detections.jsonl and one picture per frame [default: eval, inside
    /// the frames folder's parent].
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Also write each camera's changed pixels per frame (`change_NNNN_<camera>.png`).
    #[arg(long)]
    change_pictures: bool,
    /// Fail (exit 1) when MODA is below this, %.
    #[arg(long)]
    min_moda: Option<f64>,
    /// Print the figures as one JSON document on stdout (the text goes to stderr).
    #[arg(long)]
    json: bool,
}

/// Which change test `eval` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Change {
    /// `|Y_I - Y_B| > tau` (the paper's).
    Luminance,
    /// Luma or chroma differs by more than tau.
    Colour,
}

/// `--chroma-weight` in 16ths, or why it is out of range.
fn chroma_weight_16ths(w: f64) -> Result<u8> {
    if !(0.0..=15.0).contains(&w) {
        anyhow::bail!("--chroma-weight {w}: expected 0 to 15");
    }
    Ok((w * 16.0).round() as u8)
}

/// Runs the evaluation, writes detections and pictures, prints the figures.
pub fn run(a: Args) -> Result<()> {
    let site = Site::load(&a.site)?;
    let origin = match a.position_origin_mm.as_slice() {
        [x, y] => [*x, *y],
        _ => anyhow::bail!("--position-origin-mm: expected X,Y"),
    };
    let opts = EvalOptions {
        frames: a.frames.clone(),
        annotations: a.annotations.clone(),
        positions: PositionGrid {
            cols: a.position_cols,
            cell_mm: a.position_cell_mm,
            origin_mm: origin,
            axes: a.world_axes,
        },
        annotation_offset: a.annotation_offset,
        background_files: a.background_files,
        min_area_m2: a.min_area_m2,
        floor_radius_mm: a.floor_radius_mm,
        match_radius_mm: 500.0,
        safety_radius_mm: 300.0,
        safety_min_views: 2,
        fill_px: a.fill_px,
        min_cameras: a.min_cameras,
        merge_mm: a.merge_mm,
        plane_radius_mm: a.plane_radius_mm,
        chroma_weight: match a.change {
            Change::Luminance => None,
            Change::Colour => Some(chroma_weight_16ths(a.chroma_weight)?),
        },
        verify: eval::verify::Verify {
            min_share: a.min_explained,
            ..Default::default()
        },
        change_driven: a.change_driven,
    };
    let lut = match &a.lut {
        Some(p) => {
            lutgen::site_lut(&site, Some(p), <dyn freespace_host::Progress>::none())?;
            std::fs::read(p).with_context(|| format!("{}: cannot read", p.display()))?
        }
        None => {
            let pb = bar(0, "LUTs");
            let (bytes, report) = lutgen::generate_stack(&site, None, &a.planes, &pb)
                .with_context(|| format!("{}: cannot generate the LUT", a.site.display()))?;
            pb.finish_and_clear();
            for w in &report.warnings {
                eprintln!("warning: {w}");
            }
            bytes
        }
    };
    let out = a.out.clone().unwrap_or_else(|| {
        a.frames
            .parent()
            .map_or_else(|| PathBuf::from("eval"), |p| p.join("eval"))
    });
    std::fs::create_dir_all(&out)
        .with_context(|| format!("{}: cannot create the folder", out.display()))?;
    let pb = bar(0, "frames");
    let grid = site.grid;
    let mut write_picture = |v: &eval::InstantView<'_>| -> Result<()> {
        let p = out.join(format!("eval_{:04}.png", v.frame));
        eval::instant_picture(v, &grid, opts.match_radius_mm)
            .save(&p)
            .with_context(|| format!("{}: cannot write", p.display()))?;
        if a.change_pictures {
            for (c, cam) in site.cameras.iter().enumerate() {
                let Some(img) = eval::change_picture(v, &site, c) else {
                    continue;
                };
                let p = out.join(format!("change_{:04}_{}.png", v.frame, cam.name));
                img.save(&p)
                    .with_context(|| format!("{}: cannot write", p.display()))?;
            }
        }
        Ok(())
    };
    let report = eval::run(&site, &lut, &opts, &pb, &mut write_picture)?;
    pb.finish_and_clear();
    let jsonl = out.join("detections.jsonl");
    eval::write_detections(&jsonl, &report.detections)?;
    let text = format!(
        "{}wrote {} and eval_NNNN.png (floor map, obstacles orange, people green, detections \
         red) in {}\n",
        report.to_text(),
        jsonl.display(),
        out.display()
    );
    if a.json {
        eprint!("{text}");
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{text}");
    }
    if let Some(min) = a.min_moda {
        if 100.0 * report.moda < min {
            return Err(CheckFailed(format!(
                "MODA {:.1}% is below the {min:.1}% asked",
                100.0 * report.moda
            ))
            .into());
        }
    }
    Ok(())
}
