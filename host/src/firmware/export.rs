//! What the firmware embeds and replays: the small-node site (4 cameras 320x240 -> 160x120
//! map, `luts/small/`), and the export of its LUT, backgrounds and a replayed capture session
//! with the map frames the host expects (compared with the device's by
//! [`super::check_frames`]).
//!
//! `freespace export-firmware luts/small/site.toml firmware/data` writes into the folder:
//!
//! - `small.lut`: the site's device LUT ([`freespace_luts`] format with the compact `L_I`
//!   only: the streaming kernel reads nothing else), embedded by the firmware;
//! - `backgrounds.bin`: the empty-room image of every camera, concatenated in camera order;
//! - `replay.bin`: the rendered demo scene as a capture session in the replay format of
//!   [`freespace_core::capture::replay`], camera lines interleaved, with scripted faults (a
//!   camera missing a band of rows, a camera missing a whole frame, lines out of order);
//! - `expected.bin`: the map frames the device must send for it ([`freespace_core::wire`]),
//!   computed on the host from equation 5 over the delivered pixels (and checked equal to the
//!   frame-based kernel on every complete frame).
//!
//! May use [`crate::sim`], [`crate::setup`] and the core crate.

use crate::setup::lutgen;
use crate::setup::site::Site;
use crate::sim::scene::{CameraView, Scene, DEMO_CAMERAS, DEMO_WIDTH};
use anyhow::{ensure, Context, Result};
#[cfg(test)]
use freespace_core::camera::CameraParams;
use freespace_core::camera::{Sensor, TsaiParams};
use freespace_core::capture::replay;
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::{Cell, OccupancyMap};
use freespace_core::wire::{self, FrameMeta};
use freespace_luts::Lut;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// Image width of the small-node cameras.
pub const SMALL_WIDTH: u32 = 320;
/// Image height of the small-node cameras.
pub const SMALL_HEIGHT: u32 = 240;
/// Frame period of the replayed session, microseconds (25 frames per second).
pub const FRAME_PERIOD_US: u64 = 40_000;
/// Scene frames between two replayed frames (the obstacles move visibly between them).
pub const SCENE_STEP: u32 = 9;

/// The small-node cameras: the demo cameras' poses and lenses on a 320x240 sensor of the same
/// size (pixel pitch doubled, principal point scaled with the pixel grid).
pub fn small_cameras() -> Vec<(&'static str, TsaiParams)> {
    let s = DEMO_WIDTH as f64 / SMALL_WIDTH as f64;
    DEMO_CAMERAS
        .iter()
        .map(|c| {
            let mut p = c.params();
            p.sensor = Sensor::square(SMALL_WIDTH as f64, 0.0075 * s);
            p.cx = (p.cx + 0.5) / s - 0.5;
            p.cy = (p.cy + 0.5) / s - 0.5;
            (c.name, p)
        })
        .collect()
}

/// The bundled small-node site file, as a path inside the source tree.
pub fn small_site() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../luts/small/site.toml")
}

/// Which lines of frame `f` camera `c` delivers: frame 2 loses rows 80..160 of camera 1 (a
/// capture overrun), frame 5 all of camera 3 (a camera down), every other line arrives.
pub fn delivered(f: u32, c: usize, row: u32) -> bool {
    !(f == 2 && c == 1 && (80..160).contains(&row) || f == 5 && c == 3)
}

/// Equation 5 over the delivered pixels only (each pixel's `L_I` cell and the cells of its
/// extra mappings): the host's reference for the device.
fn reference_map(
    lut: &Lut<'_>,
    live: &[Vec<u8>],
    bg: &[Vec<u8>],
    delivered: impl Fn(usize, u32) -> bool,
) -> Result<OccupancyMap<Vec<u8>>> {
    let cells = lut.cell_count();
    let mut seen = vec![false; cells];
    let mut free = vec![false; cells];
    for (c, cam) in lut.cameras().enumerate() {
        let table = lut.image_cells(c).context("camera table")?;
        let extras = lut.extras(c).context("camera extras")?;
        let extras = extras.iter().map(|(p, cell)| (p as usize, cell));
        let w = cam.width as usize;
        for (p, cell) in table.enumerate().chain(extras) {
            if cell as usize >= cells || !delivered(c, (p / w) as u32) {
                continue;
            }
            seen[cell as usize] = true;
            if live[c][p].abs_diff(bg[c][p]) <= cam.threshold {
                free[cell as usize] = true;
            }
        }
    }
    let mut store: Vec<u8> = (0..cells)
        .map(|i| match (seen[i], free[i]) {
            (_, true) => Cell::Free as u8,
            (true, false) => Cell::Occupied as u8,
            (false, false) => Cell::Unknown as u8,
        })
        .collect();
    store.push(Cell::Unknown as u8);
    Ok(OccupancyMap::from_storage(lut.cols(), lut.rows(), store)?)
}

