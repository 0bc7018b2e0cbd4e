//! The `freespace` command line: one file per subcommand, each with its `Args` (clap) and its
//! `run`. This layer parses, draws progress bars and prints; the work is done by the library
//! (`freespace_host`), which never writes to the terminal.
//!
//! Subcommands are declared in the order a user meets them: the demo, calibration and site
//! set-up, mapping image files, live mapping, the long-term map, the benchmark, nodes and the fuser over MQTT, the firmware.

use clap::Subcommand;

pub mod background;
pub mod bench;
pub mod calibrate;
pub mod change_eval;
pub mod demo;
pub mod eval;
pub mod firmware;
pub mod fuse;
pub mod fuse_bench;
pub mod fuse_check;
pub mod gateway;
pub mod import_calib;
pub mod live;
pub mod longterm;
pub mod lutgen;
pub mod map;
pub mod node;
pub mod out;
pub mod preview;
pub mod progress;
pub mod record_demo;
pub mod soak;

/// Every subcommand, in workflow order.
#[derive(Subcommand)]
pub enum Command {
    /// Run the demo on the bundled 4-camera site: render obstacles moving, map every frame,
    /// print accuracy against ground truth and speed, write pictures.
    Demo(demo::Args),
    /// Calibrate a camera: Tsai's method from world <-> image points, or a checkerboard with
    /// Zhang's method; `calibrate check` prints the calibration figures.
    Calibrate(calibrate::Args),
    /// Convert an OpenCV (FileStorage XML/YAML) or Tsai XML calibration to the native TOML.
    ImportCalib(import_calib::Args),
    /// Generate the LUTs of a site (image->map L_I, map->image L_M, coverage) and print their
    /// figures; also writes a coverage picture (cameras per cell) beside the LUT.
    Lutgen(lutgen::Args),
    /// Check a site: per camera, the background with the floor mask, the projected map grid
    /// and the cell coverage overlaid; plus the coverage map (cameras per cell).
    Preview(preview::Args),
    /// Take every camera's background while the floor is empty: the per-pixel median of its
    /// frames in FRAMES (`<camera>_<number>.pgm|png`, the first COUNT numbers), written as
    /// `<camera>_background.png`; warns when something moved during the frames.
    Background(background::Args),
    /// Compute occupancy maps from image files: in FRAMES, `<camera>_background.pgm|png` and
    /// `<camera>_<number>.pgm|png` for every camera of the site. Writes `map_<number>.png`, and
    /// with `--format` ROS map_server maps and wire frames. With a LUT that has plane records
    /// (`lutgen --planes`), also the obstacle map, `obstacles_<number>.png` (obstacle cells
    /// orange over the map; the rule with `freespace eval`'s default distances, on unfilled
    /// changes).
    Map(map::Args),
    /// Score the map on an annotated data set: floor, plane and obstacle maps of every frame,
    /// obstacles as detections matched to the annotated people (MODA, MODP, precision,
    /// recall), and the share of people with no obstacle near them; per-stage times.
    Eval(eval::Args),
    /// Capture from the site's V4L2 cameras (or replay a recording), map every frame group,
    /// write the maps and serve a live page on loopback; Ctrl-C stops.
    Live(live::Args),
    /// Render the demo scene into a recording (with backgrounds) for `freespace live --replay`
    /// on a machine without cameras.
    RecordDemo(record_demo::Args),
    /// The long-term map: tracking, heights, static layer, background adaptation on rendered
    /// sequences; prints every accuracy figure and writes layers, tracks and a ROS map.
    Longterm(longterm::Args),
    /// Measure the change tests (luminance, colour, shadow) on a hand-labelled CDnet sequence:
    /// per threshold, moving pixels detected, shadow pixels wrongly detected, precision and
    /// F-measure, and the shadow test against the luminance test; `--plot` draws the curves.
    ChangeEval(change_eval::Args),
    /// Measure the kernel: maps per second of every variant and decomposition for the paper's
    /// and other configurations, as ratios against the paper's literal loop and a plain read
    /// of the bytes touched; writes bench.json and tau.png. Use a release build.
    Bench(bench::Args),
    /// A capture node: map some cameras of a site (replaying a recording) and publish each
    /// map frame over MQTT, with a retained status and the last will `offline`.
    Node(node::Args),
    /// Forward a board's map frames (COBS-framed, from a serial device or a TCP stream) to its
    /// node topic over MQTT; bad frames are counted in its status, never published.
    Gateway(gateway::Args),
    /// Fuse the map frames of a site's nodes over MQTT into the site's map: group them, OR
    /// their evidence, publish the fused map, its obstacles and tracks, and a status naming
    /// every node.
    Fuse(fuse::Args),
    /// The end-to-end check of nodes and fuser on a real mosquitto with passwords and an ACL:
    /// fused maps and tracks against the single-process ones, a broker restart, a node killed,
    /// intruders, a stale LUT.
    FuseCheck(fuse_check::Args),
    /// Measure the fuser under load: simulated nodes on a real mosquitto (fused maps per
    /// second, latency, CPU) and its own cost per map for 8, 16, 32 nodes and three map sizes.
    /// Use a release build.
    FuseBench(fuse_bench::Args),
    /// Run the streaming kernel and the long-term layers on rendered demo frames for many
    /// frames (1,000,000 by default): allocations during the loop, peak memory, per-frame
    /// time's median and maximum. Use a release build.
    Soak(soak::Args),
    /// Write the firmware's data (small-node LUT, backgrounds, a replayed capture session and
    /// the map frames the device must send for it) into DIR (see `firmware/README.md`).
    ExportFirmware(firmware::ExportArgs),
    /// Compare the device's map frames with the host's, byte for byte (decodes both streams).
    CheckFrames(firmware::CheckArgs),
    /// Print the firmware's flash and static RAM from its ELF, the LUT and background bytes
    /// per camera, and the inner loop's instructions per pixel from the disassembly.
    Budget(firmware::BudgetArgs),
}

impl Command {
    /// Runs the subcommand.
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            Command::Demo(a) => demo::run(a),
            Command::Calibrate(a) => calibrate::run(a),
            Command::ImportCalib(a) => import_calib::run(a),
            Command::Lutgen(a) => lutgen::run(a),
            Command::Preview(a) => preview::run(a),
            Command::Background(a) => background::run(a),
            Command::Map(a) => map::run(a),
            Command::Eval(a) => eval::run(a),
            Command::Live(a) => live::run(a),
            Command::RecordDemo(a) => record_demo::run(a),
            Command::Longterm(a) => longterm::run(a),
            Command::ChangeEval(a) => change_eval::run(a),
            Command::Bench(a) => bench::run(a),
            Command::Node(a) => node::run(a),
            Command::Gateway(a) => gateway::run(a),
            Command::Fuse(a) => fuse::run(a),
            Command::FuseCheck(a) => fuse_check::run(a),
            Command::FuseBench(a) => fuse_bench::run(a),
            Command::Soak(a) => soak::run(a),
            Command::ExportFirmware(a) => firmware::run_export(a),
            Command::CheckFrames(a) => firmware::run_check(a),
            Command::Budget(a) => firmware::run_budget(a),
        }
    }
}
