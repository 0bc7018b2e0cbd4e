//! Detections matched to annotated positions and the scores of multi-view detection papers
//! (the CLEAR metrics as MVDet reports them): a detection and a person match when they are at
//! most the match radius apart, pairs chosen by the Hungarian method to maximise the matches and
//! then minimise the distance; `MODA = 1 - (FP + FN) / GT`, `MODP` the mean of `1 - d / radius`
//! over the matches, precision `TP / (TP + FP)`, recall `TP / GT`.

use pathfinding::kuhn_munkres::kuhn_munkres;
use pathfinding::matrix::Matrix;

/// The matching of one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct FrameScore {
    /// Annotated people.
    pub gt: u32,
    /// Detections.
    pub detections: u32,
    /// Matched pairs.
    pub tp: u32,
    /// Detections without a person.
    pub fp: u32,
    /// People without a detection.
    pub fn_: u32,
    /// Sum over the matches of `1 - d / radius`.
    pub overlap: f64,
}

impl FrameScore {
    /// The scores of several instants together.
    pub fn sum(scores: &[FrameScore]) -> FrameScore {
        scores
            .iter()
            .fold(FrameScore::default(), |a, s| FrameScore {
                gt: a.gt + s.gt,
                detections: a.detections + s.detections,
                tp: a.tp + s.tp,
                fp: a.fp + s.fp,
                fn_: a.fn_ + s.fn_,
                overlap: a.overlap + s.overlap,
            })
    }

    /// `1 - (FP + FN) / GT` (0 when there are no people).
    pub fn moda(&self) -> f64 {
        if self.gt == 0 {
            return 0.0;
        }
        1.0 - f64::from(self.fp + self.fn_) / f64::from(self.gt)
    }

    /// Mean of `1 - d / radius` over the matches (0 without matches).
    pub fn modp(&self) -> f64 {
        if self.tp == 0 {
            0.0
        } else {
            self.overlap / f64::from(self.tp)
        }
    }

    /// `TP / (TP + FP)`.
    pub fn precision(&self) -> f64 {
        ratio(self.tp, self.tp + self.fp)
    }

    /// `TP / GT`.
    pub fn recall(&self) -> f64 {
        ratio(self.tp, self.gt)
    }
}

fn ratio(a: u32, b: u32) -> f64 {
    if b == 0 {
        0.0
    } else {
        f64::from(a) / f64::from(b)
    }
}

/// Matches `detections` to `people` (positions in mm) within `radius_mm`; returns the score
/// and, per detection, the person it matched.
pub fn match_frame(
    detections: &[[f64; 2]],
    people: &[[f64; 2]],
    radius_mm: f64,
) -> (FrameScore, Vec<Option<usize>>) {
    let (nd, np) = (detections.len(), people.len());
    let mut assigned = vec![None; nd];
    let mut score = FrameScore {
        gt: np as u32,
        detections: nd as u32,
        ..FrameScore::default()
    };
    if nd > 0 && np > 0 {
        // Square weights: a pair within the radius weighs a large constant (every possible
        // match counts first) plus the unused part of the radius in micrometres.
        let n = nd.max(np);
        let big = 1_000_000_000i64;
        let dist = |d: usize, p: usize| {
            let (a, b) = (detections[d], people[p]);
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
        };
        let weights = Matrix::from_fn(n, n, |(d, p)| {
            if d >= nd || p >= np {
                return 0;
            }
            let r = dist(d, p);
            if r <= radius_mm {
                big + ((radius_mm - r) * 1000.0) as i64
            } else {
                0
            }
        });
        let (_, pairs) = kuhn_munkres(&weights);
        for (d, &p) in pairs.iter().enumerate().take(nd) {
            if p < np && dist(d, p) <= radius_mm {
                assigned[d] = Some(p);
                score.tp += 1;
                score.overlap += 1.0 - dist(d, p) / radius_mm;
            }
        }
    }
    score.fp = score.detections - score.tp;
    score.fn_ = score.gt - score.tp;
    (score, assigned)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hungarian_prefers_more_matches_then_shorter_ones() {
        // Detection 0 is near both people; greedy nearest would take person 0 and leave
        // person 1 unmatched; the optimum matches both.
        let dets = [[0.0, 0.0], [700.0, 0.0]];
        let people = [[100.0, 0.0], [-300.0, 0.0]];
        let (s, m) = match_frame(&dets, &people, 500.0);
        assert_eq!((s.tp, s.fp, s.fn_), (1, 1, 1), "{m:?}");
        let dets = [[0.0, 0.0], [250.0, 0.0]];
        let people = [[300.0, 0.0], [-200.0, 0.0]];
        let (s, m) = match_frame(&dets, &people, 500.0);
        assert_eq!((s.tp, s.fp, s.fn_), (2, 0, 0));
        assert_eq!(m, vec![Some(1), Some(0)]);
        // d = 200 and 50: MODP = ((1 - 0.4) + (1 - 0.1)) / 2.
        assert!((s.modp() - 0.75).abs() < 1e-9);
        assert!((s.moda() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn scores_of_empty_and_missed_frames() {
        let (s, _) = match_frame(&[], &[[0.0, 0.0]], 500.0);
        assert_eq!((s.tp, s.fn_, s.moda()), (0, 1, 0.0));
        let (s, _) = match_frame(&[[0.0, 0.0], [5000.0, 0.0]], &[[0.0, 0.0]], 500.0);
        assert_eq!((s.tp, s.fp, s.moda(), s.precision()), (1, 1, 0.0, 0.5));
        let total = FrameScore::sum(&[s, s]);
        assert_eq!((total.gt, total.tp, total.fp), (2, 2, 2));
    }
}
