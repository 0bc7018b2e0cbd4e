//! `freespace demo`: the main job on the bundled default site.

use super::out::outln;
use super::progress::bar;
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
    /// Print the summary (as in summary.json) as one JSON document on standard output; the
    /// per-frame lines and the text summary go to standard error.
    #[arg(long)]
    json: bool,
}

/// Renders, maps and scores the demo sequence; fails the check when recall drops below 0.99.
pub fn run(a: Args) -> Result<()> {
    let opts = demo::DemoOptions {
        site: a.site.unwrap_or_else(demo::default_site),
        out: a.out,
        frames: a.frames,
        seed: a.seed,
        pictures: true,
    };
    // Prose goes to standard output, or to standard error when that carries the JSON.
    let say = |text: &str| {
        if a.json {
            eprintln!("{text}");
        } else {
            super::out::line_or_exit(format_args!("{text}"));
        }
    };
    let pb = bar(0, "LUTs");
    let summary = demo::run(&opts, &pb, &mut |frame, s| {
        // Printed above the bar, and also when output is not a terminal (no bar then).
        pb.suspend(|| {
            say(&format!(
                "frame {frame:3}: recall {:.4}  precision {:.4}  plain precision {:.4}  ({} obstacle cells, {} occupied)",
                s.recall(),
                s.precision(),
                s.precision_plain(),
                s.obstacle_cells,
                s.occupied
            ))
        });
    })?;
    pb.finish_and_clear();
    say(&format!("\n{}", summary.to_text()));
    say(&format!(
        "wrote {}: maps/map_NNNN.png, montage.png, montage.gif, summary.json, summary.txt",
        opts.out.display()
    ));
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&summary)?)?;
    }
    if summary.min_recall < 0.99 {
        return Err(CheckFailed(format!(
            "recall {:.4} is below 0.99 on the demo scene",
            summary.min_recall
        ))
        .into());
    }
    Ok(())
}
