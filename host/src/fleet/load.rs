//! The fuser under load (`freespace fuse-bench`): a benchmark that prints figures, never a
//! timed test.
//!
//! Two parts:
//! - **On the broker**: a real mosquitto, one `freespace fuse` process and N simulated nodes
//!   (sessions of this process, each publishing a precomputed map frame of the site's size per
//!   group at the given rate, stamped with the wall clock in microseconds). A subscriber takes
//!   the fused maps and measures the latency from the frames' capture timestamp (the earliest
//!   of the group) to the fused map's arrival: median and 99th percentile. The CPU time of the
//!   broker and of the fuser comes from `/proc/<pid>/stat` (clock ticks of 10 ms).
//! - **The fuser's own cost**: [`Fuser`] fed pre-encoded frames in this process, without the
//!   broker, for several node counts and map sizes: microseconds per fused map (decoding
//!   every node's frame, OR of the evidence, the fused map; encoding it for the wire).
//!
//! Uses `broker.rs`, the session, `fuse.rs`, `setup::lutgen` and core's wire format.

use super::broker::{Access, TestBroker, User};
use super::fuse::{FuseConfig, Fuser, Grouping};
use super::mqtt::{BrokerConfig, BrokerUrl, Credentials, Event, Session, PASSWORD_ENV};
use super::status::{NodeStatus, State};
use super::topics::{NodeId, Topics};
use crate::setup::lutgen;
use crate::setup::site::Site;
use anyhow::{Context, Result};
use freespace_core::map::{Cell, OccupancyMap};
use freespace_core::wire::{encode_frame, max_frame_len, FrameMeta, MapFrame};
use rumqttc::QoS;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// What the benchmark runs.
#[derive(Debug, Clone)]
pub struct LoadOptions {
    /// The `freespace` binary (runs the fuser).
    pub exe: PathBuf,
    /// The site (its grid is the map size on the broker).
    pub site: PathBuf,
    /// Node counts to run on the broker.
    pub nodes: Vec<usize>,
    /// Groups per run.
    pub groups: u32,
    /// Groups per second the nodes send.
    pub fps: f64,
    /// Working folder.
    pub dir: PathBuf,
}

/// One run on the broker.
#[derive(Debug, Clone, Serialize)]
pub struct BrokerRow {
    /// Simulated nodes.
    pub nodes: usize,
    /// Cells of each map.
    pub cells: usize,
    /// Groups sent.
    pub groups: u32,
    /// Fused maps received.
    pub fused: usize,
    /// Fused maps per second over the run.
    pub maps_per_second: f64,
    /// Capture timestamp to fused map, median and 99th percentile, milliseconds.
    pub latency_ms: (f64, f64),
    /// CPU of the fuser process and of the broker over the run, percent of one core.
    pub cpu_percent: (f64, f64),
    /// The fuser's CPU per fused map, milliseconds.
    pub fuser_ms_per_map: f64,
}

/// The fuser's own cost for one configuration.
#[derive(Debug, Clone, Serialize)]
pub struct CostRow {
    /// Nodes per group.
    pub nodes: usize,
    /// Cells of each map.
    pub cells: usize,
    /// Microseconds per fused map, decoding to encoding.
    pub us_per_map: f64,
}

/// Both parts' figures.
#[derive(Debug, Clone, Serialize)]
pub struct LoadReport {
    /// On the broker.
    pub broker: Vec<BrokerRow>,
    /// In process.
    pub cost: Vec<CostRow>,
}

