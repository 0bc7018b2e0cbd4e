//! `freespace longterm`: the long-term layered map (after "A Consistent and Long-term Mapping
//! Approach for Navigation") over host storage, run on rendered sequences with ground truth;
//! its outputs, its accuracy figures and its per-frame cost.
//!
//! [`Pipeline`] runs one frame through the layers of [`freespace_core::layers`] in the order
//! documented there (kernel, adaptive backgrounds, blocks of kernel cells, temporal filter,
//! static layer, obstacles, tracking, heights from plane LUTs). [`plane_luts`] builds the
//! site's LUT file with the floor and the horizontal planes of [`PLANES`] (one file,
//! [`freespace_luts::LutStack`]). The scenarios of [`evaluate`] extend the demo scene: an
//! object placed and left (static layer), a 20% brightness ramp over 10 s and a sudden light
//! switch (background adaptation), all at [`FPS`] frames per second; brightness is applied to
//! the rendered pixels here, not in the renderer.
//!
//! Outputs people use: the static layer as a ROS `map_server` map ([`write_static_map`], through
//! [`crate::io::ros`]), obstacles and tracks per frame as JSON lines ([`frame_json`]), and
//! pictures of the layers with track ids and heights ([`layers_image`]).
//!
//! | file | what lives there |
//! |---|---|
//! | [`pipeline`] | the plane LUTs, the pipeline and its options, heights of obstacles |
//! | [`cost`] | the time of each stage per frame, the cost on the paper's configuration |
//! | [`scenario`] | the rendered sequences: the evaluation site, the placed object, brightness |
//! | [`evaluation`] | the scenarios run and scored: the accuracy figures and their targets |
//! | [`outputs`] | tracks as JSON lines, layer pictures, the static layer as a ROS map |
//! | `font` | the bitmap font of the layer pictures' labels |
//! | [`command`] | `freespace longterm` as a function: options in, a report out |
//!
//! Uses [`crate::sim`] (rendering, ground truth), [`crate::bench`] (the evaluation site),
//! [`crate::setup`] (LUTs) and [`crate::io`] (pictures, ROS maps). Nothing here prints.

pub mod command;
pub mod cost;
pub mod evaluation;
mod font;
pub mod outputs;
pub mod pipeline;
pub mod scenario;

pub use command::{run, CostMode, Options, Report};
pub use cost::{cost_text, costs, Cost, CostFigures, StepTime};
pub use evaluation::{evaluate, EvalOptions, Figures};
pub use outputs::{
    demo_outputs, frame_json, frame_value, layers_image, track_colour, write_static_map,
};
pub use pipeline::{plane_luts, Pipeline, PipelineOptions, SiteLuts};
pub use scenario::{brighten, eval_site, placed_object, scene_at, PLACED_AT};

/// Frames per second of the rendered sequences (times in seconds are converted with it).
pub const FPS: f64 = 10.0;
/// Heights of the planes above the floor that obstacles' heights are judged on, mm.
pub const PLANES: [f32; 4] = [500.0, 1000.0, 1500.0, 2000.0];
/// Run capacity of the obstacle extraction.
pub const MAX_RUNS: usize = 32768;
/// Most cameras of a site.
pub const MAX_CAMERAS: usize = 16;
/// Most planes of a site.
pub const MAX_PLANES: usize = 8;
/// Obstacles, largest first, that get a height.
pub const MAX_HEIGHTS: usize = 16;
/// Obstacle capacity.
pub const MAX_OBSTACLES: usize = 64;
/// Track capacity.
pub const MAX_TRACKS: usize = 64;
