//! The `freespace calibrate` and `freespace import-calib` commands (arguments and runners; the
//! binary only dispatches to them).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use freespace_core::camera::{Camera, CameraParams, Sensor, TsaiCamera};

use super::checkerboard::{self, Pattern};
use super::opencv::{self, ImportOptions};
use super::tsai::{self, Method, Setup};
use super::{check, points, report, zhang, Correspondence};
use crate::setup::camera_file::{self, TsaiXml};

/// `freespace calibrate`: calibrate a camera.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// What to calibrate from.
    #[command(subcommand)]
    pub command: CalibrateCommand,
}

/// The inputs of `freespace calibrate`.
#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Tsai's method from world <-> image points: a Willson point file (`xw yw zw Xf Yf` per
    /// line, mm and pixels), or --world and --image files. Writes OUT.toml, OUT.xml and
    /// OUT.residuals.png and prints the parameters and errors.
    Points(PointsArgs),
    /// Detect a checkerboard in grayscale images and calibrate the pinhole + Brown-Conrady model
    /// by Zhang's method (and, with --tsai, Tsai coplanar per view). Writes OUT.toml (the camera
    /// posed as in view --view) and OUT.residuals.png.
    Checkerboard(CheckerboardArgs),
    /// Print every figure of the calibration issue: accuracy on the reference sets and speed
    /// (use a release build for the speed).
    Check {
        /// Folder holding the shared data sets [default: ../shared/data or
        /// $FREESPACE_SHARED/data].
        #[arg(long)]
        data: Option<PathBuf>,
    },
}

/// Which case of Tsai's method.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum MethodArg {
    /// All points on zw = 0.
    Coplanar,
    /// Points on several planes.
    NonCoplanar,
}

/// Arguments of `freespace calibrate points`.
#[derive(Debug, Args)]
pub struct PointsArgs {
    /// Willson point file (`xw yw zw Xf Yf` per line). Omit when giving --world and --image.
    pub file: Option<PathBuf>,
    /// World points file (`xw yw` or `xw yw zw` per line), with --image.
    #[arg(long, requires = "image")]
    pub world: Option<PathBuf>,
    /// Image points file (`Xf Yf` per line), with --world.
    #[arg(long, requires = "world")]
    pub image: Option<PathBuf>,
    /// Tsai's case [default: coplanar when every zw is 0, else non-coplanar].
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
    /// Sensor elements in x (Ncx).
    #[arg(long)]
    pub ncx: f64,
    /// Pixels in a frame-grabber line (Nfx).
    #[arg(long)]
    pub nfx: f64,
    /// Sensor element spacing in x, mm (dx).
    #[arg(long)]
    pub dx: f64,
    /// Sensor element spacing in y, mm (dy).
    #[arg(long)]
    pub dy: f64,
    /// Initial principal point x, pixels (Cx).
    #[arg(long)]
    pub cx: f64,
    /// Initial principal point y, pixels (Cy).
    #[arg(long)]
    pub cy: f64,
    /// Horizontal scale factor (sx): fixed for the coplanar method.
    #[arg(long, default_value_t = 1.0)]
    pub sx: f64,
    /// The coplanar target is a grid of separate squares (four corners each) that the world file puts
    /// on one uniform pitch: estimate the offset of every other corner along xw and yw with the
    /// camera.
    #[arg(long)]
    pub square_target: bool,
    /// Image size WIDTHxHEIGHT (Tsai XML and the residual plot) [default: from the points].
    #[arg(long, value_parser = parse_size)]
    pub image_size: Option<(u32, u32)>,
    /// Output prefix [default: the point file without extension].
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    /// Camera name recorded in the files [default: the output file name].
    #[arg(long)]
    pub name: Option<String>,
}

/// Arguments of `freespace calibrate checkerboard`.
#[derive(Debug, Args)]
pub struct CheckerboardArgs {
    /// Grayscale (or colour) images of the board.
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Inner corners along a row.
    #[arg(long)]
    pub cols: usize,
    /// Inner corners along a column.
    #[arg(long)]
    pub rows: usize,
    /// Square size, mm.
    #[arg(long)]
    pub square: f64,
    /// Keep fx = fy.
    #[arg(long)]
    pub fix_aspect_ratio: bool,
    /// Hold k3 at zero.
    #[arg(long)]
    pub fix_k3: bool,
    /// Also calibrate Tsai coplanar per view, with square pixels of this size (mm).
    #[arg(long)]
    pub tsai_pixel_mm: Option<f64>,
    /// The view (0-based, among the images where the board was found) whose pose the written
    /// camera takes.
    #[arg(long, default_value_t = 0)]
    pub view: usize,
    /// Output prefix [default: ./checkerboard].
    #[arg(short, long, default_value = "checkerboard")]
    pub out: PathBuf,
}

