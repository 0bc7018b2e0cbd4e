//! The verdict of the end-to-end check: the single-process maps of the recording against the
//! fused maps, and the figures turned into failures.

use super::{CheckOptions, CheckReport, Seen};
use crate::io::recording::Replay;
use crate::setup::site::Site;
use anyhow::{Context, Result};
use freespace_core::evidence::Evidence;
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::OccupancyMap;
use freespace_luts::LutStack;

/// The single-process maps of the recording: all cameras (fast kernel), and the cameras of
/// every node but the killed one (evidence camera by camera); compares each fused map, and
/// measures the fusing latency (one pass over the recording does both).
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
    let survivors: Vec<usize> = parts
        .iter()
        .take(parts.len().saturating_sub(1))
        .flat_map(|(_, c)| c.iter().copied())
        .collect();
    let mut replay = Replay::open(&opts.dir.join("recording"))?;
    let last = report.killed.as_ref().map(|(_, s)| *s);
    let cells = lut.cell_count();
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
        let mut ev = Evidence::new(cells, vec![0; Evidence::<Vec<u8>>::storage_len(cells)])?;
        for &c in &survivors {
            ev.add_camera(&lut, c, live[c], bg_refs[c])?;
        }
        let mut part = OccupancyMap::new(lut.cols(), lut.rows(), vec![0; cells + 1])?;
        ev.write_map(&mut part)?;
        match seen.fused.get(&seq).map(|v| v.as_slice()) {
            None | Some([]) => report.missing.push(seq),
            Some(got) => {
                if got.len() > 1 {
                    report.duplicated.push(seq);
                }
                let cells_got = &got[0].0;
                let after_kill = last.is_some_and(|l| seq > l);
                if !after_kill && cells_got.as_slice() == &full.as_bytes()[..cells] {
                    report.equal_all_cameras += 1;
                } else if after_kill && cells_got.as_slice() == &part.as_bytes()[..cells] {
                    report.equal_without_killed += 1;
                    if part.as_bytes()[..cells] != full.as_bytes()[..cells] {
                        report.without_killed_differs += 1;
                    }
                } else {
                    report.mismatched.push(seq);
                }
            }
        }
        seq += 1;
    }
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

/// Turns the figures into failures (one check after the other, each a few lines: kept in one
/// list so that every failure condition is in one place).
pub(super) fn judge(
    seen: &Seen,
    victim: &str,
    first: &str,
    parts: &[(String, Vec<usize>)],
    r: &mut CheckReport,
) {
    let mut failures = Vec::new();
    let mut fail = |s: String| failures.push(s);
    if !r.mismatched.is_empty() {
        fail(format!(
            "fused maps differ from the single-process map at groups {:?}",
            r.mismatched
        ));
    }
    if !r.missing.is_empty() {
        fail(format!("groups never fused: {:?}", r.missing));
    }
    if !r.duplicated.is_empty() {
        fail(format!("groups fused more than once: {:?}", r.duplicated));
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
    let others: u64 = parts
        .iter()
        .skip(1)
        .filter_map(|(n, _)| st.nodes.get(n))
        .map(|n| n.duplicate + n.late)
        .sum::<u64>()
        + st.nodes
            .get("intruder")
            .map_or(0, |n| n.fused + n.other_site)
        + st.unknown_node_messages;
    r.forged_counted = others;
    if others > 0 {
        fail(format!("{others} forged frames reached the fuser"));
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
    if (g.frames, g.published) != (b.frames, b.frames) || b.frames != r.frames as u64 {
        fail(format!(
            "gateway: {} good frames read and {} published of {} the board sent ({} recorded)",
            g.frames, g.published, b.frames, r.frames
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
