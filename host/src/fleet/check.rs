//! The end-to-end check of nodes and fuser (`freespace fuse-check`): a real mosquitto with a
//! password file and an ACL, the site's cameras split over three nodes (two `freespace node`
//! processes replaying one recording at its recorded speed, and a board behind `freespace
//! gateway`: the firmware in QEMU fed the same recording's lines, or a simulated board, see
//! [`super::board`]), one `freespace fuse`, and faults:
//!
//! - the broker is stopped (SIGKILL) a quarter of the way in and started again 0.7 s later on
//!   the same port with the same configuration: the nodes, the gateway and the fuser reconnect
//!   through their sessions' event loops and publish their retained statuses again (a new
//!   subscriber must get them all), the groups lost across it (never fused, or fused without
//!   a node) must stay within [`RestartReport`]'s bound, and the maps after it must equal the
//!   single-process maps again;
//! - the last node is killed (SIGKILL) once half of its frames have come: from the group after its last frame on, the
//!   fused map must equal the map of the other nodes' cameras, and the fuser must name it
//!   offline (its last will);
//! - a client with a wrong password is refused;
//! - a node's credentials used to publish under another node's topic and under an unknown
//!   node's topic (all-free maps, which would show in every fused map): the ACL drops them;
//! - damaged messages under the node's own topic (truncated, corrupted, another map size):
//!   counted by the fuser under that node, never fused;
//! - a fourth node with another site's LUT: rejected by name.
//!
//! Every fused map is compared, cell for cell, with the map one process computes from all
//! the cameras of the same recorded frames (the fast kernel), or, after the kill, with the map
//! of the remaining cameras (their evidence, camera by camera). Every fused map must come with
//! its record on the tracks topic, equal to the record the long-term layers of one process
//! ([`crate::longterm::Pipeline::step_map`]) give for the same maps in the same order, and the
//! scene's objects must be under the published obstacles. The fuser writes its records to a
//! file too: the checker follows every one of them (the topic's QoS 0 messages published
//! while a client is away are lost) and compares those the topic brought with the file's.
//!
//! Uses `broker.rs`, the session, `io::recording`, `setup::lutgen`, `longterm`, `sim::scene`
//! and core's kernel, evidence and wire.

use super::broker::{Access, TestBroker, User};
use super::gateway::GatewayStatus;
use super::mqtt::{BrokerConfig, BrokerUrl, Credentials, Event, Session, PASSWORD_ENV};
use super::status::{FuserStatus, NodeStatus};
use super::topics::{Incoming, NodeId, NodeTopic, Topics};
use super::zones::HOMEASSISTANT_PREFIX;
use crate::io::recording::{render_demo, Replay};
use crate::setup::lutgen;
use crate::setup::site::Site;
use anyhow::{bail, Context, Result};
use freespace_core::camera::{Camera, CameraParams};
use freespace_core::map::{Cell, OccupancyMap};
use freespace_core::wire::{encode_frame, max_frame_len, FrameMeta, MapFrame};
use freespace_luts::LutStack;
use rumqttc::QoS;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use verdict::{compare, judge};

#[path = "check_verdict.rs"]
mod verdict;

/// What the check runs.
#[derive(Debug, Clone)]
pub struct CheckOptions {
    /// The `freespace` binary that runs the nodes and the fuser.
    pub exe: PathBuf,
    /// The site (the demo site: the recording is rendered from its scene).
    pub site: PathBuf,
    /// Frames of the recording.
    pub frames: u32,
    /// Its frame rate (the nodes replay at this speed).
    pub fps: f64,
    /// Working folder (broker files, recording, logs).
    pub dir: PathBuf,
    /// The firmware ELF that maps node [`GATEWAY_NODE`]'s cameras in QEMU, built for the site;
    /// `None` for a simulated board (the host computes its frames).
    pub firmware: Option<PathBuf>,
}

