//! Host tools for freespace: calibration files, the site description, LUT generation,
//! synthetic scenes and the demo. The `freespace` binary is a thin CLI over this library.
#![warn(missing_docs)]

pub mod calib;
pub mod lutgen;
pub mod site;
pub mod synth;
