//! Tracking in map space: obstacles followed from frame to frame with stable ids, position,
//! velocity, age and last-seen frame; the temporary layer of moving cuboids (`M_temp`, second
//! paper, section 3.2). The source paper proposes exactly this as future work (section 6):
//! "track the footprints of a moving person", where "the object of interest maintains a
//! constant size" and "there is no required switching between the multiple cameras".
//!
//! # Rules
//!
//! Every frame each track predicts its position `p + v` (constant velocity, world units per
//! frame). A track and an obstacle are *gated* when the prediction is within `gate` of the
//! obstacle's centroid or inside its axis-aligned box grown by `gate / 2`.
//!
//! - **Association**: gated pairs are assigned greedily by distance, confirmed and merged
//!   tracks before tentative ones; each track takes at most one obstacle and each obstacle
//!   at most one track. A matched track is corrected with an alpha-beta filter
//!   (`p += alpha r`, `v += beta r` for the residual `r`).
//! - **Enter**: an obstacle no track takes starts a *tentative* track without an id. It is
//!   *confirmed*, and given the next id, after `confirm_hits` frames matched in a row; a
//!   tentative track that misses one frame is dropped. Ids are never reused.
//! - **Leave**: a confirmed track without an obstacle coasts on its prediction and is deleted
//!   after `max_misses` frames in a row without one.
//! - **Merge**: a confirmed track without an obstacle whose prediction lies inside an obstacle
//!   that another track took is *merged*: two objects are seen as one blob. It keeps its id,
//!   coasts on its prediction held inside the blob's box with its velocity fading (by 0.8 per
//!   frame: objects that meet often stop or turn), and is deleted after
//!   `max_merge_frames` frames merged.
//! - **Split**: an obstacle no track took is offered first to merged tracks gated with it, the
//!   nearest first, so the ids that went into a blob come out of it; otherwise, if it is
//!   gated with a track that took another obstacle, it is a split piece and starts a tentative
//!   track (counted in [`TrackReport::splits`]); otherwise it enters.
//!
//! Capacity is `N` tracks; an obstacle that would start a track when all are in use is counted
//! in [`TrackReport::overflow`] and not tracked.

use super::obstacles::Obstacle;
use heapless::Vec;

/// Parameters of the tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TrackParams {
    /// Gate radius, world units.
    pub gate: f32,
    /// Frames matched in a row before a track is confirmed.
    pub confirm_hits: u8,
    /// Frames without an obstacle before a confirmed track is deleted.
    pub max_misses: u16,
    /// Frames a track may stay merged.
    pub max_merge_frames: u16,
    /// Position gain of the alpha-beta filter, `0..=1`.
    pub alpha: f32,
    /// Velocity gain, `0..=1`.
    pub beta: f32,
}

impl TrackParams {
    /// Defaults for a map of `cell_size` world units at about 10 frames per second: gate of
    /// 8 cells, confirmed after 3 frames, deleted after 10 frames unseen or 50 merged.
    pub fn for_cell_size(cell_size: f32) -> TrackParams {
        TrackParams {
            gate: 8.0 * cell_size,
            confirm_hits: 3,
            max_misses: 10,
            max_merge_frames: 50,
            alpha: 0.85,
            beta: 0.3,
        }
    }
}

/// Where a track stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TrackState {
    /// Seen, not yet confirmed; no id.
    Tentative,
    /// Confirmed and matched or coasting.
    Confirmed,
    /// Inside a blob that another track took.
    Merged,
}

/// One tracked object.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Track {
    /// Stable id, from 1; 0 while tentative.
    pub id: u32,
    /// State.
    pub state: TrackState,
    /// Position, world units.
    pub position: [f32; 2],
    /// Velocity, world units per frame.
    pub velocity: [f32; 2],
    /// Frames since the track started.
    pub age: u32,
    /// Frame number at which it last had an obstacle.
    pub last_seen: u32,
    /// Frames matched in a row.
    pub hits: u32,
    /// Frames in a row without an obstacle (or merged).
    pub misses: u16,
    /// Index of this frame's obstacle it took, if any.
    pub obstacle: Option<u16>,
    /// Footprint half extents of the last obstacle it took, world units.
    pub half: [f32; 2],
    /// Height of the last obstacle it took that had one.
    pub height: Option<f32>,
    /// [`Track::half`] when [`Track::height`] was set: a footprint that changed since asks for
    /// a new height ([`Tracker::wants_height`]).
    pub height_half: [f32; 2],
}