/// What [`export`] wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportReport {
    /// The site's name.
    pub site: String,
    /// The site file.
    pub site_path: PathBuf,
    /// Cameras of the site.
    pub cameras: usize,
    /// Map columns.
    pub cols: u32,
    /// Map rows.
    pub rows: u32,
    /// Bytes of `small.lut`.
    pub lut_bytes: usize,
    /// `K` of the LUT, pixel slots per cell of `L_M`.
    pub k: u16,
    /// Bytes of `backgrounds.bin`.
    pub background_bytes: usize,
    /// Bytes of `replay.bin`.
    pub replay_bytes: usize,
    /// Every replayed frame's expected map.
    pub frames: Vec<ExportedFrame>,
    /// The data folder.
    pub dir: PathBuf,
}

/// One replayed frame's expected map.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ExportedFrame {
    /// Free cells.
    pub free: usize,
    /// Occupied cells.
    pub occupied: usize,
    /// Unknown cells.
    pub unknown: usize,
    /// Whether every camera line was delivered.
    pub complete: bool,
    /// Bytes of its map frame on the wire.
    pub wire_bytes: usize,
}

impl fmt::Display for ExportReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "site {} ({}): {} cameras, map {}x{}, LUT {} bytes (K = {}), backgrounds {} bytes, \
             replay {} bytes, {} frames",
            self.site,
            self.site_path.display(),
            self.cameras,
            self.cols,
            self.rows,
            self.lut_bytes,
            self.k,
            self.background_bytes,
            self.replay_bytes,
            self.frames.len()
        )?;
        for (i, x) in self.frames.iter().enumerate() {
            writeln!(
                f,
                "frame {i}: {} free, {} occupied, {} unknown{}; {} bytes on the wire",
                x.free,
                x.occupied,
                x.unknown,
                if x.complete {
                    ""
                } else {
                    " (camera lines missing)"
                },
                x.wire_bytes
            )?;
        }
        write!(f, "wrote {}", self.dir.display())
    }
}

