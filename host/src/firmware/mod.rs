//! The host side of the firmware: what it embeds and replays and the comparison of its map
//! frames with the host's ([`export`]), and its flash and RAM budget read from its ELF
//! ([`budget`]).
//!
//! May use [`crate::sim`], [`crate::setup`] and [`crate::io`].

pub mod budget;
pub mod export;