/// `freespace import-calib`: convert an OpenCV or Tsai XML calibration to the native TOML.
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// OpenCV FileStorage files (.yml, .yaml, .xml; intrinsics and extrinsics may be separate
    /// files) or one Tsai XML file (root element Camera).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output native calibration file (.toml).
    #[arg(short, long)]
    pub out: PathBuf,
    /// Millimetres per world unit of the OpenCV files (10 for cm, 1000 for m).
    #[arg(long, default_value_t = 1.0)]
    pub world_unit_mm: f64,
    /// Row of `extrinsic_parameters` to use when the files have no rvec/tvec (0-based).
    #[arg(long)]
    pub view: Option<usize>,
    /// Camera name recorded in the file [default: the output file stem].
    #[arg(long)]
    pub name: Option<String>,
}

fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WIDTHxHEIGHT, found \"{s}\""))?;
    let p = |t: &str| {
        t.trim()
            .parse::<u32>()
            .ok()
            .filter(|v| *v > 0)
            .ok_or_else(|| format!("expected WIDTHxHEIGHT with positive integers, found \"{s}\""))
    };
    Ok((p(w)?, p(h)?))
}

/// Runs `freespace calibrate`.
pub fn run_calibrate(args: CalibrateArgs) -> Result<()> {
    match args.command {
        CalibrateCommand::Points(a) => run_points(&a),
        CalibrateCommand::Checkerboard(a) => run_checkerboard(&a),
        CalibrateCommand::Check { data } => {
            let dir = data.unwrap_or_else(|| crate::reference_data::root().join("data"));
            let shared = dir.is_dir().then_some(dir.as_path());
            if shared.is_none() {
                eprintln!(
                    "warning: {} not found: the figures on shared data are skipped",
                    dir.display()
                );
            }
            print!("{}", check::run(shared)?);
            Ok(())
        }
    }
}