/// A node's map: it sees a band of columns (free with a few occupied cells), the rest unknown.
fn node_map(cols: u32, rows: u32, node: usize, nodes: usize) -> OccupancyMap<Vec<u8>> {
    let band = (cols as usize).div_ceil(nodes.max(1)).max(1);
    let mut store = Vec::with_capacity(cols as usize * rows as usize + 1);
    for r in 0..rows as usize {
        for c in 0..cols as usize {
            let mine =
                c / band == node % nodes.max(1) || (c + band / 2) / band == node % nodes.max(1);
            store.push(if !mine {
                Cell::Unknown as u8
            } else if (r * 31 + c * 17 + node).is_multiple_of(23) {
                Cell::Occupied as u8
            } else {
                Cell::Free as u8
            });
        }
    }
    store.push(Cell::Unknown as u8);
    OccupancyMap::from_storage(cols, rows, store).unwrap_or_else(|_| {
        OccupancyMap::from_storage(1, 1, vec![Cell::Unknown as u8; 2])
            .unwrap_or_else(|_| unreachable!())
    })
}

fn encode(map: &OccupancyMap<Vec<u8>>, meta: FrameMeta) -> Vec<u8> {
    let mut out = vec![0; max_frame_len(map.cell_count())];
    let n = encode_frame(&meta, map, &mut out).unwrap_or(0);
    out.truncate(n);
    out
}

/// The fuser's own cost: microseconds per fused map for each node count and map size.
pub fn fuser_cost(nodes: &[usize], sizes: &[(u32, u32)], groups: u32) -> Vec<CostRow> {
    let mut rows = Vec::new();
    for &(cols, rows_) in sizes {
        for &n in nodes {
            let ids: Vec<NodeId> = (0..n)
                .filter_map(|i| NodeId::new(&format!("s{i}")).ok())
                .collect();
            let maps: Vec<_> = (0..n).map(|i| node_map(cols, rows_, i, n)).collect();
            let frames: Vec<Vec<Vec<u8>>> = (0..groups)
                .map(|g| {
                    maps.iter()
                        .map(|m| {
                            encode(
                                m,
                                FrameMeta {
                                    site_id: 1,
                                    seq: g,
                                    timestamp_us: g as u64,
                                },
                            )
                        })
                        .collect()
                })
                .collect();
            let t0 = Instant::now();
            let mut f = Fuser::new(
                FuseConfig {
                    site: "bench".into(),
                    site_id: 1,
                    cols,
                    rows: rows_,
                    grouping: Grouping::Sequence,
                    group_timeout: Duration::from_secs(10),
                    node_timeout: Duration::from_secs(60),
                    nodes: Some(ids.clone()),
                },
                t0,
            );
            let mut out = vec![0; max_frame_len(cols as usize * rows_ as usize)];
            let start = Instant::now();
            let mut fused = 0usize;
            for g in &frames {
                for (id, fr) in ids.iter().zip(g) {
                    f.frame(id, fr, t0);
                }
                for m in f.take_ready() {
                    let _ = encode_frame(&m.meta, &m.map, &mut out);
                    fused += 1;
                }
            }
            let us = start.elapsed().as_secs_f64() * 1e6 / fused.max(1) as f64;
            rows.push(CostRow {
                nodes: n,
                cells: cols as usize * rows_ as usize,
                us_per_map: us,
            });
        }
    }
    rows
}

