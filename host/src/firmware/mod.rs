//! The host side of the firmware: what it embeds and replays ([`export`]), the comparison of
//! its map frames with the host's ([`check_frames`]), and its flash and RAM budget read from
//! its ELF ([`budget`]), with the Thumb-2 decoder that counts the inner loop ([`thumb`]).
//!
//! May use [`crate::sim`], [`crate::setup`] and [`crate::io`].

pub mod budget;
pub mod check_frames;
pub mod export;
pub mod thumb;
