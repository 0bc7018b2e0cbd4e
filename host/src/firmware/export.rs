//! What the firmware embeds and replays, and how its output is checked: the small-node site
//! (4 cameras 320x240 -> 160x120 map, `luts/small/`), the export of its LUT, backgrounds and a
//! replayed capture session with the map frames the host expects, and the byte-for-byte
//! comparison of the device's map frames with those.
//!
//! `freespace export-firmware luts/small/site.toml firmware/data` writes into the folder:
//!
//! - `small.lut`: the site's LUT ([`freespace_luts`] format), embedded by the firmware;
//! - `backgrounds.bin`: the empty-room image of every camera, concatenated in camera order;
//! - `replay.bin`: the rendered demo scene as a capture session in the replay format of
//!   [`freespace_core::capture::replay`], camera lines interleaved, with scripted faults (a
//!   camera missing a band of rows, a camera missing a whole frame, lines out of order);
//! - `expected.bin`: the map frames the device must send for it ([`freespace_core::wire`]),
//!   computed on the host from equation 5 over the delivered pixels (and checked equal to the
//!   frame-based kernel on every complete frame).
//!
//! `freespace check-frames firmware/data/expected.bin firmware/data/device.bin` decodes both
//! streams and fails unless they are identical byte for byte.

use crate::setup::lutgen;
use crate::setup::site::Site;
use crate::sim::scene::{CameraView, Scene, DEMO_CAMERAS, DEMO_WIDTH};
use anyhow::{bail, ensure, Context, Result};
#[cfg(test)]
use freespace_core::camera::CameraParams;
use freespace_core::camera::{Sensor, TsaiParams};
use freespace_core::capture::replay;
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::{Cell, OccupancyMap};
use freespace_core::wire::{self, Deframer, FrameMeta};
use freespace_luts::Lut;
use rayon::prelude::*;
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

/// Options of `freespace export-firmware`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// The site file (TOML) [default: the bundled luts/small/site.toml].
    #[arg(long)]
    pub site: Option<PathBuf>,
    /// Output folder.
    pub dir: PathBuf,
    /// Number of replayed frames.
    #[arg(long, default_value_t = 8)]
    pub frames: u32,
}

/// Which lines of frame `f` camera `c` delivers: frame 2 loses rows 80..160 of camera 1 (a
/// capture overrun), frame 5 all of camera 3 (a camera down), every other line arrives.
pub fn delivered(f: u32, c: usize, row: u32) -> bool {
    !(f == 2 && c == 1 && (80..160).contains(&row) || f == 5 && c == 3)
}

/// Equation 5 over the delivered pixels only: the host's reference for the device.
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
        let table = lut.image_table(c).context("camera table")?;
        let w = cam.width as usize;
        for (p, cell) in table.iter().enumerate() {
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

/// The site id the firmware sends: the LUT's CRC-32 (its last four bytes).
pub fn site_id(lut_bytes: &[u8]) -> u32 {
    match lut_bytes {
        [.., a, b, c, d] => u32::from_le_bytes([*a, *b, *c, *d]),
        _ => 0,
    }
}

/// Writes the firmware's data folder (see the module documentation); returns a summary.
pub fn export(site_path: &Path, dir: &Path, frames: u32) -> Result<String> {
    let site = Site::load(site_path)?;
    let (enc, report) = lutgen::generate(&site, None, <dyn crate::Progress>::none())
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

    let id = site_id(&enc.bytes);
    let mut rec = replay::header().to_vec();
    let mut expected = Vec::new();
    let mut out = vec![0u8; wire::max_frame_len(lut.cell_count())];
    let mut map = OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1])?;
    let mut summary = String::new();
    for f in 0..frames {
        let live: Vec<Vec<u8>> = views
            .par_iter()
            .map(|v| v.render(&scene, f * SCENE_STEP).pixels)
            .collect();
        let ts = f as u64 * FRAME_PERIOD_US;
        rec.extend_from_slice(&replay::frame_start(f, ts));
        // Lines row by row, cameras interleaved; odd frames take the cameras in reverse order
        // and frame 3 sends camera 0 bottom-up.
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
        summary += &format!(
            "frame {f}: {} free, {} occupied, {} unknown{}; {n} bytes on the wire\n",
            want.count(Cell::Free),
            want.count(Cell::Occupied),
            want.count(Cell::Unknown),
            if complete {
                ""
            } else {
                " (camera lines missing)"
            },
        );
    }
    rec.push(replay::END);
    write("replay.bin", &rec)?;
    write("expected.bin", &expected)?;
    summary = format!(
        "site {} ({}): {} cameras, map {}x{}, LUT {} bytes (K = {}), backgrounds {} bytes, \
         replay {} bytes, {frames} frames\n{summary}wrote {}",
        site.name,
        site_path.display(),
        site.cameras.len(),
        lut.cols(),
        lut.rows(),
        enc.bytes.len(),
        report.k,
        bg.iter().map(|b| b.len()).sum::<usize>(),
        rec.len(),
        dir.display()
    );
    Ok(summary)
}

