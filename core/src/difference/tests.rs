//! The change tests' rules pixel by pixel, the pixel format conversions, and the change image
//! through the kernel: with a zero background it gives the map the luminance test's rule gives.

use super::*;
use crate::kernel::{compute, FrameSet, Variant};
use crate::luts::Lut;
use crate::map::OccupancyMap;
use crate::testcase::case;
use proptest::prelude::*;
use std::vec;
use std::vec::Vec;

fn yuv() -> impl Strategy<Value = Yuv> {
    (any::<u8>(), any::<u8>(), any::<u8>()).prop_map(|(y, u, v)| Yuv::new(y, u, v))
}

const BAND: ShadowBand = ShadowBand {
    alpha: 100,
    beta: 230,
    chroma: 6,
};

#[test]
fn grey_and_primaries_convert_by_the_jpeg_rule() {
    for g in [0u8, 1, 77, 128, 200, 255] {
        assert_eq!(Yuv::from_rgb(g, g, g), Yuv::grey(g));
    }
    // JFIF: red (76, 85, 255), green (150, 44, 21), blue (29, 255, 107), within one level.
    for ((r, g, b), want) in [
        ((255, 0, 0), (76, 85, 255)),
        ((0, 255, 0), (150, 44, 21)),
        ((0, 0, 255), (29, 255, 107)),
    ] {
        let p = Yuv::from_rgb(r, g, b);
        for (got, want) in [(p.y, want.0), (p.u, want.1), (p.v, want.2)] {
            assert!(got.abs_diff(want) <= 1, "{p:?} for {:?}", (r, g, b));
        }
    }
}

#[test]
fn yuyv_and_nv12_lines_share_chroma_by_pairs() {
    let mut out = [Yuv::default(); 4];
    let n = yuv_from_yuyv(&[10, 100, 20, 150, 30, 110, 40, 160], &mut out);
    assert_eq!(n, 4);
    assert_eq!(
        out,
        [
            Yuv::new(10, 100, 150),
            Yuv::new(20, 100, 150),
            Yuv::new(30, 110, 160),
            Yuv::new(40, 110, 160)
        ]
    );
    // A cut last group: its luma is kept, its chroma grey; out shorter than the line.
    let mut out = [Yuv::default(); 3];
    assert_eq!(yuv_from_yuyv(&[10, 100, 20, 150, 30, 110], &mut out), 3);
    assert_eq!(out[2], Yuv::grey(30));
    let mut out = [Yuv::default(); 1];
    assert_eq!(yuv_from_yuyv(&[10, 100, 20, 150], &mut out), 1);

    let mut out = [Yuv::default(); 3];
    assert_eq!(yuv_from_nv12(&[1, 2, 3], &[100, 150], &mut out), 3);
    assert_eq!(
        out,
        [Yuv::new(1, 100, 150), Yuv::new(2, 100, 150), Yuv::grey(3)]
    );
    let mut out = [Yuv::default(); 2];
    assert_eq!(yuv_from_rgb(&[255, 255, 255, 0, 0, 0, 9], &mut out), 2);
    assert_eq!(out, [Yuv::grey(255), Yuv::grey(0)]);
}

#[test]
fn shadow_band_takes_darker_floor_of_the_same_colour() {
    let bg = Yuv::new(160, 100, 140); // a coloured floor: chroma (-28, +12)
    let t = ChangeTest::Shadow {
        tau: 10,
        band: BAND,
    };
    let lum = ChangeTest::Luminance { tau: 10 };
    // Half as bright, chroma offsets halved: the same chromaticity, floor in shadow.
    let shade = Yuv::new(80, 114, 134);
    assert!(BAND.is_shadow(shade, bg));
    assert!(lum.changed(shade, bg) && !t.changed(shade, bg));
    // Half as bright but grey: the colour changed, so it is an object.
    assert!(t.changed(Yuv::grey(80), bg));
    // Darker than the band (a black car) or brighter than the floor: objects.
    assert!(t.changed(Yuv::new(20, 124, 130), bg));
    assert!(t.changed(Yuv::new(220, 90, 145), bg));
    // Within tau the pixel is floor in both tests.
    let close = Yuv::new(155, 100, 140);
    assert!(!lum.changed(close, bg) && !t.changed(close, bg));
    // A black background has no shadow.
    assert!(!BAND.is_shadow(Yuv::grey(0), Yuv::grey(0)));
}

#[test]
fn colour_test_finds_an_object_of_the_floors_brightness() {
    let bg = Yuv::grey(120);
    let red = Yuv::new(121, 110, 170);
    assert!(!ChangeTest::Luminance { tau: 10 }.changed(red, bg));
    let colour = ChangeTest::Colour {
        tau: 10,
        chroma_weight: 16,
    };
    assert_eq!(colour.distance(red, bg), 18 + 42);
    assert!(colour.changed(red, bg));
    // Weight 0: the luminance test.
    let grey_only = ChangeTest::Colour {
        tau: 10,
        chroma_weight: 0,
    };
    assert!(!grey_only.changed(red, bg));
}

#[test]
fn tests_keep_their_parameters_under_with_tau() {
    let s = ChangeTest::Shadow { tau: 3, band: BAND };
    assert_eq!(
        s.with_tau(40),
        ChangeTest::Shadow {
            tau: 40,
            band: BAND
        }
    );
    assert_eq!(s.with_tau(40).tau(), 40);
    assert_eq!(ChangeTest::default().name(), "luminance");
    let c = ChangeTest::Colour {
        tau: 1,
        chroma_weight: 9,
    };
    assert_eq!(
        c.with_tau(7),
        ChangeTest::Colour {
            tau: 7,
            chroma_weight: 9
        }
    );
}