/// The figures of a run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct CheckReport {
    /// Nodes and their cameras.
    pub nodes: Vec<(String, Vec<String>)>,
    /// Groups in the recording.
    pub frames: u32,
    /// Fused maps received.
    pub fused: usize,
    /// Fused maps equal to the single-process map of all cameras (groups up to the kill).
    pub equal_all_cameras: usize,
    /// Fused maps after the kill equal to the map of the remaining nodes' cameras.
    pub equal_without_killed: usize,
    /// Of those, maps that differ from the all-camera map: the killed node's cells went
    /// unknown or occupied.
    pub without_killed_differs: usize,
    /// Sequence numbers of fused maps that equal neither as they should.
    pub mismatched: Vec<u32>,
    /// Sequence numbers fused more than once, or not at all.
    pub duplicated: Vec<u32>,
    /// Sequence numbers never fused.
    pub missing: Vec<u32>,
    /// The killed node and its last frame's sequence number.
    pub killed: Option<(String, u32)>,
    /// How the fuser reported the killed node: state and reason.
    pub killed_reported: Option<String>,
    /// The wrong password's outcome.
    pub wrong_password: String,
    /// Forged frames sent under other nodes' topics.
    pub forged_sent: u64,
    /// Of those, frames the fuser counted for the forged topics' nodes beyond their own.
    pub forged_counted: u64,
    /// Messages the broker denied (its log's "Denied PUBLISH" lines).
    pub broker_denied: usize,
    /// Damaged messages counted by the fuser: truncated, corrupt, wrong size.
    pub damaged_counted: (u64, u64, u64),
    /// Frames of the stale-LUT node rejected, and the fuser's reason.
    pub stale_rejected: (u64, String),
    /// Latency from the last node frame of a group to its fused map, at the checker: median
    /// and 99th percentile, milliseconds.
    pub fuse_latency_ms: (f64, f64),
    /// Tracks records received on `freespace/<site>/tracks`.
    pub tracks_records: usize,
    /// Records of the fuser's file equal to what the long-term layers of one process compute
    /// from the single-process maps of the same groups, in the same order.
    pub tracks_equal: usize,
    /// Groups whose tracks record differs from that.
    pub tracks_differ: Vec<u32>,
    /// Fused groups whose tracks record never came.
    pub tracks_missing: Vec<u32>,
    /// Records in the fuser's tracks file (every record it made, those the broker lost too).
    pub tracks_file_records: usize,
    /// Groups whose record on the topic differs from the one in the fuser's file.
    pub tracks_topic_differs: Vec<u32>,
    /// The scene's obstacles and in how many of the fuser's records before the kill a
    /// published obstacle overlaps their footprint (all but two are expected).
    pub tracks_objects_found: Vec<(String, usize)>,
    /// Records before the kill (the base of `tracks_objects_found`).
    pub tracks_records_before_kill: usize,
    /// The most confirmed tracks in one record.
    pub tracks_most_confirmed: usize,
    /// Per zone of the site: the states its topic brought (repeats folded), and those the
    /// same layers of one process give for the fuser's records, in order.
    pub zones: Vec<ZoneReport>,
    /// The fuser's live page as fetched just before the kill.
    pub page: Option<PageReport>,
    /// Groups fused without every node that was online (their maps equal the single-process
    /// map of the nodes they name).
    pub partial: Vec<u32>,
    /// The board behind the gateway: the firmware in QEMU, or a simulated one.
    pub board: String,
    /// What the board's link carried to the gateway: good and bad frames.
    pub board_served: super::board::Served,
    /// Groups of camera lines fed to the firmware (0 for a simulated board).
    pub firmware_fed: u32,
    /// What the gateway counted: good frames, published, bad frames.
    pub gateway_counted: (u64, u64, u64),
    /// The broker's restart.
    pub restart: RestartReport,
    /// Late and duplicate frames counted for the nodes whose topics were forged, in the
    /// fuser's last status before the restart (the forged frames were sent before it) and in
    /// its last status of all (with the frames that came late across the restart).
    pub late_before_restart: u64,
    /// See `late_before_restart`.
    pub late_at_end: u64,
    /// What failed, in words; empty when the check passed.
    pub failures: Vec<String>,
}

/// The broker restart of the check: when it happened, how long every client took to come
/// back, and the groups lost across it against their bound.
///
/// The bound: a group is lost when one of its node frames is published while its node is
/// disconnected, on its way at the stop, or before the fuser has subscribed again. The nodes
/// publish the frames of one group within `spread` of each other, and every client is back
/// `back` after the stop, so the first node frames of the groups lost lie in an interval of
/// `back + spread` (plus the frame on its way at the stop); at `fps` groups a second that is at
/// most `ceil((back + spread) x fps) + 1` groups, all after the last group every node had
/// delivered before the stop.
///
/// The check sees the nodes' frames as one subscriber and the fuser is another: the broker's
/// copies of a frame to the two are not sent at one instant, and the fuser's map of a group
/// goes back through the broker. So the groups after the last fused map the check had received
/// at the stop, up to the last group every node had delivered, may be lost too (the fuser's
/// lag at the stop); the window of groups that may be lost starts after that map.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RestartReport {
    /// Whether the broker was restarted.
    pub done: bool,
    /// The highest sequence number each node had delivered when the broker stopped.
    pub last_before: BTreeMap<String, u32>,
    /// The highest group whose fused map the check had received when the broker stopped.
    pub fused_before: Option<u32>,
    /// The last group every node of the site had delivered when the broker stopped (the
    /// lowest of `last_before` over the site's nodes): the bound on the groups lost counts
    /// from it. `None` when a node had delivered nothing.
    pub delivered_before: Option<u32>,
    /// The first sequence number each node delivered after the restart.
    pub first_after: BTreeMap<String, u32>,
    /// Milliseconds from the stop until the broker accepted connections again.
    pub down_ms: f64,
    /// Milliseconds from the stop until every client (the fuser and each node) had published
    /// its status again.
    pub back_ms: f64,
    /// The largest time between the first and the last node frame of one group before the
    /// stop, milliseconds.
    pub spread_ms: f64,
    /// Groups lost across the restart: never fused, or fused without a node.
    pub lost: Vec<u32>,
    /// The most groups that may be lost (see the type's documentation).
    pub bound: u32,
    /// The status topics a new subscriber received as retained messages after the restart.
    pub retained: Vec<String>,
    /// Frames the nodes (and the gateway) dropped while disconnected, by their statuses.
    pub dropped_frames: BTreeMap<String, u64>,
}

fn password(user: &str) -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let mut h: u64 = 0xcbf29ce484222325;
    for b in user
        .bytes()
        .chain(t.to_le_bytes())
        .chain(std::process::id().to_le_bytes())
    {
        h = (h ^ b as u64).wrapping_mul(0x100000001b3);
    }
    format!("{h:016x}")
}

