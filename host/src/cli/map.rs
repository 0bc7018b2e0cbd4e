//! `freespace map`: occupancy maps from image files.

use super::out::outln;
use super::progress::bar;
use anyhow::{Context, Result};
use clap::builder::PossibleValue;
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::{Cell, OccupancyMap};
use freespace_core::wire;
use freespace_host::eval::{self, ObstacleMaps, StageTimes};
use freespace_host::io::{frames, picture, ros};
use freespace_host::setup::{lutgen, site::Site};
use freespace_luts::Lut;
use freespace_luts::LutStack;
use std::io::Write;
use std::path::PathBuf;
use std::sync::LazyLock;
use std::time::Instant;

/// A kernel variant as the command line names it: every [`Variant::ALL`], by [`Variant::name`].
#[derive(Clone, Copy)]
pub struct VariantArg(pub Variant);

static VARIANTS: LazyLock<Vec<VariantArg>> =
    LazyLock::new(|| Variant::ALL.iter().map(|&v| VariantArg(v)).collect());

impl clap::ValueEnum for VariantArg {
    fn value_variants<'a>() -> &'a [Self] {
        &VARIANTS
    }
    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.0.name()))
    }
}

/// What `freespace map` writes per frame.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// `map_NNNN.png`: free white, occupied dark grey, unknown blue-grey.
    Png,
    /// `map_NNNN.pgm` + `map_NNNN.yaml`: a ROS map_server map (occupied 0, free 254, unknown
    /// 205; resolution and origin from the site's grid, in metres).
    Ros,
    /// `maps.bin`: every frame's map as a wire frame (COBS-framed, one after another), with
    /// the LUT's site id (`Lut::site_id`) and the frame number as sequence number.
    Wire,
}

/// Arguments of `freespace map`.
#[derive(clap::Args)]
pub struct Args {
    /// The site file (TOML).
    site: PathBuf,
    /// Folder with the background and live images.
    #[arg(long)]
    frames: PathBuf,
    /// A LUT from `freespace lutgen` [default: generated from the site].
    #[arg(long)]
    lut: Option<PathBuf>,
    /// Output folder [default: maps, inside the frames folder].
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Kernel variant (all give the same map).
    #[arg(long, value_enum, default_value = "fast")]
    variant: VariantArg,
    /// Outputs, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "png")]
    format: Vec<Format>,
}

