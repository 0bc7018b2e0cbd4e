//! `freespace export-firmware`, `check-frames` and `budget`: the host side of the firmware.

use super::out::{out, outln};
use anyhow::Result;
use freespace_host::firmware::{budget, check_frames, export};
use std::path::PathBuf;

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

/// Options of `freespace budget`.
#[derive(Debug, Clone, clap::Args)]
pub struct BudgetArgs {
    /// The firmware ELF.
    pub elf: PathBuf,
    /// The firmware's data folder (`small.lut`, `backgrounds.bin`).
    #[arg(long, default_value = "firmware/data")]
    pub data: PathBuf,
    /// The symbol of the inner loop's function (a substring of its mangled name).
    #[arg(long, default_value = "free_coded")]
    pub symbol: String,
    /// Print the budget as one JSON document instead of the text report.
    #[arg(long)]
    pub json: bool,
}

/// Writes the firmware's data and prints what was written.
pub fn run_export(a: ExportArgs) -> Result<()> {
    let site = a.site.unwrap_or_else(export::small_site);
    outln!("{}", export::export(&site, &a.dir, a.frames)?)?;
    Ok(())
}

/// Compares the device's map frames with the host's: prints a line per frame, then fails
/// (exit 1) on the first difference.
pub fn run_check(a: CheckArgs) -> Result<()> {
    let c = check_frames::check_files(&a.expected, &a.device)?;
    let text = c.to_string();
    if !text.is_empty() {
        outln!("{text}")?;
    }
    c.verdict()?;
    Ok(())
}

/// Prints the firmware's budget, as text or as JSON.
pub fn run_budget(a: BudgetArgs) -> Result<()> {
    let b = budget::budget(&a.elf, &a.data, &a.symbol)?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&b)?)?;
    } else {
        out!("{b}")?;
    }
    Ok(())
}
