//! Change detection measured on real labelled video: the core's change tests
//! ([`freespace_core::difference`]: the paper's luminance test, a colour test, a shadow test)
//! run over a range of thresholds on a CDnet sequence (by default the shared
//! `cdnet-highway-subset`: a road in sunlight, cars with hard shadows, hand labels) and counted
//! against its labels: moving pixels detected, shadow pixels wrongly detected, precision,
//! F-measure; and the shadow test against the luminance test at the latter's operating point.
//!
//! The background is the per-pixel, per-channel median of the sequence's background-learning
//! frames (those before its temporal region of interest, as CDnet provides them for a method to
//! learn its background; the highway has no frame without cars, and the median of 200 frames
//! drops them). The labelled frames within the temporal region of interest are scored.
//!
//! | file | what lives there |
//! |---|---|
//! | [`cdnet`] | the sequence folder read into memory: background, frames, labels |
//! | [`figures`] | counts per label class and threshold, the figures, the headline comparison |
//! | [`plot`] | the recall against shadow-detection curves |
//!
//! May use core's `difference`, `image`, `plotters` and the bundled font of the benchmark's
//! plot; reads frames with the `image` crate directly (not through `io`).

pub mod cdnet;
pub mod figures;
pub mod plot;

use crate::progress::Progress;
use cdnet::{CdnetError, Sequence};
use figures::{Counts, Headline, Row, TestFigures};
use freespace_core::difference::{ChangeTest, ShadowBand};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The shared data set the evaluation reads by default (a folder of the reference data).
pub const DATA_SET: &str = "cdnet-highway-subset";

/// The parameters of the tests and of the background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Background-learning frames the background is the median of (`None`: all of them).
    pub background_frames: Option<usize>,
    /// The colour test's chroma weight, in 16ths.
    pub chroma_weight: u8,
    /// The shadow test's band.
    pub band: ShadowBand,
}

/// The default shadow band: shadows from 0.40 to 0.90 of the background's luma, chromaticity
/// kept within 6 chroma levels. It is not tuned on shadow labels: the frames of the shared
/// highway subset hold none (its cars are few and far; the hard shadow right under a car is
/// darker still, 0.05 to 0.4 of the road, and taking it would take dark cars too).
pub const SHADOW_BAND: ShadowBand = ShadowBand {
    alpha: 102,
    beta: 230,
    chroma: 6,
};

impl Default for Options {
    fn default() -> Self {
        Options {
            background_frames: None,
            chroma_weight: 16,
            band: SHADOW_BAND,
        }
    }
}

impl Options {
    /// The three tests (luminance, colour, shadow), their thresholds left to the sweep.
    pub fn tests(&self) -> [ChangeTest; 3] {
        [
            ChangeTest::Luminance { tau: 0 },
            ChangeTest::Colour {
                tau: 0,
                chroma_weight: self.chroma_weight,
            },
            ChangeTest::Shadow {
                tau: 0,
                band: self.band,
            },
        ]
    }
}

/// Every threshold the evaluation runs: `d > tau` for `tau` in `0..=254`.
pub fn thresholds() -> Vec<u8> {
    (0..=254).collect()
}

/// The result of an evaluation.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Evaluation {
    /// The sequence folder.
    pub data: PathBuf,
    /// How the background was made.
    pub background: String,
    /// The frames the background is the median of: first, last, count.
    pub background_frames: (u32, u32, usize),
    /// The labelled frames scored: first, last, count.
    pub labelled_frames: (u32, u32, usize),
    /// Frame width and height, pixels.
    pub size: (u32, u32),
    /// The scored pixels per class (their `*_changed` fields are 0).
    pub pixels: Counts,
    /// Per test, the figures at every threshold.
    pub tests: Vec<TestFigures>,
    /// The shadow test against the luminance test.
    pub headline: Option<Headline>,
}

/// Evaluates `tests` at every threshold of [`thresholds`] on `seq`. The headline compares
/// the first shadow test with the first luminance test, when both are among `tests`.
pub fn evaluate(seq: &Sequence, tests: &[ChangeTest], progress: &dyn Progress) -> Evaluation {
    let taus = thresholds();
    progress.set_message("tests");
    progress.set_length(tests.len() as u64);
    let figures: Vec<TestFigures> = tests
        .iter()
        .map(|t| {
            let f = TestFigures::of(seq, t, &taus);
            progress.advance(1);
            f
        })
        .collect();
    let find = |pick: fn(&ChangeTest) -> bool| tests.iter().position(pick).map(|i| &figures[i]);
    let lum = find(|t| matches!(t, ChangeTest::Luminance { .. }));
    let sh = find(|t| matches!(t, ChangeTest::Shadow { .. }));
    let headline = lum.zip(sh).map(|(l, s)| Headline::of(l, s));
    let all = figures
        .first()
        .and_then(|f| f.rows.first())
        .map_or(Counts::default(), |r| r.counts);
    let pixels = Counts {
        moving: all.moving,
        shadow: all.shadow,
        statics: all.statics,
        ..Counts::default()
    };
    let span = |v: &[u32]| {
        (
            v.first().copied().unwrap_or(0),
            v.last().copied().unwrap_or(0),
            v.len(),
        )
    };
    let labelled: Vec<u32> = seq.frames.iter().map(|f| f.number).collect();
    Evaluation {
        data: seq.dir.clone(),
        background: "per-pixel, per-channel median of the background-learning frames".into(),
        background_frames: span(&seq.background_frames),
        labelled_frames: span(&labelled),
        size: (seq.width, seq.height),
        pixels,
        tests: figures,
        headline,
    }
}

