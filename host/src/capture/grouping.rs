//! Frame grouping: frames of unsynchronised cameras, matched by timestamp into map frames.
//!
//! The cameras of A. Hoover and B. D. Olsen's "A real-time occupancy map from multiple video
//! streams" shared a sync signal; ordinary cameras do not, and each runs at its own
//! phase. A [`Grouper`] takes the frames of every camera as they arrive (each camera in its own
//! timestamp order, cameras in any order) and emits [`Group`]s: the earliest pending frame
//! opens a window `[t0, t0 + 2 * tolerance)` (every frame in it is within `tolerance` of the
//! window's centre), every camera contributes its earliest frame in the window, and a camera
//! with none is reported missing. With the default tolerance of half a frame period the window
//! is one period long, so a running camera has exactly one frame in it whatever its phase. A
//! missing camera gives no free evidence for that map frame, as in the streaming kernel: the
//! cells only it sees are unknown, never stale free.
//!
//! A group is decided when every camera either has a frame in the window, has already
//! delivered a later frame (it skipped this one), or has been silent while another camera got
//! more than `latency` ahead (it is stalled or unplugged), so a dead camera never stops the map.
//!
//! What it does to fast-moving objects: the frames of a group are up to `2 * tolerance` apart
//! (one frame period by default, 40 ms at 25 Hz), so an object moving at `v` is seen by
//! different cameras up to `v * 2 * tolerance` apart (a person walking at 1.5 m/s: 6 cm; a
//! robot at 3 m/s: 12 cm). The freespace rule marks a cell free when any camera sees floor
//! there, so the object's footprint in the map is the intersection of its positions in the
//! cameras' views: it shrinks by up to that distance along its direction of motion, rather
//! than smearing. Cameras with an external trigger, or a higher frame rate, shrink the effect.

use std::collections::VecDeque;

/// One camera frame with its capture timestamp.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TimedFrame<T> {
    /// Camera index (site order).
    pub camera: usize,
    /// Capture time, microseconds on a clock shared by the cameras.
    pub timestamp_us: u64,
    /// The frame.
    pub frame: T,
}

/// One map frame's worth of camera frames.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Group<T> {
    /// The group's time: the earliest timestamp in it.
    pub timestamp_us: u64,
    /// Per camera, its frame and timestamp, or `None` when it missed the group.
    pub frames: Vec<Option<(u64, T)>>,
}

impl<T> Group<T> {
    /// Cameras that missed this group.
    pub fn missing(&self) -> Vec<usize> {
        self.frames
            .iter()
            .enumerate()
            .filter(|(_, f)| f.is_none())
            .map(|(c, _)| c)
            .collect()
    }

    /// Whether every camera is in the group.
    pub fn is_complete(&self) -> bool {
        self.frames.iter().all(|f| f.is_some())
    }
}

/// Groups frames of `cameras` cameras by timestamp (see the module documentation).
#[derive(Debug, Clone)]
pub struct Grouper<T> {
    tolerance_us: u64,
    latency_us: u64,
    pending: Vec<VecDeque<(u64, T)>>,
    last: Vec<Option<u64>>,
    newest: u64,
}

impl<T> Grouper<T> {
    /// A grouper matching frames within `tolerance_us` of a group's centre (a window of
    /// `2 * tolerance_us`), and giving up on a silent camera once another is `latency_us`
    /// past a group's time.
    pub fn new(cameras: usize, tolerance_us: u64, latency_us: u64) -> Self {
        Grouper {
            tolerance_us,
            latency_us: latency_us.max(tolerance_us),
            pending: (0..cameras).map(|_| VecDeque::new()).collect(),
            last: vec![None; cameras],
            newest: 0,
        }
    }

    /// The defaults for cameras at `fps` frames per second: tolerance half a frame period,
    /// latency three periods.
    pub fn for_frame_rate(cameras: usize, fps: f64) -> Self {
        let period = (1e6 / fps.max(1e-3)) as u64;
        Self::new(cameras, period / 2, 3 * period)
    }

    /// Takes one frame; returns the groups it decided, oldest first. A frame of an unknown
    /// camera, or older than one its camera already delivered, is returned as `Err`.
    pub fn push(&mut self, f: TimedFrame<T>) -> Result<Vec<Group<T>>, TimedFrame<T>> {
        let Some(last) = self.last.get(f.camera).copied() else {
            return Err(f);
        };
        if last.is_some_and(|l| f.timestamp_us < l) {
            return Err(f);
        }
        self.last[f.camera] = Some(f.timestamp_us);
        self.newest = self.newest.max(f.timestamp_us);
        self.pending[f.camera].push_back((f.timestamp_us, f.frame));
        Ok(self.drain(false))
    }

    /// Emits every pending frame in groups, deciding the rest as if no more frames came.
    pub fn flush(&mut self) -> Vec<Group<T>> {
        self.drain(true)
    }

