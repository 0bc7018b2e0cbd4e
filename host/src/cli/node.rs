//! `freespace node`: a capture node that maps some cameras of a site and publishes each map
//! frame over MQTT; also the broker options every MQTT subcommand shares.

use anyhow::{Context, Result};
use freespace_host::fleet::mqtt::{BrokerConfig, BrokerUrl, Credentials, PASSWORD_ENV};
use freespace_host::fleet::node::NodeOptions;
use freespace_host::fleet::topics::NodeId;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// How to reach the broker (shared by `node` and `fuse`).
#[derive(Debug, Clone, clap::Args)]
pub struct MqttArgs {
    /// The broker: mqtt://HOST:PORT, or mqtts://HOST:PORT with --mqtt-ca.
    #[arg(long, value_name = "URL")]
    pub mqtt: String,
    /// The broker user; the password comes from the FREESPACE_MQTT_PASSWORD environment
    /// variable or from --mqtt-password-file, never from the command line.
    #[arg(long, value_name = "USER")]
    pub mqtt_user: Option<String>,
    /// A file whose first line is the broker password.
    #[arg(long, value_name = "FILE", requires = "mqtt_user")]
    pub mqtt_password_file: Option<PathBuf>,
    /// The broker's CA certificate (PEM) for mqtts:// (builds with the `tls` feature).
    #[arg(long, value_name = "FILE")]
    pub mqtt_ca: Option<PathBuf>,
    /// Seconds to wait for the first connection to the broker.
    #[arg(long, default_value_t = 10)]
    pub connect_timeout: u64,
}

impl MqttArgs {
    /// The broker's configuration.
    pub fn broker(&self) -> Result<BrokerConfig> {
        Ok(BrokerConfig {
            url: BrokerUrl::parse(&self.mqtt)?,
            credentials: Credentials::resolve(
                self.mqtt_user.as_deref(),
                self.mqtt_password_file.as_deref(),
                std::env::var(PASSWORD_ENV).ok(),
            )?,
            ca: self.mqtt_ca.clone(),
        })
    }
}

/// Arguments of `freespace node`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The site file (TOML).
    pub site: PathBuf,
    /// The node's id: letters, digits, `-` and `_` (one MQTT topic level).
    #[arg(long, value_name = "ID")]
    pub node_id: String,
    /// The site cameras this node maps, by name.
    #[arg(long, value_delimiter = ',', required = true, value_name = "NAMES")]
    pub cameras: Vec<String>,
    #[command(flatten)]
    pub mqtt: MqttArgs,
    /// The recording to replay (from `freespace record-demo` or `freespace live --record`).
    #[arg(long, value_name = "DIR")]
    pub replay: PathBuf,
    /// Folder of `<camera>_background.png|pgm` [default: the recording's folder].
    #[arg(long, value_name = "DIR")]
    pub backgrounds: Option<PathBuf>,
    /// Replay as fast as possible instead of at the recorded speed.
    #[arg(long)]
    pub fast: bool,
    /// The site's LUT from `freespace lutgen` [default: generated from the site].
    #[arg(long)]
    pub lut: Option<PathBuf>,
    /// Stop after N map frames.
    #[arg(long)]
    pub frames: Option<u64>,
}

/// Runs the node until the recording ends or Ctrl-C.
pub fn run(a: Args) -> Result<()> {
    let opts = NodeOptions {
        site: a.site,
        lut: a.lut,
        node: NodeId::new(&a.node_id)?,
        cameras: a.cameras,
        broker: a.mqtt.broker()?,
        replay: a.replay,
        backgrounds: a.backgrounds,
        fast: a.fast,
        frames: a.frames,
        connect_timeout: Duration::from_secs(a.mqtt.connect_timeout),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;
    let s = freespace_host::fleet::node::run(&opts, &stop, &mut |l| eprintln!("{l}"))?;
    let st = &s.status;
    eprintln!(
        "node {}: {} map frames, {} published, {} dropped, {:.1} maps/s",
        st.node, st.frames, st.published, st.dropped, st.fps
    );
    Ok(())
}