/// Reads the sequence in `dir` and evaluates the three tests of `opts` on it.
pub fn run(dir: &Path, opts: &Options, progress: &dyn Progress) -> Result<Evaluation, CdnetError> {
    progress.set_message("frames");
    let seq = Sequence::load(dir, opts.background_frames, progress)?;
    Ok(evaluate(&seq, &opts.tests(), progress))
}

/// A row of the table; the shadow column shows `-` when no pixel is labelled shadow.
fn row_text(name: &str, r: &Row) -> String {
    let shadow = if r.counts.shadow > 0 {
        format!("{:.3}", r.shadow_detected)
    } else {
        "-".into()
    };
    format!(
        "{name:<10} {:>4} {:>8.3} {shadow:>8} {:>8.4} {:>9.3} {:>7.3}\n",
        r.tau, r.recall, r.static_detected, r.precision, r.f_measure
    )
}

impl Evaluation {
    /// The figures as a table: the rows at thresholds `taus` of every test, each test's best
    /// F-measure, then the headline.
    pub fn to_text(&self, taus: &[u8]) -> String {
        let (bf, bl, bn) = self.background_frames;
        let (lf, ll, ln) = self.labelled_frames;
        let mut s = format!(
            "{}: {}x{} pixels; background: {} {bf}..{bl} ({bn} frames); \
             {ln} labelled frames {lf}..{ll}\n\
             scored pixels: {} moving, {} shadow, {} static \
             (outside the region of interest and unknown not counted)\n\n",
            self.data.display(),
            self.size.0,
            self.size.1,
            self.background,
            self.pixels.moving,
            self.pixels.shadow,
            self.pixels.statics,
        );
        let header = format!(
            "{:<10} {:>4} {:>8} {:>8} {:>8} {:>9} {:>7}\n",
            "test", "tau", "recall", "shadow", "static", "precision", "F"
        );
        s += &header;
        for t in &self.tests {
            for r in t.rows.iter().filter(|r| taus.contains(&r.tau)) {
                s += &row_text(t.name, r);
            }
        }
        s += "\nbest F-measure per test:\n";
        s += &header;
        for t in &self.tests {
            s += &row_text(t.name, &t.best);
        }
        if let Some(h) = &self.headline {
            s += &h.to_text();
        }
        s
    }
}

impl Headline {
    /// The comparison in words.
    pub fn to_text(&self) -> String {
        let l = &self.luminance;
        let shadows = |r: &Row| {
            if self.shadow_pixels > 0 {
                format!("{:.1}% of shadow pixels", 100.0 * r.shadow_detected)
            } else {
                "no pixel labelled shadow".to_string()
            }
        };
        let mut s = String::new();
        let _ = writeln!(
            s,
            "\nluminance test at its best F ({:.3}, tau {}): recall {:.3}, {}, {:.4}% of static \
             pixels detected as changed",
            l.f_measure,
            l.tau,
            l.recall,
            shadows(l),
            100.0 * l.static_detected
        );
        let Some(r) = &self.shadow else {
            let _ = writeln!(
                s,
                "shadow test: no threshold reaches the luminance test's recall {:.3} (at most \
                 {:.3}): target NOT met",
                l.recall, self.shadow_best_recall
            );
            return s;
        };
        let _ = writeln!(
            s,
            "shadow test at recall {:.3} or more (tau {}, recall {:.3}, F {:.3}): {}, {:.4}% of \
             static pixels detected (static ratio {})",
            l.recall,
            r.tau,
            r.recall,
            r.f_measure,
            shadows(r),
            100.0 * r.static_detected,
            self.static_ratio
                .map_or("undefined".to_string(), |q| format!("{q:.2}")),
        );
        match self.ratio {
            _ if self.shadow_pixels == 0 => {
                let _ = writeln!(
                    s,
                    "the labels hold no shadow pixels (class 50) in the scored frames: the \
                     share of shadow pixels detected cannot be measured on this sequence; \
                     target (at most {:.2} of the luminance test's) NOT shown",
                    self.target_ratio
                );
            }
            Some(q) => {
                let _ = writeln!(
                    s,
                    "shadow pixels detected: {:.2} times the luminance test's (target at most \
                     {:.2}): {}",
                    q,
                    self.target_ratio,
                    if self.met { "met" } else { "NOT met" }
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "shadow pixels detected: the luminance test detects none, the shadow test \
                     some: target NOT met"
                );
            }
        }
        s
    }
}

#[cfg(test)]
mod tests;
