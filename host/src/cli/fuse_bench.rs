//! `freespace fuse-bench`: the fuser under load (simulated nodes on a real mosquitto) and the
//! fuser's own cost per map as nodes and cells grow.

use anyhow::{Context, Result};
use freespace_host::fleet::load::LoadOptions;
use freespace_host::sim::demo;
use std::path::PathBuf;

/// Arguments of `freespace fuse-bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Site file [default: the bundled luts/demo/site.toml]; its grid is the maps' size.
    #[arg(long)]
    pub site: Option<PathBuf>,
    /// Simulated node counts, one run each.
    #[arg(long, value_delimiter = ',', default_value = "8,16,32")]
    pub nodes: Vec<usize>,
    /// Groups per run.
    #[arg(long, default_value_t = 100)]
    pub groups: u32,
    /// Groups per second the nodes send.
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
    /// Print the figures as one JSON document on standard output.
    #[arg(long)]
    pub json: bool,
}

/// Runs the benchmark and prints its figures (use a release build).
pub fn run(a: Args) -> Result<()> {
    let tmp = tempfile::tempdir().context("cannot create a temporary folder")?;
    let opts = LoadOptions {
        exe: std::env::current_exe().context("cannot find the freespace binary")?,
        site: a.site.unwrap_or_else(demo::default_site),
        nodes: a.nodes,
        groups: a.groups,
        fps: a.fps,
        dir: tmp.path().to_path_buf(),
    };
    let r = freespace_host::fleet::load::run(&opts, &mut |l| eprintln!("{l}"))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!("on mosquitto (loopback, one fuser process, simulated nodes in one process):");
    println!("nodes  cells  groups  fused  maps/s  latency median  p99 ms  fuser CPU %  broker CPU %  fuser ms/map");
    for b in &r.broker {
        println!(
            "{:>5}  {:>5}  {:>6}  {:>5}  {:>6.1}  {:>14.1}  {:>6.1}  {:>11.1}  {:>12.1}  {:>12.2}",
            b.nodes,
            b.cells,
            b.groups,
            b.fused,
            b.maps_per_second,
            b.latency_ms.0,
            b.latency_ms.1,
            b.cpu_percent.0,
            b.cpu_percent.1,
            b.fuser_ms_per_map
        );
    }
    println!(
        "the fuser's own cost in process (decode every node's frame, OR, encode the fused map):"
    );
    println!("nodes   cells  us/map  us/map/node");
    for c in &r.cost {
        println!(
            "{:>5}  {:>6}  {:>6.0}  {:>11.1}",
            c.nodes,
            c.cells,
            c.us_per_map,
            c.us_per_map / c.nodes as f64
        );
    }
    Ok(())
}
