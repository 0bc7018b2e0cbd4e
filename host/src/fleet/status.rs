//! The retained JSON status documents of a node and of the fuser, and the last will.
//!
//! A node's status (`freespace/<site>/node/<node>/status`) is replaced by the broker with the
//! plain text [`OFFLINE`] when the node goes away without saying so (its last will); a node that
//! stops cleanly publishes its status with `state` [`State::Offline`] itself. Uses serde only.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The last will's payload.
pub const OFFLINE: &str = "offline";

/// A node's or the fuser's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum State {
    /// Running and connected.
    Online,
    /// Stopped, or gone (last will, timeout).
    Offline,
}

/// One camera of a node, in its status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraStatus {
    /// The site camera's name.
    pub name: String,
    /// Groups in which the camera delivered no frame.
    pub missed_frames: u64,
    /// Lines the camera missed in frames it delivered.
    pub missed_lines: u64,
}

/// A node's retained status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeStatus {
    /// Online, or offline after a clean stop.
    pub state: State,
    /// The node id.
    pub node: String,
    /// The site name.
    pub site: String,
    /// The site id its frames carry (the site LUT's `site_id`).
    pub site_id: u32,
    /// Its cameras.
    pub cameras: Vec<CameraStatus>,
    /// Map frames made.
    pub frames: u64,
    /// Map frames published.
    pub published: u64,
    /// Map frames not published (no connection, or the send queue full).
    pub dropped: u64,
    /// Maps per second over the run.
    pub fps: f64,
    /// The last sequence number sent.
    pub last_seq: Option<u32>,
    /// The last error (connection, recording), if any.
    pub last_error: Option<String>,
}

/// What the fuser counts per node.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NodeCounts {
    /// `online`, `offline`, `waiting` (listed, not heard yet) or `rejected`.
    pub state: String,
    /// Why the node is offline or rejected, in words.
    pub reason: Option<String>,
    /// Frames fused.
    pub fused: u64,
    /// Frames that came after their group was published (dropped).
    pub late: u64,
    /// Frames of a group the node had already sent (dropped).
    pub duplicate: u64,
    /// Frames with another site id: another site's or a stale LUT (dropped).
    pub other_site: u64,
    /// Frames of another map size (dropped).
    pub wrong_size: u64,
    /// Messages cut short: fewer bytes than the smallest frame or than their COBS blocks
    /// say (dropped).
    pub truncated: u64,
    /// Messages that do not decode: CRC, magic, version, header or cells (dropped).
    pub corrupt: u64,
    /// Groups published without this node's frame.
    pub missed_groups: u64,
    /// The last sequence number fused.
    pub last_seq: Option<u32>,
}

/// The fuser's retained status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FuserStatus {
    /// Online, or offline after it stopped.
    pub state: State,
    /// The site name.
    pub site: String,
    /// The site id (the site LUT's `site_id`).
    pub site_id: u32,
    /// How frames are grouped: `sequence` or `timestamp`.
    pub grouping: String,
    /// Fused maps published.
    pub groups: u64,
    /// Of those, groups with every expected node.
    pub complete: u64,
    /// Per node.
    pub nodes: BTreeMap<String, NodeCounts>,
    /// Messages under a node topic whose id is not valid, or from a node not in `--nodes`.
    pub unknown_node_messages: u64,
    /// The nodes of the last group published, and its sequence number.
    pub last_group: Option<(u32, Vec<String>)>,
    /// Fused maps per second over the run.
    pub maps_per_second: f64,
    /// The last error, if any.
    pub last_error: Option<String>,
}
