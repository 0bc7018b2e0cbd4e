//! Fusing evidence: per camera and per node, in any order, equals the map of all cameras.

use super::*;
use crate::stream::StreamKernel;
use crate::testcase::case;
use proptest::prelude::*;
use std::vec::Vec;

fn evidence(cells: usize) -> Evidence<Vec<u8>> {
    Evidence::new(cells, vec![0u8; Evidence::<Vec<u8>>::storage_len(cells)]).unwrap()
}

proptest! {
    #[test]
    fn per_camera_evidence_fuses_to_the_full_map(
        case in case(),
        order in proptest::collection::vec(any::<u32>(), 4),
    ) {
        let bytes = case.lut_bytes();
        let lut = Lut::parse(&bytes).unwrap();
        let cells = case.cells();
        let per_camera: Vec<Evidence<Vec<u8>>> = (0..case.tables.len())
            .map(|c| {
                let mut e = evidence(cells);
                e.add_camera(&lut, c, &case.live[c], &case.bg[c]).unwrap();
                e
            })
            .collect();
        let mut idx: Vec<usize> = (0..per_camera.len()).collect();
        idx.sort_by_key(|&i| (order[i], i));
        let mut fused = evidence(cells);
        for i in idx {
            fused.merge(&per_camera[i]).unwrap();
        }
        let mut map = OccupancyMap::new(case.cols, case.rows, vec![0u8; cells + 1]).unwrap();
        fused.write_map(&mut map).unwrap();
        prop_assert_eq!(map.as_bytes(), &case.frame_map(&lut)[..]);
    }

    #[test]
    fn node_evidence_from_streaming_kernels_fuses_to_the_full_map(
        case in case(),
        node_of in proptest::collection::vec(0usize..3, 4),
    ) {
        let bytes = case.lut_bytes();
        let lut = Lut::parse(&bytes).unwrap();
        let cells = case.cells();
        let bg: Vec<&[u8]> = case.bg.iter().map(|b| b.as_slice()).collect();
        let mut fused = evidence(cells);
        // Three capture nodes, each streaming only its own cameras' lines.
        for node in 0..3 {
            let mut k: StreamKernel<'_, Vec<u8>, 4> =
                StreamKernel::new(&lut, &bg, vec![0; cells + 1], vec![0; cells + 1]).unwrap();
            k.begin_frame();
            for (c, t) in case.tables.iter().enumerate() {
                if node_of[c] != node {
                    continue;
                }
                let w = t.width as usize;
                for r in 0..t.height as usize {
                    k.push_line(c, r, &case.live[c][r * w..(r + 1) * w]).unwrap();
                }
            }
            k.finish_frame();
            let mut e = evidence(cells);
            e.add_map(k.map()).unwrap();
            fused.merge(&e).unwrap();
        }
        let mut map = OccupancyMap::new(case.cols, case.rows, vec![0u8; cells + 1]).unwrap();
        fused.write_map(&mut map).unwrap();
        prop_assert_eq!(map.as_bytes(), &case.frame_map(&lut)[..]);
    }
}

#[test]
fn sizes_are_checked() {
    assert_eq!(
        Evidence::new(9, vec![0u8; 3]).unwrap_err(),
        EvidenceError::StorageSize {
            expected: 4,
            got: 3
        }
    );
    let mut a = evidence(9);
    let b = evidence(8);
    assert_eq!(
        a.merge(&b).unwrap_err(),
        EvidenceError::CellCount {
            expected: 9,
            got: 8
        }
    );
    a.mark(8, true);
    a.mark(9, true); // past the end: ignored
    assert!(a.seen(8) && a.free(8) && !a.seen(9));
    assert_eq!(a.as_bytes(), &[0, 1, 0, 1]);
}
