//! `freespace preview`: the site check pictures.

use freespace_host::setup::preview::{self, PreviewOptions};
use std::path::PathBuf;

/// Arguments of `freespace preview`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The site file (TOML).
    site: PathBuf,
    /// Folder with `<camera>_background.png|pgm` [default: the site's folder].
    #[arg(long)]
    backgrounds: Option<PathBuf>,
    /// A LUT from `freespace lutgen` [default: generated from the site].
    #[arg(long)]
    lut: Option<PathBuf>,
    /// Output folder.
    #[arg(short, long, default_value = "out/preview")]
    out: PathBuf,
    /// Draw every N-th grid line.
    #[arg(long, default_value_t = 10)]
    grid_every: u32,
}

/// Draws the site check pictures, a line per picture.
pub fn run(a: Args) -> anyhow::Result<()> {
    let opts = PreviewOptions {
        site: a.site,
        backgrounds: a.backgrounds,
        lut: a.lut,
        out: a.out,
        grid_every: a.grid_every,
    };
    preview::write_previews(&opts, &mut |l| {
        super::out::line_or_exit(format_args!("{l}"))
    })
    .map(|_| ())
}
