//! The fuser's state: nodes' map frames in, fused map frames out, without any I/O (the MQTT
//! side is in `fuser.rs`), so every rule here is tested with frames and a clock of the tests'
//! own.
//!
//! A node's map frame carries its evidence: a cell its cameras see is free or occupied, a cell
//! they do not see is unknown ([`freespace_core::evidence`], `add_map`). The fuser groups the
//! frames of one capture instant and ORs their evidence, so the fused map equals the map one
//! process would compute from all the cameras of those frames.
//!
//! Grouping:
//! - **By sequence number** (default): the nodes share a frame-sync line (or replay one
//!   recording), so the frames of one instant carry the same number.
//! - **By timestamp** within a window (half a frame period is the natural choice): the frames'
//!   capture timestamps must come from one clock, e.g. wall clocks disciplined by NTP or PTP.
//!   A node whose clock is off by more than the window lands in groups of its own: its frames
//!   are then late (counted, dropped) or fill a group alone, and the fused maps lose its cells.
//!
//! A group is published when every expected node has sent its frame, or when its deadline (the
//! group timeout after its first frame) passes; then a node that missed it contributes no
//! evidence at all, so the cells only it sees are unknown or occupied, never stale free. Groups
//! are published in order: publishing one publishes every older open group first. A frame for
//! a group already published is late: counted and dropped.
//!
//! Expected nodes: those listed (`--nodes`), plus those heard from (status `online` or a good
//! frame), less those offline (last will, a clean stop, or nothing heard for the node timeout)
//! and those rejected. A frame is rejected, counted under its node's name and never fused when
//! it does not decode (truncated, corrupt), carries another site id (another site's or a stale
//! LUT), has another map size, or comes from a node that is not listed. A node is rejected (no
//! longer waited for) when such a frame comes while it is not online; an online node's bad
//! frame is only counted.

use super::status::{FuserStatus, NodeCounts, NodeStatus, State, OFFLINE};
use super::topics::NodeId;
use freespace_core::evidence::Evidence;
use freespace_core::map::OccupancyMap;
use freespace_core::wire::{FrameMeta, MapFrame, WireError};
use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

/// How frames are grouped (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grouping {
    /// By sequence number.
    Sequence,
    /// By capture timestamp, within `window_us` of the group's first frame.
    Timestamp {
        /// The window, microseconds.
        window_us: u64,
    },
}

/// What the fuser is set up with.
#[derive(Debug, Clone)]
pub struct FuseConfig {
    /// The site name (for the status).
    pub site: String,
    /// The site id frames must carry (the site LUT's `site_id`).
    pub site_id: u32,
    /// Map columns.
    pub cols: u32,
    /// Map rows.
    pub rows: u32,
    /// How frames are grouped.
    pub grouping: Grouping,
    /// How long a group waits for missing nodes after its first frame.
    pub group_timeout: Duration,
    /// A node not heard from for this long is offline.
    pub node_timeout: Duration,
    /// The site's nodes, when fixed; `None`: every node that sends good frames.
    pub nodes: Option<Vec<NodeId>>,
}

/// A fused map, ready to publish.
#[derive(Debug, Clone)]
pub struct FusedMap {
    /// Site id, the group's sequence number and its earliest capture timestamp.
    pub meta: FrameMeta,
    /// The fused map (cells + 1 bytes of storage, as every map of the crate).
    pub map: OccupancyMap<Vec<u8>>,
    /// The nodes whose frames are in it.
    pub nodes: Vec<NodeId>,
    /// The expected nodes whose frames are not.
    pub missing: Vec<NodeId>,
}

/// Something worth a log line: a node's state changed, or a frame was rejected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Notice {
    /// The node is online.
    Online(NodeId),
    /// The node is offline, and why.
    Offline(NodeId, String),
    /// The node's frames are rejected, and why.
    Rejected(NodeId, String),
}

impl std::fmt::Display for Notice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Notice::Online(n) => write!(f, "node {n}: online"),
            Notice::Offline(n, why) => write!(f, "node {n}: offline ({why})"),
            Notice::Rejected(n, why) => write!(f, "node {n}: rejected: {why}"),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum NodeState {
    Waiting,
    Online,
    Offline(String),
    Rejected(String),
}

struct Node {
    state: NodeState,
    last_heard: Instant,
    counts: NodeCounts,
}

struct Group {
    seq: u32,
    timestamp_us: u64,
    deadline: Instant,
    evidence: Evidence<Vec<u8>>,
    nodes: BTreeSet<NodeId>,
}

/// The most nodes the fuser keeps a record of; messages of further ids are only counted.
pub const MAX_NODES: usize = 1024;

