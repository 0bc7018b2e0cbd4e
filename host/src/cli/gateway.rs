//! `freespace gateway`: a board's UART (or a TCP stream) of map frames to its node topic.

use super::node::MqttArgs;
use anyhow::{Context, Result};
use freespace_host::fleet::gateway::{GatewayOptions, LinkSource};
use freespace_host::fleet::topics::NodeId;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Arguments of `freespace gateway`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The board's link: a serial device (set its speed first: `stty -F DEV 115200 raw`) or
    /// tcp:HOST:PORT.
    #[arg(long, value_name = "PATH|tcp:HOST:PORT")]
    pub serial: String,
    /// The site's name (the `name` of its site file; the topics' second level).
    #[arg(long, value_name = "NAME")]
    pub site: String,
    /// The node id the board's frames are published as.
    #[arg(long, value_name = "ID")]
    pub node_id: String,
    #[command(flatten)]
    pub mqtt: MqttArgs,
}

/// Forwards good frames until the link ends or Ctrl-C, then prints the counts.
pub fn run(a: Args) -> Result<()> {
    let opts = GatewayOptions {
        link: LinkSource::parse(&a.serial),
        site: a.site,
        node: NodeId::new(&a.node_id)?,
        broker: a.mqtt.broker()?,
        connect_timeout: Duration::from_secs(a.mqtt.connect_timeout),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;
    let s = freespace_host::fleet::gateway::run(&opts, &stop, &mut |l| eprintln!("{l}"))?;
    eprintln!(
        "gateway {}: {} bytes, {} good frames ({} published, {} dropped), bad frames: {} truncated, {} corrupt, {} too long",
        s.node, s.bytes, s.frames, s.published, s.dropped, s.truncated, s.corrupt, s.overflow
    );
    Ok(())
}
