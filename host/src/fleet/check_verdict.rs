//! The verdict of the end-to-end check: the single-process maps of the recording against the
//! fused maps, and the figures turned into failures.

use super::{CheckOptions, CheckReport, Seen, ZoneReport};
use crate::fleet::fuser::GROUP_KEYS;
use crate::io::recording::Replay;
use crate::longterm::{frame_value, Pipeline, PipelineOptions, SiteLuts};
use crate::setup::site::Site;
use crate::sim::scene::{Aabb, Scene};
use anyhow::{Context, Result};
use freespace_core::evidence::Evidence;
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::OccupancyMap;
use freespace_luts::LutStack;
use std::time::Instant;

/// The single-process maps of the recording: all cameras (fast kernel), and the cameras of
/// every node but the killed one, or of the nodes a fused group names (evidence camera by
/// camera); compares each fused map, runs the long-term layers over those maps in the
/// fuser's order and compares the tracks records, and measures the fusing latency (one pass
/// over the recording does all of it).
pub(super) fn compare(
    opts: &CheckOptions,
    site: &Site,
    lut_bytes: &[u8],
    parts: &[(String, Vec<usize>)],
    seen: &Seen,
    report: &mut CheckReport,
) -> Result<()> {
    let lut = LutStack::parse(lut_bytes)
        .context("the site's LUT")?
        .floor();
    let bgs = crate::fleet::node::node_backgrounds(
        site,
        &(0..site.cameras.len()).collect::<Vec<_>>(),
        &opts.dir.join("recording"),
    )?;
    let bg_refs: Vec<&[u8]> = bgs.iter().map(|b| b.as_slice()).collect();
    let all_nodes: Vec<&str> = parts.iter().map(|(n, _)| n.as_str()).collect();
    let survivors = &all_nodes[..all_nodes.len().saturating_sub(1)];
    let luts = SiteLuts {
        bytes: lut.as_bytes().to_vec(),
    };
    let mut layers = Pipeline::for_maps(site, &luts, PipelineOptions::default())?;
    let mut zones = crate::fleet::zones::ZoneTracker::new(site);
    let mut zone_changes: Vec<(String, bool)> = Vec::new();
    let scene = Scene::demo();
    let mut found = vec![0usize; scene.obstacles.len()];
    let mut replay = Replay::open(&opts.dir.join("recording"))?;
    let last = report.killed.as_ref().map(|(_, s)| *s);
    let cells = lut.cell_count();
    let filed: std::collections::BTreeMap<u32, &serde_json::Value> = seen
        .tracks_file
        .iter()
        .filter_map(|r| Some((r["group"].as_u64()? as u32, r)))
        .collect();
    report.tracks_file_records = seen.tracks_file.len();
    let mut seq = 0u32;
    while let Some(group) = replay.next_group() {
        let live: Vec<&[u8]> = group
            .frames
            .iter()
            .map(|f| f.as_ref().map_or(&[][..], |(_, p)| p.as_slice()))
            .collect();
        let frames = FrameSet::new(&lut, &live, &bg_refs).context("recorded frames")?;
        let mut full = OccupancyMap::new(lut.cols(), lut.rows(), vec![0; cells + 1])?;
        compute(&frames, Variant::Fast, &mut full)?;
        let nodes_map = |nodes: &[&str]| -> Result<OccupancyMap<Vec<u8>>> {
            let mut ev = Evidence::new(cells, vec![0; Evidence::<Vec<u8>>::storage_len(cells)])?;
            for (_, cams) in parts.iter().filter(|(n, _)| nodes.contains(&n.as_str())) {
                for &c in cams {
                    ev.add_camera(&lut, c, live[c], bg_refs[c])?;
                }
            }
            let mut m = OccupancyMap::new(lut.cols(), lut.rows(), vec![0; cells + 1])?;
            ev.write_map(&mut m)?;
            Ok(m)
        };
        let part = nodes_map(survivors)?;
        let after_kill = last.is_some_and(|l| seq > l);
        // The fuser's own record of the group, and the one the topic brought.
        let record = filed.get(&seq).copied();
        let sent = seen.tracks.get(&seq).and_then(|v| v.first());
        // The nodes the fuser says are in the group; without its record, those expected.
        let named: Option<Vec<&str>> = record.or(sent).and_then(|r| {
            r["nodes"]
                .as_array()
                .map(|a| a.iter().filter_map(|n| n.as_str()).collect())
        });
        let expected: &[&str] = if after_kill { survivors } else { &all_nodes };
        let partial = named.as_ref().filter(|n| {
            let mut n = n.to_vec();
            n.sort_unstable();
            let mut e = expected.to_vec();
            e.sort_unstable();
            n != e
        });
        let partial_map = match partial {
            Some(n) => Some(nodes_map(n)?),
            None => None,
        };
        let fused = seen.fused.get(&seq).map(|v| v.as_slice()).unwrap_or(&[]);
        match fused {
            [] => report.missing.push(seq),
            got => {
                if got.len() > 1 {
                    report.duplicated.push(seq);
                }
                let cells_got = &got[0].0;
                if let Some(m) = &partial_map {
                    if cells_got.as_slice() == &m.as_bytes()[..cells] {
                        report.partial.push(seq);
                    } else {
                        report.mismatched.push(seq);
                    }
                } else if !after_kill && cells_got.as_slice() == &full.as_bytes()[..cells] {
                    report.equal_all_cameras += 1;
                } else if after_kill && cells_got.as_slice() == &part.as_bytes()[..cells] {
                    report.equal_without_killed += 1;
                    if part.as_bytes()[..cells] != full.as_bytes()[..cells] {
                        report.without_killed_differs += 1;
                    }
                } else {
                    report.mismatched.push(seq);
                }
                if sent.is_none() {
                    report.tracks_missing.push(seq);
                }
            }
        }
        if let (Some(a), Some(b)) = (record, sent) {
            if a != b {
                report.tracks_topic_differs.push(seq);
            }
        }
        // The fuser's layers took this group's map when it made a record of it.
        if let Some(r) = record {
            let map = match (&partial_map, after_kill) {
                (Some(m), _) => m,
                (None, true) => &part,
                (None, false) => &full,
            };
            layers.step_map(map)?;
            follow_tracks(r, &layers, seq, report);
            let t_us = r["timestamp_us"].as_u64().unwrap_or(0);
            let cells = (0..layers.obstacles().len()).flat_map(|k| layers.obstacle_cells(k));
            for c in zones.update(cells, t_us) {
                zone_changes.push((c.name, c.on));
            }
            if !after_kill {
                report.tracks_records_before_kill += 1;
                for (k, o) in scene.obstacles.iter().enumerate() {
                    if overlaps(r, &o.aabb(seq)) {
                        found[k] += 1;
                    }
                }
            }
        }
        seq += 1;
    }
    report.zones = zone_report(site, seen, &zone_changes);
    report.tracks_records = seen.tracks.values().map(|v| v.len()).sum();
    report.tracks_most_confirmed = seen
        .tracks
        .values()
        .flatten()
        .filter_map(|r| r["tracks"].as_array().map(|t| t.len()))
        .max()
        .unwrap_or(0);
    report.tracks_objects_found = scene
        .obstacles
        .iter()
        .zip(found)
        .map(|(o, n)| (o.name.clone(), n))
        .collect();
    report.fused = seen.fused.values().map(|v| v.len()).sum();
    let mut lat: Vec<f64> = seen
        .fused
        .iter()
        .filter_map(|(s, v)| {
            let t_fused = v.first()?.1;
            let t_last = seen.node_seqs.values().filter_map(|m| m.get(s)).max()?;
            Some(t_fused.saturating_duration_since(*t_last).as_secs_f64() * 1e3)
        })
        .collect();
    lat.sort_by(|a, b| a.total_cmp(b));
    let pick = |q: f64| {
        lat.get(((lat.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    report.fuse_latency_ms = (pick(0.5), pick(0.99));
    Ok(())
}

/// The site's name as the fuser's status gives it.
fn site_of(seen: &Seen) -> String {
    seen.fuser_status
        .as_ref()
        .map(|s| s.site.clone())
        .unwrap_or_default()
}

/// The groups the broker's restart may have lost, `first..=hi`, and the figures behind them
/// (the spread of the nodes' frames and the bound, see [`super::RestartReport`]): `first`
/// follows the last group fused before the stop or the last every node had delivered,
/// whichever is lower (group 0 when none was fused), and `hi` is the bound past the latter
/// (recorded in the report as `delivered_before`, restart or not). `None` without a restart
/// every client came back from.
fn restart_window(
    seen: &Seen,
    parts: &[(String, Vec<usize>)],
    fps: f64,
    r: &mut CheckReport,
) -> Option<(u32, u32)> {
    for (n, m) in &seen.node_seqs {
        if let Some(last) = r.restart.last_before.get(n) {
            if let Some(first) = m.keys().find(|s| *s > last) {
                r.restart.first_after.insert(n.clone(), *first);
            }
        }
    }
    let lo = parts
        .iter()
        .map(|(n, _)| r.restart.last_before.get(n).copied())
        .collect::<Option<Vec<u32>>>()
        .and_then(|last| last.into_iter().min());
    r.restart.delivered_before = lo;
    if !r.restart.done || r.restart.back_ms == 0.0 {
        return None;
    }
    let lo = lo?;
    let mut spread = 0.0f64;
    for seq in 0..=lo {
        let times: Option<Vec<Instant>> = parts
            .iter()
            .map(|(n, _)| seen.node_seqs.get(n).and_then(|m| m.get(&seq)).copied())
            .collect();
        if let Some(t) = times {
            let (a, b) = (t.iter().min()?, t.iter().max()?);
            spread = spread.max((*b - *a).as_secs_f64());
        }
    }
    r.restart.spread_ms = spread * 1e3;
    let span = r.restart.back_ms / 1e3 + spread;
    r.restart.bound = (span * fps).ceil() as u32 + 1;
    let first = r.restart.fused_before.map_or(0, |f| f.min(lo) + 1);
    Some((first, lo + r.restart.bound))
}

/// Compares the fuser's record of `group` with the layers of one process after the same
/// maps (the record less the group's keys).
fn follow_tracks(
    record: &serde_json::Value,
    layers: &Pipeline<'_>,
    group: u32,
    report: &mut CheckReport,
) {
    let mine = frame_value(layers);
    let mut theirs = record.clone();
    if let Some(o) = theirs.as_object_mut() {
        for k in GROUP_KEYS {
            o.remove(k);
        }
    }
    if theirs == mine {
        report.tracks_equal += 1;
    } else {
        report.tracks_differ.push(group);
    }
}

/// Whether one of the record's obstacles' boxes overlaps the footprint of `b`.
fn overlaps(record: &serde_json::Value, b: &Aabb) -> bool {
    let Some(obstacles) = record["obstacles"].as_array() else {
        return false;
    };
    obstacles.iter().any(|o| {
        let a: Vec<f64> = o["aabb"]
            .as_array()
            .map(|v| v.iter().filter_map(|x| x.as_f64()).collect())
            .unwrap_or_default();
        a.len() == 4 && a[0] <= b.max[0] && a[2] >= b.min[0] && a[1] <= b.max[1] && a[3] >= b.min[1]
    })
}

/// Turns the figures into failures (one check after the other, each a few lines: kept in one
/// list so that every failure condition is in one place).
pub(super) fn judge(
    seen: &Seen,
    victim: &str,
    first: &str,
    parts: &[(String, Vec<usize>)],
    fps: f64,
    r: &mut CheckReport,
) {
    let mut failures = Vec::new();
    let window = restart_window(seen, parts, fps, r);
    let in_window = |s: &u32| window.is_some_and(|(first, hi)| (first..=hi).contains(s));
    let mut lost: Vec<u32> = r.missing.iter().chain(&r.partial).copied().collect();
    lost.retain(in_window);
    lost.sort_unstable();
    r.restart.lost = lost;
    let missing: Vec<u32> = r
        .missing
        .iter()
        .copied()
        .filter(|s| !in_window(s))
        .collect();
    let partial: Vec<u32> = r
        .partial
        .iter()
        .copied()
        .filter(|s| !in_window(s))
        .collect();
    let mut fail = |s: String| failures.push(s);
    if !r.mismatched.is_empty() {
        fail(format!(
            "fused maps differ from the single-process map at groups {:?}",
            r.mismatched
        ));
    }
    if !missing.is_empty() {
        fail(format!("groups never fused: {missing:?}"));
    }
    let rs = &r.restart;
    if !rs.done {
        fail("the broker was not restarted".into());
    } else if rs.back_ms == 0.0 {
        fail("not every client came back after the broker's restart".into());
    } else if window.is_none() {
        fail("a node had delivered no frame before the broker's restart".into());
    }
    if rs.done {
        let mut want = vec![format!("freespace/{}/status", site_of(seen))];
        want.extend(
            parts
                .iter()
                .map(|(n, _)| format!("freespace/{}/node/{n}/status", site_of(seen))),
        );
        let absent: Vec<&String> = want.iter().filter(|t| !rs.retained.contains(t)).collect();
        if !absent.is_empty() {
            fail(format!(
                "statuses not retained by the broker after its restart: {absent:?}"
            ));
        }
    }
    if !r.duplicated.is_empty() {
        fail(format!("groups fused more than once: {:?}", r.duplicated));
    }
    if !partial.is_empty() {
        fail(format!(
            "groups fused without every online node: {partial:?}"
        ));
    }
    if r.tracks_records == 0 {
        fail("no tracks record on the tracks topic".into());
    }
    if !r.tracks_missing.is_empty() {
        fail(format!(
            "fused groups without a tracks record: {:?}",
            r.tracks_missing
        ));
    }
    if !r.tracks_differ.is_empty() {
        fail(format!(
            "tracks records differ from the long-term layers of one process at groups {:?}",
            r.tracks_differ
        ));
    }
    if !r.tracks_topic_differs.is_empty() {
        fail(format!(
            "tracks records on the topic differ from the fuser's own at groups {:?}",
            r.tracks_topic_differs
        ));
    }
    if r.tracks_most_confirmed == 0 {
        fail("no tracks record holds a confirmed track".into());
    }
    // Every record but two: the temporal filter may take a frame or two to show an object.
    let need = r.tracks_records_before_kill.saturating_sub(2).max(1);
    for (name, n) in &r.tracks_objects_found {
        if *n < need {
            fail(format!(
                "{name} is under a published obstacle in {n} of {} records before the kill (at least {need} expected)",
                r.tracks_records_before_kill
            ));
        }
    }
    match &r.page {
        None => fail("the fuser's page was not fetched".into()),
        Some(p) => {
            let nodes: Vec<&str> = parts.iter().map(|(n, _)| n.as_str()).collect();
            let online = nodes
                .iter()
                .all(|n| p.rows.iter().any(|(m, s)| m == n && s == "online"));
            if p.error.is_some()
                || !online
                || !p.html_names_rows
                || p.map_png.is_none()
                || p.cells != p.map_cells
            {
                fail(format!(
                    "the fuser's page: {:?} (rows {:?}, every node in the table {}, map picture {:?}, {} of {} cells counted)",
                    p.error, p.rows, p.html_names_rows, p.map_png, p.cells, p.map_cells
                ));
            }
        }
    }
    if !r.zones.is_empty() && !r.zones.iter().any(|z| z.expected.iter().any(|s| s == "ON")) {
        fail("no zone of the site turned ON: the check's scene should cross one".into());
    }
    for z in &r.zones {
        if z.received != z.expected {
            fail(format!(
                "zone {}: states {:?} on its topic, {:?} from the fuser's records",
                z.name, z.received, z.expected
            ));
        }
        if !z.discovery {
            fail(format!(
                "zone {}: no Home Assistant discovery config as an occupancy sensor",
                z.name
            ));
        }
    }
    let Some(st) = &seen.fuser_status else {
        fail("no status from the fuser".into());
        r.failures.extend(failures);
        return;
    };
    match &r.killed {
        Some((_, last)) if *last + 1 < r.frames => {}
        _ => fail(format!(
            "node {victim} was not killed before the recording's end"
        )),
    }
    if r.equal_without_killed == 0 || r.without_killed_differs == 0 {
        fail(format!(
            "no fused map after {victim} was killed that shows its cells gone"
        ));
    }
    let v = st.nodes.get(victim);
    r.killed_reported = v.map(|n| format!("{} ({})", n.state, n.reason.as_deref().unwrap_or("-")));
    if !v.is_some_and(|n| n.reason.as_deref().is_some_and(|w| w.contains("last will"))) {
        fail(format!(
            "the fuser did not report {victim} offline by its last will: {:?}",
            r.killed_reported
        ));
    }
    if !r.wrong_password.contains("refused") {
        fail(format!("wrong password: {}", r.wrong_password));
    }
    r.late_at_end = parts
        .iter()
        .skip(1)
        .filter_map(|(n, _)| st.nodes.get(n))
        .map(|n| n.duplicate + n.late)
        .sum::<u64>();
    // The forged frames were sent before the restart: the late frames counted after it are
    // the nodes' own, delayed across it.
    let others: u64 = r.late_before_restart
        + st.nodes
            .get("intruder")
            .map_or(0, |n| n.fused + n.other_site)
        + st.unknown_node_messages;
    r.forged_counted = others;
    if others > 0 {
        fail(format!("{others} forged frames reached the fuser"));
    }
    if r.tracks_file_records as u64 != st.groups || r.tracks_file_records == 0 {
        fail(format!(
            "the fuser's tracks file holds {} records for {} fused groups",
            r.tracks_file_records, st.groups
        ));
    }
    let f = st.nodes.get(first).cloned().unwrap_or_default();
    r.damaged_counted = (f.truncated, f.corrupt, f.wrong_size);
    if r.damaged_counted != (1, 1, 1) {
        fail(format!(
            "damaged messages under {first}: truncated, corrupt, wrong size counted {:?}, expected (1, 1, 1)",
            r.damaged_counted
        ));
    }
    let s = st.nodes.get("stale").cloned().unwrap_or_default();
    r.stale_rejected = (s.other_site, s.reason.clone().unwrap_or_default());
    if s.other_site == 0 || s.state != "rejected" || s.fused > 0 {
        fail(format!(
            "the stale-LUT node was not rejected by name: {s:?}"
        ));
    }
    let g = seen.gateway_status.clone().unwrap_or_default();
    r.gateway_counted = (g.frames, g.published, g.truncated + g.corrupt + g.overflow);
    let b = r.board_served;
    // The gateway drops what it reads while the broker is away (lost groups, bounded above).
    if g.frames != b.frames || g.published + g.dropped != g.frames || b.frames != r.frames as u64 {
        fail(format!(
            "gateway: {} good frames read, {} published and {} dropped of {} the board sent ({} recorded)",
            g.frames, g.published, g.dropped, b.frames, r.frames
        ));
    }
    if r.gateway_counted.2 != b.bad {
        fail(format!(
            "gateway: {} bad frames counted, the board's link had {}",
            r.gateway_counted.2, b.bad
        ));
    }
    r.failures.extend(failures);
}

/// Each zone's received and expected states (`changes`: the zone changes one process computes
/// from the fuser's records, in order), repeats folded, and whether its discovery config came.
fn zone_report(site: &Site, seen: &Seen, changes: &[(String, bool)]) -> Vec<ZoneReport> {
    let fold = |states: Vec<&str>| -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for s in states {
            if out.last().map(String::as_str) != Some(s) {
                out.push(s.to_string());
            }
        }
        out
    };
    let topics = crate::fleet::topics::Topics::new(&site.name).ok();
    site.zones
        .iter()
        .map(|z| {
            let received = seen
                .zone_states
                .iter()
                .filter(|(n, _)| *n == z.name)
                .map(|(_, p)| p.as_str())
                .collect();
            let expected = changes
                .iter()
                .filter(|(n, _)| *n == z.name)
                .map(|(_, on)| crate::fleet::zones::state_payload(*on))
                .collect();
            let discovery = topics.as_ref().is_some_and(|t| {
                let (topic, want) = crate::fleet::zones::discovery(
                    t,
                    crate::fleet::zones::HOMEASSISTANT_PREFIX,
                    &z.name,
                );
                seen.discovery.get(&topic) == Some(&want)
            });
            ZoneReport {
                name: z.name.clone(),
                received: fold(received),
                expected: fold(expected),
                discovery,
            }
        })
        .collect()
}
