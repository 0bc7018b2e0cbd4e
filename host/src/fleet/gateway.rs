//! The gateway for boards with only a UART: reads the COBS-framed map frames a board sends
//! (`firmware/`'s output link) from a serial device or a TCP stream, and publishes every good
//! frame as that node's map frame over MQTT.
//!
//! The byte stream is split by the core's [`Deframer`], which resynchronises at the next
//! `0x00` after noise or a lost byte. A frame is forwarded exactly as it arrived (its COBS
//! bytes and delimiter) once the deframer has decoded and checked it; a frame that does not
//! decode is counted in the gateway's status by kind and never published. Noise before the
//! first delimiter counts as one bad frame. The status is the node's retained status topic, in
//! the gateway's own JSON ([`GatewayStatus`]), with the last will `offline`.
//!
//! A serial device is read as a file: set its speed and raw mode first (`stty -F /dev/ttyUSB0
//! 115200 raw`). Uses the session, the topics and core's wire format.

use super::mqtt::{BrokerConfig, Event, Session, Will};
use super::status::{State, OFFLINE};
use super::topics::{NodeId, Topics};
use anyhow::{bail, Context, Result};
use freespace_core::wire::{Deframer, FrameMeta, WireError};
use rumqttc::QoS;
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The most bytes one frame may have on the link (the deframer's buffer).
pub const MAX_FRAME: usize = super::mqtt::MAX_PACKET;

/// Where the bytes come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkSource {
    /// A serial device (or any file or pipe).
    Serial(PathBuf),
    /// A TCP stream (QEMU's `-serial tcp:...,server`, a serial-to-network bridge).
    Tcp(String),
}

impl LinkSource {
    /// `tcp:HOST:PORT`, or else a device path.
    pub fn parse(s: &str) -> LinkSource {
        match s.strip_prefix("tcp:") {
            Some(addr) => LinkSource::Tcp(addr.to_string()),
            None => LinkSource::Serial(PathBuf::from(s)),
        }
    }

    fn open(&self) -> Result<Box<dyn Read + Send>> {
        Ok(match self {
            LinkSource::Serial(p) => Box::new(
                std::fs::File::open(p).with_context(|| format!("{}: cannot open", p.display()))?,
            ),
            LinkSource::Tcp(a) => Box::new(
                std::net::TcpStream::connect(a)
                    .with_context(|| format!("tcp:{a}: cannot connect"))?,
            ),
        })
    }
}

/// The gateway's retained status.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GatewayStatus {
    /// Online, or offline after the link ended.
    pub state: Option<State>,
    /// The node id it publishes as.
    pub node: String,
    /// The link it reads.
    pub link: String,
    /// Bytes read.
    pub bytes: u64,
    /// Good frames.
    pub frames: u64,
    /// Good frames published.
    pub published: u64,
    /// Good frames not published (no connection, send queue full).
    pub dropped: u64,
    /// Bad frames: cut short (COBS, length).
    pub truncated: u64,
    /// Bad frames: CRC, magic, version, header or cells.
    pub corrupt: u64,
    /// Bad frames: longer than the receive buffer.
    pub overflow: u64,
    /// Header of the last good frame: site id, sequence number, timestamp.
    pub last_frame: Option<(u32, u32, u64)>,
    /// The last error.
    pub last_error: Option<String>,
}

/// The byte-level part: deframes, checks and counts; no I/O.
pub struct Forwarder {
    deframer: Deframer<Vec<u8>>,
    raw: Vec<u8>,
    /// The counts so far.
    pub status: GatewayStatus,
}

impl Default for Forwarder {
    fn default() -> Self {
        Forwarder {
            deframer: Deframer::new(vec![0; MAX_FRAME]),
            raw: Vec::new(),
            status: GatewayStatus::default(),
        }
    }
}

impl Forwarder {
    /// Takes bytes from the link; returns the good frames they closed, each as it arrived
    /// (COBS bytes and the trailing zero), with its header.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<(FrameMeta, Vec<u8>)> {
        let mut out = Vec::new();
        self.status.bytes += bytes.len() as u64;
        for &b in bytes {
            if b != 0 && self.raw.len() <= MAX_FRAME {
                self.raw.push(b);
            }
            match self.deframer.push(b) {
                None => {}
                Some(Ok(frame)) => {
                    let meta = frame.header().meta;
                    self.status.frames += 1;
                    self.status.last_frame = Some((meta.site_id, meta.seq, meta.timestamp_us));
                    let mut bytes = std::mem::take(&mut self.raw);
                    bytes.push(0);
                    out.push((meta, bytes));
                }
                Some(Err(e)) => {
                    match e {
                        WireError::Truncated | WireError::Cobs => self.status.truncated += 1,
                        WireError::Overflow => self.status.overflow += 1,
                        _ => self.status.corrupt += 1,
                    }
                    self.status.last_error = Some(e.to_string());
                }
            }
            if b == 0 {
                self.raw.clear();
            }
        }
        out
    }
}

/// Everything the gateway needs.
#[derive(Debug, Clone)]
pub struct GatewayOptions {
    /// The link.
    pub link: LinkSource,
    /// The site name (the topics' second level).
    pub site: String,
    /// The node id the board's frames are published as.
    pub node: NodeId,
    /// The broker.
    pub broker: BrokerConfig,
    /// How long to wait for the first connection.
    pub connect_timeout: Duration,
}

