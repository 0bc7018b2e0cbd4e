//! The evaluation on a synthetic sequence (exact counts), on sequence folders written here
//! (errors), and on the shared CDnet highway sequence (skipped with a reason when absent).

use super::cdnet::{label, LabelledFrame, Sequence};
use super::figures::{count_frame, count_sequence, Histograms};
use super::*;
use freespace_core::difference::Yuv;
use std::sync::OnceLock;

/// Four pixels over a road: a car (darker and bluer), its shadow (the road at half brightness), a road
/// pixel with noise, and one not scored.
fn synthetic() -> Sequence {
    let road = Yuv::new(160, 120, 132);
    let shade = Yuv::new(80, 124, 130);
    Sequence {
        dir: "synthetic".into(),
        width: 2,
        height: 2,
        background_frames: vec![1],
        background: vec![road; 4],
        frames: vec![LabelledFrame {
            number: 2,
            pixels: vec![
                Yuv::new(100, 140, 110),
                shade,
                Yuv::new(163, 120, 132),
                road,
            ],
            labels: vec![label::MOVING, label::SHADOW, label::STATIC, label::UNKNOWN],
        }],
    }
}

#[test]
fn synthetic_counts_are_exact() {
    let seq = synthetic();
    let eval = evaluate(&seq, &Options::default().tests(), <dyn Progress>::none());
    assert_eq!(
        (eval.pixels.moving, eval.pixels.shadow, eval.pixels.statics),
        (1, 1, 1)
    );
    let lum = &eval.tests[0];
    let at = |t: &TestFigures, tau: u8| t.rows[tau as usize];
    // tau 10: car and shadow changed, the road's 3 levels of noise not.
    let r = at(lum, 10);
    assert_eq!(
        (r.recall, r.shadow_detected, r.static_detected),
        (1.0, 1.0, 0.0)
    );
    assert_eq!(r.precision, 0.5);
    assert!((r.f_measure - 2.0 / 3.0).abs() < 1e-12);
    // tau 2: the noise too.
    assert_eq!(at(lum, 2).static_detected, 1.0);
    // tau 60 (the car differs by 60): no car.
    assert_eq!(at(lum, 60).counts.moving_changed, 0);
    assert_eq!(at(lum, 60).f_measure, 0.0);
    // The shadow test keeps the car and drops the shadow.
    let sh = &eval.tests[2];
    let r = at(sh, 10);
    assert_eq!((r.recall, r.shadow_detected, r.precision), (1.0, 0.0, 1.0));
    let h = eval.headline.unwrap();
    assert_eq!(h.luminance.tau, 3);
    assert_eq!(h.luminance.shadow_detected, 1.0);
    assert_eq!(h.shadow.unwrap().shadow_detected, 0.0);
    assert_eq!(h.ratio, Some(0.0));
    assert!(h.met);
    let text = eval.to_text(&[10]);
    assert!(text.contains("met"), "{text}");
}

#[test]
fn histogram_counts_equal_the_row_function_on_the_synthetic_sequence() {
    let seq = synthetic();
    for test in Options::default().tests() {
        let h = Histograms::of(&seq, &test);
        for tau in [0u8, 1, 3, 10, 79, 80, 200, 254] {
            let t = test.with_tau(tau);
            assert_eq!(h.counts(tau), count_sequence(&t, &seq), "{t:?}");
        }
    }
}

#[test]
fn the_plot_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("change.png");
    let eval = evaluate(
        &synthetic(),
        &Options::default().tests(),
        <dyn Progress>::none(),
    );
    plot::plot(&eval, &path).unwrap();
    let img = image::open(&path).unwrap();
    assert_eq!((img.width(), img.height()), (900, 640));
}

/// A sequence folder of two background frames and one labelled frame, 4 x 2 pixels.
fn write_sequence(dir: &Path, label_value: u8) {
    std::fs::create_dir_all(dir.join("input")).unwrap();
    std::fs::create_dir_all(dir.join("groundtruth")).unwrap();
    std::fs::write(dir.join("temporalROI.txt"), "3 9\n").unwrap();
    for n in 1..=3 {
        let img = image::RgbImage::from_pixel(4, 2, image::Rgb([100, 100, 100 + n as u8]));
        img.save(dir.join(format!("input/in{n:06}.jpg"))).unwrap();
    }
    let gt = image::GrayImage::from_pixel(4, 2, image::Luma([label_value]));
    gt.save(dir.join("groundtruth/gt000003.png")).unwrap();
}

#[test]
fn sequence_folders_are_read_and_their_faults_named() {
    let dir = tempfile::tempdir().unwrap();
    write_sequence(dir.path(), label::SHADOW);
    let seq = Sequence::load(dir.path(), None, <dyn Progress>::none()).unwrap();
    assert_eq!(seq.background_frames, [1, 2]);
    assert_eq!(seq.frames.len(), 1);
    assert_eq!((seq.width, seq.height), (4, 2));
    assert_eq!(seq.frames[0].labels, [label::SHADOW; 8]);
    // The lower median of frames 1 and 2 is frame 1's (JPEG may move a level or two).
    assert!(seq.background.iter().all(|p| p.y.abs_diff(100) <= 2));

    write_sequence(dir.path(), 7);
    let e = Sequence::load(dir.path(), None, <dyn Progress>::none()).unwrap_err();
    assert!(matches!(e, CdnetError::Label { value: 7, .. }), "{e}");

    std::fs::write(dir.path().join("temporalROI.txt"), "x").unwrap();
    let e = Sequence::load(dir.path(), None, <dyn Progress>::none()).unwrap_err();
    assert!(matches!(e, CdnetError::TemporalRoi { .. }), "{e}");

    let e = Sequence::load(&dir.path().join("nope"), None, <dyn Progress>::none()).unwrap_err();
    assert!(matches!(e, CdnetError::Missing { .. }), "{e}");
}

