//! The fuser over MQTT: subscribes to every node of a site, feeds [`Fuser`] and publishes the
//! fused map frames (`freespace/<site>/map`), the obstacles and tracks of every fused map
//! (`freespace/<site>/tracks`), the site's zone states (`freespace/<site>/zone/<zone>/state`,
//! retained, see [`super::zones`]; with Home Assistant's discovery configs when asked) and its
//! retained status (`freespace/<site>/status`, last will `offline`).
//!
//! The tracks come from the long-term layers ([`crate::longterm::Pipeline::step_map`]) run on
//! the fused maps in the order they are published: one record per fused group, the record
//! `freespace longterm` writes to `tracks.jsonl` ([`crate::longterm::frame_value`]) with the
//! group added ([`tracks_record`]). Its `frame` counts the fused maps the layers have seen,
//! and velocities assume the recordings' [`crate::longterm::FPS`] groups a second. No heights:
//! the fuser has maps, not images. Uses `setup`, `longterm` and this module's parts.

use super::fuse::{FuseConfig, FusedMap, Fuser, Grouping};
use super::mqtt::{BrokerConfig, Event, Session, Will};
use super::status::{FuserStatus, State, OFFLINE};
use super::topics::{Incoming, NodeId, NodeTopic, Topics};
use super::zones::{self, ZoneTracker};
use crate::live::page;
use crate::longterm::{frame_value, Pipeline, PipelineOptions, SiteLuts};
use crate::setup::lutgen;
use crate::setup::site::Site;
use anyhow::{Context, Result};
use freespace_core::map::Cell;
use freespace_core::wire::{encode_frame, max_frame_len};
use freespace_luts::LutStack;
use rumqttc::QoS;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Everything the fuser needs.
#[derive(Debug, Clone)]
pub struct FuserOptions {
    /// The site file.
    pub site: PathBuf,
    /// The site's LUT (generated from the site when `None`): its site id is the one frames must carry.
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
    /// A file that gets every tracks record too, one JSON line each.
    pub tracks_file: Option<PathBuf>,
    /// Publish Home Assistant's discovery config of every zone under this prefix
    /// (`homeassistant`); `None`: zone states only.
    pub homeassistant: Option<String>,
    /// Serve the live page of the fused map on this loopback port (0: any free one); `None`:
    /// no page.
    pub page_port: Option<u16>,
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
    let lut = LutStack::parse(&lut_bytes)
        .context("LUT checked by site_lut")?
        .floor();
    let site_id = lut.site_id();
    let luts = SiteLuts {
        bytes: lut.as_bytes().to_vec(),
    };
    let mut layers = Pipeline::for_maps(&site, &luts, PipelineOptions::default())
        .context("the long-term layers of the fused maps")?;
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
    // Retained, so that Home Assistant finds the zones whenever it starts; again after every
    // reconnection, as a restarted broker without persistence has forgotten them.
    let publish_discovery = |s: &Session| {
        let Some(prefix) = &opts.homeassistant else {
            return;
        };
        for zone in &site.zones {
            let (topic, config) = zones::discovery(&topics, prefix, &zone.name);
            let _ = s
                .client
                .try_publish(topic, QoS::AtLeastOnce, true, config.to_string());
        }
    };
    publish_discovery(&session);
    let tracks_file = match &opts.tracks_file {
        Some(path) => Some((
            std::io::BufWriter::new(
                std::fs::File::create(path)
                    .with_context(|| format!("{}: cannot write", path.display()))?,
            ),
            path.clone(),
        )),
        None => None,
    };
    let page = match opts.page_port {
        Some(port) => {
            let nodes: Vec<String> = opts.nodes.iter().flatten().map(|n| n.to_string()).collect();
            let status = Arc::new(Mutex::new(page::Status::for_nodes(
                &site,
                format!("fused from the nodes on {}", session.url),
                lut.cell_count(),
                &nodes,
            )));
            let server = page::Server::start(port, status.clone())?;
            log(&format!("fused map page on http://{}/", server.addr()));
            Some((status, server))
        }
        None => None,
    };
    let mut out_topics = OutTopics {
        map: topics.site_map(),
        tracks: topics.site_tracks(),
        file: tracks_file,
        zones: ZoneTracker::new(&site),
        topics: topics.clone(),
        page: page.as_ref().map(|(s, _)| s.clone()),
        started: Instant::now(),
    };
    let mut out = vec![0u8; max_frame_len(lut.cell_count())];
    let mut last_status = Instant::now();
    let mut last_error: Option<String> = None;
    let tick = Duration::from_millis(20);
    while !stop.load(Ordering::Relaxed) {
        let mut changed = false;
        match session.events.recv_timeout(tick) {
            Ok(Event::Message { topic, payload, .. }) => match topics.classify(&topic) {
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
                publish_discovery(&session);
                out_topics.republish_zones(&session);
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
        publish_ready(&mut fuser, &mut layers, &session, &mut out_topics, &mut out)?;
        if changed || last_status.elapsed() >= opts.status_every {
            publish_status(&fuser, State::Online, last_error.clone());
            last_status = Instant::now();
        }
        if opts.until_all_offline && fuser.all_offline() {
            break;
        }
    }
    fuser.flush();
    publish_ready(&mut fuser, &mut layers, &session, &mut out_topics, &mut out)?;
    let status = fuser.status(State::Offline, Instant::now(), last_error);
    let body = serde_json::to_vec(&status).unwrap_or_default();
    let _ = session
        .client
        .try_publish(status_topic.clone(), QoS::AtLeastOnce, true, body);
    session.close();
    if let Some((_, server)) = page {
        server.stop();
    }
    Ok(status)
}

/// Where the fused maps and their tracks go.
struct OutTopics {
    map: String,
    tracks: String,
    /// The tracks file and its path, if any.
    file: Option<(std::io::BufWriter<std::fs::File>, PathBuf)>,
    /// The zones' states.
    zones: ZoneTracker,
    /// The site's topics (for the zones').
    topics: Topics,
    /// The live page's status, when it is served.
    page: Option<Arc<Mutex<page::Status>>>,
    /// When the fuser started (the page's map rate).
    started: Instant,
}

impl OutTopics {
    /// Publishes zone `name`'s state, retained.
    fn publish_zone(&self, session: &Session, name: &str, on: bool) {
        let _ = session.client.try_publish(
            zones::state_topic(&self.topics, name),
            QoS::AtLeastOnce,
            true,
            zones::state_payload(on),
        );
    }

    /// Publishes every decided zone state again (after a reconnection).
    fn republish_zones(&self, session: &Session) {
        for (name, on) in self.zones.states() {
            if let Some(on) = on {
                self.publish_zone(session, name, on);
            }
        }
    }
}

/// Publishes the fused maps that are ready, oldest first, each followed by its tracks record
/// (QoS 0: a map superseded by the next is not worth a retransmission).
fn publish_ready(
    fuser: &mut Fuser,
    layers: &mut Pipeline<'_>,
    session: &Session,
    topics: &mut OutTopics,
    out: &mut [u8],
) -> Result<()> {
    for fused in fuser.take_ready() {
        let n = encode_frame(&fused.meta, &fused.map, out).context("encoding the fused map")?;
        let _ = session
            .client
            .try_publish(&topics.map, QoS::AtMostOnce, false, out[..n].to_vec());
        layers
            .step_map(&fused.map)
            .context("the long-term layers of a fused map")?;
        let record = tracks_record(layers, &fused).to_string();
        if let Some((f, path)) = &mut topics.file {
            use std::io::Write as _;
            writeln!(f, "{record}")
                .and_then(|()| f.flush())
                .with_context(|| format!("{}: cannot write", path.display()))?;
        }
        let _ = session
            .client
            .try_publish(&topics.tracks, QoS::AtMostOnce, false, record);
        if let Some(page) = &topics.page {
            show(page, fuser, &fused, topics.started);
        }
        if !topics.zones.is_empty() {
            let cells = (0..layers.obstacles().len()).flat_map(|k| layers.obstacle_cells(k));
            for change in topics.zones.update(cells, fused.meta.timestamp_us) {
                topics.publish_zone(session, &change.name, change.on);
            }
        }
    }
    Ok(())
}

/// The tracks record of a fused group after `layers` has taken its map: the record of
/// `tracks.jsonl` ([`frame_value`]) plus `group` (the group's sequence number),
/// `timestamp_us` (its earliest capture time), `nodes` (whose frames are in it) and `missing`
/// (the expected nodes whose frames are not).
pub fn tracks_record(layers: &Pipeline<'_>, fused: &FusedMap) -> serde_json::Value {
    let mut v = frame_value(layers);
    if let Some(o) = v.as_object_mut() {
        let names = |ids: &[NodeId]| -> Vec<String> { ids.iter().map(|n| n.to_string()).collect() };
        o.insert("group".into(), fused.meta.seq.into());
        o.insert("timestamp_us".into(), fused.meta.timestamp_us.into());
        o.insert("nodes".into(), names(&fused.nodes).into());
        o.insert("missing".into(), names(&fused.missing).into());
    }
    v
}

/// The keys [`tracks_record`] adds to the record of `tracks.jsonl`.
pub const GROUP_KEYS: [&str; 4] = ["group", "timestamp_us", "nodes", "missing"];

/// Puts fused map `fused` on the live page: its counts and picture, and one row per node with
/// its state, frames fused, groups missed and why it is offline or rejected.
fn show(page: &Mutex<page::Status>, fuser: &Fuser, fused: &FusedMap, started: Instant) {
    let mut png = std::io::Cursor::new(Vec::new());
    let scale = (640 / fused.map.cols().max(1)).clamp(1, 4);
    let _ = crate::io::picture::map_image(&fused.map, scale)
        .write_to(&mut png, image::ImageFormat::Png);
    let status = fuser.status(State::Online, Instant::now(), None);
    let mut st = page.lock().unwrap_or_else(|e| e.into_inner());
    st.frame = u64::from(fused.meta.seq);
    st.free = fused.map.count(Cell::Free);
    st.occupied = fused.map.count(Cell::Occupied);
    st.unknown = fused.map.count(Cell::Unknown);
    st.maps_per_second = status.groups as f64 / started.elapsed().as_secs_f64().max(1e-9);
    st.map_png = Arc::new(png.into_inner());
    st.cameras = status
        .nodes
        .iter()
        .map(|(id, n)| page::CameraStatus {
            name: id.clone(),
            state: n.state.clone(),
            detail: n.reason.clone().unwrap_or_default(),
            frames: n.fused,
            missed: n.missed_groups,
        })
        .collect();
}