/// What one update did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TrackReport {
    /// Tracks confirmed this frame (got an id).
    pub entered: u32,
    /// Confirmed tracks deleted this frame.
    pub left: u32,
    /// Tracks that became merged this frame.
    pub merges: u32,
    /// Merged tracks that took an obstacle again (came out of a blob).
    pub unmerged: u32,
    /// Obstacles that started a track as split pieces.
    pub splits: u32,
    /// Obstacles not tracked because every track slot was in use.
    pub overflow: u32,
}

/// A multi-object tracker with room for `N` tracks.
#[derive(Debug, Clone)]
pub struct Tracker<const N: usize> {
    params: TrackParams,
    tracks: Vec<Track, N>,
    next_id: u32,
    frame: u32,
}

/// Room for the gated (track, obstacle) pairs of one association.
const PAIRS: usize = 256;

/// Factor by which a merged track's velocity fades per frame.
const MERGED_DAMPING: f32 = 0.8;

/// Where track `t` is expected this frame: one frame of its velocity on.
fn predicted(t: &Track) -> [f32; 2] {
    [t.position[0] + t.velocity[0], t.position[1] + t.velocity[1]]
}

/// Half extents of obstacle `o`'s axis-aligned footprint.
fn half_extents(o: &Obstacle) -> [f32; 2] {
    [(o.aabb[2] - o.aabb[0]) / 2.0, (o.aabb[3] - o.aabb[1]) / 2.0]
}

fn gated(gate: f32, pred: [f32; 2], o: &Obstacle) -> Option<f32> {
    let d = libm::hypotf(pred[0] - o.centroid[0], pred[1] - o.centroid[1]);
    let g = gate / 2.0;
    let inside = pred[0] >= o.aabb[0] - g
        && pred[0] <= o.aabb[2] + g
        && pred[1] >= o.aabb[1] - g
        && pred[1] <= o.aabb[3] + g;
    (d <= gate || inside).then_some(d)
}

impl<const N: usize> Tracker<N> {
    /// An empty tracker.
    pub const fn new(params: TrackParams) -> Self {
        Tracker {
            params,
            tracks: Vec::new(),
            next_id: 1,
            frame: 0,
        }
    }

    /// The tracks (tentative ones included; filter on [`Track::id`] `!= 0` for confirmed).
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// Gives `height` to every track that took obstacle `obstacle` in the last update: for
    /// heights estimated after tracking, only for the tracks that need a new one (see
    /// [`Tracker::wants_height`]).
    pub fn set_height(&mut self, obstacle: u16, height: Option<f32>) {
        if height.is_none() {
            return;
        }
        for t in self.tracks.iter_mut() {
            if t.obstacle == Some(obstacle) {
                t.height = height;
                t.height_half = t.half;
            }
        }
    }

    /// The obstacles of the last update whose confirmed tracks want a height now, as bit `i`
    /// for obstacle `i < 64`: a track without a height yet, or whose footprint grew or shrank
    /// by more than a quarter along an axis since its height was set (it came out of a blob,
    /// or was half hidden), at once; every other one every `every` frames of its age (heights
    /// change slowly; the estimate is the costly part). Tentative tracks, mostly noise that
    /// never comes back, get none.
    pub fn wants_height(&self, every: u32) -> u64 {
        let every = every.max(1);
        let mut want = 0u64;
        for t in self.tracks.iter() {
            if let Some(o) = t.obstacle {
                let changed = (0..2).any(|a| {
                    let (now, then) = (t.half[a], t.height_half[a]);
                    4.0 * libm::fabsf(now - then) > then.max(1.0)
                });
                let due = t.height.is_none() || changed || t.age % every == 0;
                if o < 64 && t.state != TrackState::Tentative && due {
                    want |= 1 << o;
                }
            }
        }
        want
    }

    /// Frames processed.
    pub fn frame(&self) -> u32 {
        self.frame
    }

