//! Counting a change test against hand labels: per test and threshold, the moving pixels
//! detected (recall), the shadow pixels wrongly detected, precision and F-measure, and the
//! comparison of the shadow test with the luminance test at the latter's operating point.
//!
//! Every test has the form `d(I, B) > tau` ([`ChangeTest::distance`]), so one histogram of
//! `d` per label class gives the counts of every threshold at once ([`Histograms`]); the
//! direct path through the core's row function ([`count_frame`]) is tested equal to it. Pixels
//! labelled outside the region of interest or unknown are not counted; shadow pixels are
//! background (a shadow detected as changed is a false detection), as CDnet scores them.
//! May use core's `difference` and the sequence of [`super::cdnet`].

use super::cdnet::{label, LabelledFrame, Sequence};
use freespace_core::difference::{classify_row, ChangeTest, Yuv, CHANGED};
use rayon::prelude::*;

/// Histogram bins: `d` clamped to 256, so that bin 256 holds every `d` above any threshold.
const BINS: usize = 257;

/// The scored pixels of each label class, and of those the ones a test detected as changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counts {
    /// Pixels labelled moving.
    pub moving: u64,
    /// Moving pixels detected as changed (true detections).
    pub moving_changed: u64,
    /// Pixels labelled shadow.
    pub shadow: u64,
    /// Shadow pixels detected as changed (false detections).
    pub shadow_changed: u64,
    /// Pixels labelled static.
    pub statics: u64,
    /// Static pixels detected as changed (false detections).
    pub static_changed: u64,
}

fn share(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        part as f64 / whole as f64
    }
}

impl Counts {
    /// Share of moving pixels detected: `TP / (TP + FN)`.
    pub fn recall(&self) -> f64 {
        share(self.moving_changed, self.moving)
    }
    /// Share of shadow pixels detected as changed.
    pub fn shadow_detected(&self) -> f64 {
        share(self.shadow_changed, self.shadow)
    }
    /// Share of static pixels detected as changed.
    pub fn static_detected(&self) -> f64 {
        share(self.static_changed, self.statics)
    }
    /// `TP / (TP + FP)`, false detections on shadow and static pixels; 0 when nothing is
    /// detected.
    pub fn precision(&self) -> f64 {
        share(
            self.moving_changed,
            self.moving_changed + self.shadow_changed + self.static_changed,
        )
    }
    /// The harmonic mean of precision and recall; 0 when both are 0.
    pub fn f_measure(&self) -> f64 {
        let (p, r) = (self.precision(), self.recall());
        if p + r == 0.0 {
            0.0
        } else {
            2.0 * p * r / (p + r)
        }
    }
    fn add(&mut self, o: &Counts) {
        self.moving += o.moving;
        self.moving_changed += o.moving_changed;
        self.shadow += o.shadow;
        self.shadow_changed += o.shadow_changed;
        self.statics += o.statics;
        self.static_changed += o.static_changed;
    }
}

/// Per label class (static, shadow, moving), how many pixels have each difference measure.
#[derive(Debug, Clone)]
pub struct Histograms {
    classes: [[u64; BINS]; 3],
}

/// The class index of a label, `None` for those not scored.
fn class(l: u8) -> Option<usize> {
    match l {
        label::STATIC => Some(0),
        label::SHADOW => Some(1),
        label::MOVING => Some(2),
        _ => None,
    }
}

impl Histograms {
    fn empty() -> Histograms {
        Histograms {
            classes: [[0; BINS]; 3],
        }
    }

    fn add_frame(&mut self, test: &ChangeTest, frame: &LabelledFrame, background: &[Yuv]) {
        let px = frame.pixels.iter().zip(background).zip(&frame.labels);
        for ((&l, &b), &lab) in px {
            if let Some(c) = class(lab) {
                let d = (test.distance(l, b) as usize).min(BINS - 1);
                self.classes[c][d] += 1;
            }
        }
    }

