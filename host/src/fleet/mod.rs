//! Many capture nodes, one map: nodes publish their map frames over MQTT, a fuser ORs their
//! evidence into the site's map and publishes it.
//!
//! | file | what lives there |
//! |---|---|
//! | `topics.rs` | the topics of a site, validated site names and node ids |
//! | `mqtt.rs` | broker URLs, credentials, a session over rumqttc's reconnecting event loop |
//! | `status.rs` | the retained JSON status of a node and of the fuser, the last will |
//! | `node.rs` | a node: some cameras of a site, the streaming kernel, one frame per message |
//! | `fuse.rs` | the fuser's state: grouping, OR of the evidence, rejections, offline nodes |
//! | `fuse_tests.rs` | the tests of the fuser's state |
//! | `fuser.rs` | the fuser over MQTT: fused maps, their tracks, zone states, its status |
//! | `zones.rs` | zone occupancy (`ON`/`OFF` with a hold-off) and Home Assistant's discovery configs |
//! | `gateway.rs` | a board's UART (or a TCP stream) of COBS-framed map frames to its node topic |
//! | `load.rs` | the fuser under load: simulated nodes on the broker, and the fuser's own cost |
//! | `board.rs` | a simulated board on a UART for the check: frames over loopback TCP with noise |
//! | `broker.rs` | a real mosquitto on a loopback port with password and ACL files, restartable, for checks |
//! | `check.rs` | the end-to-end check: nodes, fuser, faults and intruders on that broker |
//! | `check_verdict.rs` | the check's verdict: fused maps against the single-process maps, failures |
//!
//! Every message on a map topic is one map frame of [`freespace_core::wire`] as
//! [`freespace_core::wire::encode_frame`] writes it: COBS-encoded with its trailing zero, the
//! same bytes a serial link carries, so a gateway forwards them unchanged and one decoder
//! serves both (MQTT delimits the messages; the COBS overhead is one byte in 254). The fuser
//! also takes a message without the trailing zero. The site id in every frame is the site's
//! LUT's ([`freespace_luts::Lut::site_id`], a CRC-32 of its mapping): a board's device LUT and
//! the host's LUT of one site have the same.
//!
//! May use [`crate::io`], [`crate::setup`],
//! [`crate::longterm`] (the layers behind the tracks topic), [`crate::sim`] (the check's
//! scene) and core's `stream`, `evidence` and `wire`.

pub mod board;
pub mod broker;
pub mod check;
pub mod fuse;
pub mod fuser;
pub mod gateway;
pub mod load;
pub mod mqtt;
pub mod node;
pub mod status;
pub mod topics;
pub mod zones;