    /// A frame without trustworthy obstacles: every track moves on its prediction and ages;
    /// nothing is matched, started or deleted.
    pub fn coast(&mut self) {
        for t in self.tracks.iter_mut() {
            t.position = predicted(t);
            t.age += 1;
            t.obstacle = None;
        }
        self.frame += 1;
    }

    /// Track `ti` takes obstacle `oi` (alpha-beta update of its position and velocity;
    /// confirmed after `confirm_hits`).
    fn take(
        &mut self,
        ti: usize,
        oi: usize,
        obstacles: &[Obstacle],
        taken: &mut Vec<bool, 256>,
        rep: &mut TrackReport,
    ) {
        let p = self.params;
        let frame = self.frame;
        if let (Some(t), Some(o), Some(tk)) = (
            self.tracks.get_mut(ti),
            obstacles.get(oi),
            taken.get_mut(oi),
        ) {
            *tk = true;
            let pr = predicted(t);
            let r = [o.centroid[0] - pr[0], o.centroid[1] - pr[1]];
            t.position = [pr[0] + p.alpha * r[0], pr[1] + p.alpha * r[1]];
            t.velocity = [t.velocity[0] + p.beta * r[0], t.velocity[1] + p.beta * r[1]];
            if t.state == TrackState::Merged {
                t.state = TrackState::Confirmed;
                rep.unmerged += 1;
            }
            t.obstacle = Some(oi as u16);
            t.hits += 1;
            t.misses = 0;
            t.last_seen = frame;
            t.half = half_extents(o);
            if o.height.is_some() {
                t.height = o.height;
                t.height_half = t.half;
            }
            if t.state == TrackState::Tentative && t.hits >= p.confirm_hits as u32 {
                t.state = TrackState::Confirmed;
                t.id = self.next_id;
                self.next_id = self.next_id.wrapping_add(1).max(1);
                rep.entered += 1;
            }
        }
    }

    /// Greedy association by (rank, distance, track, obstacle) over the gated pairs, found
    /// once and sorted: the same as [`Tracker::associate_greedy`] at a fraction of its cost.
    /// Returns `false`, having taken nothing, when there are more than [`PAIRS`] pairs.
    fn associate_sorted(
        &mut self,
        obstacles: &[Obstacle],
        taken: &mut Vec<bool, 256>,
        rep: &mut TrackReport,
    ) -> bool {
        let gate = self.params.gate;
        let mut pairs: Vec<(u8, f32, u16, u16), PAIRS> = Vec::new();
        for (ti, t) in self.tracks.iter().enumerate() {
            let rank = (t.state == TrackState::Tentative) as u8;
            let pr = predicted(t);
            for (oi, o) in obstacles.iter().enumerate() {
                if let Some(d) = gated(gate, pr, o) {
                    if pairs.push((rank, d, ti as u16, oi as u16)).is_err() {
                        return false;
                    }
                }
            }
        }
        pairs.sort_unstable_by(|a, b| {
            a.0.cmp(&b.0)
                .then(a.1.total_cmp(&b.1))
                .then((a.2, a.3).cmp(&(b.2, b.3)))
        });
        for &(_, _, ti, oi) in pairs.iter() {
            let (ti, oi) = (ti as usize, oi as usize);
            let free_track = self.tracks.get(ti).is_some_and(|t| t.obstacle.is_none());
            if free_track && !taken.get(oi).copied().unwrap_or(true) {
                self.take(ti, oi, obstacles, taken, rep);
            }
        }
        true
    }

    /// Greedy association: again and again, the gated pair of a free track and a free
    /// obstacle with the lowest (rank, distance), first in (track, obstacle) order on ties.
    fn associate_greedy(
        &mut self,
        obstacles: &[Obstacle],
        taken: &mut Vec<bool, 256>,
        rep: &mut TrackReport,
    ) {
        let gate = self.params.gate;
        loop {
            let mut best: Option<(u8, f32, usize, usize)> = None;
            for (ti, t) in self.tracks.iter().enumerate() {
                if t.obstacle.is_some() {
                    continue;
                }
                let rank = (t.state == TrackState::Tentative) as u8;
                let pr = predicted(t);
                for (oi, o) in obstacles.iter().enumerate() {
                    if taken.get(oi).copied().unwrap_or(true) {
                        continue;
                    }
                    if let Some(d) = gated(gate, pr, o) {
                        let better = match best {
                            None => true,
                            Some((br, bd, _, _)) => (rank, d) < (br, bd),
                        };
                        if better {
                            best = Some((rank, d, ti, oi));
                        }
                    }
                }
            }
            let Some((_, _, ti, oi)) = best else { break };
            self.take(ti, oi, obstacles, taken, rep);
        }
    }