/// Writes the firmware's data folder (see the module documentation).
pub fn export(site_path: &Path, dir: &Path, frames: u32) -> Result<ExportReport> {
    let site = Site::load(site_path)?;
    let (enc, lut_report) = lutgen::generate_tables(
        &site,
        None,
        freespace_luts::Tables::DEVICE,
        <dyn crate::Progress>::none(),
    )
    .with_context(|| format!("{}: cannot encode LUT", site_path.display()))?;
    let lut = Lut::parse(&enc.bytes).context("generated LUT does not parse")?;
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let write = |name: &str, bytes: &[u8]| -> Result<()> {
        let p = dir.join(name);
        std::fs::write(&p, bytes).with_context(|| format!("{}: cannot write", p.display()))
    };
    write("small.lut", &enc.bytes)?;

    let scene = Scene::demo();
    let views = CameraView::for_site(&site, &scene);
    let bg: Vec<Vec<u8>> = views.iter().map(|v| v.background()).collect();
    write("backgrounds.bin", &bg.concat())?;

    let id = lut.site_id();
    let mut rec = replay::header().to_vec();
    let mut expected = Vec::new();
    let mut out = vec![0u8; wire::max_frame_len(lut.cell_count())];
    let mut map = OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1])?;
    let mut exported = Vec::new();
    for f in 0..frames {
        let live: Vec<Vec<u8>> = views
            .par_iter()
            .map(|v| v.render(&scene, f * SCENE_STEP).pixels)
            .collect();
        let ts = f as u64 * FRAME_PERIOD_US;
        replay_frame(&mut rec, &site, f, ts, &live);

        let want = reference_map(&lut, &live, &bg, |c, r| delivered(f, c, r))?;
        let complete = (0..site.cameras.len())
            .all(|c| (0..site.cameras[c].height).all(|r| delivered(f, c, r)));
        if complete {
            let l: Vec<&[u8]> = live.iter().map(|x| x.as_slice()).collect();
            let b: Vec<&[u8]> = bg.iter().map(|x| x.as_slice()).collect();
            compute(
                &FrameSet::new(&lut, &l, &b)?,
                Variant::ImageSentinel,
                &mut map,
            )?;
            ensure!(
                map == want,
                "frame {f}: the kernel and the reference disagree"
            );
        }
        let meta = FrameMeta {
            site_id: id,
            seq: f,
            timestamp_us: ts,
        };
        let n = wire::encode_frame(&meta, &want, &mut out)?;
        expected.extend_from_slice(&out[..n]);
        exported.push(ExportedFrame {
            free: want.count(Cell::Free),
            occupied: want.count(Cell::Occupied),
            unknown: want.count(Cell::Unknown),
            complete,
            wire_bytes: n,
        });
    }
    rec.push(replay::END);
    write("replay.bin", &rec)?;
    write("expected.bin", &expected)?;
    Ok(ExportReport {
        site: site.name.clone(),
        site_path: site_path.to_path_buf(),
        cameras: site.cameras.len(),
        cols: lut.cols(),
        rows: lut.rows(),
        lut_bytes: enc.bytes.len(),
        k: lut_report.k,
        background_bytes: bg.iter().map(|b| b.len()).sum(),
        replay_bytes: rec.len(),
        frames: exported,
        dir: dir.to_path_buf(),
    })
}

/// Appends frame `f` (captured at `ts` µs) to the replay `rec`: the delivered lines row by row,
/// cameras interleaved; odd frames take the cameras in reverse order and frame 3 sends camera
/// 0 bottom-up.
fn replay_frame(rec: &mut Vec<u8>, site: &Site, f: u32, ts: u64, live: &[Vec<u8>]) {
    rec.extend_from_slice(&replay::frame_start(f, ts));
    let h = site.cameras.iter().map(|c| c.height).max().unwrap_or(0);
    let mut order: Vec<usize> = (0..site.cameras.len()).collect();
    if f % 2 == 1 {
        order.reverse();
    }
    for r in 0..h {
        for &c in &order {
            let cam = &site.cameras[c];
            let row = if f == 3 && c == 0 { h - 1 - r } else { r };
            if row >= cam.height || !delivered(f, c, row) {
                continue;
            }
            let w = cam.width as usize;
            rec.extend_from_slice(&replay::line_head(c as u8, row as u16, w as u16));
            rec.extend_from_slice(&live[c][row as usize * w..(row as usize + 1) * w]);
        }
    }
    rec.push(replay::FRAME_END);
}

#[cfg(test)]
mod tests {
    use super::super::check_frames::{check, decode_stream};
    use super::*;

    fn small_dir() -> PathBuf {
        small_site().parent().unwrap().to_path_buf()
    }

    /// Writes the small-node site's camera files from [`small_cameras`]. Run:
    /// `FREESPACE_WRITE_SMALL=1 cargo test -p freespace-host --lib firmware::export -- --ignored`.
    #[test]
    #[ignore]
    fn generate_small_site_files() {
        if std::env::var_os("FREESPACE_WRITE_SMALL").is_none() {
            return;
        }
        for (name, p) in small_cameras() {
            let p = CameraParams::from(p);
            crate::setup::camera_file::write_toml(
                &small_dir().join(format!("{name}.toml")),
                &p,
                Some(name),
            )
            .unwrap();
        }
    }