/// Maps every frame of the folder and writes the pictures.
pub fn run(a: Args) -> Result<()> {
    let variant = a.variant.0;
    let site = Site::load(&a.site)?;
    let pb = bar(0, "LUTs");
    let bytes = lutgen::site_lut(&site, a.lut.as_deref(), &pb)?;
    pb.finish_and_clear();
    let stack = LutStack::parse(&bytes).context("the LUT was checked when it was loaded")?;
    let lut = stack.floor();
    // With plane records, the obstacle map too, by the rule with `freespace eval`'s defaults.
    let planes: Vec<Lut<'_>> = stack.planes().collect();
    let rule_floor_bytes = if planes.is_empty() {
        None
    } else {
        Some(lutgen::fallback_record(&lut)?.bytes)
    };
    let rule_floor = rule_floor_bytes
        .as_deref()
        .map(Lut::parse)
        .transpose()
        .context("the floor record for the obstacle rule")?;
    let rule = eval::rule_in_cells(
        &site.grid,
        eval::FLOOR_RADIUS_MM,
        eval::MIN_CAMERAS,
        eval::PLANE_RADIUS_MM,
        eval::MERGE_MM,
    );
    let mut obstacles = match rule_floor {
        Some(_) => Some(ObstacleMaps::new(&site.grid, planes.len(), rule)?),
        None => None,
    };
    let dir = &a.frames;
    let names: Vec<&str> = site.cameras.iter().map(|c| c.name.as_str()).collect();
    let files = frames::find(dir, &names)?;
    let backgrounds = files
        .backgrounds
        .iter()
        .zip(&site.cameras)
        .map(|(p, c)| frames::load_gray(p, c.width, c.height).map(|g| g.pixels))
        .collect::<Result<Vec<_>>>()?;
    let bg: Vec<&[u8]> = backgrounds.iter().map(|b| b.as_slice()).collect();
    let out = a.out.unwrap_or_else(|| dir.join("maps"));
    std::fs::create_dir_all(&out)
        .with_context(|| format!("{}: cannot create the folder", out.display()))?;
    let mut map = OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1])?;
    let site_id = lut.site_id();
    let wire_path = out.join("maps.bin");
    let mut wire_out = if a.format.contains(&Format::Wire) {
        let f = std::fs::File::create(&wire_path)
            .with_context(|| format!("{}: cannot create", wire_path.display()))?;
        Some(std::io::BufWriter::new(f))
    } else {
        None
    };
    let mut frame = vec![0u8; wire::max_frame_len(lut.cell_count())];
    let pb = bar(files.frames.len() as u64, "maps");
    let mut kernel = 0.0;
    for (n, paths) in &files.frames {
        let live = paths
            .iter()
            .zip(&site.cameras)
            .map(|(p, c)| frames::load_gray(p, c.width, c.height).map(|g| g.pixels))
            .collect::<Result<Vec<_>>>()?;
        let l: Vec<&[u8]> = live.iter().map(|b| b.as_slice()).collect();
        let set = FrameSet::new(&lut, &l, &bg).with_context(|| format!("frame {n}"))?;
        let t = Instant::now();
        compute(&set, variant, &mut map)?;
        kernel += t.elapsed().as_secs_f64();
        let mut obstacle_cells = None;
        if let (Some(o), Some(rf)) = (obstacles.as_mut(), rule_floor.as_ref()) {
            o.compute(rf, &planes, &l, &bg, &mut StageTimes::default())
                .with_context(|| format!("frame {n}: the obstacle map"))?;
            obstacle_cells = Some(o.joined().iter().filter(|&&c| c != 0).count());
        }
        if a.format.contains(&Format::Png) {
            let p = out.join(format!("map_{n:04}.png"));
            picture::map_image(&map, 4)
                .save(&p)
                .with_context(|| format!("{}: cannot write", p.display()))?;
            if let Some(o) = &obstacles {
                let p = out.join(format!("obstacles_{n:04}.png"));
                eval::obstacle_picture(&map, o.joined(), 4)
                    .save(&p)
                    .with_context(|| format!("{}: cannot write", p.display()))?;
            }
        }
        if a.format.contains(&Format::Ros) {
            ros::write_occupancy(&out.join(format!("map_{n:04}")), &site.grid, &map)?;
        }
        if let Some(w) = wire_out.as_mut() {
            let meta = wire::FrameMeta {
                site_id,
                seq: *n as u32,
                timestamp_us: 0,
            };
            let len = wire::encode_frame(&meta, &map, &mut frame)?;
            w.write_all(&frame[..len])
                .with_context(|| format!("{}: cannot write", wire_path.display()))?;
        }
        let obstacle_text =
            obstacle_cells.map_or_else(String::new, |c| format!(", {c} obstacle cells"));
        pb.suspend(|| {
            outln!(
                "frame {n}: {} free, {} occupied, {} unknown{obstacle_text}",
                map.count(Cell::Free),
                map.count(Cell::Occupied),
                map.count(Cell::Unknown)
            )
        })?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    if let Some(mut w) = wire_out {
        w.flush()
            .with_context(|| format!("{}: cannot write", wire_path.display()))?;
    }
    outln!(
        "{} maps ({}) written to {}; kernel {:.0} maps/s",
        files.frames.len(),
        variant.name(),
        out.display(),
        files.frames.len() as f64 / kernel.max(1e-9)
    )?;
    Ok(())
}
