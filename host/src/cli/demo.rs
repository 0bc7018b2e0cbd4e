//! `freespace demo`: the main job on the bundled default site.

use anyhow::Result;
use freespace_host::sim::demo;
use freespace_host::CheckFailed;
use std::path::PathBuf;

/// Arguments of `freespace demo`.
#[derive(clap::Args)]
pub struct Args {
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
}

/// Renders, maps and scores the demo sequence; fails the check when recall drops below 0.99.
pub fn run(a: Args) -> Result<()> {
    let opts = demo::DemoOptions {
        site: a.site.unwrap_or_else(demo::default_site),
        out: a.out,
        frames: a.frames,
        seed: a.seed,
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
        return Err(CheckFailed(format!(
            "recall {:.4} is below 0.99 on the demo scene",
            summary.min_recall
        ))
        .into());
    }
    Ok(())
}
