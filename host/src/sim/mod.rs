//! Rendered scenes with ground truth: the scene and its renderer ([`scene`]), scoring a map
//! against the truth ([`score`]), and the demo on the bundled site ([`demo`]).
//!
//! Our own renderer draws what we expect: it exercises the pipeline, it is not evidence that
//! the map matches reality. May use [`crate::io`], [`crate::setup`] and [`crate::longterm`].

pub mod demo;
pub mod scene;
pub mod score;
