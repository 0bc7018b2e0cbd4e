//! Cameras: V4L2 capture of several cameras at once (`v4l2`, feature `v4l`), grouping their
//! frames by timestamp ([`grouping`]), and taking backgrounds while the floor is empty
//! ([`background`]).
//!
//! May use [`crate::io`] and [`crate::setup`].

pub mod background;
pub mod grouping;
#[cfg(feature = "v4l")]
pub mod v4l2;
