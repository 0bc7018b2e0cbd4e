//! `freespace import-calib`: OpenCV or Tsai XML calibrations to the native TOML.

use super::out::{out, outln};
use std::path::PathBuf;

use freespace_host::calibrate::opencv::ImportOptions;
use freespace_host::calibrate::orientation::WorldAxes;
use freespace_host::calibrate::{report, workflow};

/// Arguments of `freespace import-calib`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// OpenCV FileStorage files (.yml, .yaml, .xml; intrinsics and extrinsics may be separate
    /// files) or one Tsai XML file (root element Camera).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Output native calibration file (.toml).
    #[arg(short, long)]
    out: PathBuf,
    /// Millimetres per world unit of the OpenCV files (10 for cm, 1000 for m).
    #[arg(long, default_value_t = 1.0)]
    world_unit_mm: f64,
    /// Row of `extrinsic_parameters` to use when the files have no rvec/tvec (0-based).
    #[arg(long)]
    view: Option<usize>,
    /// The frame the calibration was made in, as the project's x,y,z axes named in it: `x,-y,z`
    /// or `y,x,z` for a left-handed world with z up (Unity-made data sets), `x,y,-z` for a z-down
    /// world. The camera is converted to the project's right-handed, z-up frame.
    #[arg(long, default_value = "x,y,z", value_name = "AXES")]
    world_axes: WorldAxes,
    /// Camera name recorded in the file [default: the output file stem].
    #[arg(long)]
    name: Option<String>,
}

/// Converts the calibration files and prints the parameters.
pub fn run(a: Args) -> anyhow::Result<()> {
    let opts = ImportOptions {
        world_unit_mm: a.world_unit_mm,
        view: a.view,
        world_axes: a.world_axes,
    };
    let imported = workflow::import_calibration(&a.files, &a.out, &opts, a.name.as_deref())?;
    out!("{}", report::params_text(&imported.params))?;
    outln!(
        "wrote {}{}",
        a.out.display(),
        imported
            .image_size
            .map_or_else(String::new, |(w, h)| format!(
                " (image {w}x{h}: use it as the site camera's width and height)"
            ))
    )?;
    Ok(())
}
