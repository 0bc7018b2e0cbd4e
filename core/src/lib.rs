//! The freespace kernel: a `no_std`, allocation-free occupancy map from several calibrated
//! cameras.
//!
//! Each live image is differenced against its background; every pixel that still sees the
//! empty floor marks the map cell it views as free (the freespace paradigm of the source
//! paper, equation 5). A cell no pixel views free stays occupied, a cell no pixel views at all
//! is unknown. The look-up tables come from [`freespace_luts`] (checked once, then read without
//! failure); the camera model and the map grid live here so that host tools and the device agree
//! on them.
//!
//! Contract of the kernel: inputs are validated once by [`kernel::FrameSet::new`]; after that
//! no function of the hot path can panic or allocate.
#![cfg_attr(not(test), no_std)]
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod camera;
pub mod capture;
pub mod evidence;
pub mod kernel;
pub mod layers;
pub mod map;
pub mod stream;
pub mod wire;

#[cfg(test)]
mod testcase;

pub use freespace_luts as luts;
