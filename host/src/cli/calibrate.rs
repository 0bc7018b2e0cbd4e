//! `freespace calibrate points|checkerboard|check`.

pub use freespace_host::calibrate::cli::CalibrateArgs as Args;

/// Runs the calibration subcommand.
pub fn run(a: Args) -> anyhow::Result<()> {
    freespace_host::calibrate::cli::run_calibrate(a)
}