    /// One frame: associates `obstacles` with the tracks following the rules of the module
    /// documentation. Obstacles past index `u16::MAX` are ignored.
    pub fn update(&mut self, obstacles: &[Obstacle]) -> TrackReport {
        let obstacles = obstacles
            .get(..obstacles.len().min(u16::MAX as usize))
            .unwrap_or(&[]);
        let p = self.params;
        let mut rep = TrackReport::default();
        let frame = self.frame;
        let mut taken: Vec<bool, 256> = Vec::new();
        for _ in 0..obstacles.len().min(256) {
            let _ = taken.push(false);
        }
        let obstacles = obstacles.get(..taken.len()).unwrap_or(&[]);
        for t in self.tracks.iter_mut() {
            t.obstacle = None;
        }
        let before = self.tracks.clone();
        // Association: greedy by (rank, distance).
        if !self.associate_sorted(obstacles, &mut taken, &mut rep) {
            self.associate_greedy(obstacles, &mut taken, &mut rep);
        }
        // Unmatched tracks: merged into a blob another track took, or coasting.
        let mut blobs: Vec<u16, N> = Vec::new();
        for i in 0..self.tracks.len() {
            let Some(t) = self.tracks.get(i).copied() else {
                break;
            };
            if t.obstacle.is_some() || t.state == TrackState::Tentative {
                continue;
            }
            let pr = predicted(&t);
            let blob = self.tracks.iter().filter_map(|u| u.obstacle).find(|&oi| {
                obstacles.get(oi as usize).is_some_and(|o| {
                    pr[0] >= o.aabb[0]
                        && pr[0] <= o.aabb[2]
                        && pr[1] >= o.aabb[1]
                        && pr[1] <= o.aabb[3]
                })
            });
            let Some(u) = self.tracks.get_mut(i) else {
                break;
            };
            u.misses = u.misses.saturating_add(1);
            u.hits = 0;
            u.position = pr;
            match blob.and_then(|oi| obstacles.get(oi as usize).map(|o| (oi, o))) {
                Some((oi, o)) => {
                    if u.state != TrackState::Merged {
                        rep.merges += 1;
                    }
                    u.state = TrackState::Merged;
                    u.position = [
                        pr[0].clamp(o.aabb[0], o.aabb[2]),
                        pr[1].clamp(o.aabb[1], o.aabb[3]),
                    ];
                    // Objects that meet often stop or turn: the velocity fades while merged.
                    u.velocity = [
                        u.velocity[0] * MERGED_DAMPING,
                        u.velocity[1] * MERGED_DAMPING,
                    ];
                    let _ = blobs.push(oi);
                }
                None => u.state = TrackState::Confirmed,
            }
        }
        // A track whose obstacle is a blob with merged tracks in it is not corrected by the
        // blob's centroid (the mean of several objects): it coasts like them, inside the box.
        for (t, old) in self.tracks.iter_mut().zip(before.iter()) {
            let Some(oi) = t.obstacle else { continue };
            if t.state == TrackState::Tentative || !blobs.contains(&oi) {
                continue;
            }
            let Some(o) = obstacles.get(oi as usize) else {
                continue;
            };
            let pr = predicted(old);
            t.position = [
                pr[0].clamp(o.aabb[0], o.aabb[2]),
                pr[1].clamp(o.aabb[1], o.aabb[3]),
            ];
            t.velocity = old.velocity;
        }
        // Delete what has been unseen or merged too long, and tentative tracks that missed.
        let mut i = 0;
        while i < self.tracks.len() {
            let Some(t) = self.tracks.get(i).copied() else {
                break;
            };
            let keep = match t.state {
                _ if t.obstacle.is_some() => true,
                TrackState::Tentative => false,
                TrackState::Merged => t.misses <= p.max_merge_frames,
                TrackState::Confirmed => t.misses <= p.max_misses,
            };
            if keep {
                i += 1;
            } else {
                if t.state != TrackState::Tentative {
                    rep.left += 1;
                }
                self.tracks.swap_remove(i);
            }
        }
        // Obstacles no track took: split pieces or entries.
        for (oi, o) in obstacles.iter().enumerate() {
            if taken.get(oi).copied().unwrap_or(true) {
                continue;
            }
            let split = self.tracks.iter().any(|t| {
                t.obstacle.is_some_and(|k| k as usize != oi)
                    && gated(p.gate, t.position, o).is_some()
            });
            let t = Track {
                id: 0,
                state: TrackState::Tentative,
                position: o.centroid,
                velocity: [0.0, 0.0],
                age: 0,
                last_seen: frame,
                hits: 1,
                misses: 0,
                obstacle: Some(oi as u16),
                half: half_extents(o),
                height: o.height,
                height_half: half_extents(o),
            };
            if self.tracks.push(t).is_err() {
                rep.overflow += 1;
            } else if split {
                rep.splits += 1;
            }
        }
        for t in self.tracks.iter_mut() {
            t.age += 1;
        }
        self.frame += 1;
        rep
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(x: f32, y: f32, half: f32) -> Obstacle {
        Obstacle {
            cells: 16,
            area: 4.0 * half * half,
            centroid: [x, y],
            aabb: [x - half, y - half, x + half, y + half],
            ..Obstacle::default()
        }
    }

    fn params() -> TrackParams {
        TrackParams::for_cell_size(50.0)
    }

    fn ids<const N: usize>(t: &Tracker<N>) -> heapless::Vec<u32, N> {
        let mut v: heapless::Vec<u32, N> = t
            .tracks()
            .iter()
            .filter(|t| t.id != 0)
            .map(|t| t.id)
            .collect();
        v.sort_unstable();
        v
    }

    #[test]
    fn enter_confirm_move_and_leave() {
        let mut tr = Tracker::<8>::new(params());
        for f in 0..20 {
            let r = tr.update(&[obs(1000.0 + 25.0 * f as f32, 500.0, 200.0)]);
            if f == 2 {
                assert_eq!(r.entered, 1);
            }
        }
        let t = tr.tracks()[0];
        assert_eq!(t.id, 1);
        assert!((t.velocity[0] - 25.0).abs() < 1.0, "{:?}", t.velocity);
        assert!((t.position[0] - 1475.0).abs() < 5.0);
        assert_eq!(t.age, 20);
        // Gone: coasts for max_misses frames, then leaves.
        let mut left = 0;
        for _ in 0..=params().max_misses {
            left += tr.update(&[]).left;
        }
        assert_eq!(left, 1);
        assert!(tr.tracks().is_empty());
        // A new object gets a new id, never 1 again.
        for _ in 0..3 {
            tr.update(&[obs(0.0, 0.0, 100.0)]);
        }
        assert_eq!(ids(&tr).as_slice(), &[2]);
    }

    #[test]
    fn heights_are_asked_for_when_missing_then_every_few_frames() {
        let mut tr = Tracker::<8>::new(params());
        let (a, b) = (obs(0.0, 0.0, 200.0), obs(3000.0, 0.0, 200.0));
        // Tentative tracks are not asked for.
        for _ in 1..params().confirm_hits {
            tr.update(&[a, b]);
            assert_eq!(tr.wants_height(4), 0);
        }
        tr.update(&[a, b]);
        // Confirmed tracks with no height: both obstacles are asked for.
        assert_eq!(tr.wants_height(4), 0b11);
        tr.set_height(1, Some(800.0));
        tr.set_height(0, None);
        let mut asked = [0u32; 2];
        for _ in 0..8 {
            tr.update(&[a, b]);
            let w = tr.wants_height(4);
            for (k, n) in asked.iter_mut().enumerate() {
                *n += (w >> k & 1) as u32;
            }
        }
        // Obstacle 0 never got one: asked every frame; obstacle 1 every fourth frame.
        assert_eq!(asked, [8, 2]);
        let t = tr.tracks().iter().find(|t| t.obstacle == Some(1)).unwrap();
        assert_eq!(t.height, Some(800.0));
        // A footprint that grew by more than a quarter (out of a blob) asks at once.
        tr.update(&[a, b]);
        assert_eq!(tr.wants_height(1000) & 0b10, 0);
        tr.update(&[a, obs(3000.0, 0.0, 260.0)]);
        assert_eq!(tr.wants_height(1000) & 0b10, 0b10);
        tr.set_height(1, Some(900.0));
        tr.update(&[a, obs(3000.0, 0.0, 260.0)]);
        assert_eq!(tr.wants_height(1000) & 0b10, 0);
        // Tracks that took no obstacle in the last frame are not asked for.
        tr.coast();
        assert_eq!(tr.wants_height(1), 0);
    }

    #[test]
    fn sorted_association_equals_greedy() {
        // Crowded random scenes, tracks and obstacles close enough to gate many pairs.
        let mut next = crate::layers::xorshift(7);
        let mut rnd = move || (next() % 1000) as f32;
        let mut a = Tracker::<32>::new(params());
        for _ in 0..40 {
            let n = (rnd() as usize) % 20;
            let obstacles: heapless::Vec<Obstacle, 32> = (0..n)
                .map(|_| obs(rnd() * 2.0, rnd() * 2.0, 50.0 + rnd() / 10.0))
                .collect();
            a.update(&obstacles);
            // One more frame both ways, from the same state.
            let mut b = a.clone();
            let mut c = a.clone();
            for t in b.tracks.iter_mut().chain(c.tracks.iter_mut()) {
                t.obstacle = None;
            }
            let (mut tb, mut tc) = (heapless::Vec::<bool, 256>::new(), heapless::Vec::new());
            for _ in 0..n {
                let _ = tb.push(false);
                let _ = tc.push(false);
            }
            let (mut rb, mut rc) = (TrackReport::default(), TrackReport::default());
            assert!(b.associate_sorted(&obstacles, &mut tb, &mut rb));
            c.associate_greedy(&obstacles, &mut tc, &mut rc);
            assert_eq!(tb, tc);
            assert_eq!(rb, rc);
            for (x, y) in b.tracks.iter().zip(&c.tracks) {
                assert_eq!(
                    (x.id, x.obstacle, x.position),
                    (y.id, y.obstacle, y.position)
                );
            }
        }
    }

    #[test]
    fn tentative_noise_is_dropped() {
        let mut tr = Tracker::<8>::new(params());
        tr.update(&[obs(0.0, 0.0, 50.0)]);
        tr.update(&[]);
        assert!(tr.tracks().is_empty());
    }

    #[test]
    fn merge_and_split_keep_ids() {
        let mut tr = Tracker::<8>::new(params());
        // Two people walking towards each other along x, meeting, passing.
        let pos = |f: i32| (2000.0 + 30.0 * f as f32, 3000.0 - 30.0 * f as f32);
        let mut merges = 0;
        let mut unmerged = 0;
        for f in 0..40 {
            let (a, b) = pos(f);
            let r = if (b - a).abs() < 400.0 {
                // One blob covering both.
                let c = (a + b) / 2.0;
                let mut o = obs(c, 0.0, 200.0);
                o.aabb[0] = a.min(b) - 200.0;
                o.aabb[2] = a.max(b) + 200.0;
                tr.update(&[o])
            } else {
                tr.update(&[obs(a, 0.0, 200.0), obs(b, 0.0, 200.0)])
            };
            merges += r.merges;
            unmerged += r.unmerged;
            if f == 5 {
                assert_eq!(ids(&tr).as_slice(), &[1, 2]);
            }
        }
        assert!(merges >= 1 && unmerged >= 1, "{merges} {unmerged}");
        // Both ids survive, and each kept its direction.
        assert_eq!(ids(&tr).as_slice(), &[1, 2]);
        let (a, b) = pos(39);
        for t in tr.tracks() {
            let expect = if t.velocity[0] > 0.0 { a } else { b };
            assert!((t.position[0] - expect).abs() < 100.0, "{t:?}");
        }
    }

    #[test]
    fn overflow_counted() {
        let mut tr = Tracker::<2>::new(params());
        let r = tr.update(&[
            obs(0.0, 0.0, 10.0),
            obs(5000.0, 0.0, 10.0),
            obs(9000.0, 0.0, 10.0),
        ]);
        assert_eq!(r.overflow, 1);
        assert_eq!(tr.tracks().len(), 2);
    }
}