proptest! {
    #[test]
    fn rgb_conversion_is_the_float_rule_within_one_level(r: u8, g: u8, b: u8) {
        let p = Yuv::from_rgb(r, g, b);
        let (r, g, b) = (r as f64, g as f64, b as f64);
        let y = 0.299 * r + 0.587 * g + 0.114 * b;
        let u = 128.0 - 0.168736 * r - 0.331264 * g + 0.5 * b;
        let v = 128.0 + 0.5 * r - 0.418688 * g - 0.081312 * b;
        for (got, want) in [(p.y, y), (p.u, u), (p.v, v)] {
            prop_assert!((got as f64 - want.clamp(0.0, 255.0)).abs() <= 1.0);
        }
    }

    #[test]
    fn rules_per_pixel(l in yuv(), b in yuv(), tau: u8, w in 0u8..40) {
        let dy = l.y.abs_diff(b.y);
        prop_assert_eq!(ChangeTest::Luminance { tau }.changed(l, b), dy > tau);
        // Shadow only ever removes changed pixels, and only those in its band.
        let s = ChangeTest::Shadow { tau, band: BAND };
        prop_assert_eq!(s.changed(l, b), dy > tau && !BAND.is_shadow(l, b));
        if BAND.is_shadow(l, b) {
            prop_assert!(l.y < b.y && 256 * l.y as u32 >= 100 * b.y as u32);
        }
        // Colour only ever adds changed pixels.
        let c = ChangeTest::Colour { tau, chroma_weight: w };
        let dc = (l.u.abs_diff(b.u) as u32 + l.v.abs_diff(b.v) as u32) * w as u32 / 16;
        prop_assert_eq!(c.changed(l, b), dy > tau || dc > tau as u32);
    }

    #[test]
    fn a_shadow_of_any_uniform_ratio_in_the_band_is_floor(
        b in yuv(), ratio in 110u32..220,
    ) {
        prop_assume!(b.y >= 100);
        let scale = |x: u8| ((x as i32 - 128) * ratio as i32 / 256 + 128) as u8;
        let l = Yuv::new((b.y as u32 * ratio / 256) as u8, scale(b.u), scale(b.v));
        prop_assert!(BAND.is_shadow(l, b), "{:?} over {:?}", l, b);
    }

    #[test]
    fn classify_row_writes_the_rule_and_stops_at_the_shortest(
        pairs in proptest::collection::vec((yuv(), yuv()), 0..40), tau: u8, extra in 0usize..4,
    ) {
        let (live, bg): (Vec<Yuv>, Vec<Yuv>) = pairs.iter().copied().unzip();
        let test = ChangeTest::Shadow { tau, band: BAND };
        let mut out = vec![7u8; live.len() + extra];
        let n = classify_row(&test, &live, &bg, &mut out);
        prop_assert_eq!(n, live.len());
        for (k, (&l, &b)) in live.iter().zip(&bg).enumerate() {
            prop_assert_eq!(out[k], if test.changed(l, b) { CHANGED } else { FLOOR });
        }
        prop_assert!(out[n..].iter().all(|&x| x == 7));
    }

    /// The luminance test's change image, fed to the kernel with a zero background and any
    /// kernel threshold below 255, gives the map the kernel computes from the luma planes with
    /// the test's threshold, for every variant.
    #[test]
    fn luminance_change_image_through_the_kernel_equals_its_rule(
        c in case(), chroma in proptest::collection::vec(any::<(u8, u8, u8, u8)>(), 90),
        kernel_tau in 0u8..255,
    ) {
        let bytes = c.lut_bytes();
        let lut = Lut::parse(&bytes).unwrap();
        let want = c.frame_map(&lut);
        let mut change = Vec::new();
        for (k, t) in c.tables.iter().enumerate() {
            let q = |i: usize| chroma[i % chroma.len()];
            let live: Vec<Yuv> = c.live[k]
                .iter()
                .enumerate()
                .map(|(i, &y)| Yuv::new(y, q(i).0, q(i).1))
                .collect();
            let bg: Vec<Yuv> = c.bg[k]
                .iter()
                .enumerate()
                .map(|(i, &y)| Yuv::new(y, q(i).2, q(i).3))
                .collect();
            let test = ChangeTest::Luminance { tau: t.threshold };
            let mut out = vec![0u8; live.len()];
            let w = t.width as usize;
            for (o, (l, b)) in out.chunks_mut(w).zip(live.chunks(w).zip(bg.chunks(w))) {
                prop_assert_eq!(classify_row(&test, l, b, o), w);
            }
            change.push(out);
        }
        let zeros: Vec<Vec<u8>> = change.iter().map(|x| vec![0u8; x.len()]).collect();
        let live: Vec<&[u8]> = change.iter().map(|x| x.as_slice()).collect();
        let bg: Vec<&[u8]> = zeros.iter().map(|x| x.as_slice()).collect();
        let taus = vec![kernel_tau; c.tables.len()];
        let frames = FrameSet::new(&lut, &live, &bg).unwrap().with_thresholds(&taus).unwrap();
        for variant in Variant::ALL {
            if variant == Variant::MapBased && !lut.tables().map {
                continue;
            }
            let mut map =
                OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; c.cells() + 1]).unwrap();
            compute(&frames, variant, &mut map).unwrap();
            prop_assert_eq!(map.as_bytes(), &want[..], "{:?}", variant);
        }
    }
}