/// The highway sequence, read once for all tests that need it.
fn highway() -> Option<&'static Sequence> {
    static SEQ: OnceLock<Option<Sequence>> = OnceLock::new();
    SEQ.get_or_init(|| {
        let dir = crate::reference_data::data_dir(DATA_SET)?;
        Some(Sequence::load(&dir, None, <dyn Progress>::none()).unwrap())
    })
    .as_ref()
}

#[test]
fn highway_figures_are_shares_and_the_shadow_target_is_measured_or_said_unmeasurable() {
    let Some(seq) = highway() else { return };
    assert_eq!((seq.width, seq.height), (320, 240));
    assert_eq!(seq.background_frames.len(), 200);
    assert_eq!(seq.frames.len(), 100);
    let eval = evaluate(seq, &Options::default().tests(), <dyn Progress>::none());
    // The labelled frames of the subset: few, small cars far up the road.
    assert!(eval.pixels.moving > 20_000 && eval.pixels.statics > 7_000_000);
    for t in &eval.tests {
        assert_eq!(t.rows.len(), 255);
        for r in &t.rows {
            for x in [
                r.recall,
                r.shadow_detected,
                r.static_detected,
                r.precision,
                r.f_measure,
            ] {
                assert!((0.0..=1.0).contains(&x), "{} {r:?}", t.name);
            }
        }
        // Recall and false detections fall as the threshold rises.
        for w in t.rows.windows(2) {
            assert!(w[1].recall <= w[0].recall && w[1].shadow_detected <= w[0].shadow_detected);
        }
        assert!(t.best.f_measure > 0.5, "{} best {:?}", t.name, t.best);
    }
    assert!(
        eval.tests[0].best.f_measure > 0.7,
        "{:?}",
        eval.tests[0].best
    );
    let (lum, colour, shadow) = (&eval.tests[0], &eval.tests[1], &eval.tests[2]);
    for ((l, c), s) in lum.rows.iter().zip(&colour.rows).zip(&shadow.rows) {
        // Colour only adds detections, shadow only removes them, at every threshold.
        assert!(c.recall >= l.recall && c.shadow_detected >= l.shadow_detected);
        assert!(s.recall <= l.recall && s.shadow_detected <= l.shadow_detected);
    }
    let h = eval.headline.unwrap();
    let at = h
        .shadow
        .expect("the shadow test reaches the luminance test's recall");
    assert!(at.recall >= h.luminance.recall);
    assert!(at.shadow_detected <= h.luminance.shadow_detected);
    assert_eq!(h.shadow_pixels, eval.pixels.shadow);
    if h.shadow_pixels == 0 {
        // Nothing to count the target on: it must not be reported met.
        assert!(!h.met && h.ratio.is_none(), "{h:?}");
        assert!(h.to_text().contains("NOT shown"), "{}", h.to_text());
    } else {
        assert!(at.shadow_detected < h.luminance.shadow_detected);
        assert!(h.met, "{}", h.to_text());
    }
}

#[test]
fn highway_histograms_equal_the_row_function_on_two_frames() {
    let Some(seq) = highway() else { return };
    let two = Sequence {
        frames: seq.frames[40..42].to_vec(),
        ..seq.clone()
    };
    for test in Options::default().tests() {
        let h = Histograms::of(&two, &test);
        for tau in [5u8, 25, 60] {
            assert_eq!(h.counts(tau), count_sequence(&test.with_tau(tau), &two));
        }
    }
}

/// The luminance test's counts on the first labelled frame, written out from the files: luma
/// by the JPEG rule, the background's luma, `|Y - Y_B| > tau`, pixels counted per label.
#[test]
fn highway_luminance_figures_equal_a_plain_count_on_one_frame() {
    let Some(seq) = highway() else { return };
    let n = seq.frames[0].number;
    let input = image::open(seq.dir.join(format!("input/in{n:06}.jpg")))
        .unwrap()
        .into_rgb8();
    let gt = image::open(seq.dir.join(format!("groundtruth/gt{n:06}.png")))
        .unwrap()
        .into_luma8();
    let tau = 25u8;
    let (mut moving, mut moving_hit, mut shadow, mut shadow_hit) = (0u64, 0u64, 0u64, 0u64);
    for ((p, g), b) in input.pixels().zip(gt.pixels()).zip(&seq.background) {
        let [r, gr, bl] = p.0.map(|x| x as i32);
        let y = ((77 * r + 150 * gr + 29 * bl + 128) >> 8) as u8;
        let hit = u64::from(y.abs_diff(b.y) > tau);
        match g.0[0] {
            255 => (moving, moving_hit) = (moving + 1, moving_hit + hit),
            50 => (shadow, shadow_hit) = (shadow + 1, shadow_hit + hit),
            _ => {}
        }
    }
    let one = Sequence {
        frames: seq.frames[..1].to_vec(),
        ..seq.clone()
    };
    let eval = evaluate(
        &one,
        &[ChangeTest::Luminance { tau: 0 }],
        <dyn Progress>::none(),
    );
    let r = eval.tests[0].rows[tau as usize];
    assert_eq!(r.counts.moving, moving);
    assert_eq!(r.counts.moving_changed, moving_hit);
    assert_eq!(r.counts.shadow, shadow);
    assert_eq!(r.counts.shadow_changed, shadow_hit);
    assert_eq!(r.recall, moving_hit as f64 / moving as f64);
    let direct = count_frame(
        &ChangeTest::Luminance { tau },
        &one.frames[0],
        &one.background,
        one.width,
    );
    assert_eq!(direct, r.counts);
}
