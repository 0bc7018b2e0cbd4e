//! `freespace fuse-check`: nodes and fuser end to end on a real mosquitto, with faults.

use anyhow::{Context, Result};
use freespace_host::fleet::check::{CheckOptions, CheckReport};
use freespace_host::sim::demo;
use std::path::PathBuf;

/// Arguments of `freespace fuse-check`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Site file [default: the bundled luts/demo/site.toml; the recording is its scene].
    #[arg(long)]
    pub site: Option<PathBuf>,
    /// Frames of the recording the nodes replay (at least 6 s of them: the broker restart
    /// and the node kill both need room).
    #[arg(long, default_value_t = 60)]
    pub frames: u32,
    /// Its frame rate; the nodes replay at this speed.
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
    /// Working folder (broker configuration and log, recording, every process's log)
    /// [default: a temporary folder, removed at the end].
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Run node n2 as the firmware in QEMU (qemu-system-arm on PATH): the firmware ELF, built
    /// for the site (`freespace export-firmware SITE firmware/data`, then `cargo build
    /// --release` in firmware/: the small-node site luts/small/site.toml), its camera lines
    /// fed at the recording's pace and its UART read by `freespace gateway` [default: a
    /// simulated board, whose frames the host computes].
    #[arg(long, value_name = "ELF")]
    pub firmware: Option<PathBuf>,
    /// Print the figures as one JSON document on standard output.
    #[arg(long)]
    pub json: bool,
}

/// Runs the check and prints its figures; a failed figure exits with 1.
pub fn run(a: Args) -> Result<()> {
    let tmp = tempfile::tempdir().context("cannot create a temporary folder")?;
    let dir = a.dir.clone().unwrap_or_else(|| tmp.path().to_path_buf());
    let opts = CheckOptions {
        exe: std::env::current_exe().context("cannot find the freespace binary")?,
        site: a.site.unwrap_or_else(demo::default_site),
        frames: a.frames,
        fps: a.fps,
        dir: dir.clone(),
        firmware: a.firmware,
    };
    let r = freespace_host::fleet::check::run(&opts, &mut |l| eprintln!("{l}"))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        print_report(&r);
    }
    if r.failures.is_empty() {
        Ok(())
    } else {
        if a.dir.is_none() {
            // Keep the logs of a failed run.
            let kept = tmp.keep();
            eprintln!("logs kept in {}", kept.display());
        }
        Err(freespace_host::CheckFailed(format!("fuse-check: {}", r.failures.join("; "))).into())
    }
}

fn print_report(r: &CheckReport) {
    let nodes: Vec<String> = r
        .nodes
        .iter()
        .map(|(n, c)| format!("{n} ({})", c.join(",")))
        .collect();
    println!(
        "nodes: {} (n2 through freespace gateway: {})",
        nodes.join(", "),
        r.board
    );
    println!(
        "groups fused: {} of {} recorded ({} missing, {} twice)",
        r.fused,
        r.frames,
        r.missing.len(),
        r.duplicated.len()
    );
    println!(
        "equal to the single-process map of all cameras: {}",
        r.equal_all_cameras
    );
    if let Some((n, last)) = &r.killed {
        println!(
            "{n} killed after its frame {last}: {} later maps equal the map without its cameras ({} of them differ from the all-camera map); the fuser says {n} is {}",
            r.equal_without_killed,
            r.without_killed_differs,
            r.killed_reported.as_deref().unwrap_or("?")
        );
    }
    println!("maps that differ: {}", r.mismatched.len());
    let found: Vec<String> = r
        .tracks_objects_found
        .iter()
        .map(|(n, k)| format!("{n} {k}"))
        .collect();
    println!(
        "tracks records: {} on the topic ({} fused maps without one, {} unlike the fuser's file), {} in the fuser's file: {} equal to the long-term layers of one process on the same maps, {} differ; at most {} confirmed tracks in one; scene objects under a published obstacle, of {} records before the kill: {}",
        r.tracks_records,
        r.tracks_missing.len(),
        r.tracks_topic_differs.len(),
        r.tracks_file_records,
        r.tracks_equal,
        r.tracks_differ.len(),
        r.tracks_most_confirmed,
        r.tracks_records_before_kill,
        found.join(", ")
    );
    if let Some(p) = &r.page {
        let rows: Vec<String> = p.rows.iter().map(|(n, s)| format!("{n} {s}")).collect();
        println!(
            "fuser's page {} before the kill: {} (every node in its table: {}), map picture {}, {} of {} cells counted{}",
            p.url,
            rows.join(", "),
            if p.html_names_rows { "yes" } else { "no" },
            p.map_png.map_or("missing".to_string(), |(w, h)| format!("{w}x{h}")),
            p.cells,
            p.map_cells,
            p.error.as_ref().map_or(String::new(), |e| format!("; error: {e}"))
        );
    }
    for z in &r.zones {
        println!(
            "zone {}: states {} on its topic, {} from the same layers in one process; Home Assistant discovery config: {}",
            z.name,
            z.received.join(" -> "),
            z.expected.join(" -> "),
            if z.discovery { "yes" } else { "MISSING" }
        );
    }
    let rs = &r.restart;
    println!(
        "broker restarted: down {:.0} ms, every client back {:.0} ms after the stop, nodes' frames of one group within {:.0} ms; at the stop, fused maps seen up to group {} and every node's frames up to group {}; groups lost across the restart: {} {:?} (the fuser's lag, plus at most ceil((back + spread) x fps) + 1 = {}); frames dropped while disconnected: {:?}; retained statuses after it: {}",
        rs.down_ms,
        rs.back_ms,
        rs.spread_ms,
        rs.fused_before
            .map_or_else(|| "none".to_string(), |g| g.to_string()),
        rs.delivered_before
            .map_or_else(|| "none".to_string(), |g| g.to_string()),
        rs.lost.len(),
        rs.lost,
        rs.bound,
        rs.dropped_frames,
        rs.retained.len()
    );
    println!("wrong password: {}", r.wrong_password);
    println!(
        "forged frames under other nodes' topics: {} sent, {} reached the fuser ({} publishes denied in the broker's log)",
        r.forged_sent, r.forged_counted, r.broker_denied
    );
    let (t, c, w) = r.damaged_counted;
    println!(
        "damaged messages counted, none fused: {t} truncated, {c} corrupt, {w} of another map size"
    );
    println!(
        "stale-LUT node: {} frames rejected ({})",
        r.stale_rejected.0, r.stale_rejected.1
    );
    println!(
        "gateway for n2 (the board's link over TCP, noise injected): {} good frames read, {} published ({} dropped while the broker was away), {} bad frames counted; the link carried {} good and {} bad{}",
        r.gateway_counted.0,
        r.gateway_counted.1,
        r.restart.dropped_frames.get("n2").copied().unwrap_or(0),
        r.gateway_counted.2,
        r.board_served.frames,
        r.board_served.bad,
        if r.firmware_fed > 0 {
            format!("; {} groups of camera lines fed to the firmware", r.firmware_fed)
        } else {
            String::new()
        }
    );
    println!(
        "latency from a group's last node frame to its fused map: median {:.1} ms, p99 {:.1} ms",
        r.fuse_latency_ms.0, r.fuse_latency_ms.1
    );
    if r.failures.is_empty() {
        println!("fuse-check passed");
    }
}