    fn merge(mut self, o: Histograms) -> Histograms {
        for (a, b) in self.classes.iter_mut().zip(&o.classes) {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
        self
    }

    /// The histograms of `test`'s measure over every labelled frame of `seq`.
    pub fn of(seq: &Sequence, test: &ChangeTest) -> Histograms {
        seq.frames
            .par_iter()
            .fold(Histograms::empty, |mut h, f| {
                h.add_frame(test, f, &seq.background);
                h
            })
            .reduce(Histograms::empty, Histograms::merge)
    }

    /// The counts with threshold `tau`: a pixel is changed when its measure exceeds `tau`.
    pub fn counts(&self, tau: u8) -> Counts {
        let [s, h, m] = &self.classes;
        let above = |c: &[u64; BINS]| c[tau as usize + 1..].iter().sum::<u64>();
        Counts {
            moving: m.iter().sum(),
            moving_changed: above(m),
            shadow: h.iter().sum(),
            shadow_changed: above(h),
            statics: s.iter().sum(),
            static_changed: above(s),
        }
    }
}

/// The counts of one frame under `test`, through the core's row function
/// ([`classify_row`]): the direct path the histograms are checked against.
pub fn count_frame(
    test: &ChangeTest,
    frame: &LabelledFrame,
    background: &[Yuv],
    width: u32,
) -> Counts {
    let w = width.max(1) as usize;
    let mut change = vec![0u8; w];
    let mut c = Counts::default();
    let rows = frame
        .pixels
        .chunks(w)
        .zip(background.chunks(w))
        .zip(frame.labels.chunks(w));
    for ((live, bg), labels) in rows {
        let n = classify_row(test, live, bg, &mut change);
        for (&x, &lab) in change[..n].iter().zip(labels) {
            let (all, changed) = match class(lab) {
                Some(0) => (&mut c.statics, &mut c.static_changed),
                Some(1) => (&mut c.shadow, &mut c.shadow_changed),
                Some(_) => (&mut c.moving, &mut c.moving_changed),
                None => continue,
            };
            *all += 1;
            *changed += u64::from(x == CHANGED);
        }
    }
    c
}

/// The counts of `test` over every labelled frame of `seq`, by [`count_frame`].
pub fn count_sequence(test: &ChangeTest, seq: &Sequence) -> Counts {
    let mut total = Counts::default();
    for f in &seq.frames {
        total.add(&count_frame(test, f, &seq.background, seq.width));
    }
    total
}

/// One threshold of one test.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Row {
    /// The threshold.
    pub tau: u8,
    /// Share of moving pixels detected.
    pub recall: f64,
    /// Share of shadow pixels detected as changed.
    pub shadow_detected: f64,
    /// Share of static pixels detected as changed.
    pub static_detected: f64,
    /// Precision (false detections on shadow and static pixels).
    pub precision: f64,
    /// F-measure.
    pub f_measure: f64,
    /// The pixel counts behind the figures.
    pub counts: Counts,
}

impl Row {
    /// The figures of `counts` at threshold `tau`.
    pub fn new(tau: u8, counts: Counts) -> Row {
        Row {
            tau,
            recall: counts.recall(),
            shadow_detected: counts.shadow_detected(),
            static_detected: counts.static_detected(),
            precision: counts.precision(),
            f_measure: counts.f_measure(),
            counts,
        }
    }
}

/// One test's figures at every threshold.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TestFigures {
    /// The test's name.
    pub name: &'static str,
    /// The test with its parameters (the threshold is each row's).
    pub test: ChangeTestDescription,
    /// One row per threshold, increasing.
    pub rows: Vec<Row>,
    /// The row of the highest F-measure (the lowest threshold among equals).
    pub best: Row,
}

/// A test's parameters other than its threshold, as the JSON output spells them.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ChangeTestDescription {
    /// The luminance test.
    Luminance,
    /// The colour test.
    Colour {
        /// The chroma difference's weight, in 16ths.
        chroma_weight: u8,
    },
    /// The shadow test.
    Shadow {
        /// The darkest shadow, `Y_I / Y_B`.
        alpha: f64,
        /// The lightest shadow, `Y_I / Y_B`.
        beta: f64,
        /// The chromaticity tolerance, chroma levels.
        chroma: u8,
    },
}

