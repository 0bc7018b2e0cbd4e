//! `freespace live`: capture or replay, map every frame group, serve the live page.

use super::out::outln;
use anyhow::{bail, Context, Result};
use freespace_host::capture::background;
use freespace_host::live::{LiveOptions, MapFiles, SourceSpec};
use freespace_host::setup::site::Site;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Runs the live loop until Ctrl-C (or its frame count), then prints the summary.
pub fn run(args: Args) -> Result<()> {
    let opts = args.options()?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;
    let s = freespace_host::live::run(&opts, stop, &mut |_| {}, &mut |l| {
        super::out::line_or_exit(format_args!("{l}"))
    })?;
    outln!(
        "{} map frames ({} with every camera), {:.1} maps/s; maps in {}",
        s.frames,
        s.complete,
        s.maps_per_second,
        opts.out.join("maps").display()
    )?;
    if s.skipped > 0 {
        outln!(
            "{} groups skipped because mapping fell behind the cameras",
            s.skipped
        )?;
    }
    for (c, m) in s.missed.iter().enumerate().filter(|(_, &m)| m > 0) {
        outln!("camera {c} missed {m} groups")?;
    }
    for (c, why) in &s.lost {
        outln!("camera {c} was lost: {why}")?;
    }
    Ok(())
}

/// Arguments of `freespace live`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The site file (TOML); its cameras' `device` keys name the V4L2 devices.
    pub site: PathBuf,
    /// A camera's device, overriding the site: NAME=PATH (repeatable).
    #[arg(long = "device", value_name = "NAME=PATH")]
    pub devices: Vec<String>,
    /// Replay a recording instead of capturing.
    #[arg(long, value_name = "DIR", conflicts_with = "devices")]
    pub replay: Option<PathBuf>,
    /// Replay as fast as possible instead of at the recorded speed.
    #[arg(long, requires = "replay")]
    pub fast: bool,
    /// Replay again from the start at the end, until Ctrl-C.
    #[arg(long, requires = "replay")]
    pub repeat: bool,
    /// Record the mapped frame groups into DIR (a new folder).
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// A LUT from `freespace lutgen` [default: generated from the site].
    #[arg(long)]
    pub lut: Option<PathBuf>,
    /// Output folder (maps/, status.json, backgrounds/).
    #[arg(short, long, default_value = "out/live")]
    pub out: PathBuf,
    /// Loopback port of the live page (0: any free port).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Do not serve the page.
    #[arg(long)]
    pub no_serve: bool,
    /// Stop after N map frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// Frames per second to ask the cameras for.
    #[arg(long, default_value_t = 10)]
    pub fps: u32,
    /// Pixel formats to accept, most preferred first (GREY, NV12, YUYV).
    #[arg(long, value_delimiter = ',', default_value = "GREY,NV12,YUYV")]
    pub formats: Vec<String>,
    /// Folder with `<camera>_background.png|pgm` [default: the site's folder].
    #[arg(long)]
    pub backgrounds: Option<PathBuf>,
    /// Take new backgrounds from the first frames even when files exist.
    #[arg(long)]
    pub take_background: bool,
    /// Frames per background.
    #[arg(long, default_value_t = background::DEFAULT_FRAMES)]
    pub background_frames: usize,
    /// Keep serving the page after a replay ended, until Ctrl-C.
    #[arg(long)]
    pub hold: bool,
    /// Keep the map pictures of the last N map frames in maps/ of the output folder (older ones
    /// are deleted).
    #[arg(long, value_name = "N", default_value_t = freespace_host::live::DEFAULT_KEEP,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub keep: usize,
    /// Keep only the latest map picture, as maps/latest.png of the output folder.
    #[arg(long, conflicts_with = "keep")]
    pub latest_only: bool,
}

impl Args {
    /// The options these arguments describe, with device paths resolved against the site.
    pub fn options(&self) -> Result<LiveOptions> {
        let source = match &self.replay {
            Some(dir) => SourceSpec::Replay {
                dir: dir.clone(),
                fast: self.fast,
                repeat: self.repeat,
            },
            None => {
                let site = Site::load(&self.site)?;
                let mut paths: Vec<Option<PathBuf>> =
                    site.cameras.iter().map(|c| c.device.clone()).collect();
                for d in &self.devices {
                    let Some((name, path)) = d.split_once('=') else {
                        bail!("--device {d}: expected NAME=PATH, e.g. cam0=/dev/video0");
                    };
                    let Some(i) = site.cameras.iter().position(|c| c.name == name) else {
                        bail!(
                            "--device {d}: the site has no camera `{name}` (it has {})",
                            site.cameras
                                .iter()
                                .map(|c| c.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        );
                    };
                    paths[i] = Some(PathBuf::from(path));
                }
                let missing: Vec<&str> = site
                    .cameras
                    .iter()
                    .zip(&paths)
                    .filter(|(_, p)| p.is_none())
                    .map(|(c, _)| c.name.as_str())
                    .collect();
                if !missing.is_empty() {
                    bail!(
                        "no device for camera {}: give `device = \"/dev/videoN\"` in {} or --device NAME=PATH",
                        missing.join(", "),
                        self.site.display()
                    );
                }
                let formats = self
                    .formats
                    .iter()
                    .map(|f| {
                        freespace_host::io::luma::PixelFormat::parse(f).with_context(|| {
                            format!("--formats: unknown pixel format `{f}` (GREY, NV12, YUYV)")
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                SourceSpec::Devices {
                    paths: paths.into_iter().flatten().collect(),
                    formats,
                    fps: self.fps,
                }
            }
        };
        Ok(LiveOptions {
            site: self.site.clone(),
            lut: self.lut.clone(),
            source,
            out: self.out.clone(),
            record: self.record.clone(),
            port: (!self.no_serve).then_some(self.port),
            frames: self.frames,
            backgrounds: self.backgrounds.clone(),
            take_background: self.take_background,
            background_frames: self.background_frames,
            hold: self.hold,
            maps: if self.latest_only {
                MapFiles::LatestOnly
            } else {
                MapFiles::Last(self.keep)
            },
        })
    }
}
