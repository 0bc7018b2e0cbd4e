//! `freespace calibrate points|checkerboard|check`: arguments, and the printing of what the
//! library computed.

use super::out::{out, outln};
use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::{Subcommand, ValueEnum};
use freespace_core::camera::{CameraParams, Sensor};
use freespace_host::calibrate::checkerboard::Pattern;
use freespace_host::calibrate::tsai::{Method, Setup};
use freespace_host::calibrate::workflow::{self, CheckerboardOptions, PointsInput, PointsOptions};
use freespace_host::calibrate::{check, report, zhang};
use freespace_host::CheckFailed;

/// Arguments of `freespace calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// What to calibrate from.
    #[command(subcommand)]
    command: CalibrateCommand,
}

/// The inputs of `freespace calibrate`.
#[derive(Debug, Subcommand)]
enum CalibrateCommand {
    /// Tsai's method from world <-> image points: a Willson point file (`xw yw zw Xf Yf` per
    /// line, mm and pixels), or --world and --image files. Writes OUT.toml, OUT.xml and
    /// OUT.residuals.png and prints the parameters and errors.
    Points(PointsArgs),
    /// Detect a checkerboard in grayscale images and calibrate the pinhole + Brown-Conrady model
    /// by Zhang's method (and, with --tsai-pixel-mm, Tsai coplanar per view). Writes OUT.toml
    /// (the camera posed as in view --view) and OUT.residuals.png.
    Checkerboard(CheckerboardArgs),
    /// Print every accuracy and speed figure of the calibration methods on the reference data
    /// sets, with their targets (use a release build for the speed). Exits with 1 when a figure
    /// misses its target, except f and Tz on Willson's set: its data determine them to about 5%
    /// only, and the report shows why.
    Check {
        /// Folder holding the shared data sets [default: ../shared/data or
        /// $FREESPACE_SHARED/data].
        #[arg(long)]
        data: Option<PathBuf>,
        /// Print the figures as one JSON document on stdout (the text goes to stderr).
        #[arg(long)]
        json: bool,
    },
}

/// Which case of Tsai's method.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum MethodArg {
    /// All points on zw = 0.
    Coplanar,
    /// Points on several planes.
    NonCoplanar,
}

/// Arguments of `freespace calibrate points`.
#[derive(Debug, clap::Args)]
struct PointsArgs {
    /// Willson point file (`xw yw zw Xf Yf` per line). Omit when giving --world and --image.
    file: Option<PathBuf>,
    /// World points file (`xw yw` or `xw yw zw` per line), with --image.
    #[arg(long, requires = "image")]
    world: Option<PathBuf>,
    /// Image points file (`Xf Yf` per line), with --world.
    #[arg(long, requires = "world")]
    image: Option<PathBuf>,
    /// Tsai's case [default: coplanar when every zw is 0, else non-coplanar].
    #[arg(long, value_enum)]
    method: Option<MethodArg>,
    /// Sensor elements in x (Ncx).
    #[arg(long)]
    ncx: f64,
    /// Pixels in a frame-grabber line (Nfx).
    #[arg(long)]
    nfx: f64,
    /// Sensor element spacing in x, mm (dx).
    #[arg(long)]
    dx: f64,
    /// Sensor element spacing in y, mm (dy).
    #[arg(long)]
    dy: f64,
    /// Initial principal point x, pixels (Cx).
    #[arg(long)]
    cx: f64,
    /// Initial principal point y, pixels (Cy).
    #[arg(long)]
    cy: f64,
    /// Horizontal scale factor (sx): fixed for the coplanar method.
    #[arg(long, default_value_t = 1.0)]
    sx: f64,
    /// The coplanar target is a grid of separate squares (four corners each) that the world file
    /// puts on one uniform pitch: estimate the offset of every other corner along xw and yw with
    /// the camera.
    #[arg(long)]
    square_target: bool,
    /// Image size WIDTHxHEIGHT (Tsai XML and the residual plot) [default: from the points].
    #[arg(long, value_parser = parse_size)]
    image_size: Option<(u32, u32)>,
    /// Output prefix [default: the point file without extension].
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Camera name recorded in the files [default: the output file name].
    #[arg(long)]
    name: Option<String>,
}

