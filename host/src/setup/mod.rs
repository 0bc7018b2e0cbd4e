//! Setting up a site: the site file ([`site`]), the cameras' calibration files
//! ([`camera_file`]), the LUTs generated from them ([`lutgen`]), and the picture that checks
//! calibration, floor mask and map grid agree ([`preview`]).
//!
//! May use [`crate::calibrate`] (camera models), [`crate::io`] (pictures, frames) and
//! [`crate::progress`]; never the terminal.

pub mod camera_file;
pub mod lutgen;
pub mod preview;
pub mod site;
