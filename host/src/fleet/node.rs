//! A capture node: maps some cameras of a site and publishes each map frame over MQTT.
//!
//! The node reads the site's one LUT (which may cover every camera of the building) and feeds
//! the streaming kernel ([`StreamKernel`]) the lines of its own cameras only. The kernel treats
//! the other cameras as cameras that delivered nothing, so its map is exactly this node's
//! evidence ([`freespace_core::evidence`]): free where one of its pixels sees the floor,
//! occupied where its pixels see something else, unknown where none of its pixels looks.
//! Nobody needs a LUT per node, and the frames carry the site LUT's site id (a CRC-32 of its
//! mapping, [`freespace_luts::Lut::site_id`]), so a node with a stale LUT is recognised by
//! the fuser. The other cameras' backgrounds are never
//! read (zeros).
//!
//! Frames come from a recording (`freespace record-demo`, `freespace live --record`), at its
//! recorded speed or as fast as possible; the sequence number is the group's place in the
//! recording, the timestamp its capture timestamp. Each frame is one MQTT message on
//! `freespace/<site>/node/<node>/map` (QoS 0): the COBS-encoded map frame exactly as a serial
//! link carries it, trailing zero included. The status is retained, with the last will
//! `offline`. Uses `io::recording`, `setup` and the MQTT session of this module.

use super::mqtt::{BrokerConfig, Event, Session, Will};
use super::status::{CameraStatus, NodeStatus, State, OFFLINE};
use super::topics::{NodeId, Topics};
use crate::io::recording::{Pacer, Replay};
use crate::setup::lutgen;
use crate::setup::site::Site;
use anyhow::{bail, Context, Result};
use freespace_core::luts::Lut;
use freespace_core::map::OccupancyMap;
use freespace_core::stream::{FrameReport, StreamKernel};
use freespace_core::wire::{encode_frame, max_frame_len, FrameMeta};
use freespace_luts::LutStack;
use rumqttc::QoS;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Cameras of a site the node's kernel holds at most.
pub const MAX_CAMERAS: usize = crate::live::MAX_CAMERAS;

/// Everything a node needs.
#[derive(Debug, Clone)]
pub struct NodeOptions {
    /// The site file.
    pub site: PathBuf,
    /// The site's LUT (generated from the site when `None`).
    pub lut: Option<PathBuf>,
    /// The node id.
    pub node: NodeId,
    /// The names of the node's cameras.
    pub cameras: Vec<String>,
    /// The broker.
    pub broker: BrokerConfig,
    /// The recording to replay.
    pub replay: PathBuf,
    /// Folder of `<camera>_background.png|pgm` (default: the recording's folder).
    pub backgrounds: Option<PathBuf>,
    /// Replay as fast as possible instead of at the recorded speed.
    pub fast: bool,
    /// Stop after this many frames.
    pub frames: Option<u64>,
    /// How long to wait for the first connection.
    pub connect_timeout: Duration,
}

/// What a node run did.
#[derive(Debug, Clone)]
pub struct NodeSummary {
    /// The final status.
    pub status: NodeStatus,
}

/// The streaming kernel fed only some cameras of a LUT (see the module documentation).
pub struct NodeMapper<'a> {
    kernel: StreamKernel<'a, Vec<u8>, MAX_CAMERAS>,
    cameras: Vec<usize>,
}

impl<'a> NodeMapper<'a> {
    /// A mapper for the cameras `cameras` (LUT indices) of `lut`; `backgrounds` has one entry
    /// per LUT camera (those of other cameras are never read).
    pub fn new(lut: &Lut<'a>, backgrounds: &'a [Vec<u8>], cameras: Vec<usize>) -> Result<Self> {
        let refs: Vec<&'a [u8]> = backgrounds.iter().map(|b| b.as_slice()).collect();
        let cells = lut.cell_count();
        let kernel = StreamKernel::new(lut, &refs, vec![0; cells + 1], vec![0; cells + 1])
            .context("the site's LUT and backgrounds")?;
        Ok(NodeMapper { kernel, cameras })
    }