/// The users of the check's broker: the fuser, the checker (reads everything), one per node.
fn users(site: &str, nodes: &[&str]) -> Vec<User> {
    let base = format!("freespace/{site}");
    let mut out = vec![
        User {
            name: "fuser".into(),
            password: password("fuser"),
            acl: vec![
                (Access::Read, format!("{base}/node/#")),
                (Access::Write, format!("{base}/map")),
                (Access::Write, format!("{base}/status")),
                (Access::Write, format!("{base}/tracks")),
                (Access::Write, format!("{base}/zone/#")),
                (
                    Access::Write,
                    format!("{HOMEASSISTANT_PREFIX}/binary_sensor/freespace_{site}/#"),
                ),
            ],
        },
        User {
            name: "checker".into(),
            password: password("checker"),
            acl: vec![
                (Access::Read, format!("{base}/#")),
                (Access::Read, format!("{HOMEASSISTANT_PREFIX}/#")),
            ],
        },
    ];
    for n in nodes {
        out.push(User {
            name: n.to_string(),
            password: password(n),
            acl: vec![(Access::Write, format!("{base}/node/{n}/#"))],
        });
    }
    out
}

/// Splits the site's cameras over three nodes in order (n1 the first share, ...).
fn split(site: &Site) -> Vec<(String, Vec<usize>)> {
    let n = site.cameras.len();
    let parts = 3.min(n);
    (0..parts)
        .map(|k| {
            let cams = (0..n).filter(|i| i * parts / n == k).collect();
            (format!("n{}", k + 1), cams)
        })
        .collect()
}

struct Procs {
    children: Vec<(String, Child)>,
}

impl Drop for Procs {
    fn drop(&mut self) {
        for (_, c) in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn spawn(exe: &Path, args: &[String], password: &str, log: &Path) -> Result<Child> {
    let f =
        std::fs::File::create(log).with_context(|| format!("{}: cannot write", log.display()))?;
    Command::new(exe)
        .args(args)
        .env(PASSWORD_ENV, password)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(f)
        .spawn()
        .with_context(|| format!("{}: cannot start", exe.display()))
}

/// What the checker's subscription collected.
#[derive(Default)]
struct Seen {
    fused: BTreeMap<u32, Vec<(Vec<u8>, Instant)>>,
    node_seqs: BTreeMap<String, BTreeMap<u32, Instant>>,
    fuser_status: Option<FuserStatus>,
    gateway_status: Option<GatewayStatus>,
    /// The fuser's tracks records by group, as they came.
    tracks: BTreeMap<u32, Vec<serde_json::Value>>,
    /// When each client's status came (`fuser` or the node id).
    status_times: BTreeMap<String, Vec<Instant>>,
    /// The nodes' last statuses.
    node_status: BTreeMap<String, NodeStatus>,
    /// The fuser's tracks file, read at the end: every record it made, in order.
    tracks_file: Vec<serde_json::Value>,
    /// Zone states as they came: zone name and payload.
    zone_states: Vec<(String, String)>,
    /// Home Assistant discovery configs, by topic.
    discovery: BTreeMap<String, serde_json::Value>,
}

impl Seen {
    fn take(&mut self, topics: &Topics, topic: &str, payload: &[u8]) {
        let now = Instant::now();
        let decode = |payload: &[u8]| -> Option<(u32, Vec<u8>)> {
            let mut b = payload.to_vec();
            if b.last() == Some(&0) {
                b.pop();
            }
            let f = MapFrame::decode(&mut b).ok()?;
            Some((f.header().meta.seq, f.cells().map(|c| c as u8).collect()))
        };
        if topic == topics.site_map() {
            if let Some((seq, cells)) = decode(payload) {
                self.fused.entry(seq).or_default().push((cells, now));
            }
        } else if topic == topics.site_tracks() {
            if let Ok(v) = serde_json::from_slice::<serde_json::Value>(payload) {
                if let Some(g) = v["group"].as_u64() {
                    self.tracks.entry(g as u32).or_default().push(v);
                }
            }
        } else if let Some(zone) = topic
            .strip_prefix(&format!("freespace/{}/zone/", topics.site()))
            .and_then(|t| t.strip_suffix("/state"))
        {
            self.zone_states.push((
                zone.to_string(),
                String::from_utf8_lossy(payload).into_owned(),
            ));
        } else if topic.starts_with(HOMEASSISTANT_PREFIX) {
            if let Ok(v) = serde_json::from_slice(payload) {
                self.discovery.insert(topic.to_string(), v);
            }
        } else if topic == topics.site_status() {
            self.status_times
                .entry("fuser".into())
                .or_default()
                .push(now);
            if let Ok(s) = serde_json::from_slice(payload) {
                self.fuser_status = Some(s);
            }
        } else if let Incoming::Node(id, kind) = topics.classify(topic) {
            match kind {
                NodeTopic::Map => {
                    if let Some((seq, _)) = decode(payload) {
                        self.node_seqs
                            .entry(id.to_string())
                            .or_default()
                            .entry(seq)
                            .or_insert(now);
                    }
                }
                NodeTopic::Status => {
                    self.status_times
                        .entry(id.to_string())
                        .or_default()
                        .push(now);
                    if id.as_str() == GATEWAY_NODE {
                        if let Ok(s) = serde_json::from_slice(payload) {
                            self.gateway_status = Some(s);
                        }
                    } else if let Ok(s) = serde_json::from_slice(payload) {
                        self.node_status.insert(id.to_string(), s);
                    }
                }
            }
        }
    }
}

/// The fuser's live page as the check fetched it.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PageReport {
    /// Where it was served, from the fuser's log (empty if the log never said).
    pub url: String,
    /// The page's rows (node, state) from `/status.json`.
    pub rows: Vec<(String, String)>,
    /// Whether `/` names every row's node in its table.
    pub html_names_rows: bool,
    /// The size of `/map.png`, and the cells the status counted (free + occupied + unknown).
    pub map_png: Option<(u32, u32)>,
    /// Free, occupied and unknown cells on the page.
    pub cells: usize,
    /// The map's cell count, for comparison.
    pub map_cells: usize,
    /// What went wrong fetching it.
    pub error: Option<String>,
}

/// The cells of the site's LUT (0 when it does not parse).
fn lut_cells(lut: &[u8]) -> usize {
    LutStack::parse(lut).map_or(0, |s| s.floor().cell_count())
}

/// Fetches the fuser's page (its address from the fuser's log `log`): `/status.json` for the
/// rows and counts, `/` for the table, `/map.png` for the picture.
fn probe_page(log: &Path, map_cells: usize) -> PageReport {
    let mut r = PageReport {
        map_cells,
        ..PageReport::default()
    };
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let Some(addr) = text.lines().find_map(|l| {
        l.split("fused map page on http://")
            .nth(1)
            .map(|a| a.trim_end_matches('/').to_string())
    }) else {
        r.error = Some(format!("{} names no page", log.display()));
        return r;
    };
    r.url = format!("http://{addr}/");
    let result = (|| -> Result<()> {
        let (code, body) = crate::live::http_get(&addr, "/status.json")?;
        if code != 200 {
            bail!("/status.json: HTTP {code}");
        }
        let v: serde_json::Value = serde_json::from_slice(&body)?;
        r.rows = v["cameras"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|c| {
                (
                    c["name"].as_str().unwrap_or("").to_string(),
                    c["state"].as_str().unwrap_or("").to_string(),
                )
            })
            .collect();
        r.cells = ["free", "occupied", "unknown"]
            .iter()
            .map(|k| v[*k].as_u64().unwrap_or(0) as usize)
            .sum();
        let (code, html) = crate::live::http_get(&addr, "/")?;
        if code != 200 {
            bail!("/: HTTP {code}");
        }
        let html = String::from_utf8_lossy(&html);
        r.html_names_rows = html.contains("<th>node</th>")
            && r.rows
                .iter()
                .all(|(n, _)| html.contains(&format!("<td>{n}</td>")));
        let (code, png) = crate::live::http_get(&addr, "/map.png")?;
        if code != 200 {
            bail!("/map.png: HTTP {code}");
        }
        let img = image::load_from_memory_with_format(&png, image::ImageFormat::Png)?;
        r.map_png = Some((img.width(), img.height()));
        Ok(())
    })();
    if let Err(e) = result {
        r.error = Some(format!("{e:#}"));
    }
    r
}

/// A zone's states in the check.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ZoneReport {
    /// The zone.
    pub name: String,
    /// The states received on its topic, consecutive repeats folded (`ON`/`OFF`).
    pub received: Vec<String>,
    /// The states one process computes from the fuser's records, in order.
    pub expected: Vec<String>,
    /// Whether Home Assistant's discovery config of the zone came, as an occupancy sensor on
    /// the zone's state topic.
    pub discovery: bool,
}

