//! `freespace lutgen`: the LUTs of a site and their figures.

use super::out::{out, outln};
use super::progress::bar;
use anyhow::{bail, Context, Result};
use freespace_host::io::picture;
use freespace_host::setup::limits;
use freespace_host::setup::lutgen::{self, LutReport};
use freespace_host::setup::site::Site;
use freespace_luts::LutStack;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `freespace lutgen`.
#[derive(clap::Args)]
pub struct Args {
    /// The site file (TOML).
    site: PathBuf,
    /// Output LUT file [default: the site name with .lut, in the site's folder].
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Pixel slots per cell of L_M [default: the smallest holding 95% of the mappings].
    #[arg(long)]
    k: Option<u16>,
    /// Also write the records of horizontal planes at these heights above the floor, mm,
    /// increasing (for heights in the long-term map), e.g. `500,1000,1500,2000`.
    #[arg(long, value_delimiter = ',')]
    planes: Vec<i32>,
    /// Write a device LUT: the compact L_I only, without the plain L_I and L_M (what a
    /// capture board's streaming kernel reads, a fraction of the bytes). Host tools that run
    /// the map-based variant need the full LUT.
    #[arg(long, conflicts_with = "planes")]
    device: bool,
    /// Print the figures as one JSON document on stdout (the text goes to stderr).
    #[arg(long)]
    json: bool,
}

/// One plane record of the written LUT.
#[derive(serde::Serialize)]
struct PlaneFigures {
    /// Height above the floor, mm.
    z_mm: i32,
    /// Pixel slots per cell.
    k: usize,
    /// Cells some camera sees on the plane.
    cells_seen: usize,
}

/// What `--json` prints: the floor record's report, the planes, the time and the files.
#[derive(serde::Serialize)]
struct Figures<'a> {
    /// The floor record: per camera figures, K, slot coverage, cells by cameras.
    #[serde(flatten)]
    report: &'a LutReport,
    /// The plane records.
    planes: Vec<PlaneFigures>,
    /// Time to generate every record, ms.
    generated_ms: f64,
    /// The LUT file written.
    lut: PathBuf,
    /// The coverage picture written (cameras per cell).
    coverage_png: PathBuf,
}

/// Generates and writes the LUT and its coverage picture, prints the figures.
pub fn run(a: Args) -> Result<()> {
    let site = Site::load(&a.site)?;
    let out = a
        .out
        .unwrap_or_else(|| site.dir().join(format!("{}.lut", site.name)));
    let planes = &a.planes;
    if planes.len() > freespace_luts::MAX_PLANES
        || planes.first().is_some_and(|&z| z <= 0)
        || planes.windows(2).any(|w| w[1] <= w[0])
    {
        bail!(
            "--planes: at most {} heights above 0 mm, increasing (got {planes:?})",
            freespace_luts::MAX_PLANES
        );
    }
    limits::check_generation_memory(&site, a.k, limits::available_memory())
        .with_context(|| format!("{}: cannot generate the LUT", a.site.display()))?;
    let pb = bar(0, "pixels");
    let t = Instant::now();
    let generated = if a.device {
        lutgen::generate_tables(&site, a.k, freespace_luts::Tables::DEVICE, &pb)
            .map(|(e, r)| (e.bytes, r))
    } else {
        lutgen::generate_stack(&site, a.k, planes, &pb)
    };
    let (bytes, report) =
        generated.with_context(|| format!("{}: cannot generate the LUT", a.site.display()))?;
    pb.finish_and_clear();
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    let secs = t.elapsed().as_secs_f64();
    std::fs::write(&out, &bytes).with_context(|| format!("{}: cannot write", out.display()))?;
    let stack = LutStack::parse(&bytes).context("the generated LUT does not parse")?;
    let lut = stack.floor();
    let cov = picture::coverage_image(&lut);
    let cov_path = out.with_extension("coverage.png");
    cov.save(&cov_path)
        .with_context(|| format!("{}: cannot write", cov_path.display()))?;
    let planes: Vec<PlaneFigures> = stack
        .planes()
        .map(|p| PlaneFigures {
            z_mm: p.plane_z_mm(),
            k: p.slots_per_cell(),
            cells_seen: p.coverage().iter().filter(|&&c| c > 0).count(),
        })
        .collect();
    let mut text = report.to_text();
    for p in &planes {
        text += &format!(
            "plane z = {} mm: K = {}, {} cells seen\n",
            p.z_mm, p.k, p.cells_seen
        );
    }
    text += &format!(
        "generated in {:.0} ms; wrote {} and {} (cameras per cell)\n",
        secs * 1e3,
        out.display(),
        cov_path.display()
    );
    if a.json {
        eprint!("{text}");
        let figures = Figures {
            report: &report,
            planes,
            generated_ms: secs * 1e3,
            lut: out,
            coverage_png: cov_path,
        };
        outln!("{}", serde_json::to_string_pretty(&figures)?)?;
    } else {
        out!("{text}")?;
    }
    Ok(())
}
