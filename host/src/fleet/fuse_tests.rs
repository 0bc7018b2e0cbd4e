use super::*;
use freespace_core::map::Cell;
use freespace_core::wire::{encode_frame, max_frame_len};

const SITE: u32 = 0xC0FFEE;
const COLS: u32 = 4;
const ROWS: u32 = 2;

fn id(s: &str) -> NodeId {
    NodeId::new(s).unwrap()
}

fn cfg(grouping: Grouping, nodes: Option<&[&str]>) -> FuseConfig {
    FuseConfig {
        site: "t".into(),
        site_id: SITE,
        cols: COLS,
        rows: ROWS,
        grouping,
        group_timeout: Duration::from_millis(100),
        node_timeout: Duration::from_secs(1),
        nodes: nodes.map(|l| l.iter().map(|n| id(n)).collect()),
    }
}

/// A frame of cells `F` free, `O` occupied, `.` unknown.
fn frame_of(site_id: u32, seq: u32, ts: u64, cols: u32, rows: u32, cells: &str) -> Vec<u8> {
    let mut store: Vec<u8> = cells
        .chars()
        .map(|c| match c {
            'F' => Cell::Free as u8,
            'O' => Cell::Occupied as u8,
            _ => Cell::Unknown as u8,
        })
        .collect();
    store.push(Cell::Unknown as u8);
    let map = OccupancyMap::from_storage(cols, rows, store).unwrap();
    let mut out = vec![0; max_frame_len(map.cell_count())];
    let meta = FrameMeta {
        site_id,
        seq,
        timestamp_us: ts,
    };
    let n = encode_frame(&meta, &map, &mut out).unwrap();
    out.truncate(n);
    out
}

fn frame(seq: u32, cells: &str) -> Vec<u8> {
    frame_of(SITE, seq, seq as u64 * 100_000, COLS, ROWS, cells)
}

fn text(m: &FusedMap) -> String {
    m.map
        .cells()
        .map(|c| match c {
            Cell::Free => 'F',
            Cell::Occupied => 'O',
            Cell::Unknown => '.',
        })
        .collect()
}

#[test]
fn a_complete_group_is_the_or_of_its_nodes_evidence() {
    let t0 = Instant::now();
    let mut f = Fuser::new(cfg(Grouping::Sequence, Some(&["a", "b"])), t0);
    f.frame(&id("a"), &frame(0, "FO..FO.."), t0);
    assert!(f.take_ready().is_empty(), "b is still expected");
    // Without the trailing zero too.
    let b = frame(0, "OO.F..OO");
    f.frame(&id("b"), &b[..b.len() - 1], t0);
    let ready = f.take_ready();
    assert_eq!(ready.len(), 1);
    assert_eq!(text(&ready[0]), "FO.FFOOO");
    assert_eq!(ready[0].meta.seq, 0);
    assert_eq!(ready[0].meta.site_id, SITE);
    assert!(ready[0].missing.is_empty());
    let s = f.status(State::Online, t0, None);
    assert_eq!((s.groups, s.complete), (1, 1));
    assert_eq!(s.nodes["a"].fused, 1);
}

#[test]
fn a_node_missing_at_the_deadline_contributes_no_free_evidence() {
    let t0 = Instant::now();
    let mut f = Fuser::new(cfg(Grouping::Sequence, Some(&["a", "b"])), t0);
    f.frame(&id("a"), &frame(0, "FO......"), t0);
    f.frame(&id("b"), &frame(0, "..FF...."), t0);
    f.frame(&id("a"), &frame(1, "FO......"), t0);
    f.tick(t0 + Duration::from_millis(50));
    assert_eq!(f.take_ready().len(), 1, "group 1 waits for b");
    f.tick(t0 + Duration::from_millis(150));
    let ready = f.take_ready();
    assert_eq!(ready.len(), 1);
    assert_eq!(
        text(&ready[0]),
        "FO......",
        "b's cells fall back to unknown"
    );
    assert_eq!(ready[0].missing, vec![id("b")]);
    // b's frame of group 1 comes too late.
    f.frame(
        &id("b"),
        &frame(1, "..FF...."),
        t0 + Duration::from_millis(160),
    );
    assert!(f.take_ready().is_empty());
    let s = f.status(State::Online, t0, None);
    assert_eq!(s.nodes["b"].late, 1);
    assert_eq!(s.nodes["b"].missed_groups, 1);
    assert_eq!((s.groups, s.complete), (2, 1));
}

#[test]
fn a_newer_complete_group_publishes_the_older_ones_first() {
    let t0 = Instant::now();
    let mut f = Fuser::new(cfg(Grouping::Sequence, Some(&["a", "b"])), t0);
    f.frame(&id("a"), &frame(0, "F......."), t0);
    f.frame(&id("a"), &frame(1, "F......."), t0);
    f.frame(&id("b"), &frame(1, ".F......"), t0);
    let seqs: Vec<u32> = f.take_ready().iter().map(|m| m.meta.seq).collect();
    assert_eq!(seqs, vec![0, 1]);
}

/// After a broker restart, a node that lags behind the others comes back with older frames
/// than theirs: the groups it opens are still published in capture order.
#[test]
fn an_older_group_opened_later_is_published_first() {
    let t0 = Instant::now();
    let mut f = Fuser::new(cfg(Grouping::Sequence, Some(&["a", "b"])), t0);
    f.frame(&id("a"), &frame(5, "F......."), t0);
    f.frame(&id("b"), &frame(3, ".F......"), t0);
    f.frame(&id("b"), &frame(5, ".F......"), t0);
    let ready = f.take_ready();
    let seqs: Vec<u32> = ready.iter().map(|m| m.meta.seq).collect();
    assert_eq!(seqs, vec![3, 5]);
    assert_eq!(ready[0].missing, vec![id("a")]);
    // Nothing older than what was published is fused any more.
    f.frame(&id("a"), &frame(4, "F......."), t0);
    f.tick(t0 + Duration::from_millis(500));
    assert!(f.take_ready().is_empty());
    assert_eq!(f.status(State::Online, t0, None).nodes["a"].late, 1);
}