/// The checker's subscriptions: everything of the site, and Home Assistant's discovery.
fn subscribe_all(session: &Session, topics: &Topics) {
    let _ = session
        .client
        .subscribe(format!("freespace/{}/#", topics.site()), QoS::AtMostOnce);
    let _ = session
        .client
        .subscribe(format!("{HOMEASSISTANT_PREFIX}/#"), QoS::AtMostOnce);
}

fn drain(session: &Session, topics: &Topics, seen: &mut Seen, wait: Duration) {
    let deadline = Instant::now() + wait;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match session
            .events
            .recv_timeout(left.max(Duration::from_millis(1)))
        {
            Ok(Event::Message { topic, payload, .. }) => seen.take(topics, &topic, &payload),
            // A clean session forgets its subscription (the broker restarted, say).
            Ok(Event::Connected) => subscribe_all(session, topics),
            Ok(_) => {}
            Err(_) => {}
        }
        if Instant::now() >= deadline {
            break;
        }
    }
}

/// A frame of the site's size with every cell `cell`, as forged messages carry.
fn uniform_frame(site_id: u32, seq: u32, cols: u32, rows: u32, cell: Cell) -> Vec<u8> {
    let cells = cols as usize * rows as usize;
    let mut store = vec![cell as u8; cells];
    store.push(Cell::Unknown as u8);
    let Ok(map) = OccupancyMap::from_storage(cols, rows, store) else {
        return Vec::new();
    };
    let mut out = vec![0; max_frame_len(cells)];
    let meta = FrameMeta {
        site_id,
        seq,
        timestamp_us: 0,
    };
    let n = encode_frame(&meta, &map, &mut out).unwrap_or(0);
    out.truncate(n);
    out
}

