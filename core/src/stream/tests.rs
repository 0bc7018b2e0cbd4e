//! The streaming kernel against the frame-based kernel (all lines delivered, any camera
//! interleaving) and against equation 5 over the delivered lines (lines or cameras missing).

use super::*;
use crate::testcase::{case, Case};
use proptest::prelude::*;
use std::vec::Vec;

type Kernel<'a> = StreamKernel<'a, Vec<u8>, 4>;

fn kernel<'a>(lut: &Lut<'a>, case: &'a Case) -> Kernel<'a> {
    let bg: Vec<&[u8]> = case.bg.iter().map(|b| b.as_slice()).collect();
    let n = lut.cell_count() + 1;
    StreamKernel::new(lut, &bg, vec![0u8; n], vec![0u8; n]).unwrap()
}

/// Every (camera, row) of the case, in an order given by `keys` (a permutation seed).
fn lines(case: &Case, keys: &[u32]) -> Vec<(usize, usize)> {
    let mut all: Vec<(usize, usize)> = case
        .tables
        .iter()
        .enumerate()
        .flat_map(|(c, t)| (0..t.height as usize).map(move |r| (c, r)))
        .collect();
    let mut keyed: Vec<(u32, (usize, usize))> = all
        .drain(..)
        .enumerate()
        .map(|(i, l)| (keys.get(i).copied().unwrap_or(i as u32), l))
        .collect();
    keyed.sort_by_key(|&(k, l)| (k, l));
    keyed.into_iter().map(|(_, l)| l).collect()
}

fn push(k: &mut Kernel<'_>, case: &Case, (c, r): (usize, usize)) -> Result<(), LineError> {
    let w = case.tables[c].width as usize;
    k.push_line(c, r, &case.live[c][r * w..(r + 1) * w])
}

proptest! {
    #[test]
    fn complete_frames_equal_the_frame_kernel(
        case in case(),
        keys in proptest::collection::vec(any::<u32>(), 64),
    ) {
        let bytes = case.lut_bytes();
        let lut = Lut::parse(&bytes).unwrap();
        let mut k = kernel(&lut, &case);
        // Twice: the second frame must not keep anything of the first.
        for pass in 0..2 {
            k.begin_frame();
            let order = lines(&case, &keys);
            for (i, &l) in order.iter().enumerate() {
                prop_assert!(!k.frame_complete());
                push(&mut k, &case, l).unwrap();
                prop_assert_eq!(k.frame_complete(), i + 1 == order.len());
            }
            let report = k.finish_frame();
            prop_assert!(report.is_complete(), "pass {}", pass);
            prop_assert_eq!(report.rejected, 0);
            prop_assert_eq!(k.map().as_bytes(), &case.frame_map(&lut)[..]);
        }
    }

    #[test]
    fn missing_lines_give_the_map_of_the_delivered_pixels(
        case in case(),
        keys in proptest::collection::vec(any::<u32>(), 64),
        drop in proptest::collection::vec(any::<bool>(), 64),
        missing_camera in 0usize..6,
    ) {
        let bytes = case.lut_bytes();
        let lut = Lut::parse(&bytes).unwrap();
        let mut k = kernel(&lut, &case);
        // A first, complete frame whose free evidence must not survive into the second.
        k.begin_frame();
        for l in lines(&case, &keys) {
            push(&mut k, &case, l).unwrap();
        }
        k.finish_frame();
        let order = lines(&case, &keys);
        let delivered: Vec<(usize, usize)> = order
            .iter()
            .zip(drop.iter().chain(core::iter::repeat(&false)))
            .filter(|&(&(c, _), &d)| !d && c != missing_camera)
            .map(|(&l, _)| l)
            .collect();
        k.begin_frame();
        for &l in &delivered {
            push(&mut k, &case, l).unwrap();
        }
        let report = k.finish_frame();
        let want = case.reference(|c, r| delivered.contains(&(c, r)));
        prop_assert_eq!(k.map().as_bytes(), &want[..]);
        for c in 0..case.tables.len() {
            let got = delivered.iter().filter(|l| l.0 == c).count();
            prop_assert_eq!(report.lines[c] as usize, got);
            prop_assert_eq!(report.missing_lines(c) as usize, case.tables[c].height as usize - got);
            prop_assert_eq!(report.camera_missing(c), got == 0);
        }
        prop_assert_eq!(report.is_complete(), delivered.len() == order.len());
    }
}

