//! The fuser over MQTT: subscribes to every node of a site, feeds [`Fuser`] and publishes the
//! fused map frames (`freespace/<site>/map`) and its retained status
//! (`freespace/<site>/status`, last will `offline`). Uses `setup` and this module's parts.

use super::fuse::{FuseConfig, Fuser, Grouping};
use super::mqtt::{BrokerConfig, Event, Session, Will};
use super::status::{FuserStatus, State, OFFLINE};
use super::topics::{Incoming, NodeId, NodeTopic, Topics};
use crate::setup::lutgen;
use crate::setup::site::Site;
use anyhow::{Context, Result};
use freespace_core::wire::{encode_frame, max_frame_len};
use freespace_luts::LutStack;
use rumqttc::QoS;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Everything the fuser needs.
#[derive(Debug, Clone)]
pub struct FuserOptions {
    /// The site file.
    pub site: PathBuf,
    /// The site's LUT (generated from the site when `None`): its CRC is the site id.
    pub lut: Option<PathBuf>,
    /// The broker.
    pub broker: BrokerConfig,
    /// How frames are grouped.
    pub grouping: Grouping,
    /// How long a group waits for missing nodes.
    pub group_timeout: Duration,
    /// A node not heard from for this long is offline.
    pub node_timeout: Duration,
    /// The site's nodes, when fixed.
    pub nodes: Option<Vec<NodeId>>,
    /// How often the status is republished.
    pub status_every: Duration,
    /// Stop once every node heard of is offline.
    pub until_all_offline: bool,
    /// How long to wait for the first connection.
    pub connect_timeout: Duration,
}

/// Runs the fuser until `stop` is set (or, with `until_all_offline`, every node is offline).
/// Returns its final status. `log` gets node state changes and connection events. Set-up, the
/// loop and the clean stop are one function because they share the session and the status.
pub fn run(
    opts: &FuserOptions,
    stop: &AtomicBool,
    log: &mut dyn FnMut(&str),
) -> Result<FuserStatus> {
    let site = Site::load(&opts.site)?;
    let topics = Topics::new(&site.name)
        .with_context(|| format!("{}: the site's name", opts.site.display()))?;
    let lut_bytes = lutgen::site_lut(&site, opts.lut.as_deref(), <dyn crate::Progress>::none())?;
    let site_id = crate::firmware::export::site_id(&lut_bytes);
    let lut = LutStack::parse(&lut_bytes)
        .context("LUT checked by site_lut")?
        .floor();
    let mut fuser = Fuser::new(
        FuseConfig {
            site: site.name.clone(),
            site_id,
            cols: lut.cols(),
            rows: lut.rows(),
            grouping: opts.grouping,
            group_timeout: opts.group_timeout,
            node_timeout: opts.node_timeout,
            nodes: opts.nodes.clone(),
        },
        Instant::now(),
    );
    let status_topic = topics.site_status();
    let session = Session::start(
        &opts.broker,
        &format!("freespace-fuser-{}-{}", site.name, std::process::id()),
        Some(Will {
            topic: status_topic.clone(),
            payload: OFFLINE.as_bytes().to_vec(),
        }),
    )?;
    session.wait_connected(opts.connect_timeout, log)?;
    let subscribe = |s: &Session| {
        let _ = s.client.subscribe(topics.all_node_maps(), QoS::AtMostOnce);
        let _ = s
            .client
            .subscribe(topics.all_node_status(), QoS::AtLeastOnce);
    };
    subscribe(&session);
    log(&format!(
        "fusing site {} (id {site_id:#010x}) on {}",
        site.name, session.url
    ));
    let publish_status = |f: &Fuser, state: State, err: Option<String>| {
        let body = serde_json::to_vec(&f.status(state, Instant::now(), err)).unwrap_or_default();
        let _ = session
            .client
            .try_publish(status_topic.clone(), QoS::AtLeastOnce, true, body);
    };
    publish_status(&fuser, State::Online, None);
    let map_topic = topics.site_map();
    let mut out = vec![0u8; max_frame_len(lut.cell_count())];
    let mut last_status = Instant::now();
    let mut last_error: Option<String> = None;
    let tick = Duration::from_millis(20);
    while !stop.load(Ordering::Relaxed) {
        let mut changed = false;
        match session.events.recv_timeout(tick) {
            Ok(Event::Message { topic, payload }) => match topics.classify(&topic) {
                Incoming::Node(id, NodeTopic::Map) => fuser.frame(&id, &payload, Instant::now()),
                Incoming::Node(id, NodeTopic::Status) => {
                    fuser.status_message(&id, &payload, Instant::now())
                }
                Incoming::BadNodeId(id) => {
                    fuser.bad_node_id();
                    log(&format!(
                        "message under a node topic with an invalid id `{id}`, dropped"
                    ));
                }
                Incoming::Other => {}
            },
            Ok(Event::Connected) => {
                log(&format!("reconnected to {}", session.url));
                // A clean session forgets subscriptions.
                subscribe(&session);
                changed = true;
            }
            Ok(Event::Refused(e) | Event::Error(e)) => {
                let e = format!("{}: {e}", session.url);
                if last_error.as_ref() != Some(&e) {
                    log(&format!("{e}; retrying"));
                }
                last_error = Some(e);
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        }
        fuser.tick(Instant::now());
        for n in fuser.take_notices() {
            log(&n.to_string());
            changed = true;
        }
        publish_ready(&mut fuser, &session, &map_topic, &mut out)?;
        if changed || last_status.elapsed() >= opts.status_every {
            publish_status(&fuser, State::Online, last_error.clone());
            last_status = Instant::now();
        }
        if opts.until_all_offline && fuser.all_offline() {
            break;
        }
    }
    fuser.flush();
    publish_ready(&mut fuser, &session, &map_topic, &mut out)?;
    let status = fuser.status(State::Offline, Instant::now(), last_error);
    let body = serde_json::to_vec(&status).unwrap_or_default();
    let _ = session
        .client
        .try_publish(status_topic.clone(), QoS::AtLeastOnce, true, body);
    session.close();
    Ok(status)
}

/// Publishes the fused maps that are ready, oldest first (QoS 0: a map superseded by the next
/// is not worth a retransmission).
fn publish_ready(fuser: &mut Fuser, session: &Session, topic: &str, out: &mut [u8]) -> Result<()> {
    for fused in fuser.take_ready() {
        let n = encode_frame(&fused.meta, &fused.map, out).context("encoding the fused map")?;
        let _ = session
            .client
            .try_publish(topic, QoS::AtMostOnce, false, out[..n].to_vec());
    }
    Ok(())
}