/// Runs the check (see the module documentation). Failures are in the report's `failures`;
/// an error means the check could not run (no mosquitto, a process did not start). It is one
/// long function on purpose: a scenario whose steps (broker, fuser, nodes, gateway, intruders,
/// the kill) share their processes and timing reads best in order.
pub fn run(opts: &CheckOptions, log: &mut dyn FnMut(&str)) -> Result<CheckReport> {
    let seconds = opts.frames as f64 / opts.fps;
    if seconds.is_nan() || seconds < MIN_SECONDS {
        bail!(
            "{} frames at {} fps last {seconds:.1} s: the check needs at least {MIN_SECONDS} s \
             (the broker's restart costs about 2 s of groups, and the node is killed once half \
             of its frames have come)",
            opts.frames,
            opts.fps
        );
    }
    let site = Site::load(&opts.site)?;
    let topics = Topics::new(&site.name)?;
    std::fs::create_dir_all(&opts.dir)
        .with_context(|| format!("{}: cannot create folder", opts.dir.display()))?;
    let dir = &opts.dir;
    log("generating the site's LUT and a stale one (from before its first camera was turned) ...");
    let (enc, _) = lutgen::generate(&site, None, <dyn crate::Progress>::none())?;
    let lut_path = dir.join("site.lut");
    std::fs::write(&lut_path, &enc.bytes)?;
    // Same grid, cameras and thresholds, so the node accepts it for the site; another
    // mapping, so its site id is not the site's.
    let (stale, _) = lutgen::generate(&stale_site(&site)?, None, <dyn crate::Progress>::none())?;
    let stale_path = dir.join("stale.lut");
    std::fs::write(&stale_path, &stale.bytes)?;
    let site_id = LutStack::parse(&enc.bytes)
        .context("the site's LUT")?
        .floor()
        .site_id();
    let rec = dir.join("recording");
    if !rec.join("index.csv").exists() {
        log(&format!(
            "rendering {} frames of the demo scene ...",
            opts.frames
        ));
        render_demo(&site, &rec, opts.frames, opts.fps)?;
    }
    let parts = split(&site);
    let mut names: Vec<&str> = parts.iter().map(|(n, _)| n.as_str()).collect();
    names.push("stale");
    let users = users(&site.name, &names);
    let pw = |u: &str| {
        users
            .iter()
            .find(|x| x.name == u)
            .map(|x| x.password.clone())
            .unwrap_or_default()
    };
    let mut broker = TestBroker::start(dir, &users)?;
    let url = broker.url();
    log(&format!("mosquitto on {url} with passwords and an ACL"));
    let cfg = |user: &str, password: &str| -> Result<BrokerConfig> {
        Ok(BrokerConfig::new(
            BrokerUrl::parse(&url)?,
            Some(Credentials::new(user, password)),
        ))
    };
    let mut checker = Session::start(&cfg("checker", &pw("checker"))?, "freespace-check", None)?;
    checker.wait_connected(Duration::from_secs(10), log)?;
    subscribe_all(&checker, &topics);
    let mut seen = Seen::default();
    let site_arg = opts.site.display().to_string();
    let lut_arg = lut_path.display().to_string();
    let node_list: Vec<&str> = parts.iter().map(|(n, _)| n.as_str()).collect();
    let mut procs = Procs {
        children: Vec::new(),
    };
    let tracks_path = dir.join("fuser-tracks.jsonl");
    let tracks_arg = tracks_path.display().to_string();
    let fuser_args: Vec<String> = [
        "fuse",
        &site_arg,
        "--lut",
        &lut_arg,
        "--mqtt",
        &url,
        "--mqtt-user",
        "fuser",
        "--nodes",
        &node_list.join(","),
        "--group-timeout-ms",
        "2000",
        "--node-timeout-ms",
        "5000",
        "--status-every-ms",
        "200",
        "--until-all-offline",
        "--tracks-file",
        &tracks_arg,
        "--homeassistant",
        "--page-port",
        "0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    procs.children.push((
        "fuser".into(),
        spawn(&opts.exe, &fuser_args, &pw("fuser"), &dir.join("fuser.log"))?,
    ));
    let up = Instant::now();
    while seen.fuser_status.is_none() {
        if up.elapsed() > Duration::from_secs(20) {
            bail!(
                "the fuser published no status within 20 s (see {})",
                dir.join("fuser.log").display()
            );
        }
        drain(&checker, &topics, &mut seen, Duration::from_millis(50));
    }
    let mut report = CheckReport {
        frames: opts.frames,
        ..Default::default()
    };
    let rec_arg = rec.display().to_string();
    let mut board = None;
    let firmware = match &opts.firmware {
        Some(elf) => {
            let cams = parts
                .iter()
                .find(|(n, _)| n == GATEWAY_NODE)
                .map(|(_, c)| c.clone())
                .unwrap_or_default();
            log(&format!(
                "starting the firmware {} in QEMU as node {GATEWAY_NODE} ...",
                elf.display()
            ));
            let fw = super::board::Firmware::start(&super::board::FirmwareRun {
                elf,
                dir: &dir.join("firmware"),
                cameras: &cams,
                recording: &rec,
                fps: opts.fps,
            })?;
            report.board = format!("the firmware in QEMU ({})", elf.display());
            Some(fw)
        }
        None => {
            report.board = "a simulated board (the host computes its frames)".into();
            None
        }
    };
    let nodes_start = Instant::now();
    for (name, cams) in &parts {
        let cam_names: Vec<String> = cams.iter().map(|&c| site.cameras[c].name.clone()).collect();
        report.nodes.push((name.clone(), cam_names.clone()));
        if name == GATEWAY_NODE {
            let source = match &firmware {
                Some(fw) => super::board::Board::Uart(fw.uart.try_clone()?),
                None => super::board::Board::Simulated {
                    frames: board_frames(&site, &enc.bytes, cams, &rec)?,
                    fps: opts.fps,
                    start: nodes_start,
                },
            };
            let (port, served) = super::board::serve(source)?;
            let link = format!("tcp:127.0.0.1:{port}");
            let args: Vec<String> = [
                "gateway",
                "--serial",
                &link,
                "--site",
                &site.name,
                "--node-id",
                name,
                "--mqtt",
                &url,
                "--mqtt-user",
                name,
            ]
            .iter()
            .map(|s| s.to_string())
            .collect();
            let log_path = dir.join(format!("{name}-gateway.log"));
            procs
                .children
                .push((name.clone(), spawn(&opts.exe, &args, &pw(name), &log_path)?));
            board = Some(served);
            continue;
        }
        let args: Vec<String> = [
            "node",
            &site_arg,
            "--lut",
            &lut_arg,
            "--node-id",
            name,
            "--cameras",
            &cam_names.join(","),
            "--mqtt",
            &url,
            "--mqtt-user",
            name,
            "--replay",
            &rec_arg,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let log_path = dir.join(format!("{name}.log"));
        procs
            .children
            .push((name.clone(), spawn(&opts.exe, &args, &pw(name), &log_path)?));
    }
    let stale_args: Vec<String> = [
        "node",
        &site_arg,
        "--lut",
        &stale_path.display().to_string(),
        "--node-id",
        "stale",
        "--cameras",
        &site.cameras[0].name,
        "--mqtt",
        &url,
        "--mqtt-user",
        "stale",
        "--replay",
        &rec_arg,
        "--frames",
        "10",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    procs.children.push((
        "stale".into(),
        spawn(&opts.exe, &stale_args, &pw("stale"), &dir.join("stale.log"))?,
    ));
    if let Some(fw) = &firmware {
        let _ = fw.go.send(nodes_start);
    }
    let first = &parts[0].0;
    let victim = parts.last().map(|(n, _)| n.clone()).unwrap_or_default();
    log(&format!(
        "{} nodes replaying {} frames at {} fps, a stale-LUT node, one fuser; {victim} is killed halfway",
        parts.len(),
        opts.frames,
        opts.fps
    ));
    let start = Instant::now();
    let run_for =
        Duration::from_secs_f64(opts.frames as f64 / opts.fps.max(0.1)) + Duration::from_secs(40);
    let mut intruded = false;
    let mut killed = false;
    let mut restart = Restart::default();
    loop {
        drain(&checker, &topics, &mut seen, Duration::from_millis(20));
        if intruded
            && restart.stopped.is_none()
            && seen
                .node_seqs
                .get(first)
                .is_some_and(|m| m.len() as u32 >= opts.frames / 4)
        {
            restart_broker(
                &mut broker,
                &mut restart,
                &mut report,
                &seen,
                &node_list,
                log,
            )?;
            // What the old session took in before the stop, then a new session at once, not
            // the old one's back-off: the checker is subscribed before the nodes and the
            // fuser come back (their next try is 1.4 s after the stop), so it sees every
            // message published after the restart.
            drain(&checker, &topics, &mut seen, Duration::from_millis(10));
            checker = Session::start(
                &cfg("checker", &pw("checker"))?,
                "freespace-check-after-restart",
                None,
            )?;
            checker.wait_connected(Duration::from_secs(10), log)?;
            subscribe_all(&checker, &topics);
        }
        if restart.stopped.is_some() && !restart.probed {
            probe_retained(
                &mut restart,
                &mut report,
                &seen,
                &cfg,
                &pw,
                &node_list,
                &topics,
                log,
            )?;
        }
        let victim_seen = seen.node_seqs.get(&victim).map_or(0, |m| m.len() as u32);
        if !intruded && seen.node_seqs.get(first).is_some_and(|m| m.len() >= 3) {
            intruded = true;
            intrude(
                &mut report,
                &cfg,
                &pw,
                first,
                &parts,
                &topics,
                site_id,
                &site,
                log,
            )?;
        }
        if !killed && victim_seen >= opts.frames / 2 {
            killed = true;
            report.page = Some(probe_page(&dir.join("fuser.log"), lut_cells(&enc.bytes)));
            if let Some((_, c)) = procs.children.iter_mut().find(|(n, _)| *n == victim) {
                let _ = c.kill();
                let _ = c.wait();
            }
            log(&format!("killed node {victim} after {victim_seen} frames"));
        }
        let fuser_done = procs
            .children
            .iter_mut()
            .find(|(n, _)| n == "fuser")
            .is_some_and(|(_, c)| matches!(c.try_wait(), Ok(Some(_))));
        if fuser_done {
            break;
        }
        if start.elapsed() > run_for {
            report.failures.push(format!(
                "the fuser did not stop within {} s of the nodes' end",
                run_for.as_secs()
            ));
            break;
        }
    }
    drain(&checker, &topics, &mut seen, Duration::from_millis(500));
    if let Some(b) = board {
        report.board_served = b.join().unwrap_or_default();
    }
    if let Some(mut fw) = firmware {
        match fw.fed() {
            Some(Ok(n)) => report.firmware_fed = n,
            Some(Err(e)) => report
                .failures
                .push(format!("feeding the firmware failed: {e:#}")),
            None => report.failures.push(format!(
                "the firmware did not take its last lines (see {})",
                fw.log.display()
            )),
        }
    }
    seen.tracks_file = std::fs::read_to_string(&tracks_path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    report.broker_denied = broker.log_text().matches("Denied PUBLISH").count();
    for (n, st) in seen
        .node_status
        .iter()
        .filter(|(n, _)| node_list.contains(&n.as_str()))
    {
        report.restart.dropped_frames.insert(n.clone(), st.dropped);
    }
    if let Some(g) = &seen.gateway_status {
        report
            .restart
            .dropped_frames
            .insert(GATEWAY_NODE.into(), g.dropped);
    }
    let last_victim = seen
        .node_seqs
        .get(&victim)
        .and_then(|m| m.keys().next_back().copied());
    report.killed = last_victim.map(|s| (victim.clone(), s));
    compare(opts, &site, &enc.bytes, &parts, &seen, &mut report)?;
    judge(&seen, &victim, first, &parts, opts.fps, &mut report);
    let board_node = seen
        .fuser_status
        .as_ref()
        .and_then(|st| st.nodes.get(GATEWAY_NODE));
    if let (Some(elf), Some(n)) = (&opts.firmware, board_node) {
        if n.state == "rejected" {
            report.failures.insert(
                0,
                format!(
                    "the fuser rejected the firmware's frames ({}): {} was built for another \
                     site; build it for this one (freespace export-firmware {} firmware/data, \
                     then cargo build --release in firmware/)",
                    n.reason.clone().unwrap_or_default(),
                    elf.display(),
                    opts.site.display()
                ),
            );
        }
    }
    Ok(report)
}

/// Where the check's broker restart is.
#[derive(Default)]
struct Restart {
    /// When the broker was stopped.
    stopped: Option<Instant>,
    /// Whether every client is back and the retained statuses were looked at.
    probed: bool,
}

/// Stops the broker and starts it again (a pause of 700 ms between: the clients, whose tries
/// are 0.2, 0.6 and 1.4 s after the connection broke, find it down twice), noting what every
/// node had delivered of the recording and the fuser's counts of the forged nodes before.
fn restart_broker(
    broker: &mut TestBroker,
    restart: &mut Restart,
    report: &mut CheckReport,
    seen: &Seen,
    nodes: &[&str],
    log: &mut dyn FnMut(&str),
) -> Result<()> {
    for n in nodes {
        // Of the recording's groups: the damaged messages carry a sequence number beyond.
        let recorded =
            |m: &BTreeMap<u32, Instant>| m.range(..report.frames).next_back().map(|(s, _)| *s);
        if let Some(last) = seen.node_seqs.get(*n).and_then(recorded) {
            report.restart.last_before.insert(n.to_string(), last);
        }
    }
    report.restart.fused_before = seen
        .fused
        .range(..report.frames)
        .next_back()
        .map(|(s, _)| *s);
    report.late_before_restart = seen
        .fuser_status
        .as_ref()
        .map_or(0, |st| forged_late(st, &nodes[1.min(nodes.len())..]));
    let t = Instant::now();
    restart.stopped = Some(t);
    broker
        .restart(Duration::from_millis(700))
        .context("restarting mosquitto")?;
    report.restart.done = true;
    report.restart.down_ms = t.elapsed().as_secs_f64() * 1e3;
    log(&format!(
        "broker stopped and started again on the same port ({:.0} ms down)",
        report.restart.down_ms
    ));
    Ok(())
}

/// Late and duplicate frames the fuser counted for `nodes`.
fn forged_late(st: &FuserStatus, nodes: &[&str]) -> u64 {
    nodes
        .iter()
        .filter_map(|n| st.nodes.get(*n))
        .map(|n| n.duplicate + n.late)
        .sum()
}

/// Once the fuser and every node have published a status after the restart: notes when, and
/// subscribes a new client to the status topics to see which came back as retained messages.
#[allow(clippy::too_many_arguments)]
fn probe_retained(
    restart: &mut Restart,
    report: &mut CheckReport,
    seen: &Seen,
    cfg: &dyn Fn(&str, &str) -> Result<BrokerConfig>,
    pw: &dyn Fn(&str) -> String,
    nodes: &[&str],
    topics: &Topics,
    log: &mut dyn FnMut(&str),
) -> Result<()> {
    let Some(stopped) = restart.stopped else {
        return Ok(());
    };
    let mut back = stopped;
    for who in std::iter::once("fuser").chain(nodes.iter().copied()) {
        let after = seen
            .status_times
            .get(who)
            .and_then(|v| v.iter().find(|t| **t > stopped));
        match after {
            Some(t) => back = back.max(*t),
            None => {
                if stopped.elapsed() > Duration::from_secs(20) {
                    restart.probed = true;
                    log(&format!(
                        "{who} did not come back within 20 s of the restart"
                    ));
                }
                return Ok(());
            }
        }
    }
    restart.probed = true;
    report.restart.back_ms = (back - stopped).as_secs_f64() * 1e3;
    let probe = Session::start(
        &cfg("checker", &pw("checker"))?,
        "freespace-check-retained",
        None,
    )?;
    probe.wait_connected(Duration::from_secs(5), log)?;
    for t in [topics.site_status(), topics.all_node_status()] {
        probe.client.subscribe(t, QoS::AtMostOnce)?;
    }
    let deadline = Instant::now() + Duration::from_millis(500);
    let mut retained = std::collections::BTreeSet::new();
    while let Some(left) = deadline.checked_duration_since(Instant::now()) {
        if let Ok(Event::Message {
            topic,
            retained: true,
            ..
        }) = probe.events.recv_timeout(left)
        {
            retained.insert(topic);
        }
    }
    probe.close();
    report.restart.retained = retained.into_iter().collect();
    log(&format!(
        "every client back {:.0} ms after the stop; retained statuses: {}",
        report.restart.back_ms,
        report.restart.retained.len()
    ));
    Ok(())
}

/// The shortest recording the check runs, seconds.
pub const MIN_SECONDS: f64 = 6.0;

/// The node whose cameras are mapped by a (simulated) board and reach the broker through
/// `freespace gateway`.
pub const GATEWAY_NODE: &str = "n2";

/// The map frames a board with the cameras `cams` sends for the recording in `rec`.
fn board_frames(site: &Site, lut_bytes: &[u8], cams: &[usize], rec: &Path) -> Result<Vec<Vec<u8>>> {
    let lut = LutStack::parse(lut_bytes)
        .context("the site's LUT")?
        .floor();
    let bgs = super::node::node_backgrounds(site, cams, rec)?;
    let mut mapper = super::node::NodeMapper::new(&lut, &bgs, cams.to_vec())?;
    let site_id = lut.site_id();
    let mut replay = Replay::open(rec)?;
    let mut out = Vec::new();
    let mut buf = vec![0u8; max_frame_len(lut.cell_count())];
    let mut seq = 0u32;
    while let Some(g) = replay.next_group() {
        let (map, _) = mapper.map(&g.frames);
        let meta = FrameMeta {
            site_id,
            seq,
            timestamp_us: g.timestamp_us,
        };
        let n = encode_frame(&meta, map, &mut buf)?;
        out.push(buf[..n].to_vec());
        seq += 1;
    }
    Ok(out)
}

/// `site` as it was before its first camera was turned (one of its rotation angles, or its
/// rotation vector's last component, one degree more): the LUT of a board nobody updated
/// after a camera was knocked and calibrated again.
fn stale_site(site: &Site) -> Result<Site> {
    let mut old = site.clone();
    let Some(cam) = old.cameras.first_mut() else {
        bail!("the site has no camera");
    };
    let mut params = cam.params;
    match &mut params {
        CameraParams::Tsai(p) => p.rz += 1f64.to_radians(),
        CameraParams::Brown(p) => p.rvec[2] += 1f64.to_radians(),
    }
    cam.camera = Camera::new(params).context("the turned camera")?;
    cam.params = params;
    Ok(old)
}

/// The wrong password, forged and damaged messages.
#[allow(clippy::too_many_arguments)]
fn intrude(
    report: &mut CheckReport,
    cfg: &dyn Fn(&str, &str) -> Result<BrokerConfig>,
    pw: &dyn Fn(&str) -> String,
    first: &str,
    parts: &[(String, Vec<usize>)],
    topics: &Topics,
    site_id: u32,
    site: &Site,
    log: &mut dyn FnMut(&str),
) -> Result<()> {
    let wrong = Session::start(
        &cfg(first, "not-the-password")?,
        "freespace-check-wrong",
        None,
    )?;
    report.wrong_password = match wrong.wait_connected(Duration::from_secs(5), &mut |_| {}) {
        Ok(()) => "connected (the broker accepted a wrong password)".into(),
        Err(e) => crate::error_chain(&e),
    };
    drop(wrong);
    let forger = Session::start(&cfg(first, &pw(first))?, "freespace-check-forger", None)?;
    forger.wait_connected(Duration::from_secs(5), log)?;
    let (cols, rows) = (site.grid.cols, site.grid.rows);
    let mut targets = parts
        .iter()
        .skip(1)
        .map(|(n, _)| node_topic(topics, n))
        .collect::<Result<Vec<_>>>()?;
    targets.push(node_topic(topics, "intruder")?);
    for seq in 0..report.frames {
        let forged = uniform_frame(site_id, seq, cols, rows, Cell::Free);
        for t in &targets {
            let _ = forger
                .client
                .publish(t.clone(), QoS::AtMostOnce, false, forged.clone());
            report.forged_sent += 1;
        }
    }
    // Damaged messages under the node's own topic.
    let own = node_topic(topics, first)?;
    let good = uniform_frame(site_id, u32::MAX / 2, cols, rows, Cell::Free);
    let corrupt = super::board::damaged(&good);
    let small = uniform_frame(site_id, u32::MAX / 2, 8, 8, Cell::Free);
    for payload in [good[..5].to_vec(), corrupt, small] {
        let _ = forger
            .client
            .publish(own.clone(), QoS::AtMostOnce, false, payload);
    }
    let _ = forger.client.disconnect();
    std::thread::sleep(Duration::from_millis(300));
    log(&format!(
        "wrong password: {}; {} forged frames under other nodes' topics, 3 damaged under {first}'s",
        report.wrong_password, report.forged_sent
    ));
    Ok(())
}

/// The map topic of node `name`.
fn node_topic(topics: &Topics, name: &str) -> Result<String> {
    Ok(topics.node_map(&NodeId::new(name)?))
}