#[test]
fn bad_lines_are_rejected_and_change_nothing() {
    let case = Case {
        cols: 2,
        rows: 1,
        tables: vec![crate::luts::CameraTable {
            width: 2,
            height: 2,
            threshold: 10,
            cells: vec![0, 1, 1, crate::luts::NO_CELL],
            extra: vec![],
        }],
        live: vec![vec![0, 0, 0, 0]],
        bg: vec![vec![0, 0, 0, 0]],
        lut_tables: crate::luts::Tables::HOST,
    };
    let bytes = case.lut_bytes();
    let lut = Lut::parse(&bytes).unwrap();
    let mut k = kernel(&lut, &case);
    assert_eq!(k.push_line(0, 0, &[0, 0]), Err(LineError::NoFrame));
    k.begin_frame();
    assert_eq!(k.push_line(1, 0, &[0, 0]), Err(LineError::Camera(1)));
    assert_eq!(
        k.push_line(0, 2, &[0, 0]),
        Err(LineError::Row { camera: 0, row: 2 })
    );
    assert_eq!(
        k.push_line(0, 0, &[0]),
        Err(LineError::Length {
            camera: 0,
            expected: 2,
            got: 1
        })
    );
    k.push_line(0, 1, &[0, 0]).unwrap();
    assert_eq!(
        k.push_line(0, 1, &[0, 0]),
        Err(LineError::Duplicate { camera: 0, row: 1 })
    );
    let report = k.finish_frame();
    assert_eq!(report.rejected, 4);
    assert_eq!(report.missing_lines(0), 1);
    // Row 1 sees cell 1 free; cell 0 only by the missing row 0: unknown, not occupied.
    assert_eq!(k.map().as_bytes(), &[Cell::Unknown as u8, Cell::Free as u8]);
}

#[test]
fn construction_is_checked() {
    let case = Case {
        cols: 1,
        rows: 1,
        tables: vec![crate::luts::CameraTable {
            width: 1,
            height: 1,
            threshold: 10,
            cells: vec![0],
            extra: vec![],
        }],
        live: vec![vec![0]],
        bg: vec![vec![0]],
        lut_tables: crate::luts::Tables::DEVICE,
    };
    let bytes = case.lut_bytes();
    let lut = Lut::parse(&bytes).unwrap();
    let short: &[u8] = &[];
    assert_eq!(
        StreamKernel::<Vec<u8>, 1>::new(&lut, &[short], vec![0; 2], vec![0; 2]).err(),
        Some(StreamError::BackgroundSize {
            camera: 0,
            expected: 1,
            got: 0
        })
    );
    assert_eq!(
        StreamKernel::<Vec<u8>, 0>::new(&lut, &[], vec![0; 2], vec![0; 2]).err(),
        Some(StreamError::TooManyCameras {
            cameras: 1,
            capacity: 0
        })
    );
    let bg: &[u8] = &[0];
    assert!(matches!(
        StreamKernel::<Vec<u8>, 1>::new(&lut, &[bg], vec![0; 1], vec![0; 2]),
        Err(StreamError::Map(_))
    ));
    let mut k = StreamKernel::<Vec<u8>, 1>::new(&lut, &[bg], vec![0; 2], vec![0; 2]).unwrap();
    // Nothing published before the first frame, and finishing without a frame is a no-op.
    assert_eq!(k.map().as_bytes(), &[Cell::Unknown as u8]);
    assert_eq!(k.finish_frame().lines[0], 0);
    assert_eq!(k.map().as_bytes(), &[Cell::Unknown as u8]);
}