fn cpu_ticks(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command's closing parenthesis: state is field 3, utime 14, stime 15.
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

fn wall_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// Runs both parts.
pub fn run(opts: &LoadOptions, log: &mut dyn FnMut(&str)) -> Result<LoadReport> {
    let site = Site::load(&opts.site)?;
    std::fs::create_dir_all(&opts.dir)
        .with_context(|| format!("{}: cannot create folder", opts.dir.display()))?;
    let (enc, _) = lutgen::generate(&site, None, <dyn crate::Progress>::none())?;
    let lut_path = opts.dir.join("site.lut");
    std::fs::write(&lut_path, &enc.bytes)?;
    let site_id = freespace_luts::LutStack::parse(&enc.bytes)
        .context("the site's LUT")?
        .floor()
        .site_id();
    let mut broker_rows = Vec::new();
    for &n in &opts.nodes {
        log(&format!(
            "{n} simulated nodes, {} groups at {} fps ...",
            opts.groups, opts.fps
        ));
        broker_rows.push(broker_run(opts, &site, &lut_path, site_id, n)?);
    }
    log("the fuser's own cost, in process ...");
    let cost = fuser_cost(&[8, 16, 32], &[(160, 120), (320, 240), (640, 480)], 50);
    Ok(LoadReport {
        broker: broker_rows,
        cost,
    })
}

/// One run on the broker with `n` simulated nodes. One long function on purpose: the broker,
/// the fuser process, the nodes' sessions and the measurement share their timing.
fn broker_run(
    opts: &LoadOptions,
    site: &Site,
    lut: &Path,
    site_id: u32,
    n: usize,
) -> Result<BrokerRow> {
    let topics = Topics::new(&site.name)?;
    let base = format!("freespace/{}", site.name);
    let users = vec![
        User {
            name: "fuser".into(),
            password: "fuser-pw".into(),
            acl: vec![
                (Access::Read, format!("{base}/node/#")),
                (Access::Write, format!("{base}/map")),
                (Access::Write, format!("{base}/status")),
            ],
        },
        User {
            name: "sim".into(),
            password: "sim-pw".into(),
            acl: vec![
                (Access::Write, format!("{base}/node/#")),
                (Access::Read, format!("{base}/#")),
            ],
        },
    ];
    let dir = opts.dir.join(format!("nodes{n}"));
    std::fs::create_dir_all(&dir)?;
    let broker = TestBroker::start_quiet(&dir, &users)?;
    let url = BrokerUrl::parse(&broker.url())?;
    let cfg = BrokerConfig::new(url, Some(Credentials::new("sim", "sim-pw")));
    let ids: Vec<NodeId> = (0..n)
        .filter_map(|i| NodeId::new(&format!("s{i:02}")).ok())
        .collect();
    let list: Vec<String> = ids.iter().map(|i| i.to_string()).collect();
    let log_file = std::fs::File::create(dir.join("fuser.log"))?;
    let mut fuser = Command::new(&opts.exe)
        .args([
            "fuse",
            &site.path.display().to_string(),
            "--lut",
            &lut.display().to_string(),
        ])
        .args([
            "--mqtt",
            &broker.url(),
            "--mqtt-user",
            "fuser",
            "--nodes",
            &list.join(","),
        ])
        .args(["--group-timeout-ms", "1000", "--until-all-offline"])
        .env(PASSWORD_ENV, "fuser-pw")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log_file)
        .spawn()
        .context("cannot start the fuser")?;
    let watcher = Session::start(&cfg, "freespace-bench-watch", None)?;
    watcher.wait_connected(Duration::from_secs(10), &mut |_| {})?;
    watcher
        .client
        .subscribe(topics.site_map(), QoS::AtMostOnce)?;
    watcher
        .client
        .subscribe(topics.site_status(), QoS::AtMostOnce)?;
    // The fuser is up once its status is there.
    let up = Instant::now();
    while up.elapsed() < Duration::from_secs(20) {
        if let Ok(Event::Message { topic, .. }) =
            watcher.events.recv_timeout(Duration::from_millis(100))
        {
            if topic == topics.site_status() {
                break;
            }
        }
    }
    let mut sessions = Vec::new();
    for id in &ids {
        let s = Session::start(&cfg, &format!("freespace-bench-{id}"), None)?;
        s.wait_connected(Duration::from_secs(10), &mut |_| {})?;
        sessions.push(s);
    }
    let status = |id: &NodeId, state: State| {
        serde_json::to_vec(&NodeStatus {
            state,
            node: id.to_string(),
            site: site.name.clone(),
            site_id,
            cameras: Vec::new(),
            frames: 0,
            published: 0,
            dropped: 0,
            fps: 0.0,
            last_seq: None,
            last_error: None,
        })
        .unwrap_or_default()
    };
    for (id, s) in ids.iter().zip(&sessions) {
        let _ = s.client.publish(
            topics.node_status(id),
            QoS::AtLeastOnce,
            true,
            status(id, State::Online),
        );
    }
    std::thread::sleep(Duration::from_millis(500));
    let (cols, rows) = (site.grid.cols, site.grid.rows);
    let maps: Vec<_> = (0..n).map(|i| node_map(cols, rows, i, n)).collect();
    let period = Duration::from_secs_f64(1.0 / opts.fps.max(0.1));
    let cpu0 = (cpu_ticks(fuser.id()), cpu_ticks(broker.pid()));
    let start = Instant::now();
    let mut latencies = Vec::new();
    let mut arrivals: Vec<Instant> = Vec::new();
    let mut take = |latencies: &mut Vec<f64>, wait: Duration| {
        let deadline = Instant::now() + wait;
        while let Ok(ev) = watcher.events.recv_timeout(
            deadline
                .saturating_duration_since(Instant::now())
                .max(Duration::from_micros(1)),
        ) {
            if let Event::Message {
                topic, mut payload, ..
            } = ev
            {
                if topic == topics.site_map() {
                    if payload.last() == Some(&0) {
                        payload.pop();
                    }
                    if let Ok(f) = MapFrame::decode(&mut payload) {
                        let ts = f.header().meta.timestamp_us;
                        latencies.push(wall_us().saturating_sub(ts) as f64 / 1e3);
                        arrivals.push(Instant::now());
                    }
                }
            }
            if Instant::now() >= deadline {
                break;
            }
        }
    };
    for g in 0..opts.groups {
        let due = start + period * g;
        take(
            &mut latencies,
            due.saturating_duration_since(Instant::now()),
        );
        let ts = wall_us();
        for ((id, s), m) in ids.iter().zip(&sessions).zip(&maps) {
            let meta = FrameMeta {
                site_id,
                seq: g,
                timestamp_us: ts,
            };
            let _ =
                s.client
                    .try_publish(topics.node_map(id), QoS::AtMostOnce, false, encode(m, meta));
        }
    }
    take(&mut latencies, Duration::from_millis(1500));
    let elapsed = start.elapsed().as_secs_f64();
    // The rate over the fused maps' arrivals: the wait for stragglers after the last group
    // is not part of it.
    let span = match (arrivals.first(), arrivals.last()) {
        (Some(a), Some(b)) if arrivals.len() > 1 => {
            b.saturating_duration_since(*a).as_secs_f64() / (arrivals.len() - 1) as f64
        }
        _ => f64::NAN,
    };
    let cpu1 = (cpu_ticks(fuser.id()), cpu_ticks(broker.pid()));
    for (id, s) in ids.iter().zip(&sessions) {
        let _ = s.client.publish(
            topics.node_status(id),
            QoS::AtLeastOnce,
            true,
            status(id, State::Offline),
        );
    }
    let end = Instant::now();
    while end.elapsed() < Duration::from_secs(10) {
        if let Ok(Some(_)) = fuser.try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = fuser.kill();
    let _ = fuser.wait();
    let pct = |a: Option<u64>, b: Option<u64>| match (a, b) {
        (Some(a), Some(b)) => (b.saturating_sub(a)) as f64 * 10.0 / 1e3 / elapsed * 100.0,
        _ => f64::NAN,
    };
    let fused = latencies.len();
    let fuser_cpu = pct(cpu0.0, cpu1.0);
    latencies.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| {
        latencies
            .get(((latencies.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    Ok(BrokerRow {
        nodes: n,
        cells: cols as usize * rows as usize,
        groups: opts.groups,
        fused,
        maps_per_second: 1.0 / span,
        latency_ms: (q(0.5), q(0.99)),
        cpu_percent: (fuser_cpu, pct(cpu0.1, cpu1.1)),
        fuser_ms_per_map: fuser_cpu / 100.0 * elapsed * 1e3 / fused.max(1) as f64,
    })
}