/// The fuser's state (see the module documentation).
pub struct Fuser {
    cfg: FuseConfig,
    nodes: BTreeMap<NodeId, Node>,
    open: Vec<Group>,
    ready: Vec<FusedMap>,
    last_seq: Option<u32>,
    last_timestamp_us: Option<u64>,
    next_seq: u32,
    groups: u64,
    complete: u64,
    unknown: u64,
    last_group: Option<(u32, Vec<String>)>,
    started: Instant,
    notices: Vec<Notice>,
}

impl Fuser {
    /// A fuser with no frame yet; listed nodes wait from `now`.
    pub fn new(cfg: FuseConfig, now: Instant) -> Fuser {
        let mut nodes = BTreeMap::new();
        for n in cfg.nodes.iter().flatten() {
            nodes.insert(
                n.clone(),
                Node {
                    state: NodeState::Waiting,
                    last_heard: now,
                    counts: NodeCounts::default(),
                },
            );
        }
        Fuser {
            cfg,
            nodes,
            open: Vec::new(),
            ready: Vec::new(),
            last_seq: None,
            last_timestamp_us: None,
            next_seq: 0,
            groups: 0,
            complete: 0,
            unknown: 0,
            last_group: None,
            started: now,
            notices: Vec::new(),
        }
    }

    fn cells(&self) -> usize {
        self.cfg.cols as usize * self.cfg.rows as usize
    }

    fn node(&mut self, id: &NodeId, now: Instant) -> Option<&mut Node> {
        if !self.nodes.contains_key(id) && self.nodes.len() < MAX_NODES {
            self.nodes.insert(
                id.clone(),
                Node {
                    state: NodeState::Offline("not heard yet".into()),
                    last_heard: now,
                    counts: NodeCounts::default(),
                },
            );
        }
        self.nodes.get_mut(id)
    }

    fn set_state(&mut self, id: &NodeId, state: NodeState) {
        let Some(n) = self.nodes.get_mut(id) else {
            return;
        };
        if n.state == state {
            return;
        }
        n.state = state.clone();
        self.notices.push(match state {
            NodeState::Online | NodeState::Waiting => Notice::Online(id.clone()),
            NodeState::Offline(why) => Notice::Offline(id.clone(), why),
            NodeState::Rejected(why) => Notice::Rejected(id.clone(), why),
        });
    }

    fn listed(&self, id: &NodeId) -> bool {
        self.cfg.nodes.as_ref().is_none_or(|l| l.contains(id))
    }

