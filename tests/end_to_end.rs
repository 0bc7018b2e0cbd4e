//! End to end: the bundled site file -> LUTs -> kernel -> map, compared with the ground truth
//! of rendered scenes.

use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::OccupancyMap;
use freespace_host::setup::lutgen;
use freespace_host::setup::site::Site;
use freespace_host::sim::demo::{self, truth_of};
use freespace_host::sim::scene::{self, CameraView, Scene};
use freespace_host::sim::score;
use freespace_luts::Lut;
use indicatif::ProgressBar;

/// Every camera of `site` set up to render `scene`, and its background.
fn render_setup(site: &Site, scene: &Scene) -> (Vec<CameraView>, Vec<Vec<u8>>) {
    let views: Vec<CameraView> = site
        .cameras
        .iter()
        .map(|c| CameraView::new(&c.camera, c.width, c.height, scene))
        .collect();
    let bgs = views.iter().map(|v| v.background()).collect();
    (views, bgs)
}

#[test]
fn demo_site_maps_match_ground_truth() {
    let site = Site::load(&demo::default_site()).expect("bundled site loads");
    let (enc, report) = lutgen::generate(&site, None, &ProgressBar::hidden()).unwrap();
    assert!(
        report.slot_coverage >= 0.95,
        "K coverage {}",
        report.slot_coverage
    );
    assert_eq!(
        report.unseen_cells(),
        0,
        "every demo cell is seen by a camera"
    );
    let lut = Lut::parse(&enc.bytes).unwrap();
    let scene = Scene::demo();
    let (views, bgs) = render_setup(&site, &scene);
    let bg: Vec<&[u8]> = bgs.iter().map(|b| b.as_slice()).collect();
    let mut map =
        OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1]).unwrap();
    let mut other = map.clone();
    for frame in [0, 30, 60, 90] {
        let rendered: Vec<scene::Rendered> =
            views.iter().map(|v| v.render(&scene, frame)).collect();
        let live: Vec<&[u8]> = rendered.iter().map(|r| r.pixels.as_slice()).collect();
        let frames = FrameSet::new(&lut, &live, &bg).unwrap();
        compute(&frames, Variant::ImageSentinel, &mut map).unwrap();
        for v in Variant::ALL.into_iter().skip(1) {
            compute(&frames, v, &mut other).unwrap();
            assert!(
                other == map,
                "frame {frame}: {} differs from image-sentinel",
                v.name()
            );
        }
        let truth = truth_of(&scene::ground_truth(&site.grid, &scene, frame).coverage);
        let floor: Vec<&[bool]> = rendered.iter().map(|r| r.sees_floor.as_slice()).collect();
        let s = score::score(&map, &truth, &score::floor_seen(&lut, &floor));
        eprintln!(
            "frame {frame}: recall {:.4} precision {:.4} plain {:.4} ({} obstacle cells)",
            s.recall(),
            s.precision(),
            s.precision_plain(),
            s.obstacle_cells
        );
        assert!(
            s.obstacle_cells > 0,
            "frame {frame}: the scene has obstacles on the map"
        );
        assert!(s.recall() >= 0.99, "frame {frame}: recall {}", s.recall());
        // Occupied cells are obstacles, touched or occluded: differencing adds no false
        // occupancy beyond a few noisy cells.
        assert!(
            s.precision() >= 0.98,
            "frame {frame}: precision {}",
            s.precision()
        );
    }
}

#[test]
fn empty_scene_is_all_free() {
    let site = Site::load(&demo::default_site()).unwrap();
    let (enc, _) = lutgen::generate(&site, None, &ProgressBar::hidden()).unwrap();
    let lut = Lut::parse(&enc.bytes).unwrap();
    let mut scene = Scene::demo();
    scene.obstacles.clear();
    let (views, bgs) = render_setup(&site, &scene);
    let bg: Vec<&[u8]> = bgs.iter().map(|b| b.as_slice()).collect();
    let rendered: Vec<scene::Rendered> = views.iter().map(|v| v.render(&scene, 5)).collect();
    let live: Vec<&[u8]> = rendered.iter().map(|r| r.pixels.as_slice()).collect();
    let frames = FrameSet::new(&lut, &live, &bg).unwrap();
    let mut map =
        OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1]).unwrap();
    compute(&frames, Variant::ImageSentinel, &mut map).unwrap();
    let occupied = map.count(freespace_core::map::Cell::Occupied);
    assert_eq!(
        occupied, 0,
        "an empty room with image noise only leaves no cell occupied"
    );
}
