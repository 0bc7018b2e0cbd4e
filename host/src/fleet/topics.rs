//! The MQTT topics of a site and the names that go into them.
//!
//! | topic | from | payload | QoS, retained |
//! |---|---|---|---|
//! | `freespace/<site>/node/<node>/map` | a node | one map frame ([`freespace_core::wire`]) | 0, no |
//! | `freespace/<site>/node/<node>/status` | a node (its last will: `offline`) | JSON ([`super::status::NodeStatus`]) | 1, yes |
//! | `freespace/<site>/map` | the fuser | one fused map frame | 0, no |
//! | `freespace/<site>/status` | the fuser | JSON ([`super::status::FuserStatus`]) | 1, yes |
//! | `freespace/<site>/tracks` | the fuser | JSON: a fused group's obstacles and tracks ([`super::fuser::tracks_record`]) | 0, no |
//!
//! A site name and a node id are one topic level each: 1 to [`MAX_NAME_LEN`] bytes of ASCII
//! letters, digits, `-` and `_` ([`crate::setup::site::check_level`], the rule the site file's
//! zone names follow too). That keeps out the MQTT wildcards `+` and `#`, the level separator
//! `/`, spaces and control characters, so a name can never widen a subscription or an ACL
//! entry. Uses the site's name rule and std.

use std::fmt;

/// The first topic level of every freespace topic.
pub const ROOT: &str = "freespace";
use crate::setup::site::check_level as check_name;
pub use crate::setup::site::{NameError, MAX_NAME_LEN};

/// A validated node id (one topic level).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(String);

impl NodeId {
    /// Checks `id` (see the module documentation).
    pub fn new(id: &str) -> Result<NodeId, NameError> {
        check_name("node id", id)?;
        Ok(NodeId(id.to_string()))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for NodeId {
    type Err = NameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        NodeId::new(s)
    }
}

/// What a topic under a site's `node/` level carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeTopic {
    /// `.../map`: map frames.
    Map,
    /// `.../status`: the retained status or the last will.
    Status,
}

/// What an incoming topic is, as the fuser sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Incoming {
    /// A node's topic with a valid id.
    Node(NodeId, NodeTopic),
    /// A node's topic whose id is not valid (counted, never fused).
    BadNodeId(String),
    /// Any other topic (the fuser's own, or unknown).
    Other,
}

/// The topics of one site.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    site: String,
}

impl Topics {
    /// The topics of the site `site` (the site file's `name`).
    pub fn new(site: &str) -> Result<Topics, NameError> {
        check_name("site name", site)?;
        Ok(Topics {
            site: site.to_string(),
        })
    }

    /// The site name.
    pub fn site(&self) -> &str {
        &self.site
    }

    /// `freespace/<site>/node/<node>/map`.
    pub fn node_map(&self, node: &NodeId) -> String {
        format!("{ROOT}/{}/node/{node}/map", self.site)
    }

    /// `freespace/<site>/node/<node>/status`.
    pub fn node_status(&self, node: &NodeId) -> String {
        format!("{ROOT}/{}/node/{node}/status", self.site)
    }

    /// `freespace/<site>/node/+/map`: every node's map frames.
    pub fn all_node_maps(&self) -> String {
        format!("{ROOT}/{}/node/+/map", self.site)
    }

    /// `freespace/<site>/node/+/status`: every node's status.
    pub fn all_node_status(&self) -> String {
        format!("{ROOT}/{}/node/+/status", self.site)
    }

    /// `freespace/<site>/map`: the fused map frames.
    pub fn site_map(&self) -> String {
        format!("{ROOT}/{}/map", self.site)
    }

    /// `freespace/<site>/tracks`: the obstacles and tracks of every fused group.
    pub fn site_tracks(&self) -> String {
        format!("{ROOT}/{}/tracks", self.site)
    }

    /// `freespace/<site>/status`: the fuser's status.
    pub fn site_status(&self) -> String {
        format!("{ROOT}/{}/status", self.site)
    }

    /// What `topic` is.
    pub fn classify(&self, topic: &str) -> Incoming {
        let mut levels = topic.split('/');
        let (Some(ROOT), Some(site), Some("node"), Some(id), Some(kind), None) = (
            levels.next(),
            levels.next(),
            levels.next(),
            levels.next(),
            levels.next(),
            levels.next(),
        ) else {
            return Incoming::Other;
        };
        if site != self.site {
            return Incoming::Other;
        }
        let kind = match kind {
            "map" => NodeTopic::Map,
            "status" => NodeTopic::Status,
            _ => return Incoming::Other,
        };
        match NodeId::new(id) {
            Ok(id) => Incoming::Node(id, kind),
            Err(_) => Incoming::BadNodeId(id.to_string()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_ids_keep_out_wildcards_separators_and_long_names() {
        assert!(NodeId::new("cam-rig_01").is_ok());
        for bad in ["a+b", "a#", "a/b", "a b", "é", "x\n"] {
            let e = NodeId::new(bad).unwrap_err();
            assert!(matches!(e, NameError::Character { .. }), "{bad}: {e}");
            assert!(e.to_string().starts_with("node id `"), "{e}");
        }
        assert_eq!(
            NodeId::new("").unwrap_err().to_string(),
            "node id: the name is empty"
        );
        let long = "n".repeat(MAX_NAME_LEN + 1);
        assert!(matches!(
            NodeId::new(&long),
            Err(NameError::TooLong { len: 65, .. })
        ));
        assert!(NodeId::new(&"n".repeat(MAX_NAME_LEN)).is_ok());
        assert!(Topics::new("de/mo").is_err());
    }

    #[test]
    fn topics_round_trip_through_classify() {
        let t = Topics::new("demo").unwrap();
        let n = NodeId::new("n1").unwrap();
        assert_eq!(t.node_map(&n), "freespace/demo/node/n1/map");
        assert_eq!(
            t.classify(&t.node_map(&n)),
            Incoming::Node(n.clone(), NodeTopic::Map)
        );
        assert_eq!(
            t.classify(&t.node_status(&n)),
            Incoming::Node(n, NodeTopic::Status)
        );
        assert_eq!(t.classify(&t.site_map()), Incoming::Other);
        assert_eq!(t.classify("freespace/other/node/n1/map"), Incoming::Other);
        assert_eq!(t.classify("freespace/demo/node/n1/map/x"), Incoming::Other);
        assert_eq!(
            t.classify("freespace/demo/node/a b/map"),
            Incoming::BadNodeId("a b".into())
        );
    }
}