    fn expected(&self) -> BTreeSet<NodeId> {
        self.nodes
            .iter()
            .filter(|(_, n)| matches!(n.state, NodeState::Online | NodeState::Waiting))
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// A message under a node topic whose id is not valid.
    pub fn bad_node_id(&mut self) {
        self.unknown += 1;
    }

    /// A node's status message (JSON, or the last will [`OFFLINE`]).
    pub fn status_message(&mut self, id: &NodeId, payload: &[u8], now: Instant) {
        if !self.listed(id) {
            return;
        }
        let state = if payload == OFFLINE.as_bytes() {
            NodeState::Offline("connection lost (last will)".into())
        } else {
            match serde_json::from_slice::<NodeStatus>(payload) {
                Ok(s) if s.state == State::Offline => NodeState::Offline("stopped".into()),
                Ok(_) => NodeState::Online,
                Err(_) => return,
            }
        };
        let Some(n) = self.node(id, now) else { return };
        if matches!(n.state, NodeState::Rejected(_)) && state == NodeState::Online {
            return;
        }
        if state == NodeState::Online {
            n.last_heard = now;
        }
        self.set_state(id, state);
        self.publish_complete();
    }

    /// A node's map frame (the message payload: the COBS-encoded frame, with or without its
    /// trailing zero). Rejections are counted and noticed; a good frame joins its group.
    pub fn frame(&mut self, id: &NodeId, payload: &[u8], now: Instant) {
        let mut buf = payload.to_vec();
        if buf.last() == Some(&0) {
            buf.pop();
        }
        let (cols, rows, site_id) = (self.cfg.cols, self.cfg.rows, self.cfg.site_id);
        let cells = self.cells();
        let decoded = MapFrame::decode(&mut buf).and_then(|f| {
            let h = *f.header();
            let mut map = OccupancyMap::new(h.cols, h.rows, vec![0u8; f.cell_count() + 1])
                .map_err(|_| WireError::Header)?;
            f.write_map(&mut map)?;
            Ok((h, map))
        });
        let listed = self.listed(id);
        let Some(node) = self.node(id, now) else {
            self.unknown += 1;
            return;
        };
        let (h, map) = match decoded {
            Ok(x) => x,
            Err(e) => {
                match e {
                    // A COBS block that runs past the end is what a cut message looks like.
                    WireError::Truncated | WireError::Cobs => node.counts.truncated += 1,
                    _ => node.counts.corrupt += 1,
                }
                return;
            }
        };
        let mut listed_only = false;
        let reject = if h.meta.site_id != site_id {
            node.counts.other_site += 1;
            Some(format!(
                "its frames carry site id {:#010x}, the site's is {site_id:#010x} \
                 (another site's or a stale LUT)",
                h.meta.site_id
            ))
        } else if (h.cols, h.rows) != (cols, rows) {
            node.counts.wrong_size += 1;
            Some(format!(
                "its map is {}x{} cells, the site's {cols}x{rows}",
                h.cols, h.rows
            ))
        } else if !listed {
            listed_only = true;
            Some("not one of the site's nodes (--nodes)".into())
        } else {
            None
        };
        if let Some(why) = reject {
            if listed_only {
                self.unknown += 1;
            }
            // A node that sends good frames stays in the groups: one bad frame (damaged on
            // the way, or forged) must not make the groups stop waiting for it.
            let online = self
                .nodes
                .get(id)
                .is_some_and(|n| n.state == NodeState::Online);
            if !online || !listed {
                self.set_state(id, NodeState::Rejected(why));
                self.publish_complete();
            }
            return;
        }
        if let Some(n) = self.nodes.get_mut(id) {
            n.last_heard = now;
        }
        self.set_state(id, NodeState::Online);
        self.join(id, h.meta, &map, now, cells);
        self.publish_complete();
    }

    /// Adds a good frame to its group (or counts it late or duplicate).
    fn join(
        &mut self,
        id: &NodeId,
        meta: FrameMeta,
        map: &OccupancyMap<Vec<u8>>,
        now: Instant,
        cells: usize,
    ) {
        let at = match self.cfg.grouping {
            Grouping::Sequence => self.open.iter().position(|g| g.seq == meta.seq),
            Grouping::Timestamp { window_us } => self
                .open
                .iter()
                .position(|g| g.timestamp_us.abs_diff(meta.timestamp_us) <= window_us),
        };
        let late = match self.cfg.grouping {
            Grouping::Sequence => self
                .last_seq
                .is_some_and(|l| (l.wrapping_sub(meta.seq) as i32) >= 0),
            Grouping::Timestamp { window_us } => self
                .last_timestamp_us
                .is_some_and(|t| meta.timestamp_us <= t.saturating_add(window_us)),
        };
        fn counts<'f>(f: &'f mut Fuser, id: &NodeId) -> Option<&'f mut NodeCounts> {
            f.nodes.get_mut(id).map(|n| &mut n.counts)
        }
        let at = match at {
            Some(i) => i,
            None if late => {
                if let Some(c) = counts(self, id) {
                    c.late += 1;
                }
                return;
            }
            None => {
                let seq = match self.cfg.grouping {
                    Grouping::Sequence => meta.seq,
                    Grouping::Timestamp { .. } => {
                        let s = self.next_seq;
                        self.next_seq = self.next_seq.wrapping_add(1);
                        s
                    }
                };
                let Ok(evidence) =
                    Evidence::new(cells, vec![0; Evidence::<Vec<u8>>::storage_len(cells)])
                else {
                    return;
                };
                // In capture order, not arrival order: a node that lags (or comes back
                // later after a broker restart) opens groups older than some already open.
                let before = |g: &Group| match self.cfg.grouping {
                    Grouping::Sequence => (meta.seq.wrapping_sub(g.seq) as i32) < 0,
                    Grouping::Timestamp { .. } => meta.timestamp_us < g.timestamp_us,
                };
                let i = self.open.iter().position(before).unwrap_or(self.open.len());
                self.open.insert(
                    i,
                    Group {
                        seq,
                        timestamp_us: meta.timestamp_us,
                        deadline: now + self.cfg.group_timeout,
                        evidence,
                        nodes: BTreeSet::new(),
                    },
                );
                i
            }
        };
        let Some(g) = self.open.get_mut(at) else {
            return;
        };
        if !g.nodes.insert(id.clone()) {
            if let Some(c) = counts(self, id) {
                c.duplicate += 1;
            }
            return;
        }
        g.timestamp_us = g.timestamp_us.min(meta.timestamp_us);
        // Same cell count: checked against the site's map size above.
        let _ = g.evidence.add_map(map);
        if let Some(c) = counts(self, id) {
            c.fused += 1;
            c.last_seq = Some(meta.seq);
        }
    }

    /// Publishes every group that has all expected nodes, with the older groups before it.
    fn publish_complete(&mut self) {
        let expected = self.expected();
        let last_complete = self
            .open
            .iter()
            .enumerate()
            .filter(|(_, g)| expected.is_subset(&g.nodes))
            .map(|(i, _)| i)
            .next_back();
        if let Some(i) = last_complete {
            self.publish_through(i);
        }
    }

    /// Publishes the open groups `0..=i` (open groups are kept in capture order: sequence
    /// numbers, or timestamps).
    fn publish_through(&mut self, i: usize) {
        let expected = self.expected();
        let cells = self.cells();
        let groups: Vec<Group> = self
            .open
            .drain(..=i.min(self.open.len().saturating_sub(1)))
            .collect();
        for g in groups {
            let mut map = match OccupancyMap::new(self.cfg.cols, self.cfg.rows, vec![0; cells + 1])
            {
                Ok(m) => m,
                Err(_) => continue,
            };
            let _ = g.evidence.write_map(&mut map);
            let missing: Vec<NodeId> = expected.difference(&g.nodes).cloned().collect();
            for m in &missing {
                if let Some(n) = self.nodes.get_mut(m) {
                    n.counts.missed_groups += 1;
                }
            }
            self.groups += 1;
            if missing.is_empty() {
                self.complete += 1;
            }
            self.last_seq = Some(g.seq);
            self.last_timestamp_us = Some(g.timestamp_us);
            let nodes: Vec<NodeId> = g.nodes.into_iter().collect();
            self.last_group = Some((g.seq, nodes.iter().map(|n| n.to_string()).collect()));
            self.ready.push(FusedMap {
                meta: FrameMeta {
                    site_id: self.cfg.site_id,
                    seq: g.seq,
                    timestamp_us: g.timestamp_us,
                },
                map,
                nodes,
                missing,
            });
        }
    }

    /// Advances the clock: nodes not heard from for the node timeout go offline, and groups
    /// past their deadline are published without the nodes they miss.
    pub fn tick(&mut self, now: Instant) {
        let timeout = self.cfg.node_timeout;
        let gone: Vec<NodeId> = self
            .nodes
            .iter()
            .filter(|(_, n)| matches!(n.state, NodeState::Online | NodeState::Waiting))
            .filter(|(_, n)| now.saturating_duration_since(n.last_heard) > timeout)
            .map(|(id, _)| id.clone())
            .collect();
        for id in gone {
            let why = format!("nothing heard for {:.1} s", timeout.as_secs_f64());
            self.set_state(&id, NodeState::Offline(why));
        }
        if let Some(i) = self.open.iter().rposition(|g| g.deadline <= now) {
            self.publish_through(i);
        }
        self.publish_complete();
    }

    /// Publishes every open group now (at the end of a run).
    pub fn flush(&mut self) {
        if !self.open.is_empty() {
            self.publish_through(self.open.len() - 1);
        }
    }

    /// The fused maps ready to publish, oldest first.
    pub fn take_ready(&mut self) -> Vec<FusedMap> {
        std::mem::take(&mut self.ready)
    }

    /// Node state changes and rejections since the last call.
    pub fn take_notices(&mut self) -> Vec<Notice> {
        std::mem::take(&mut self.notices)
    }

    /// Whether every node heard of is offline (and at least one was heard of).
    pub fn all_offline(&self) -> bool {
        let mut seen = false;
        for n in self.nodes.values() {
            match n.state {
                NodeState::Online | NodeState::Waiting => return false,
                NodeState::Offline(_) => seen = true,
                NodeState::Rejected(_) => {}
            }
        }
        seen
    }

    /// The status document.
    pub fn status(&self, state: State, now: Instant, last_error: Option<String>) -> FuserStatus {
        let secs = now.saturating_duration_since(self.started).as_secs_f64();
        FuserStatus {
            state,
            site: self.cfg.site.clone(),
            site_id: self.cfg.site_id,
            grouping: match self.cfg.grouping {
                Grouping::Sequence => "sequence".into(),
                Grouping::Timestamp { window_us } => format!("timestamp, window {window_us} us"),
            },
            groups: self.groups,
            complete: self.complete,
            nodes: self
                .nodes
                .iter()
                .map(|(id, n)| {
                    let mut c = n.counts.clone();
                    (c.state, c.reason) = match &n.state {
                        NodeState::Waiting => ("waiting".into(), None),
                        NodeState::Online => ("online".into(), None),
                        NodeState::Offline(w) => ("offline".into(), Some(w.clone())),
                        NodeState::Rejected(w) => ("rejected".into(), Some(w.clone())),
                    };
                    (id.to_string(), c)
                })
                .collect(),
            unknown_node_messages: self.unknown,
            last_group: self.last_group.clone(),
            maps_per_second: if secs > 0.0 {
                self.groups as f64 / secs
            } else {
                0.0
            },
            last_error,
        }
    }
}

#[cfg(test)]
#[path = "fuse_tests.rs"]
mod tests;
