//! Files in and out: frames from image files ([`frames`]), binary PGM images ([`pgm`]),
//! recordings of frame groups ([`recording`]), luminance from camera pixel formats ([`luma`]),
//! pictures of maps ([`picture`]) and ROS `map_server` maps ([`ros`]).
//!
//! Depends on the core and LUT crates only.

pub mod frames;
pub mod luma;
pub mod pgm;
pub mod picture;
pub mod recording;
pub mod ros;
