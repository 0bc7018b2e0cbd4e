//! `freespace`: the command-line tool of the freespace system.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::{Cell, OccupancyMap};
use freespace_host::{bench, demo, frames, lutgen, picture, site::Site};
use freespace_luts::LutStack;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A real-time floor occupancy map from several calibrated cameras.
#[derive(Parser)]
#[command(name = "freespace", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum VariantArg {
    ImageSentinel,
    ImageMasked,
    MapBased,
}

impl From<VariantArg> for Variant {
    fn from(v: VariantArg) -> Variant {
        match v {
            VariantArg::ImageSentinel => Variant::ImageSentinel,
            VariantArg::ImageMasked => Variant::ImageMasked,
            VariantArg::MapBased => Variant::MapBased,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Write the firmware's data (small-node LUT, backgrounds, a replayed capture session and
    /// the map frames the device must send for it) into DIR (see `firmware/README.md`).
    ExportFirmware(freespace_host::firmware_data::ExportArgs),
    /// Compare the device's map frames with the host's, byte for byte (decodes both streams).
    CheckFrames(freespace_host::firmware_data::CheckArgs),
    /// The long-term map (issue 7): tracking, heights, static layer, background adaptation on
    /// rendered sequences; prints every accuracy figure and writes layers, tracks and a ROS map.
    Longterm(freespace_host::longterm::LongtermArgs),
    /// Capture from the site's V4L2 cameras (or replay a recording), map every frame group,
    /// write the maps and serve a live page on loopback; Ctrl-C stops.
    Live(freespace_host::live::LiveArgs),
    /// Render the demo scene into a recording (with backgrounds) for `freespace live --replay`
    /// on a machine without cameras.
    RecordDemo {
        /// The recording folder to create.
        dir: PathBuf,
        /// Site file [default: the bundled luts/demo/site.toml].
        #[arg(long)]
        site: Option<PathBuf>,
        /// Number of frames.
        #[arg(long, default_value_t = 100)]
        frames: u32,
        /// Frame rate of the timestamps.
        #[arg(long, default_value_t = 10.0)]
        fps: f64,
    },
    /// Check a site: per camera, the background with the floor mask, the projected map grid
    /// and the cell coverage overlaid; plus the coverage map (cameras per cell).
    Preview(freespace_host::preview::PreviewArgs),
    /// Print the firmware's flash and static RAM from its ELF, the LUT and background bytes
    /// per camera, and the inner loop's instructions per pixel from the disassembly.
    Budget(freespace_host::budget::BudgetArgs),
    /// Calibrate a camera: Tsai's method from world <-> image points, or a checkerboard with
    /// Zhang's method; `calibrate check` prints the calibration figures.
    Calibrate(freespace_host::calibrate::cli::CalibrateArgs),
    /// Convert an OpenCV (FileStorage XML/YAML) or Tsai XML calibration to the native TOML.
    ImportCalib(freespace_host::calibrate::cli::ImportArgs),
    /// Generate the LUTs of a site (image->map L_I, map->image L_M, coverage) and print their
    /// figures; also writes a coverage picture (cameras per cell) beside the LUT.
    Lutgen {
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
    },
    /// Compute occupancy maps from image files: in FRAMES, `<camera>_background.pgm|png` and
    /// `<camera>_<number>.pgm|png` for every camera of the site. Writes `map_<number>.png`.
    Map {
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
        /// Kernel variant.
        #[arg(long, value_enum, default_value = "image-sentinel")]
        variant: VariantArg,
    },
    /// Measure the kernel: maps per second of every variant and decomposition for the paper's
    /// and other configurations, as ratios against the paper's literal loop and a plain read
    /// of the bytes touched; writes bench.json and tau.png. Use a release build.
    Bench {
        /// Output folder.
        #[arg(short, long, default_value = "out/bench")]
        out: PathBuf,
        /// Milliseconds spent measuring each figure.
        #[arg(long, default_value_t = 400)]
        budget_ms: u64,
        /// Worker threads for the parallel runs [default: every core].
        #[arg(long)]
        threads: Option<usize>,
        /// Only these configurations (a, b, c, d, noise).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Skip the threshold sweep.
        #[arg(long)]
        no_sweep: bool,
    },
    /// Take every camera's background while the floor is empty: the per-pixel median of its
    /// frames in FRAMES (`<camera>_<number>.pgm|png`, the first COUNT numbers), written as
    /// `<camera>_background.png`; warns when something moved during the frames.
    Background {
        /// The site file (TOML).
        site: PathBuf,
        /// Folder with the frames.
        #[arg(long)]
        frames: PathBuf,
        /// Output folder [default: FRAMES, where `freespace map` looks for backgrounds].
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Frames to use.
        #[arg(long, default_value_t = freespace_host::background::DEFAULT_FRAMES)]
        count: usize,
    },
    /// Run the demo on the bundled 4-camera site: render obstacles moving, map every frame,
    /// print accuracy against ground truth and speed, write pictures.
    Demo {
        /// Output folder.
        #[arg(short, long, default_value = "out/demo")]
        out: PathBuf,
        /// Number of frames.
        #[arg(long, default_value_t = 100)]
        frames: u32,
        /// Site file [default: the bundled luts/demo/site.toml].
        #[arg(long)]
        site: Option<PathBuf>,
        /// Seed of the image noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn bar(len: u64, msg: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(msg.to_string());
    pb
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::ExportFirmware(a) => freespace_host::firmware_data::run_export(&a),
        Command::CheckFrames(a) => freespace_host::firmware_data::run_check(&a),
        Command::Budget(a) => freespace_host::budget::run(&a),
        Command::Longterm(a) => freespace_host::longterm::run(&a),
        Command::Live(a) => cmd_live(&a),
        Command::RecordDemo {
            dir,
            site,
            frames,
            fps,
        } => {
            let site = Site::load(&site.unwrap_or_else(demo::default_site))?;
            freespace_host::record::render_demo(&site, &dir, frames, fps)?;
            println!(
                "{frames} frames of {} cameras recorded into {}; replay with\n  freespace live {} --replay {} --backgrounds {}",
                site.cameras.len(),
                dir.display(),
                site.path.display(),
                dir.display(),
                dir.display()
            );
            Ok(())
        }
        Command::Preview(a) => {
            freespace_host::preview::run(&a, &mut |l| println!("{l}")).map(|_| ())
        }
        Command::Calibrate(a) => freespace_host::calibrate::cli::run_calibrate(a),
        Command::ImportCalib(a) => freespace_host::calibrate::cli::run_import(a),
        Command::Lutgen {
            site,
            out,
            k,
            planes,
        } => cmd_lutgen(&site, out, k, &planes),
        Command::Background {
            site,
            frames,
            out,
            count,
        } => cmd_background(&site, &frames, out, count),
        Command::Map {
            site,
            frames,
            lut,
            out,
            variant,
        } => cmd_map(&site, &frames, lut.as_deref(), out, variant.into()),
        Command::Bench {
            out,
            budget_ms,
            threads,
            only,
            no_sweep,
        } => {
            let threads = threads
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            bench::run(&bench::BenchOptions {
                out,
                budget: std::time::Duration::from_millis(budget_ms),
                threads,
                only,
                no_sweep,
            })?;
            Ok(())
        }
        Command::Demo {
            out,
            frames,
            site,
            seed,
        } => {
            let opts = demo::DemoOptions {
                site: site.unwrap_or_else(demo::default_site),
                out,
                frames,
                seed,
                pictures: true,
                progress: true,
            };
            let summary = demo::run(&opts)?;
            println!("\n{}", summary.to_text());
            println!(
                "wrote {}: maps/map_NNNN.png, montage.png, montage.gif, summary.json, summary.txt",
                opts.out.display()
            );
            if summary.min_recall < 0.99 {
                bail!(
                    "recall {:.4} is below 0.99 on the demo scene",
                    summary.min_recall
                );
            }
            Ok(())
        }
    }
}

fn cmd_lutgen(
    site_path: &Path,
    out: Option<PathBuf>,
    k: Option<u16>,
    planes: &[i32],
) -> Result<()> {
    let site = Site::load(site_path)?;
    let out = out.unwrap_or_else(|| site.dir().join(format!("{}.lut", site.name)));
    let pb = bar(0, "pixels");
    let t = Instant::now();
    if planes.len() > freespace_luts::MAX_PLANES
        || planes.first().is_some_and(|&z| z <= 0)
        || planes.windows(2).any(|w| w[1] <= w[0])
    {
        bail!(
            "--planes: at most {} heights above 0 mm, increasing (got {planes:?})",
            freespace_luts::MAX_PLANES
        );
    }
    let (bytes, report) = lutgen::generate_stack(&site, k, planes, &pb)
        .with_context(|| format!("{}: cannot encode LUT", site_path.display()))?;
    pb.finish_and_clear();
    let secs = t.elapsed().as_secs_f64();
    std::fs::write(&out, &bytes).with_context(|| format!("{}: cannot write", out.display()))?;
    let stack = LutStack::parse(&bytes).context("generated LUT does not parse")?;
    let lut = stack.floor();
    let cov = picture::coverage_image(&lut);
    let cov_path = out.with_extension("coverage.png");
    cov.save(&cov_path)
        .with_context(|| format!("{}: cannot write", cov_path.display()))?;
    print!("{}", report.to_text());
    for p in stack.planes() {
        println!(
            "plane z = {} mm: K = {}, {} cells seen",
            p.plane_z_mm(),
            p.slots_per_cell(),
            p.coverage().iter().filter(|&&c| c > 0).count()
        );
    }
    println!(
        "generated in {:.0} ms; wrote {} and {} (cameras per cell)",
        secs * 1e3,
        out.display(),
        cov_path.display()
    );
    Ok(())
}

fn cmd_map(
    site_path: &Path,
    dir: &Path,
    lut_path: Option<&Path>,
    out: Option<PathBuf>,
    variant: Variant,
) -> Result<()> {
    let site = Site::load(site_path)?;
    let pb = bar(0, "LUTs");
    let bytes = lutgen::site_lut(&site, lut_path, &pb)?;
    pb.finish_and_clear();
    let lut = LutStack::parse(&bytes)
        .context("LUT checked by site_lut")?
        .floor();
    let names: Vec<&str> = site.cameras.iter().map(|c| c.name.as_str()).collect();
    let files = frames::find(dir, &names)?;
    let backgrounds = files
        .backgrounds
        .iter()
        .zip(&site.cameras)
        .map(|(p, c)| frames::load_gray(p, c.width, c.height).map(|g| g.pixels))
        .collect::<Result<Vec<_>>>()?;
    let bg: Vec<&[u8]> = backgrounds.iter().map(|b| b.as_slice()).collect();
    let out = out.unwrap_or_else(|| dir.join("maps"));
    std::fs::create_dir_all(&out)
        .with_context(|| format!("{}: cannot create folder", out.display()))?;
    let mut map = OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1])?;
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
        let p = out.join(format!("map_{n:04}.png"));
        picture::map_image(&map, 4)
            .save(&p)
            .with_context(|| format!("{}: cannot write", p.display()))?;
        pb.suspend(|| {
            println!(
                "frame {n}: {} free, {} occupied, {} unknown",
                map.count(Cell::Free),
                map.count(Cell::Occupied),
                map.count(Cell::Unknown)
            )
        });
        pb.inc(1);
    }
    pb.finish_and_clear();
    println!(
        "{} maps ({}) written to {}; kernel {:.0} maps/s",
        files.frames.len(),
        variant.name(),
        out.display(),
        files.frames.len() as f64 / kernel.max(1e-9)
    );
    Ok(())
}