#[test]
fn frames_of_another_site_size_or_damaged_are_counted_and_never_fused() {
    let t0 = Instant::now();
    let mut f = Fuser::new(cfg(Grouping::Sequence, Some(&["a", "b", "stale"])), t0);
    f.frame(
        &id("stale"),
        &frame_of(0xBAD, 0, 0, COLS, ROWS, "FFFFFFFF"),
        t0,
    );
    let notices = f.take_notices();
    assert!(
        notices
            .iter()
            .any(|n| matches!(n, Notice::Rejected(who, why)
            if who.as_str() == "stale" && why.contains("stale LUT"))),
        "{notices:?}"
    );
    f.frame(&id("b"), &frame_of(SITE, 0, 0, 2, 2, "FFFF"), t0);
    let mut bad = frame(0, "FFFFFFFF");
    bad[5] ^= 0x20;
    f.frame(&id("a"), &bad, t0);
    f.frame(&id("a"), &frame(0, "FFFFFFFF")[..4], t0);
    // Valid COBS of 39 zero bytes: not a map frame.
    f.frame(&id("a"), &[1u8; 40], t0);
    assert!(f.take_ready().is_empty());
    // Rejected nodes are not waited for.
    f.frame(&id("a"), &frame(0, "O......."), t0);
    let ready = f.take_ready();
    assert_eq!(ready.len(), 1);
    assert_eq!(text(&ready[0]), "O.......");
    let s = f.status(State::Online, t0, None);
    assert_eq!(s.nodes["stale"].other_site, 1);
    assert_eq!(s.nodes["stale"].state, "rejected");
    assert_eq!(s.nodes["b"].wrong_size, 1);
    assert_eq!(s.nodes["a"].truncated + s.nodes["a"].corrupt, 3);
    assert_eq!(s.nodes["a"].truncated, 1);
    assert_eq!(s.nodes["a"].fused, 1);
}

#[test]
fn unlisted_nodes_are_rejected_by_name() {
    let t0 = Instant::now();
    let mut f = Fuser::new(cfg(Grouping::Sequence, Some(&["a"])), t0);
    f.frame(&id("x"), &frame(0, "FFFFFFFF"), t0);
    f.frame(&id("a"), &frame(0, "O......."), t0);
    assert_eq!(text(&f.take_ready()[0]), "O.......");
    let s = f.status(State::Online, t0, None);
    assert_eq!(s.unknown_node_messages, 1);
    assert_eq!(s.nodes["x"].state, "rejected");
}

#[test]
fn the_last_will_and_silence_take_nodes_offline() {
    let t0 = Instant::now();
    let mut f = Fuser::new(cfg(Grouping::Sequence, Some(&["a", "b", "c"])), t0);
    f.frame(&id("a"), &frame(0, "F......."), t0);
    f.frame(&id("b"), &frame(0, ".F......"), t0);
    f.frame(&id("c"), &frame(0, "..F....."), t0);
    assert_eq!(text(&f.take_ready()[0]), "FFF.....");
    f.take_notices();
    f.status_message(&id("b"), OFFLINE.as_bytes(), t0);
    assert_eq!(
        f.take_notices(),
        vec![Notice::Offline(
            id("b"),
            "connection lost (last will)".into()
        )]
    );
    f.frame(&id("a"), &frame(1, "F......."), t0);
    f.frame(&id("c"), &frame(1, "..F....."), t0);
    assert_eq!(text(&f.take_ready()[0]), "F.F.....", "b is not waited for");
    // c goes silent.
    f.frame(
        &id("a"),
        &frame(2, "F......."),
        t0 + Duration::from_millis(900),
    );
    f.tick(t0 + Duration::from_millis(1100));
    let n = f.take_notices();
    assert!(
        n.iter()
            .any(|n| matches!(n, Notice::Offline(who, _) if who.as_str() == "c")),
        "{n:?}"
    );
    assert!(!f.all_offline());
    f.tick(t0 + Duration::from_secs(3));
    assert!(f.all_offline());
}

#[test]
fn timestamp_grouping_takes_frames_within_the_window() {
    let t0 = Instant::now();
    let g = Grouping::Timestamp { window_us: 50_000 };
    let mut f = Fuser::new(cfg(g, Some(&["a", "b"])), t0);
    f.frame(
        &id("a"),
        &frame_of(SITE, 7, 1_000_000, COLS, ROWS, "F......."),
        t0,
    );
    f.frame(
        &id("b"),
        &frame_of(SITE, 3, 1_030_000, COLS, ROWS, ".F......"),
        t0,
    );
    let r = f.take_ready();
    assert_eq!(r.len(), 1);
    assert_eq!(text(&r[0]), "FF......");
    assert_eq!((r[0].meta.seq, r[0].meta.timestamp_us), (0, 1_000_000));
    // 80 ms later is a new group; one within the window of a published group is late.
    f.frame(
        &id("a"),
        &frame_of(SITE, 8, 1_080_000, COLS, ROWS, "F......."),
        t0,
    );
    f.frame(
        &id("b"),
        &frame_of(SITE, 4, 1_020_000, COLS, ROWS, ".F......"),
        t0,
    );
    assert!(f.take_ready().is_empty());
    let s = f.status(State::Online, t0, None);
    assert_eq!(s.nodes["b"].late, 1);
}