    /// Maps one group: the lines of the node's cameras that have a frame (`frames` is indexed
    /// by LUT camera). Returns the map and what arrived.
    pub fn map(
        &mut self,
        frames: &[Option<(u64, Vec<u8>)>],
    ) -> (&OccupancyMap<Vec<u8>>, FrameReport<MAX_CAMERAS>) {
        self.kernel.begin_frame();
        for &c in &self.cameras {
            let Some(Some((_, px))) = frames.get(c) else {
                continue;
            };
            let w = self.kernel.lut().camera(c).map_or(1, |i| i.width as usize);
            for (row, line) in px.chunks_exact(w.max(1)).enumerate() {
                // A wrong size only loses the line; it is counted in the report.
                let _ = self.kernel.push_line(c, row, line);
            }
        }
        let report = self.kernel.finish_frame();
        (self.kernel.map(), report)
    }
}

/// Resolves camera names to site indices; an unknown name lists the site's cameras.
pub fn camera_indices(site: &Site, names: &[String]) -> Result<Vec<usize>> {
    if names.is_empty() {
        bail!("no cameras given (--cameras cam0,cam1)");
    }
    let mut out = Vec::new();
    for n in names {
        let Some(i) = site.cameras.iter().position(|c| &c.name == n) else {
            let all: Vec<&str> = site.cameras.iter().map(|c| c.name.as_str()).collect();
            bail!(
                "{}: the site has no camera `{n}` (it has {})",
                site.path.display(),
                all.join(", ")
            );
        };
        if out.contains(&i) {
            bail!("camera `{n}` is named twice in --cameras");
        }
        out.push(i);
    }
    Ok(out)
}

/// The backgrounds of the node's cameras from `dir`; zeros for the other cameras.
pub fn node_backgrounds(
    site: &Site,
    cams: &[usize],
    dir: &std::path::Path,
) -> Result<Vec<Vec<u8>>> {
    let mut out = Vec::new();
    for (i, cam) in site.cameras.iter().enumerate() {
        if !cams.contains(&i) {
            out.push(vec![0; cam.width as usize * cam.height as usize]);
            continue;
        }
        let Some(p) = crate::io::frames::background_file(dir, &cam.name) else {
            bail!(
                "{}: no {}_background.png|pgm (the recording's backgrounds; --backgrounds DIR)",
                dir.display(),
                cam.name
            );
        };
        out.push(crate::io::frames::load_gray(&p, cam.width, cam.height)?.pixels);
    }
    Ok(out)
}

