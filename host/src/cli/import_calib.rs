//! `freespace import-calib`: OpenCV or Tsai XML calibrations to the native TOML.

pub use freespace_host::calibrate::cli::ImportArgs as Args;

/// Converts the calibration files.
pub fn run(a: Args) -> anyhow::Result<()> {
    freespace_host::calibrate::cli::run_import(a)
}
