//! Rendered scenes with ground truth: the scene and the demo site's cameras ([`scene`]), its
//! images as calibrated cameras see them ([`render`]), which map cells its obstacles cover
//! ([`truth`]), scoring a map against that truth ([`score`]), and the demo on the bundled site
//! ([`demo`]).
//!
//! Our own renderer draws what we expect: it exercises the pipeline, it is not evidence that
//! the map matches reality. May use [`crate::io`], [`crate::setup`] and [`crate::longterm`].

pub mod demo;
pub mod render;
pub mod scene;
pub mod score;
pub mod truth;