    fn drain(&mut self, all: bool) -> Vec<Group<T>> {
        let mut out = Vec::new();
        while let Some(t0) = self
            .pending
            .iter()
            .filter_map(|q| q.front().map(|f| f.0))
            .min()
        {
            let end = t0 + 2 * self.tolerance_us;
            let decided = all
                || (0..self.pending.len()).all(|c| {
                    self.pending[c].front().is_some_and(|f| f.0 < end)
                        || self.last[c].is_some_and(|l| l >= end)
                        || self.newest > t0 + self.latency_us
                });
            if !decided {
                break;
            }
            let frames = self
                .pending
                .iter_mut()
                .map(|q| match q.front() {
                    Some(f) if f.0 < end => q.pop_front(),
                    _ => None,
                })
                .collect();
            out.push(Group {
                timestamp_us: t0,
                frames,
            });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tf(camera: usize, t: u64) -> TimedFrame<(usize, u64)> {
        TimedFrame {
            camera,
            timestamp_us: t,
            frame: (camera, t),
        }
    }

    fn feed(g: &mut Grouper<(usize, u64)>, frames: &[(usize, u64)]) -> Vec<Group<(usize, u64)>> {
        let mut out = Vec::new();
        for &(c, t) in frames {
            out.extend(g.push(tf(c, t)).unwrap());
        }
        out
    }

    #[test]
    fn jittered_cameras_group_by_time() {
        // Three cameras at 25 Hz (40 ms), each with its own offset within 15 ms.
        let mut g = Grouper::for_frame_rate(3, 25.0);
        let mut frames = Vec::new();
        for k in 0..5u64 {
            for (c, off) in [(2usize, 9_000u64), (0, 0), (1, 14_000)] {
                frames.push((c, k * 40_000 + off));
            }
        }
        let groups = feed(&mut g, &frames);
        assert_eq!(
            groups.len(),
            5,
            "a group is out as soon as every camera is in it"
        );
        for (k, grp) in groups.iter().enumerate() {
            assert!(grp.is_complete(), "group {k}: {:?}", grp.missing());
            assert_eq!(grp.timestamp_us, k as u64 * 40_000);
            let ts: Vec<u64> = grp.frames.iter().map(|f| f.unwrap().0).collect();
            assert_eq!(
                ts,
                vec![
                    k as u64 * 40_000,
                    k as u64 * 40_000 + 14_000,
                    k as u64 * 40_000 + 9_000
                ]
            );
        }
        assert!(g.flush().is_empty());
        // A camera still to come holds its group back; flush decides it.
        g.push(tf(0, 200_000)).unwrap();
        assert!(g.push(tf(1, 214_000)).unwrap().is_empty());
        let rest = g.flush();
        assert_eq!(rest.len(), 1);
        assert_eq!(rest[0].missing(), vec![2]);
    }

    #[test]
    fn cameras_at_any_phase_make_complete_groups() {
        // Four free-running cameras at 25 Hz whose phases spread over the whole period.
        let mut g = Grouper::for_frame_rate(4, 25.0);
        let mut frames = Vec::new();
        for k in 0..6u64 {
            for (c, off) in [(0usize, 0u64), (1, 13_000), (2, 27_000), (3, 39_000)] {
                frames.push((c, k * 40_000 + off));
            }
        }
        let groups = feed(&mut g, &frames);
        assert_eq!(groups.len(), 6);
        for (k, grp) in groups.iter().enumerate() {
            assert!(grp.is_complete(), "group {k}: {:?}", grp.missing());
            let ts: Vec<u64> = grp.frames.iter().map(|f| f.unwrap().0).collect();
            assert!(
                ts.iter().all(|&t| t / 40_000 == k as u64),
                "group {k}: {ts:?}"
            );
        }
    }

    #[test]
    fn a_dropped_frame_is_reported_missing() {
        let mut g = Grouper::for_frame_rate(2, 25.0);
        // Camera 1 drops its frame at 40 ms and continues at 80 ms.
        let groups = feed(
            &mut g,
            &[
                (0, 0),
                (1, 1_000),
                (0, 40_000),
                (0, 80_000),
                (1, 81_000),
                (0, 120_000),
                (1, 121_000),
            ],
        );
        assert_eq!(groups.len(), 4);
        assert!(groups[0].is_complete());
        assert_eq!(groups[1].timestamp_us, 40_000);
        assert_eq!(groups[1].missing(), vec![1]);
        assert!(groups[2].is_complete() && groups[3].is_complete());
    }

    #[test]
    fn a_dead_camera_does_not_stop_the_map() {
        let mut g = Grouper::for_frame_rate(2, 25.0);
        // Camera 1 never delivers: groups come out once camera 0 is three periods ahead.
        let frames: Vec<(usize, u64)> = (0..10u64).map(|k| (0, k * 40_000)).collect();
        let groups = feed(&mut g, &frames);
        assert_eq!(groups.len(), 6);
        assert!(groups.iter().all(|grp| grp.missing() == vec![1]));
    }

    #[test]
    fn frames_outside_the_tolerance_make_separate_groups() {
        let mut g = Grouper::new(2, 10_000, 100_000);
        let mut groups = feed(&mut g, &[(0, 0), (1, 25_000)]);
        groups.extend(g.flush());
        assert_eq!(groups.len(), 2);
        assert_eq!(groups[0].missing(), vec![1]);
        assert_eq!(groups[1].missing(), vec![0]);
    }

    #[test]
    fn bad_frames_are_refused() {
        let mut g = Grouper::new(2, 10_000, 100_000);
        assert!(g.push(tf(2, 0)).is_err(), "no camera 2");
        g.push(tf(0, 50_000)).unwrap();
        assert!(g.push(tf(0, 40_000)).is_err(), "time went backwards");
    }
}