/// Arguments of `freespace calibrate checkerboard`.
#[derive(Debug, clap::Args)]
struct CheckerboardArgs {
    /// Grayscale (or colour) images of the board.
    #[arg(required = true)]
    images: Vec<PathBuf>,
    /// Inner corners along a row.
    #[arg(long)]
    cols: usize,
    /// Inner corners along a column.
    #[arg(long)]
    rows: usize,
    /// Square size, mm.
    #[arg(long)]
    square: f64,
    /// Keep fx = fy.
    #[arg(long)]
    fix_aspect_ratio: bool,
    /// Hold k3 at zero.
    #[arg(long)]
    fix_k3: bool,
    /// Also calibrate Tsai coplanar per view, with square pixels of this size (mm).
    #[arg(long)]
    tsai_pixel_mm: Option<f64>,
    /// The view (0-based, among the images where the board was found) whose pose the written
    /// camera takes.
    #[arg(long, default_value_t = 0)]
    view: usize,
    /// Output prefix [default: ./checkerboard].
    #[arg(short, long, default_value = "checkerboard")]
    out: PathBuf,
}

/// An image size that is not `WIDTHxHEIGHT` with positive integers.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
enum SizeError {
    /// No `x` between the numbers.
    #[error("expected WIDTHxHEIGHT, found \"{0}\"")]
    Form(String),
    /// A number is not a positive integer.
    #[error("expected WIDTHxHEIGHT with positive integers, found \"{0}\"")]
    Number(String),
}

fn parse_size(s: &str) -> std::result::Result<(u32, u32), SizeError> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| SizeError::Form(s.to_string()))?;
    let p = |t: &str| {
        t.trim()
            .parse::<u32>()
            .ok()
            .filter(|v| *v > 0)
            .ok_or_else(|| SizeError::Number(s.to_string()))
    };
    Ok((p(w)?, p(h)?))
}

/// Runs the calibration subcommand.
pub fn run(a: Args) -> Result<()> {
    match a.command {
        CalibrateCommand::Points(a) => run_points(&a),
        CalibrateCommand::Checkerboard(a) => run_checkerboard(&a),
        CalibrateCommand::Check { data, json } => run_check(data, json),
    }
}

/// `calibrate points`: calibrates, writes the files, prints parameters and errors.
fn run_points(a: &PointsArgs) -> Result<()> {
    let input = match (&a.file, &a.world, &a.image) {
        (Some(f), None, None) => PointsInput::Willson(f.clone()),
        (None, Some(w), Some(i)) => PointsInput::Split {
            world: w.clone(),
            image: i.clone(),
        },
        _ => bail!("give either a Willson point file or --world and --image"),
    };
    let sensor = Sensor {
        ncx: a.ncx,
        nfx: a.nfx,
        dx: a.dx,
        dy: a.dy,
        dpx: a.dx * a.ncx / a.nfx,
        dpy: a.dy,
    };
    let opts = PointsOptions {
        input,
        method: a.method.map(|m| match m {
            MethodArg::Coplanar => Method::Coplanar,
            MethodArg::NonCoplanar => Method::NonCoplanar,
        }),
        setup: Setup {
            sensor,
            cx: a.cx,
            cy: a.cy,
            sx: a.sx,
        },
        square_target: a.square_target,
        image_size: a.image_size,
        out: a.out.clone(),
        name: a.name.clone(),
    };
    let out = workflow::calibrate_points(&opts)?;
    let cal = &out.calibration;
    outln!(
        "{} calibration of {} points from {}",
        out.method.name(),
        out.points.len(),
        out.source.display()
    )?;
    outln!("parameters:")?;
    out!("{}", report::tsai_text(&cal.params))?;
    if let Some(se) = &cal.std_errors {
        outln!(
            "  standard errors: f {:.4} mm, kappa1 {:.3e}, Cx {:.3} px, Cy {:.3} px, Tx {:.3} mm, Ty {:.3} mm, Tz {:.3} mm, Rx {:.4} deg, Ry {:.4} deg, Rz {:.4} deg, sx {:.2e}",
            se.f, se.kappa1, se.cx, se.cy, se.tx, se.ty, se.tz,
            se.rx.to_degrees(), se.ry.to_degrees(), se.rz.to_degrees(), se.sx
        )?;
    }
    if let Some(o) = cal.square_offsets {
        let se = o.std_errors.unwrap_or([f64::NAN; 2]);
        outln!(
            "  square target: odd corners moved by dx = {:.4} mm (+-{:.4}), dy = {:.4} mm (+-{:.4}); squares {:.4} x {:.4} mm at a {:.4} x {:.4} mm pitch",
            o.dx, se[0], o.dy, se[1], o.pitch[0] + o.dx, o.pitch[1] + o.dy, 2.0 * o.pitch[0], 2.0 * o.pitch[1]
        )?;
    }
    if !cal.converged {
        eprintln!("warning: the refinement stopped before converging; check the inputs");
    }
    outln!("errors:")?;
    out!("{}", report::errors_text(&out.errors))?;
    let w = &out.written;
    outln!(
        "wrote {}, {} and {} (error vectors x{}, bar = 1 px)",
        w.toml.display(),
        w.xml.as_deref().unwrap_or(&w.toml).display(),
        w.residuals.display(),
        w.plot_scale
    )?;
    Ok(())
}