fn cmd_live(args: &freespace_host::live::LiveArgs) -> Result<()> {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let opts = args.options()?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;
    let s = freespace_host::live::run(&opts, stop, &mut |_| {}, &mut |l| println!("{l}"))?;
    println!(
        "{} map frames ({} with every camera), {:.1} maps/s; maps in {}",
        s.frames,
        s.complete,
        s.maps_per_second,
        opts.out.join("maps").display()
    );
    if s.skipped > 0 {
        println!(
            "{} groups skipped because mapping fell behind the cameras",
            s.skipped
        );
    }
    for (c, m) in s.missed.iter().enumerate().filter(|(_, &m)| m > 0) {
        println!("camera {c} missed {m} groups");
    }
    for (c, why) in &s.lost {
        println!("camera {c} was lost: {why}");
    }
    Ok(())
}

fn cmd_background(site_path: &Path, dir: &Path, out: Option<PathBuf>, count: usize) -> Result<()> {
    let site = Site::load(site_path)?;
    let names: Vec<&str> = site.cameras.iter().map(|c| c.name.as_str()).collect();
    let mut numbered = frames::find_frames(dir, &names)?;
    numbered.truncate(count.max(1));
    let out = out.unwrap_or_else(|| dir.to_path_buf());
    std::fs::create_dir_all(&out)
        .with_context(|| format!("{}: cannot create folder", out.display()))?;
    let pb = bar(site.cameras.len() as u64, "cameras");
    for (c, cam) in site.cameras.iter().enumerate() {
        let images = numbered
            .iter()
            .map(|(_, files)| frames::load_gray(&files[c], cam.width, cam.height).map(|g| g.pixels))
            .collect::<Result<Vec<_>>>()?;
        let refs: Vec<&[u8]> = images.iter().map(|i| i.as_slice()).collect();
        let bg = freespace_host::background::median(&refs, cam.threshold)
            .with_context(|| format!("camera `{}`", cam.name))?;
        let p = frames::save_background(&out, &cam.name, cam.width, cam.height, &bg.pixels)?;
        pb.suspend(|| {
            println!(
                "{}: median of {} frames, {:.2}% unstable pixels -> {}",
                cam.name,
                bg.frames,
                100.0 * bg.unstable_share,
                p.display()
            );
            if let Some(w) = bg.warning() {
                eprintln!("warning: camera `{}`: {w}", cam.name);
            }
        });
        pb.inc(1);
    }
    pb.finish_and_clear();
    Ok(())
}
