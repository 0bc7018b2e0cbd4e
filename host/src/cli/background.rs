//! `freespace background`: every camera's background from frames of the empty floor.

use super::out::outln;
use super::progress::bar;
use anyhow::{Context, Result};
use freespace_host::capture::background;
use freespace_host::io::frames;
use freespace_host::setup::site::Site;
use std::path::PathBuf;

/// Arguments of `freespace background`.
#[derive(clap::Args)]
pub struct Args {
    /// The site file (TOML).
    site: PathBuf,
    /// Folder with the frames.
    #[arg(long)]
    frames: PathBuf,
    /// Output folder [default: FRAMES, where `freespace map` looks for backgrounds].
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Frames to use.
    #[arg(long, default_value_t = background::DEFAULT_FRAMES)]
    count: usize,
}

/// Takes and writes the backgrounds, warning when something moved.
pub fn run(a: Args) -> Result<()> {
    let site = Site::load(&a.site)?;
    let dir = &a.frames;
    let names: Vec<&str> = site.cameras.iter().map(|c| c.name.as_str()).collect();
    let mut numbered = frames::find_frames(dir, &names)?;
    numbered.truncate(a.count.max(1));
    let out = a.out.unwrap_or_else(|| dir.to_path_buf());
    std::fs::create_dir_all(&out)
        .with_context(|| format!("{}: cannot create the folder", out.display()))?;
    let pb = bar(site.cameras.len() as u64, "cameras");
    for (c, cam) in site.cameras.iter().enumerate() {
        let images = numbered
            .iter()
            .map(|(_, files)| frames::load_gray(&files[c], cam.width, cam.height).map(|g| g.pixels))
            .collect::<Result<Vec<_>>>()?;
        let refs: Vec<&[u8]> = images.iter().map(|i| i.as_slice()).collect();
        let bg = background::median(&refs, cam.threshold)
            .with_context(|| format!("camera `{}`", cam.name))?;
        let p = frames::save_background(&out, &cam.name, cam.width, cam.height, &bg.pixels)?;
        pb.suspend(|| {
            outln!(
                "{}: median of {} frames, {:.2}% unstable pixels -> {}",
                cam.name,
                bg.frames,
                100.0 * bg.unstable_share,
                p.display()
            )?;
            if let Some(w) = bg.warning() {
                eprintln!("warning: camera `{}`: {w}", cam.name);
            }
            Ok::<(), std::io::Error>(())
        })?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    Ok(())
}
