//! `freespace export-firmware`, `check-frames` and `budget`: the host side of the firmware.

use anyhow::Result;
use freespace_host::firmware::{check_frames, export};
use std::path::PathBuf;

pub use freespace_host::firmware::budget::BudgetArgs;

/// Options of `freespace export-firmware`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// The site file (TOML) [default: the bundled luts/small/site.toml].
    #[arg(long)]
    pub site: Option<PathBuf>,
    /// Output folder.
    pub dir: PathBuf,
    /// Number of replayed frames.
    #[arg(long, default_value_t = 8)]
    pub frames: u32,
}

/// Options of `freespace check-frames`.
#[derive(Debug, Clone, clap::Args)]
pub struct CheckArgs {
    /// The map frames the host computed (`expected.bin` of `export-firmware`).
    pub expected: PathBuf,
    /// The map frames the device sent.
    pub device: PathBuf,
}

/// Writes the firmware's data and prints what was written.
pub fn run_export(a: ExportArgs) -> Result<()> {
    let site = a.site.unwrap_or_else(export::small_site);
    println!("{}", export::export(&site, &a.dir, a.frames)?);
    Ok(())
}

/// Compares the device's map frames with the host's: prints a line per frame, then fails
/// (exit 1) on the first difference.
pub fn run_check(a: CheckArgs) -> Result<()> {
    let c = check_frames::check_files(&a.expected, &a.device)?;
    let text = c.to_string();
    if !text.is_empty() {
        println!("{text}");
    }
    c.verdict()?;
    Ok(())
}

/// Prints the firmware's budget.
pub fn run_budget(a: BudgetArgs) -> Result<()> {
    freespace_host::firmware::budget::run(&a)
}
