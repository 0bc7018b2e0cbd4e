//! Host tools for freespace: calibration files, the site description, LUT generation,
//! synthetic scenes, scoring, pictures and the demo. The `freespace` binary is a thin CLI over
//! this library.
#![warn(missing_docs)]

pub mod background;
pub mod bench;
pub mod budget;
pub mod calib;
pub mod calibrate;
#[cfg(feature = "v4l")]
pub mod capture;
pub mod demo;
pub mod firmware_data;
pub mod frames;
pub mod grouping;
pub mod live;
pub mod longterm;
pub mod luma;
pub mod lutgen;
pub mod picture;
pub mod preview;
pub mod record;
pub mod score;
pub mod shared;
pub mod site;
pub mod synth;
