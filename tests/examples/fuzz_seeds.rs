//! Writes the seed corpora of the fuzz targets (`luts/fuzz`, `core/fuzz`, `host/fuzz`), so that
//! no binary seed is committed: small LUTs and LUT stacks from the encoder, map frames of both
//! encodings, saved static layers, and the texts of the parsers (the demo site and camera
//! file, OpenCV FileStorage, Tsai XML, a recording index).
//!
//! `cargo run -p freespace-tests --example fuzz_seeds -- <repository root>`; `tests/fuzz.sh`
//! runs it before fuzzing.

use freespace_core::layers::statics::StaticLayer;
use freespace_core::map::OccupancyMap;
use freespace_core::wire::{self, FrameMeta};
use freespace_luts::{encode, CameraTable, NO_CELL};
use std::path::{Path, PathBuf};

fn write(root: &Path, krate: &str, target: &str, name: &str, bytes: &[u8]) {
    let dir = root.join(krate).join("fuzz/corpus").join(target);
    std::fs::create_dir_all(&dir).expect("create the corpus folder");
    std::fs::write(dir.join(name), bytes).expect("write a seed");
}

fn table(w: u32, h: u32, cells: u32, shift: u32) -> CameraTable {
    CameraTable {
        width: w,
        height: h,
        threshold: 25,
        cells: (0..w * h)
            .map(|p| {
                if (p + shift).is_multiple_of(5) {
                    NO_CELL
                } else {
                    (p * 7 + shift) % cells
                }
            })
            .collect(),
        // Every ninth pixel also views the next cell, so seeds reach the extra mappings.
        extra: (0..w * h)
            .step_by(9)
            .map(|p| (p, (p * 7 + shift + 1) % cells))
            .collect(),
    }
}

fn luts(root: &Path) {
    let cases = [
        (2, 1, 2, 1, 1),
        (6, 4, 8, 5, 2),
        (30, 20, 16, 10, 3),
        (300, 220, 8, 4, 1),
    ];
    for (i, &(cols, rows, w, h, cams)) in cases.iter().enumerate() {
        let tables: Vec<CameraTable> = (0..cams).map(|c| table(w, h, cols * rows, c)).collect();
        let floor = encode(cols, rows, &tables, Some(1)).expect("encode a seed LUT");
        write(root, "luts", "lut", &format!("lut{i}"), &floor.bytes);
        let mut plane = encode(cols, rows, &tables, Some(2)).expect("encode a seed plane");
        plane.set_plane_z(500);
        let stack = [floor.bytes.clone(), plane.bytes].concat();
        write(root, "luts", "lut_stack", &format!("stack{i}"), &stack);
        write(
            root,
            "luts",
            "lut_stack",
            &format!("floor{i}"),
            &floor.bytes,
        );
    }
}

fn core(root: &Path) {
    for (i, (cols, rows)) in [(16u32, 8u32), (12, 7), (40, 30)].into_iter().enumerate() {
        let n = (cols * rows) as usize;
        let mut cells = vec![0u8; n + 1];
        for (j, c) in cells[..n].iter_mut().enumerate() {
            *c = if i == 1 {
                (j % 3) as u8
            } else {
                (j * 3 / n) as u8
            };
        }
        let map = OccupancyMap::from_storage(cols, rows, cells.clone()).expect("a seed map");
        let meta = FrameMeta {
            site_id: 1,
            seq: i as u32,
            timestamp_us: 1000,
        };
        let mut out = vec![0u8; wire::max_frame_len(n)];
        let len = wire::encode_frame(&meta, &map, &mut out).expect("encode a seed frame");
        write(
            root,
            "core",
            "wire_decode",
            &format!("frame{i}"),
            &[&[i as u8], &out[..len - 1]].concat(),
        );
        write(root, "core", "deframer", &format!("stream{i}"), &out[..len]);
        write(
            root,
            "core",
            "wire_round_trip",
            &format!("map{i}"),
            &[&[cols as u8, rows as u8], &cells[..n]].concat(),
        );
        let mut layer = StaticLayer::new(cols, rows, 1, 1, vec![0u16; n]).expect("a seed layer");
        let occupied: Vec<u8> = cells.iter().map(|&c| if c == 1 { 1 } else { 0 }).collect();
        let occ = OccupancyMap::from_storage(cols, rows, occupied).expect("a seed map");
        layer.update(&occ).expect("a seed update");
        let mut saved = vec![0u8; layer.saved_len()];
        layer.save(&mut saved).expect("save a seed layer");
        write(root, "core", "static_record", &format!("layer{i}"), &saved);
    }
}

fn host(root: &Path) {
    let demo = root.join("luts/demo");
    let read = |p: PathBuf| std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    write(
        root,
        "host",
        "site_toml",
        "demo",
        &read(demo.join("site.toml")),
    );
    write(
        root,
        "host",
        "calibration_toml",
        "cam0",
        &read(demo.join("cam0.toml")),
    );
    let yaml = "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.1, 0.01, 0., 0., 0. ]\nrvec: [0.1, 0.2, 0.3]\ntvec: [1., 2., 3.]\nimage_width: 640\n";
    write(root, "host", "opencv_storage", "yaml", yaml.as_bytes());
    let xml = "<?xml version=\"1.0\"?>\n<opencv_storage>\n<camera_matrix type_id=\"opencv-matrix\"><rows>3</rows><cols>3</cols><dt>d</dt><data>500. 0. 320. 0. 500. 240. 0. 0. 1.</data></camera_matrix>\n<rvec>1.7 0.4 -0.3</rvec>\n</opencv_storage>\n";
    write(root, "host", "opencv_storage", "xml", xml.as_bytes());
    let tsai = r#"<?xml version="1.0" encoding="UTF-8"?>
<Camera name="View_001">
	<Geometry width="768" height="576" ncx="7.95e+02" nfx="7.52e+02" dx="4.85e-03" dy="4.65e-03" dpx="5.12e-03" dpy="4.65e-03"/>
	<Intrinsic focal="5.55" kappa1="5.11e-03" cx="324.2" cy="282.5" sx="1.09"/>
	<Extrinsic tx="828.7" ty="-3175.4" tz="35469.2" rx="2.04" ry="-0.89" rz="-0.43"/>
 </Camera>
"#;
    write(root, "host", "tsai_xml", "view", tsai.as_bytes());
    let index = "group,camera,timestamp_us,file\n0,0,0,frames/g000000_cam0.pgm\n0,1,5,frames/g000000_cam1.pgm\n1,0,100000,frames/g000001_cam0.pgm\n";
    write(root, "host", "recording_index", "index", index.as_bytes());
}

fn main() {
    let root = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| ".".into()));
    luts(&root);
    core(&root);
    host(&root);
    println!(
        "seed corpora written under {}/{{luts,core,host}}/fuzz/corpus",
        root.display()
    );
}