/// Runs a node until the recording ends, `opts.frames` frames are sent or `stop` is set.
/// `log` gets every progress line and warning. Set-up, the loop and the clean stop are kept
/// in one function because they share the session, the status and the kernel's buffers.
pub fn run(
    opts: &NodeOptions,
    stop: &AtomicBool,
    log: &mut dyn FnMut(&str),
) -> Result<NodeSummary> {
    let site = Site::load(&opts.site)?;
    let topics = Topics::new(&site.name)
        .with_context(|| format!("{}: the site's name", opts.site.display()))?;
    let cams = camera_indices(&site, &opts.cameras)?;
    let lut_bytes = lutgen::site_lut(&site, opts.lut.as_deref(), <dyn crate::Progress>::none())?;
    let lut = LutStack::parse(&lut_bytes)
        .context("LUT checked by site_lut")?
        .floor();
    let site_id = lut.site_id();
    let mut replay = Replay::open(&opts.replay)?;
    check_recording(&site, &cams, &replay, &opts.replay)?;
    let bg_dir = opts
        .backgrounds
        .clone()
        .unwrap_or_else(|| opts.replay.clone());
    let backgrounds = node_backgrounds(&site, &cams, &bg_dir)?;
    let mut mapper = NodeMapper::new(&lut, &backgrounds, cams.clone())?;

    let status_topic = topics.node_status(&opts.node);
    let session = Session::start(
        &opts.broker,
        &format!("freespace-node-{}-{}", opts.node, std::process::id()),
        Some(Will {
            topic: status_topic.clone(),
            payload: OFFLINE.as_bytes().to_vec(),
        }),
    )?;
    session.wait_connected(opts.connect_timeout, log)?;
    log(&format!(
        "node {} connected to {}: cameras {}, site id {site_id:#010x}",
        opts.node,
        session.url,
        opts.cameras.join(",")
    ));
    let mut status = NodeStatus {
        state: State::Online,
        node: opts.node.to_string(),
        site: site.name.clone(),
        site_id,
        cameras: cams
            .iter()
            .map(|&c| CameraStatus {
                name: site.cameras[c].name.clone(),
                missed_frames: 0,
                missed_lines: 0,
            })
            .collect(),
        frames: 0,
        published: 0,
        dropped: 0,
        fps: 0.0,
        last_seq: None,
        last_error: None,
    };
    let publish_status = |s: &NodeStatus| {
        let body = serde_json::to_vec(s).unwrap_or_default();
        let _ = session
            .client
            .try_publish(status_topic.clone(), QoS::AtLeastOnce, true, body);
    };
    publish_status(&status);
    let map_topic = topics.node_map(&opts.node);
    let mut out = vec![0u8; max_frame_len(lut.cell_count())];
    let mut pacer = (!opts.fast).then(Pacer::default);
    let started = Instant::now();
    let mut last_status = Instant::now();
    let mut connected = true;
    let mut seq: u32 = 0;
    while !stop.load(Ordering::Relaxed) && opts.frames.is_none_or(|n| status.frames < n) {
        for w in replay.take_warnings() {
            log(&w);
            status.last_error = Some(w);
        }
        if note_events(&session, &mut connected, &mut status, log) {
            publish_status(&status);
        }
        let Some(group) = replay.next_group() else {
            break;
        };
        if let Some(p) = &mut pacer {
            p.wait(group.timestamp_us);
        }
        let (map, report) = mapper.map(&group.frames);
        for (k, &c) in cams.iter().enumerate() {
            if report.camera_missing(c) {
                status.cameras[k].missed_frames += 1;
            } else {
                status.cameras[k].missed_lines += report.missing_lines(c) as u64;
            }
        }
        let meta = FrameMeta {
            site_id,
            seq,
            timestamp_us: group.timestamp_us,
        };
        let n = encode_frame(&meta, map, &mut out).context("encoding the map frame")?;
        status.frames += 1;
        status.last_seq = Some(seq);
        let sent = connected
            && session
                .client
                .try_publish(map_topic.clone(), QoS::AtMostOnce, false, out[..n].to_vec())
                .is_ok();
        if sent {
            status.published += 1;
        } else {
            status.dropped += 1;
        }
        seq = seq.wrapping_add(1);
        if last_status.elapsed() >= Duration::from_secs(1) {
            status.fps = status.frames as f64 / started.elapsed().as_secs_f64().max(1e-9);
            publish_status(&status);
            last_status = Instant::now();
        }
    }
    status.fps = status.frames as f64 / started.elapsed().as_secs_f64().max(1e-9);
    status.state = State::Offline;
    publish_status(&status);
    session.close();
    Ok(NodeSummary { status })
}

/// Takes the session's events: connection state into `connected`, errors into the status.
/// Returns whether the session connected again (the status is then republished).
fn note_events(
    session: &Session,
    connected: &mut bool,
    status: &mut NodeStatus,
    log: &mut dyn FnMut(&str),
) -> bool {
    let mut again = false;
    while let Ok(ev) = session.events.try_recv() {
        match ev {
            Event::Connected => {
                *connected = true;
                again = true;
                log(&format!("reconnected to {}", session.url));
            }
            Event::Refused(e) | Event::Error(e) => {
                if *connected {
                    log(&format!("{}: connection lost ({e}); retrying", session.url));
                }
                *connected = false;
                status.last_error = Some(format!("{}: {e}", session.url));
            }
            Event::Message { .. } => {}
        }
    }
    again
}

/// The recording must hold the node's cameras at the site's sizes, at the site's indices.
fn check_recording(
    site: &Site,
    cams: &[usize],
    replay: &Replay,
    dir: &std::path::Path,
) -> Result<()> {
    let rec = &replay.info().camera;
    for &c in cams {
        let cam = &site.cameras[c];
        match rec.get(c) {
            Some(r) if r.name == cam.name && (r.width, r.height) == (cam.width, cam.height) => {}
            _ => bail!(
                "{}: the recording's camera {} is not the site's `{}` {}x{}",
                dir.display(),
                c,
                cam.name,
                cam.width,
                cam.height
            ),
        }
    }
    Ok(())
}
