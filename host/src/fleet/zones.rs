//! Zone occupancy for home and building automation: per zone of the site
//! ([`crate::setup::site::Zone`]) an `ON`/`OFF` state on `freespace/<site>/zone/<zone>/state`
//! (retained), and, for Home Assistant, an MQTT discovery config per zone.
//!
//! The rule: a zone is occupied while the obstacles of the long-term layers (what moved into
//! the scene; static furniture is absorbed into the static layer and does not count) cover at
//! least its `min_area_m2` of floor inside it. It turns `ON` at the first fused map where that
//! holds, and `OFF` once it has not held for `off_delay_s` of capture time (the hold-off, so
//! that a person standing still for a moment or missed in one map does not flicker the
//! light). Times are the fused maps' capture timestamps, not the fuser's clock.
//!
//! Home Assistant's MQTT discovery: the retained config on
//! `<prefix>/binary_sensor/freespace_<site>/<zone>/config` (prefix `homeassistant` unless
//! told) makes each zone a `binary_sensor` of device class `occupancy`, available while the
//! fuser's status says `online`, all zones grouped under one device per site.
//!
//! Uses the site's zones and this module's topics.

use super::topics::Topics;
use crate::setup::site::Site;
use serde_json::json;

/// The state payloads.
pub const ON: &str = "ON";
/// See [`ON`].
pub const OFF: &str = "OFF";

/// The default discovery prefix of Home Assistant.
pub const HOMEASSISTANT_PREFIX: &str = "homeassistant";

/// One zone's fixed data and its state.
#[derive(Debug, Clone)]
struct Tracked {
    name: String,
    /// Per map cell, whether it belongs to the zone.
    member: Vec<bool>,
    /// Cells of obstacle inside the zone that make it occupied.
    min_cells: u32,
    off_delay_us: u64,
    /// The published state, `None` before the first map.
    on: Option<bool>,
    /// Capture time of the last map in which the zone was occupied.
    last_occupied_us: Option<u64>,
}

/// A zone's state changed (or was decided for the first time).
#[derive(Debug, Clone, PartialEq)]
pub struct ZoneChange {
    /// The zone.
    pub name: String,
    /// `true` for `ON`.
    pub on: bool,
    /// Obstacle floor inside the zone in the map that decided it, m².
    pub area_m2: f64,
}

/// The states of every zone of a site.
#[derive(Debug, Clone)]
pub struct ZoneTracker {
    zones: Vec<Tracked>,
    cell_m2: f64,
}

impl ZoneTracker {
    /// The zones of `site` on its grid, none decided yet.
    pub fn new(site: &Site) -> ZoneTracker {
        let grid = site.grid;
        let cell_m2 = grid.cell_size * grid.cell_size / 1e6;
        let zones = site
            .zones
            .iter()
            .map(|z| {
                let mut member = vec![false; grid.cell_count()];
                for c in z.cells(&grid) {
                    member[c as usize] = true;
                }
                Tracked {
                    name: z.name.clone(),
                    member,
                    min_cells: (z.min_area_m2 / cell_m2).ceil().max(1.0) as u32,
                    off_delay_us: (z.off_delay_s * 1e6) as u64,
                    on: None,
                    last_occupied_us: None,
                }
            })
            .collect();
        ZoneTracker { zones, cell_m2 }
    }

    /// Whether the site has no zones.
    pub fn is_empty(&self) -> bool {
        self.zones.is_empty()
    }

    /// The zone names, in site order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.zones.iter().map(|z| z.name.as_str())
    }

    /// Takes one map: `obstacle_cells` are the cells (linear indices) of its obstacles,
    /// `t_us` its capture time. Returns the zones whose state changed, and on the first map
    /// every zone.
    pub fn update(
        &mut self,
        obstacle_cells: impl IntoIterator<Item = usize>,
        t_us: u64,
    ) -> Vec<ZoneChange> {
        let mut counts = vec![0u32; self.zones.len()];
        for cell in obstacle_cells {
            for (z, n) in self.zones.iter().zip(counts.iter_mut()) {
                if z.member.get(cell).copied().unwrap_or(false) {
                    *n += 1;
                }
            }
        }
        let mut changes = Vec::new();
        for (z, &n) in self.zones.iter_mut().zip(&counts) {
            let occupied = n >= z.min_cells;
            if occupied {
                z.last_occupied_us = Some(t_us);
            }
            let on = occupied
                || z.on == Some(true)
                    && z.last_occupied_us
                        .is_some_and(|t| t_us.saturating_sub(t) < z.off_delay_us);
            if z.on != Some(on) {
                z.on = Some(on);
                changes.push(ZoneChange {
                    name: z.name.clone(),
                    on,
                    area_m2: f64::from(n) * self.cell_m2,
                });
            }
        }
        changes
    }

    /// Every zone's decided state, in site order (`None` before the first map).
    pub fn states(&self) -> impl Iterator<Item = (&str, Option<bool>)> {
        self.zones.iter().map(|z| (z.name.as_str(), z.on))
    }
}

