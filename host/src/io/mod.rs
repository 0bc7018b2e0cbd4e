//! Files in and out: frames from image files ([`frames`]), recordings of frame groups
//! ([`recording`]), luminance from camera pixel formats ([`luma`]) and pictures of maps
//! ([`picture`]).
//!
//! Depends on the core and LUT crates only.

pub mod frames;
pub mod luma;
pub mod picture;
pub mod recording;