/// Runs until the link ends (end of file, the peer closed) or `stop` is set (set-up, loop and
/// stop in one function: they share the session and the counts).
pub fn run(
    opts: &GatewayOptions,
    stop: &AtomicBool,
    log: &mut dyn FnMut(&str),
) -> Result<GatewayStatus> {
    let topics = Topics::new(&opts.site)?;
    let status_topic = topics.node_status(&opts.node);
    let session = Session::start(
        &opts.broker,
        &format!("freespace-gateway-{}-{}", opts.node, std::process::id()),
        Some(Will {
            topic: status_topic.clone(),
            payload: OFFLINE.as_bytes().to_vec(),
        }),
    )?;
    session.wait_connected(opts.connect_timeout, log)?;
    let link_text = match &opts.link {
        LinkSource::Serial(p) => p.display().to_string(),
        LinkSource::Tcp(a) => format!("tcp:{a}"),
    };
    let mut reader = opts.link.open()?;
    log(&format!(
        "gateway {}: {link_text} -> {}",
        opts.node, session.url
    ));
    let mut fwd = Forwarder::default();
    fwd.status.node = opts.node.to_string();
    fwd.status.link = link_text;
    fwd.status.state = Some(State::Online);
    let publish_status = |s: &GatewayStatus| {
        let body = serde_json::to_vec(s).unwrap_or_default();
        let _ = session
            .client
            .try_publish(status_topic.clone(), QoS::AtLeastOnce, true, body);
    };
    publish_status(&fwd.status);
    let map_topic = topics.node_map(&opts.node);
    let mut buf = vec![0u8; 4096];
    let mut last_status = Instant::now();
    let mut connected = true;
    while !stop.load(Ordering::Relaxed) {
        let n = match reader.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => bail!("{}: cannot read: {e}", fwd.status.link),
        };
        while let Ok(ev) = session.events.try_recv() {
            match ev {
                Event::Connected => {
                    // The broker may have restarted without its retained messages.
                    connected = true;
                    publish_status(&fwd.status);
                }
                Event::Refused(e) | Event::Error(e) => {
                    connected = false;
                    fwd.status.last_error = Some(format!("{}: {e}", session.url));
                }
                Event::Message { .. } => {}
            }
        }
        for (_, frame) in fwd.push(&buf[..n]) {
            let sent = connected
                && session
                    .client
                    .try_publish(map_topic.clone(), QoS::AtMostOnce, false, frame)
                    .is_ok();
            if sent {
                fwd.status.published += 1;
            } else {
                fwd.status.dropped += 1;
            }
        }
        if last_status.elapsed() >= Duration::from_secs(1) {
            publish_status(&fwd.status);
            last_status = Instant::now();
        }
    }
    fwd.status.state = Some(State::Offline);
    publish_status(&fwd.status);
    session.close();
    Ok(fwd.status)
}

#[cfg(test)]
mod tests {
    use super::*;
    use freespace_core::map::{Cell, OccupancyMap};
    use freespace_core::wire::{encode_frame, max_frame_len};

    fn frame(seq: u32) -> Vec<u8> {
        let cells: Vec<u8> = (0..61u32)
            .map(|i| {
                [Cell::Free, Cell::Occupied, Cell::Unknown][((i * 7 + seq) % 3) as usize] as u8
            })
            .chain([Cell::Unknown as u8])
            .collect();
        let map = OccupancyMap::from_storage(61, 1, cells).unwrap();
        let mut out = vec![0; max_frame_len(61)];
        let meta = FrameMeta {
            site_id: 7,
            seq,
            timestamp_us: seq as u64,
        };
        let n = encode_frame(&meta, &map, &mut out).unwrap();
        out.truncate(n);
        out
    }

    #[test]
    fn good_frames_pass_unchanged_through_noise_and_bad_frames_are_counted() {
        let mut stream = b"\x13\x37noise before the first delimiter\x00".to_vec();
        let mut sent = Vec::new();
        for seq in 0..20 {
            let f = frame(seq);
            stream.extend_from_slice(&f);
            sent.push(f);
            if seq % 5 == 2 {
                // A damaged copy (a data byte changed), then noise closed by a delimiter.
                let mut bad = frame(seq);
                let mut codes = Vec::new();
                let mut at = 0;
                while at < bad.len() - 1 {
                    codes.push(at);
                    at += bad[at] as usize;
                }
                let i = (1..bad.len() - 1)
                    .rev()
                    .find(|i| !codes.contains(i))
                    .unwrap();
                bad[i] = if bad[i] == 0x11 { 0x12 } else { 0x11 };
                stream.extend_from_slice(&bad);
                stream.extend_from_slice(&[0xAA, 0x00, 0x00, 0x05, 0x01, 0x02, 0x00]);
            }
        }
        let mut fwd = Forwarder::default();
        let mut got = Vec::new();
        // In uneven chunks, as reads return them.
        for chunk in stream.chunks(37) {
            got.extend(fwd.push(chunk));
        }
        let frames: Vec<Vec<u8>> = got.iter().map(|(_, f)| f.clone()).collect();
        assert_eq!(frames, sent, "every good frame, byte for byte, in order");
        assert_eq!(got[19].0.seq, 19);
        let s = &fwd.status;
        assert_eq!(s.frames, 20);
        let bad = s.truncated + s.corrupt + s.overflow;
        // The leading noise, four damaged copies and the noise after each of them.
        assert_eq!(bad, 1 + 4 + 4 * 2, "{s:?}");
        assert!(s.corrupt >= 4, "{s:?}");
        assert_eq!(s.bytes, stream.len() as u64);
    }
}