    #[test]
    fn small_site_files_match_the_scaled_demo_cameras() {
        let site = Site::load(&small_site()).unwrap();
        assert_eq!(site.cameras.len(), 4);
        for ((name, want), cam) in small_cameras().iter().zip(&site.cameras) {
            assert_eq!(&cam.name, name);
            assert_eq!((cam.width, cam.height), (SMALL_WIDTH, SMALL_HEIGHT));
            let got =
                crate::setup::camera_file::read_toml(&small_dir().join(format!("{name}.toml")))
                    .unwrap();
            assert_eq!(
                got,
                CameraParams::from(*want),
                "{name}.toml is stale: regenerate it"
            );
        }
        assert_eq!((site.grid.cols, site.grid.rows), (160, 120));
        // The same room as the demo site: its zones too.
        let demo = Site::load(&crate::sim::demo::default_site()).unwrap();
        assert_eq!(site.zones, demo.zones);
        assert!(!site.zones.is_empty());
    }

    #[test]
    fn export_and_check_agree_and_catch_a_difference() {
        let dir = tempfile::tempdir().unwrap();
        let text = export(&small_site(), dir.path(), 6).unwrap().to_string();
        assert!(
            text.contains("frame 5:") && text.contains("camera lines missing"),
            "{text}"
        );
        let expected = std::fs::read(dir.path().join("expected.bin")).unwrap();
        let same = check(&expected, &expected).unwrap();
        same.verdict().unwrap();
        let report = same.to_string();
        assert!(report.contains("identical byte for byte"), "{report}");
        // A device that streamed the replay through the core kernel gives the same bytes.
        let lut_bytes = std::fs::read(dir.path().join("small.lut")).unwrap();
        let device = stream_replay(&lut_bytes, dir.path());
        check(&expected, &device).unwrap().verdict().unwrap();
        // One flipped cell is found.
        let frames = decode_stream(&expected, 19_200);
        let (h, mut cells) = frames[1].clone().unwrap();
        cells[77] = if cells[77] == Cell::Free {
            Cell::Occupied
        } else {
            Cell::Free
        };
        let mut bad = expected.clone();
        let mut store: Vec<u8> = cells.iter().map(|&c| c as u8).collect();
        store.push(2);
        let m = OccupancyMap::from_storage(h.cols, h.rows, store).unwrap();
        let mut out = vec![0u8; wire::max_frame_len(19_200)];
        let n = wire::encode_frame(&h.meta, &m, &mut out).unwrap();
        let first_len = expected.iter().position(|&b| b == 0).unwrap() + 1;
        let second_len = expected[first_len..].iter().position(|&b| b == 0).unwrap() + 1;
        bad.splice(first_len..first_len + second_len, out[..n].iter().copied());
        let err = check(&expected, &bad)
            .unwrap()
            .verdict()
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("frame 1: device and host differ (1 cells"),
            "{err}"
        );
    }

    /// What the firmware does, on the host: the replay through the streaming kernel.
    fn stream_replay(lut_bytes: &[u8], dir: &Path) -> Vec<u8> {
        use freespace_core::capture::{next_map, ReplayCapture};
        use freespace_core::stream::StreamKernel;
        let lut = Lut::parse(lut_bytes).unwrap();
        let bg = std::fs::read(dir.join("backgrounds.bin")).unwrap();
        let n = (SMALL_WIDTH * SMALL_HEIGHT) as usize;
        let bgs: Vec<&[u8]> = bg.chunks(n).collect();
        let cells = lut.cell_count() + 1;
        let mut k: StreamKernel<'_, Vec<u8>, 4> =
            StreamKernel::new(&lut, &bgs, vec![0; cells], vec![0; cells]).unwrap();
        let rec = std::fs::read(dir.join("replay.bin")).unwrap();
        let mut cap: ReplayCapture<&[u8], 320> = ReplayCapture::new(&rec[..]);
        let mut start = None;
        let mut out = Vec::new();
        let mut buf = vec![0u8; wire::max_frame_len(lut.cell_count())];
        while let Some(f) = next_map(&mut cap, &mut k, &mut start).unwrap() {
            let (seq, ts) = (f.seq, f.timestamp_us);
            let meta = FrameMeta {
                site_id: Lut::parse(lut_bytes).map_or(0, |l| l.site_id()),
                seq,
                timestamp_us: ts,
            };
            let n = wire::encode_frame(&meta, k.map(), &mut buf).unwrap();
            out.extend_from_slice(&buf[..n]);
        }
        out
    }
}