/// The state topic of zone `zone`: `freespace/<site>/zone/<zone>/state`.
pub fn state_topic(topics: &Topics, zone: &str) -> String {
    format!("freespace/{}/zone/{zone}/state", topics.site())
}

/// The payload of a state.
pub fn state_payload(on: bool) -> &'static str {
    if on {
        ON
    } else {
        OFF
    }
}

/// Home Assistant's discovery topic and config payload for zone `zone`, under `prefix`.
pub fn discovery(topics: &Topics, prefix: &str, zone: &str) -> (String, serde_json::Value) {
    let site = topics.site();
    let device = format!("freespace_{site}");
    let topic = format!("{prefix}/binary_sensor/{device}/{zone}/config");
    let config = json!({
        "name": zone,
        "unique_id": format!("{device}_{zone}"),
        "device_class": "occupancy",
        "state_topic": state_topic(topics, zone),
        "payload_on": ON,
        "payload_off": OFF,
        "availability_topic": topics.site_status(),
        // The fuser's retained status is its JSON while it runs and its last will, the bare
        // word, when it is gone.
        "availability_template": "{{ 'offline' if value == 'offline' else value_json.state }}",
        "payload_available": "online",
        "payload_not_available": "offline",
        "device": {
            "identifiers": [device],
            "name": format!("freespace {site}"),
            "manufacturer": "freespace",
            "model": "fuser",
        },
    });
    (topic, config)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::site::Zone;
    use freespace_core::map::Grid;

    /// A 10 x 10 grid of 100 mm cells with one zone over its left half (columns 0..5).
    fn tracker(off_delay_s: f64) -> ZoneTracker {
        let grid = Grid {
            origin_x: 0.0,
            origin_y: 0.0,
            cell_size: 100.0,
            cols: 10,
            rows: 10,
        };
        let site = Site {
            name: "t".into(),
            path: "site.toml".into(),
            grid,
            cameras: vec![],
            zones: vec![Zone {
                name: "left".into(),
                polygon: vec![[0.0, 0.0], [500.0, 0.0], [500.0, 1000.0], [0.0, 1000.0]],
                // Three cells of 0.01 m².
                min_area_m2: 0.03,
                off_delay_s,
            }],
        };
        ZoneTracker::new(&site)
    }

    #[test]
    fn on_at_once_off_after_the_hold_off() {
        let mut t = tracker(1.0);
        // First map: empty, decided OFF.
        let c = t.update([], 0);
        assert_eq!(c.len(), 1);
        assert!(!c[0].on);
        // Two cells inside, one outside: not enough.
        assert!(t.update([0, 1, 9], 100_000).is_empty());
        // Three inside: ON at once, with its area.
        let c = t.update([0, 1, 10], 200_000);
        assert_eq!(c.len(), 1);
        assert!(c[0].on);
        assert!((c[0].area_m2 - 0.03).abs() < 1e-12);
        // Empty for less than the hold-off: stays ON.
        assert!(t.update([], 700_000).is_empty());
        assert!(t.update([], 1_199_999).is_empty());
        // A full second after the last occupied map: OFF.
        let c = t.update([], 1_200_000);
        assert_eq!(c.len(), 1);
        assert!(!c[0].on);
        assert_eq!(t.states().collect::<Vec<_>>(), vec![("left", Some(false))]);
    }

    #[test]
    fn occupancy_in_the_hold_off_restarts_it() {
        let mut t = tracker(1.0);
        t.update([0, 1, 2], 0);
        t.update([], 900_000);
        // Occupied again just before the hold-off ends, then empty: OFF one second after that.
        assert!(t.update([2, 3, 4], 950_000).is_empty());
        assert!(t.update([], 1_900_000).is_empty());
        assert!(!t.update([], 1_950_000)[0].on);
    }

    #[test]
    fn a_zero_hold_off_follows_every_map() {
        let mut t = tracker(0.0);
        assert!(t.update([0, 1, 2], 0)[0].on);
        assert!(!t.update([], 1)[0].on);
    }

    #[test]
    fn discovery_config_is_a_home_assistant_occupancy_sensor() {
        let topics = Topics::new("lab").unwrap();
        let (topic, c) = discovery(&topics, HOMEASSISTANT_PREFIX, "door");
        assert_eq!(
            topic,
            "homeassistant/binary_sensor/freespace_lab/door/config"
        );
        assert_eq!(c["device_class"], "occupancy");
        assert_eq!(c["state_topic"], "freespace/lab/zone/door/state");
        assert_eq!(c["unique_id"], "freespace_lab_door");
        assert_eq!(c["availability_topic"], topics.site_status());
        assert_eq!(c["payload_on"], ON);
        assert_eq!(c["device"]["identifiers"][0], "freespace_lab");
    }
}