/// `calibrate checkerboard`: detects, calibrates, prints, writes the chosen view's camera.
fn run_checkerboard(a: &CheckerboardArgs) -> Result<()> {
    let opts = CheckerboardOptions {
        images: a.images.clone(),
        pattern: Pattern {
            cols: a.cols,
            rows: a.rows,
            square: a.square,
        },
        zhang: zhang::Options {
            fix_aspect_ratio: a.fix_aspect_ratio,
            fix_k3: a.fix_k3,
            zero_tangential: false,
        },
        tsai_pixel_mm: a.tsai_pixel_mm,
    };
    let cal = workflow::calibrate_checkerboard(&opts, &mut |w| eprintln!("warning: {w}"))?;
    let z = &cal.zhang;
    outln!(
        "Zhang calibration from {} of {} images ({} corners each):",
        cal.views.len(),
        cal.images,
        a.cols * a.rows
    )?;
    out!(
        "{}",
        report::params_text(&CameraParams::Brown(z.intrinsics))
    )?;
    outln!("RMS reprojection error {:.4} px", z.rms)?;
    for (v, r) in cal.views.iter().zip(&z.per_view_rms) {
        outln!("  {}: RMS {r:.4} px", v.name)?;
    }
    if let Some(pixel) = a.tsai_pixel_mm {
        outln!("Tsai coplanar per view (square pixels of {pixel} mm):")?;
        for v in &cal.tsai {
            match &v.result {
                Ok((p, rms)) => {
                    outln!(
                    "  {}: f = {:.4} mm, kappa1 = {:.4e}, Cx = {:.2}, Cy = {:.2}, RMS {rms:.4} px",
                    v.name, p.f, p.kappa1, p.cx, p.cy
                )?
                }
                Err(e) => outln!("  {}: {e}", v.name)?,
            }
        }
    }
    if a.view >= cal.views.len() {
        bail!(
            "--view {}: only {} views were found",
            a.view,
            cal.views.len()
        );
    }
    let w = workflow::write_checkerboard(&cal, a.view, &a.out)?;
    outln!(
        "wrote {} (pose of {}) and {} (error vectors x{}, bar = 1 px)",
        w.toml.display(),
        cal.views[a.view].name,
        w.residuals.display(),
        w.plot_scale
    )?;
    Ok(())
}

/// `calibrate check`: every figure as text (or JSON on stdout and the text on stderr); a
/// figure that should meet its target and misses it ends in [`CheckFailed`].
fn run_check(data: Option<PathBuf>, json: bool) -> Result<()> {
    let dir = data.unwrap_or_else(|| freespace_host::reference_data::root().join("data"));
    let shared = dir.is_dir().then_some(dir.as_path());
    if shared.is_none() {
        eprintln!(
            "warning: {} not found: the figures on shared data are skipped",
            dir.display()
        );
    }
    let figures = check::figures(shared)?;
    if json {
        eprint!("{}", figures.to_text());
        outln!("{}", figures.to_json()?)?;
    } else {
        out!("{}", figures.to_text())?;
    }
    let failures = figures.failures();
    if !failures.is_empty() {
        return Err(CheckFailed(format!(
            "calibration figures missed their targets: {}",
            failures.join("; ")
        ))
        .into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_sizes() {
        assert_eq!(parse_size("640x480"), Ok((640, 480)));
        assert!(parse_size("640").is_err());
        assert!(parse_size("0x480").is_err());
    }
}
