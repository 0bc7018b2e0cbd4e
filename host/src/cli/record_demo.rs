//! `freespace record-demo`: the demo scene as a recording for `freespace live --replay`.

use super::out::outln;
use anyhow::Result;
use freespace_host::setup::site::Site;
use freespace_host::sim::demo;
use std::path::PathBuf;

/// Arguments of `freespace record-demo`.
#[derive(clap::Args)]
pub struct Args {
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
}

/// Renders the demo scene into a recording with backgrounds.
pub fn run(a: Args) -> Result<()> {
    let site = Site::load(&a.site.unwrap_or_else(demo::default_site))?;
    freespace_host::io::recording::render_demo(&site, &a.dir, a.frames, a.fps)?;
    outln!(
        "{} frames of {} cameras recorded into {}; replay with\n  freespace live {} --replay {} --backgrounds {}",
        a.frames,
        site.cameras.len(),
        a.dir.display(),
        site.path.display(),
        a.dir.display(),
        a.dir.display()
    )?;
    Ok(())
}
