//! `freespace fuse`: the fuser of a site's nodes over MQTT.

use super::node::MqttArgs;
use anyhow::{Context, Result};
use freespace_host::fleet::fuse::Grouping;
use freespace_host::fleet::fuser::FuserOptions;
use freespace_host::fleet::topics::NodeId;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Arguments of `freespace fuse`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The site file (TOML).
    pub site: PathBuf,
    #[command(flatten)]
    pub mqtt: MqttArgs,
    /// The site's LUT from `freespace lutgen` [default: generated from the site]; its CRC is
    /// the site id the nodes' frames must carry.
    #[arg(long)]
    pub lut: Option<PathBuf>,
    /// The site's nodes; frames of other nodes are rejected [default: every node that sends
    /// frames of the site].
    #[arg(long, value_delimiter = ',', value_name = "IDS")]
    pub nodes: Option<Vec<String>>,
    /// Group frames by capture timestamp within this window (microseconds; half a frame
    /// period suits) instead of by sequence number; the nodes' clocks must agree (NTP, PTP).
    #[arg(long, value_name = "US")]
    pub by_timestamp: Option<u64>,
    /// Milliseconds a group waits for missing nodes after its first frame.
    #[arg(long, default_value_t = 500)]
    pub group_timeout_ms: u64,
    /// Milliseconds without a message after which a node is offline.
    #[arg(long, default_value_t = 3000)]
    pub node_timeout_ms: u64,
    /// Milliseconds between status updates.
    #[arg(long, default_value_t = 1000)]
    pub status_every_ms: u64,
    /// Stop once every node heard of is offline.
    #[arg(long)]
    pub until_all_offline: bool,
    /// Also write every tracks record to this file, one JSON line per fused map (the lines of
    /// the tracks topic, whether or not the broker is reachable).
    #[arg(long, value_name = "FILE")]
    pub tracks_file: Option<PathBuf>,
    /// Publish Home Assistant's MQTT discovery config of every zone of the site (retained,
    /// under PREFIX/binary_sensor/), so that each appears as an occupancy sensor
    #[arg(long, value_name = "PREFIX", num_args = 0..=1, default_missing_value = "homeassistant")]
    pub homeassistant: Option<String>,
    /// Serve the live page of the fused map (one status line per node) on this loopback port;
    /// 0 picks a free one (the URL is printed)
    #[arg(long, value_name = "PORT")]
    pub page_port: Option<u16>,
}

/// Runs the fuser until Ctrl-C (or every node is offline, with `--until-all-offline`).
pub fn run(a: Args) -> Result<()> {
    let nodes = match a.nodes {
        Some(list) => Some(
            list.iter()
                .map(|n| NodeId::new(n))
                .collect::<Result<Vec<_>, _>>()?,
        ),
        None => None,
    };
    if let Some(p) = &a.homeassistant {
        if p.is_empty() || p.contains(['+', '#']) || p.starts_with('/') || p.ends_with('/') {
            anyhow::bail!(
                "--homeassistant `{p}`: a discovery prefix is one or more topic levels, without `+`, `#` or a leading or trailing `/` (Home Assistant's default: homeassistant)"
            );
        }
    }
    let opts = FuserOptions {
        site: a.site,
        lut: a.lut,
        broker: a.mqtt.broker()?,
        grouping: match a.by_timestamp {
            Some(window_us) => Grouping::Timestamp { window_us },
            None => Grouping::Sequence,
        },
        group_timeout: Duration::from_millis(a.group_timeout_ms),
        node_timeout: Duration::from_millis(a.node_timeout_ms),
        nodes,
        status_every: Duration::from_millis(a.status_every_ms),
        until_all_offline: a.until_all_offline,
        tracks_file: a.tracks_file,
        homeassistant: a.homeassistant,
        page_port: a.page_port,
        connect_timeout: Duration::from_secs(a.mqtt.connect_timeout),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;
    let s = freespace_host::fleet::fuser::run(&opts, &stop, &mut |l| eprintln!("{l}"))?;
    eprintln!(
        "{} fused maps ({} with every node), {:.1} maps/s",
        s.groups, s.complete, s.maps_per_second
    );
    for (id, n) in &s.nodes {
        eprintln!(
            "  {id}: {} ({}), {} fused, {} late, {} other site, {} wrong size, {} truncated, {} corrupt, {} groups missed",
            n.state,
            n.reason.as_deref().unwrap_or("-"),
            n.fused,
            n.late,
            n.other_site,
            n.wrong_size,
            n.truncated,
            n.corrupt,
            n.missed_groups
        );
    }
    Ok(())
}
