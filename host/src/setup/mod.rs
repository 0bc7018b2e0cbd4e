//! Setting up a site: the site file ([`site`]), the cameras' calibration files
//! ([`camera_file`]), the LUTs generated from them ([`lutgen`]), and the picture that checks
//! calibration, floor mask and map grid agree ([`preview`]); the resource limits a site
//! implies, checked before anything is allocated ([`limits`]).
//!
//! May use [`crate::calibrate`] (camera models), [`crate::io`] (pictures, frames) and
//! [`crate::progress`]; never the terminal.

pub mod camera_file;
pub mod limits;
pub mod lutgen;
pub mod preview;
pub mod site;