fn with_suffix(prefix: &Path, suffix: &str) -> PathBuf {
    let mut s = prefix.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

fn bounds_size(pts: &[Correspondence]) -> (u32, u32) {
    let (mx, my) = pts.iter().fold((0f64, 0f64), |a, p| {
        (a.0.max(p.image[0]), a.1.max(p.image[1]))
    });
    (
        (mx + 20.0).ceil().max(16.0) as u32,
        (my + 20.0).ceil().max(16.0) as u32,
    )
}

fn run_points(a: &PointsArgs) -> Result<()> {
    let (pts, source) = match (&a.file, &a.world, &a.image) {
        (Some(f), None, None) => (points::read_willson(f)?, f.clone()),
        (None, Some(w), Some(i)) => (points::read_split(w, i)?, i.clone()),
        _ => bail!("give either a Willson point file or --world and --image"),
    };
    let method = match a.method {
        Some(MethodArg::Coplanar) => Method::Coplanar,
        Some(MethodArg::NonCoplanar) => Method::NonCoplanar,
        None if pts.iter().all(|p| p.world[2] == 0.0) => Method::Coplanar,
        None => Method::NonCoplanar,
    };
    let sensor = Sensor {
        ncx: a.ncx,
        nfx: a.nfx,
        dx: a.dx,
        dy: a.dy,
        dpx: a.dx * a.ncx / a.nfx,
        dpy: a.dy,
    };
    let setup = Setup {
        sensor,
        cx: a.cx,
        cy: a.cy,
        sx: a.sx,
    };
    let options = tsai::Options {
        square_target: a.square_target,
    };
    let cal = tsai::calibrate_with(&pts, &setup, method, &options)
        .with_context(|| format!("{}: calibration failed", source.display()))?;
    let pts = cal.modelled(&pts);
    let cam = Camera::Tsai(TsaiCamera::new(cal.params)?);
    println!(
        "{} calibration of {} points from {}",
        method.name(),
        pts.len(),
        source.display()
    );
    println!("parameters:");
    print!("{}", report::tsai_text(&cal.params));
    if let Some(se) = &cal.std_errors {
        println!(
            "  standard errors: f {:.4} mm, kappa1 {:.3e}, Cx {:.3} px, Cy {:.3} px, Tx {:.3} mm, Ty {:.3} mm, Tz {:.3} mm, Rx {:.4} deg, Ry {:.4} deg, Rz {:.4} deg, sx {:.2e}",
            se.f, se.kappa1, se.cx, se.cy, se.tx, se.ty, se.tz,
            se.rx.to_degrees(), se.ry.to_degrees(), se.rz.to_degrees(), se.sx
        );
    }
    if let Some(o) = cal.square_offsets {
        let se = o.std_errors.unwrap_or([f64::NAN; 2]);
        println!(
            "  square target: odd corners moved by dx = {:.4} mm (+-{:.4}), dy = {:.4} mm (+-{:.4}); squares {:.4} x {:.4} mm at a {:.4} x {:.4} mm pitch",
            o.dx, se[0], o.dy, se[1], o.pitch[0] + o.dx, o.pitch[1] + o.dy, 2.0 * o.pitch[0], 2.0 * o.pitch[1]
        );
    }
    if !cal.converged {
        eprintln!("warning: the refinement stopped before converging; check the inputs");
    }
    println!("errors:");
    print!("{}", report::errors_text(&report::errors(&cam, &pts)));

    let prefix = a.out.clone().unwrap_or_else(|| source.with_extension(""));
    let name = a.name.clone().unwrap_or_else(|| {
        prefix
            .file_name()
            .map_or_else(|| "camera".into(), |n| n.to_string_lossy().into_owned())
    });
    let size = a.image_size.unwrap_or_else(|| bounds_size(&pts));
    let toml_path = with_suffix(&prefix, ".toml");
    let xml_path = with_suffix(&prefix, ".xml");
    let png_path = with_suffix(&prefix, ".residuals.png");
    camera_file::write_toml(&toml_path, &CameraParams::Tsai(cal.params), Some(&name))?;
    camera_file::write_tsai_xml(
        &xml_path,
        &TsaiXml {
            name,
            params: cal.params,
            width: size.0,
            height: size.1,
        },
    )?;
    let res = report::residuals(&cam, &pts);
    let scale = report::plot_scale(&res, size);
    report::write_residual_plot(&png_path, &pts, &res, size, scale)?;
    println!(
        "wrote {}, {} and {} (error vectors x{scale}, bar = 1 px)",
        toml_path.display(),
        xml_path.display(),
        png_path.display()
    );
    Ok(())
}

fn run_checkerboard(a: &CheckerboardArgs) -> Result<()> {
    let pattern = Pattern {
        cols: a.cols,
        rows: a.rows,
        square: a.square,
    };
    if a.cols < 2 || a.rows < 2 || !(a.square.is_finite() && a.square > 0.0) {
        bail!("the board needs at least 2x2 inner corners and a positive square size");
    }
    let views = checkerboard::detect_all(&a.images, &pattern, &mut |w| eprintln!("warning: {w}"))?;
    if views.len() < zhang::MIN_VIEWS {
        return Err(super::CalibrateError::TooFewViews {
            found: views.len(),
            total: a.images.len(),
            cols: a.cols,
            rows: a.rows,
            needed: zhang::MIN_VIEWS,
        }
        .into());
    }
    let size = views[0].image_size;
    if let Some(v) = views.iter().find(|v| v.image_size != size) {
        bail!(
            "{}: {}x{} pixels, but the first view is {}x{}",
            v.name,
            v.image_size.0,
            v.image_size.1,
            size.0,
            size.1
        );
    }
    let opts = zhang::Options {
        fix_aspect_ratio: a.fix_aspect_ratio,
        fix_k3: a.fix_k3,
        zero_tangential: false,
    };
    let cal = zhang::calibrate(&views, size, &opts)?;
    println!(
        "Zhang calibration from {} of {} images ({} corners each):",
        views.len(),
        a.images.len(),
        a.cols * a.rows
    );
    print!(
        "{}",
        report::params_text(&CameraParams::Brown(cal.intrinsics))
    );
    println!("RMS reprojection error {:.4} px", cal.rms);
    for (v, r) in views.iter().zip(&cal.per_view_rms) {
        println!("  {}: RMS {r:.4} px", v.name);
    }
    if let Some(pixel) = a.tsai_pixel_mm {
        println!("Tsai coplanar per view (square pixels of {pixel} mm):");
        let setup = Setup {
            sensor: Sensor::square(f64::from(size.0), pixel),
            cx: f64::from(size.0) / 2.0,
            cy: f64::from(size.1) / 2.0,
            sx: 1.0,
        };
        for v in &views {
            match tsai::calibrate(&v.correspondences(), &setup, Method::Coplanar) {
                Ok(c) => {
                    let cam = TsaiCamera::new(c.params)?;
                    println!(
                        "  {}: f = {:.4} mm, kappa1 = {:.4e}, Cx = {:.2}, Cy = {:.2}, RMS {:.4} px",
                        v.name,
                        c.params.f,
                        c.params.kappa1,
                        c.params.cx,
                        c.params.cy,
                        report::rms(&cam, &v.correspondences())
                    );
                }
                Err(e) => println!("  {}: {e}", v.name),
            }
        }
    }
    let Some(params) = cal.camera_for_view(a.view) else {
        bail!("--view {}: only {} views were found", a.view, views.len());
    };
    let cam = Camera::new(CameraParams::Brown(params))?;
    let toml_path = with_suffix(&a.out, ".toml");
    let png_path = with_suffix(&a.out, ".residuals.png");
    let name = format!("{} (pose of {})", a.out.display(), views[a.view].name);
    camera_file::write_toml(&toml_path, &CameraParams::Brown(params), Some(&name))?;
    let pts = views[a.view].correspondences();
    let res = report::residuals(&cam, &pts);
    let scale = report::plot_scale(&res, size);
    report::write_residual_plot(&png_path, &pts, &res, size, scale)?;
    println!(
        "wrote {} (pose of {}) and {} (error vectors x{scale}, bar = 1 px)",
        toml_path.display(),
        views[a.view].name,
        png_path.display()
    );
    Ok(())
}

/// Runs `freespace import-calib`.
pub fn run_import(a: ImportArgs) -> Result<()> {
    let name = a.name.clone().unwrap_or_else(|| {
        a.out
            .file_stem()
            .map_or_else(|| "camera".into(), |n| n.to_string_lossy().into_owned())
    });
    let first = &a.files[0];
    let text = std::fs::read_to_string(first)
        .with_context(|| format!("{}: cannot read the file", first.display()))?;
    let is_tsai_xml = text.contains("<Camera") && !text.contains("<opencv_storage");
    let (params, size) = if is_tsai_xml {
        if a.files.len() > 1 {
            bail!(
                "{}: a Tsai XML file is a whole calibration; give it alone",
                first.display()
            );
        }
        let xml = camera_file::read_tsai_xml(first)?;
        (
            CameraParams::Tsai(xml.params),
            Some((xml.width, xml.height)),
        )
    } else {
        let imp = opencv::import(
            &a.files,
            &ImportOptions {
                world_unit_mm: a.world_unit_mm,
                view: a.view,
            },
        )?;
        (CameraParams::Brown(imp.params), imp.image_size)
    };
    camera_file::write_toml(&a.out, &params, Some(&name))?;
    print!("{}", report::params_text(&params));
    println!(
        "wrote {}{}",
        a.out.display(),
        size.map_or_else(String::new, |(w, h)| format!(
            " (image {w}x{h}: use it as the site camera's width and height)"
        ))
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::synthetic;

    #[test]
    fn points_command_writes_files_that_load() {
        let d = tempfile::tempdir().unwrap();
        let truth = synthetic::willson_cc_truth();
        let pts = synthetic::project_grid(
            &truth,
            &synthetic::plane_grid(10, 10, 20.0, 10.0, 0.0),
            0.05,
            4,
        );
        let file = d.path().join("cc.dat");
        points::write_willson(&file, &pts).unwrap();
        let args = PointsArgs {
            file: Some(file),
            world: None,
            image: None,
            method: None,
            ncx: 576.0,
            nfx: 576.0,
            dx: 0.023,
            dy: 0.023,
            cx: 288.0,
            cy: 192.0,
            sx: 1.0,
            square_target: false,
            image_size: Some((576, 384)),
            out: None,
            name: None,
        };
        run_points(&args).unwrap();
        let toml = camera_file::load_camera(&d.path().join("cc.toml")).unwrap();
        let xml = camera_file::load_camera(&d.path().join("cc.xml")).unwrap();
        assert_eq!(toml.params, xml.params);
        assert_eq!(xml.image_size, Some((576, 384)));
        assert!(d.path().join("cc.residuals.png").is_file());
        // A bad line stops the command with the file and the line.
        let bad = d.path().join("bad.dat");
        std::fs::write(&bad, "10 10 0 519.1 94.5\n10 30 0 nan 97.4\n").unwrap();
        let e = run_points(&PointsArgs {
            file: Some(bad.clone()),
            ..args
        })
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            format!(
                "{}:2: field 4: \"nan\" is not a finite number",
                bad.display()
            )
        );
        assert_eq!(parse_size("640x480"), Ok((640, 480)));
        assert!(parse_size("640").is_err());
    }

    /// A checkerboard run goes on past an image without the board when enough views remain,
    /// and stops with a clear error when too few do.
    #[test]
    fn checkerboard_command_skips_images_without_the_board() {
        use crate::calibrate::checkerboard::test_images::{board_view, write_png};
        let d = tempfile::tempdir().unwrap();
        let (w, h) = (320, 240);
        let blank = d.path().join("blank.png");
        write_png(&blank, w, h, vec![128; (w * h) as usize]);
        let mut boards = Vec::new();
        for (k, r) in [
            [0.35, 0.0, 0.0],
            [0.0, 0.4, 0.1],
            [-0.3, 0.25, -0.1],
            [0.2, -0.35, 0.2],
        ]
        .into_iter()
        .enumerate()
        {
            let p = d.path().join(format!("board{k}.png"));
            write_png(&p, w, h, board_view(w, h, 7, 5, r));
            boards.push(p);
        }
        let args = |images: Vec<PathBuf>| CheckerboardArgs {
            images,
            cols: 7,
            rows: 5,
            square: 10.0,
            fix_aspect_ratio: false,
            fix_k3: true,
            tsai_pixel_mm: None,
            view: 0,
            out: d.path().join("cb"),
        };
        let e = run_checkerboard(&args(vec![boards[0].clone(), blank.clone()]))
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "checkerboard: 1 of 2 images show the 7x5 board, at least 3 are needed"
        );
        let mut images = boards.clone();
        images.insert(2, blank);
        run_checkerboard(&args(images)).unwrap();
        let cam = camera_file::load_camera(&d.path().join("cb.toml")).unwrap();
        let CameraParams::Brown(k) = cam.params else {
            panic!("a Brown camera: {cam:?}")
        };
        // Near the rendering camera (f = 400 px, centre (160, 120), no distortion): four small
        // views of 35 corners determine it to about a percent.
        assert!(
            (k.fx / 400.0 - 1.0).abs() < 0.02 && (k.fy / 400.0 - 1.0).abs() < 0.02,
            "{k:?}"
        );
        assert!(
            (k.cx - 160.0).abs() < 4.0 && (k.cy - 120.0).abs() < 4.0,
            "{k:?}"
        );
    }

    /// An OpenCV-style camera, saved as native TOML, referenced by a site: LUTs build from it.
    #[test]
    fn lut_from_an_imported_brown_camera() {
        let d = tempfile::tempdir().unwrap();
        let intr = d.path().join("intr.yml");
        std::fs::write(
            &intr,
            "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 535.9, 0., 342.3, 0., 535.9, 235.6, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n   data: [ -0.266, -0.0386, 0.00178, -0.00028, 0.238 ]\n",
        )
        .unwrap();
        let extr = d.path().join("extr.xml");
        std::fs::write(
            &extr,
            "<?xml version=\"1.0\"?>\n<opencv_storage>\n<rvec>0.1687 0.2757 0.0135</rvec>\n<tvec>-0.0752 -0.1090 0.3997</tvec>\n</opencv_storage>\n",
        )
        .unwrap();
        let cam_path = d.path().join("cv.toml");
        run_import(ImportArgs {
            files: vec![intr, extr],
            out: cam_path.clone(),
            world_unit_mm: 1000.0,
            view: None,
            name: None,
        })
        .unwrap();
        let site_path = d.path().join("site.toml");
        std::fs::write(
            &site_path,
            "name = \"cv\"\n[grid]\norigin_x = -50.0\norigin_y = -50.0\ncell_size = 5.0\ncols = 60\nrows = 40\n\n[[camera]]\nname = \"cv\"\ncalibration = \"cv.toml\"\nwidth = 640\nheight = 480\n",
        )
        .unwrap();
        let site = crate::setup::site::Site::load(&site_path).unwrap();
        assert_eq!(site.cameras[0].camera.model_name(), "brown");
        let pb = indicatif::ProgressBar::hidden();
        let (enc, report) = crate::setup::lutgen::generate(&site, None, &pb).unwrap();
        assert!(!enc.bytes.is_empty());
        assert!(report.cameras[0].mapped > 100_000, "{report:?}");
    }
}