/// Runs `freespace export-firmware`.
pub fn run_export(args: &ExportArgs) -> Result<()> {
    let site = args.site.clone().unwrap_or_else(small_site);
    println!("{}", export(&site, &args.dir, args.frames)?);
    Ok(())
}

/// Options of `freespace check-frames`.
#[derive(Debug, Clone, clap::Args)]
pub struct CheckArgs {
    /// The map frames the host computed (`expected.bin` of `export-firmware`).
    pub expected: PathBuf,
    /// The map frames the device sent.
    pub device: PathBuf,
}

/// One decoded frame of a stream: header and cells, or why it was rejected.
pub type Decoded = std::result::Result<(wire::FrameHeader, Vec<Cell>), wire::WireError>;

/// Decodes every map frame of a byte stream (the host decoder), resynchronising after errors.
pub fn decode_stream(bytes: &[u8], max_cells: usize) -> Vec<Decoded> {
    let mut d = Deframer::new(vec![0u8; wire::max_frame_len(max_cells)]);
    bytes
        .iter()
        .filter_map(|&b| {
            d.push(b)
                .map(|r| r.map(|f| (*f.header(), f.cells().collect())))
        })
        .collect()
}

/// Compares two map-frame streams; returns the report, or an error naming the first
/// difference.
pub fn check(expected: &[u8], device: &[u8]) -> Result<String> {
    let cells = 1 << 22;
    let want = decode_stream(expected, cells);
    let got = decode_stream(device, cells);
    let mut s = String::new();
    for (i, w) in want.iter().enumerate() {
        let w = w
            .as_ref()
            .map_err(|e| anyhow::anyhow!("expected frame {i}: {e}"))?;
        let g = match got.get(i) {
            Some(Ok(g)) => g,
            Some(Err(e)) => bail!("device frame {i}: {e}"),
            None => bail!("device sent {} frames, {} expected", got.len(), want.len()),
        };
        let count = |c: Cell| g.1.iter().filter(|&&x| x == c).count();
        s += &format!(
            "frame {:2}: seq {} t {} us site {:#010x} {}x{} {:?}: {} free {} occupied {} unknown: {}\n",
            i,
            g.0.meta.seq,
            g.0.meta.timestamp_us,
            g.0.meta.site_id,
            g.0.cols,
            g.0.rows,
            g.0.encoding,
            count(Cell::Free),
            count(Cell::Occupied),
            count(Cell::Unknown),
            if g == w { "equal" } else { "DIFFERENT" }
        );
        if g != w {
            let diff = g.1.iter().zip(&w.1).filter(|(a, b)| a != b).count();
            bail!(
                "{s}frame {i}: device and host differ ({diff} cells, headers {:?} / {:?})",
                g.0,
                w.0
            );
        }
    }
    ensure!(
        got.len() == want.len(),
        "{s}device sent {} frames, {} expected",
        got.len(),
        want.len()
    );
    ensure!(
        expected == device,
        "{s}the frames decode equal but the bytes differ"
    );
    s += &format!(
        "{} map frames, {} bytes: device and host identical byte for byte",
        want.len(),
        device.len()
    );
    Ok(s)
}

/// Runs `freespace check-frames`.
pub fn run_check(args: &CheckArgs) -> Result<()> {
    let read = |p: &Path| std::fs::read(p).with_context(|| format!("{}: cannot read", p.display()));
    println!("{}", check(&read(&args.expected)?, &read(&args.device)?)?);
    Ok(())
}

#[cfg(test)]
mod tests {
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
    }

    #[test]
    fn export_and_check_agree_and_catch_a_difference() {
        let dir = tempfile::tempdir().unwrap();
        let text = export(&small_site(), dir.path(), 6).unwrap();
        assert!(
            text.contains("frame 5:") && text.contains("camera lines missing"),
            "{text}"
        );
        let expected = std::fs::read(dir.path().join("expected.bin")).unwrap();
        let report = check(&expected, &expected).unwrap();
        assert!(report.contains("identical byte for byte"), "{report}");
        // A device that streamed the replay through the core kernel gives the same bytes.
        let lut_bytes = std::fs::read(dir.path().join("small.lut")).unwrap();
        let device = stream_replay(&lut_bytes, dir.path());
        check(&expected, &device).unwrap();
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
        let err = check(&expected, &bad).unwrap_err().to_string();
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
                site_id: site_id(lut_bytes),
                seq,
                timestamp_us: ts,
            };
            let n = wire::encode_frame(&meta, k.map(), &mut buf).unwrap();
            out.extend_from_slice(&buf[..n]);
        }
        out
    }
}