impl ChangeTestDescription {
    /// The description of `test`.
    pub fn of(test: &ChangeTest) -> ChangeTestDescription {
        match *test {
            ChangeTest::Luminance { .. } => ChangeTestDescription::Luminance,
            ChangeTest::Colour { chroma_weight, .. } => {
                ChangeTestDescription::Colour { chroma_weight }
            }
            ChangeTest::Shadow { band, .. } => ChangeTestDescription::Shadow {
                alpha: band.alpha as f64 / 256.0,
                beta: band.beta as f64 / 256.0,
                chroma: band.chroma,
            },
        }
    }
}

impl TestFigures {
    /// The figures of `test` on `seq` at thresholds `taus` (increasing, not empty).
    pub fn of(seq: &Sequence, test: &ChangeTest, taus: &[u8]) -> TestFigures {
        let h = Histograms::of(seq, test);
        let rows: Vec<Row> = taus.iter().map(|&t| Row::new(t, h.counts(t))).collect();
        let best = rows
            .iter()
            .copied()
            .reduce(|a, b| if b.f_measure > a.f_measure { b } else { a })
            .unwrap_or(Row::new(0, Counts::default()));
        TestFigures {
            name: test.name(),
            test: ChangeTestDescription::of(test),
            rows,
            best,
        }
    }

    /// The row of the fewest shadow pixels detected among those detecting at least `recall`
    /// of the moving pixels (then the fewest static pixels, then the higher threshold), if
    /// any does.
    pub fn at_recall(&self, recall: f64) -> Option<Row> {
        self.rows
            .iter()
            .copied()
            .filter(|r| r.recall >= recall)
            .reduce(|a, b| {
                let key = |r: &Row| (r.shadow_detected, r.static_detected);
                if key(&b) <= key(&a) {
                    b
                } else {
                    a
                }
            })
    }
}

/// The shadow test against the luminance test at the luminance test's operating point.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Headline {
    /// The luminance test at its best F-measure.
    pub luminance: Row,
    /// The shadow test's row with the fewest shadow pixels detected at the same or a higher
    /// recall; `None` when no threshold reaches that recall.
    pub shadow: Option<Row>,
    /// The highest recall the shadow test reaches at any threshold.
    pub shadow_best_recall: f64,
    /// The scored pixels labelled shadow: with none, the ratio cannot be measured.
    pub shadow_pixels: u64,
    /// `shadow.shadow_detected / luminance.shadow_detected`; `None` when the shadow test does
    /// not reach the recall or no pixel is labelled shadow.
    pub ratio: Option<f64>,
    /// The same ratio for the static pixels detected as changed (a shadow of a moving object
    /// labelled static, flickering foliage shadows, light changes).
    pub static_ratio: Option<f64>,
    /// The target: at most this ratio.
    pub target_ratio: f64,
    /// Whether the ratio was measured and is within the target.
    pub met: bool,
}

/// The target of [`Headline::ratio`]: at most half the shadow pixels detected.
pub const TARGET_RATIO: f64 = 0.5;

/// `a / b` of two shares, `None` when `b` is 0 (nothing to divide by), 0 when both are.
fn ratio(a: f64, b: f64) -> Option<f64> {
    if b > 0.0 {
        Some(a / b)
    } else if a > 0.0 {
        None
    } else {
        Some(0.0)
    }
}

impl Headline {
    /// The comparison of `shadow` with `luminance` (the figures of those tests).
    pub fn of(luminance: &TestFigures, shadow: &TestFigures) -> Headline {
        let l = luminance.best;
        let at = shadow.at_recall(l.recall);
        let shadow_pixels = l.counts.shadow;
        let r = at
            .filter(|_| shadow_pixels > 0)
            .and_then(|r| ratio(r.shadow_detected, l.shadow_detected));
        Headline {
            luminance: l,
            shadow: at,
            shadow_best_recall: shadow.rows.iter().map(|r| r.recall).fold(0.0, f64::max),
            shadow_pixels,
            ratio: r,
            static_ratio: at.and_then(|r| ratio(r.static_detected, l.static_detected)),
            target_ratio: TARGET_RATIO,
            met: r.is_some_and(|q| q <= TARGET_RATIO),
        }
    }
}
