//! Host tools for freespace, as a library: the `freespace` binary (`src/main.rs` and `src/cli/`)
//! is a thin command-line layer over it. Nothing here writes to the terminal: long steps take
//! a progress callback ([`Progress`]) and results are returned as values.
//!
//! | module | what lives there | may use |
//! |---|---|---|
//! | [`setup`] | site files, camera calibration files, LUT generation, the site check picture | `calibrate`, `io` |
//! | [`calibrate`] | Tsai's method, Zhang's checkerboard method, OpenCV and Tsai XML import, the reference figures | `setup::camera_file`, `io` |
//! | [`io`] | frames from image files, PGM, recordings, luminance, pictures, ROS map_server files | core, luts |
//! | [`capture`] | V4L2 cameras (feature `v4l`), grouping frames by timestamp, background acquisition | `io`, `setup` |
//! | [`live`] | the live mapping loop, its frame sources and its page on loopback | `capture`, `io`, `setup` |
//! | [`longterm`] | the long-term layered map over host storage, its outputs, evaluation and cost | `sim`, `io`, `setup` |
//! | [`eval`] | the detection score on an annotated data set: obstacle maps from the floor and planes, matching, MODA | `io`, `setup`, `capture`, `calibrate::orientation` |
//! | [`sim`] | rendered scenes with ground truth, scoring, the demo | `io`, `setup`, `longterm` |
//! | [`change`] | change tests measured on labelled video (CDnet): recall, shadow detections, F-measure, their plot | core, `bench`'s plot font |
//! | [`bench`](mod@bench) | the kernel benchmark | `sim`, `setup` |
//! | [`firmware`] | the firmware's data export, map frame comparison, flash and RAM budget | `sim`, `setup`, `io` |
//! | [`fleet`] | capture nodes and the fuser over MQTT: topics, status, the end-to-end check | `io`, `setup`, `firmware` |
//! | [`reference_data`] | where the reference data sets beside a checkout are | std |
#![warn(missing_docs)]

pub mod bench;
pub mod calibrate;
pub mod capture;
pub mod change;
pub mod check;
pub mod eval;
pub mod firmware;
pub mod fleet;
pub mod io;
pub mod live;
pub mod longterm;
pub mod progress;
pub mod reference_data;
pub mod setup;
pub mod sim;

pub use check::CheckFailed;
pub use progress::Progress;

/// An error and its causes on one line, `a: b: c`, as the `freespace` binary prints them: for
/// messages that go on (a warning about a skipped image) and for tests of whole messages.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}
