//! LUT generation: every pixel of every camera traced to the floor cell it views (paper,
//! equations 2-3 and section 4), encoded in the format of [`freespace_luts`].
//!
//! A pixel maps to a cell when its centre back-projects through the camera model to a floor
//! point (`z = 0`) inside the grid and lies inside the camera's floor mask; otherwise it gets
//! the sentinel. The map-based table `L_M` keeps `K` pixel slots per cell with `K` chosen so
//! that at least 95% of all mappings fit (section 4.2); the rest are spilled.
//!
//! May use [`crate::setup::site`] and [`crate::progress`]; long steps report to a
//! [`Progress`] and nothing here writes to the terminal.

use crate::progress::Progress;
use crate::setup::site::{Site, SiteCamera};
use freespace_core::camera::CameraModel;
use freespace_core::map::Grid;
use freespace_luts::{encode, CameraTable, EncodeError, Encoded, NO_CELL};
use nalgebra::Point2;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// What became of one camera's pixels.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct CameraReport {
    /// Camera name from the site file.
    pub name: String,
    /// Pixels that view a map cell.
    pub mapped: u64,
    /// Pixels outside the floor mask.
    pub masked: u64,
    /// Pixels whose ray never reaches the floor (above the horizon, or outside the lens
    /// model's valid domain).
    pub no_floor: u64,
    /// Pixels that see the floor outside the map grid.
    pub off_grid: u64,
    /// Distinct cells this camera views.
    pub cells_viewed: u64,
}

/// Figures of a generated LUT: table sizes, `K` and its coverage, per-cell coverage.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LutReport {
    /// Map columns and rows.
    pub cols: u32,
    /// Map rows.
    pub rows: u32,
    /// `K`, pixel slots per cell of `L_M`.
    pub k: u16,
    /// All pixel-to-cell mappings.
    pub mappings: u64,
    /// Share of mappings held in the `K` slots (the paper asks at least 95%).
    pub slot_coverage: f64,
    /// Size of the LUT file in bytes.
    pub bytes: usize,
    /// `cells_by_cameras[n]`: number of cells seen by exactly `n` cameras (index 0: unseen).
    pub cells_by_cameras: Vec<u64>,
    /// Largest number of pixels on one cell.
    pub max_pixels_per_cell: u32,
    /// Mean number of pixels per seen cell.
    pub mean_pixels_per_seen_cell: f64,
    /// Per camera.
    pub cameras: Vec<CameraReport>,
}

impl LutReport {
    /// Cells no camera sees (they are `Unknown` in every map).
    pub fn unseen_cells(&self) -> u64 {
        self.cells_by_cameras.first().copied().unwrap_or(0)
    }

    /// A human-readable multi-line summary.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let cells = self.cols as u64 * self.rows as u64;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "map {}x{} = {} cells; {} mappings; LUT {:.2} MB",
            self.cols,
            self.rows,
            cells,
            self.mappings,
            self.bytes as f64 / 1e6
        );
        let _ = writeln!(
            s,
            "L_M: K = {} slots per cell hold {:.2}% of the mappings (target >= 95%), the rest spilled",
            self.k,
            100.0 * self.slot_coverage
        );
        let _ = writeln!(
            s,
            "pixels per seen cell: mean {:.1}, max {}",
            self.mean_pixels_per_seen_cell, self.max_pixels_per_cell
        );
        let by: Vec<String> = self
            .cells_by_cameras
            .iter()
            .enumerate()
            .map(|(n, &c)| format!("{n}: {c} ({:.1}%)", 100.0 * c as f64 / cells as f64))
            .collect();
        let _ = writeln!(s, "cells by cameras that see them: {}", by.join(", "));
        let _ = writeln!(s, "cells seen by no camera: {}", self.unseen_cells());
        for c in &self.cameras {
            let _ = writeln!(
                s,
                "  {}: {} pixels mapped, {} masked, {} see no floor, {} off the grid; {} cells",
                c.name, c.mapped, c.masked, c.no_floor, c.off_grid, c.cells_viewed
            );
        }
        s
    }
}

/// Traces every pixel of `cam` to its cell in `grid` on the horizontal plane `z` mm above the
/// floor (equations 2-3; `z = 0` is the floor); rows run in parallel. For a plane, the cell is
/// where the pixel's ray crosses it: the camera and the grid are inside the room, so whatever
/// the ray meets beyond lies past the plane, and a pixel that shows no difference frees the
/// plane cell it crosses.
pub fn camera_table(
    cam: &SiteCamera,
    grid: &Grid,
    z: f64,
    progress: &dyn Progress,
) -> (CameraTable, CameraReport) {
    let (w, h) = (cam.width, cam.height);
    let rows: Vec<(Vec<u32>, [u64; 4])> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut out = Vec::with_capacity(w as usize);
            let mut counts = [0u64; 4];
            for x in 0..w {
                let cell = if !cam.mask.contains(x, y) {
                    counts[1] += 1;
                    NO_CELL
                } else {
                    match cam
                        .camera
                        .pixel_to_plane(Point2::new(x as f64, y as f64), z)
                    {
                        None => {
                            counts[2] += 1;
                            NO_CELL
                        }
                        Some(p) => match grid.index_of(p.x, p.y) {
                            Some(i) => {
                                counts[0] += 1;
                                i
                            }
                            None => {
                                counts[3] += 1;
                                NO_CELL
                            }
                        },
                    }
                };
                out.push(cell);
            }
            progress.advance(1);
            (out, counts)
        })
        .collect();
    let mut cells = Vec::with_capacity(w as usize * h as usize);
    let mut counts = [0u64; 4];
    for (r, c) in rows {
        cells.extend_from_slice(&r);
        for i in 0..4 {
            counts[i] += c[i];
        }
    }
    let mut seen = vec![false; grid.cell_count()];
    for &c in cells.iter().filter(|&&c| c != NO_CELL) {
        seen[c as usize] = true;
    }
    let report = CameraReport {
        name: cam.name.clone(),
        mapped: counts[0],
        masked: counts[1],
        no_floor: counts[2],
        off_grid: counts[3],
        cells_viewed: seen.iter().filter(|&&s| s).count() as u64,
    };
    let table = CameraTable {
        width: w,
        height: h,
        threshold: cam.threshold,
        cells,
    };
    (table, report)
}

/// The tables of every camera of a site, before encoding.
pub fn site_tables(site: &Site, progress: &dyn Progress) -> (Vec<CameraTable>, Vec<CameraReport>) {
    progress.set_length(site.cameras.iter().map(|c| c.height as u64).sum());
    site.cameras
        .iter()
        .map(|c| camera_table(c, &site.grid, 0.0, progress))
        .unzip()
}

/// Generates and encodes the LUT of a site; `k = None` chooses `K` for 95% of the mappings.
pub fn generate(
    site: &Site,
    k: Option<u16>,
    progress: &dyn Progress,
) -> Result<(Encoded, LutReport), EncodeError> {
    let (tables, cameras) = site_tables(site, progress);
    let encoded = encode(site.grid.cols, site.grid.rows, &tables, k)?;
    let report = report(site.grid.cols, site.grid.rows, &tables, &encoded, cameras);
    Ok((encoded, report))
}

/// Why the LUT a tool works with could not be had. `Display` names the LUT file (or the site
/// file whose LUT was generated); the cause is the `source`.
#[derive(Debug, thiserror::Error)]
pub enum SiteLutError {
    /// The LUT file could not be read.
    #[error("{}: cannot read", .path.display())]
    Read {
        /// The LUT file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The site's LUT could not be encoded.
    #[error("{}: cannot encode LUT", .site.display())]
    Encode {
        /// The site file.
        site: PathBuf,
        /// The encoder's error.
        #[source]
        source: EncodeError,
    },
    /// The bytes are not a LUT file.
    #[error("{name}: invalid LUT")]
    Invalid {
        /// The LUT file (or site file).
        name: String,
        /// The parser's error.
        #[source]
        source: freespace_luts::LutError,
    },
    /// The LUT was made for another grid or another number of cameras.
    #[error(
        "{name}: LUT is for a {lut_cols}x{lut_rows} map and {lut_cameras} cameras, the site has \
         {site_cols}x{site_rows} and {site_cameras}"
    )]
    Mismatch {
        /// The LUT file.
        name: String,
        /// The LUT's map columns.
        lut_cols: u32,
        /// The LUT's map rows.
        lut_rows: u32,
        /// The LUT's cameras.
        lut_cameras: usize,
        /// The site's map columns.
        site_cols: u32,
        /// The site's map rows.
        site_rows: u32,
        /// The site's cameras.
        site_cameras: usize,
    },
}

/// The LUT file a tool works with: `path` if given (a file from `freespace lutgen`, with or
/// without plane records), else the site's LUT generated now (`progress` shows it). The
/// floor record is checked to match the site's grid and cameras; errors name the file.
pub fn site_lut(
    site: &Site,
    path: Option<&Path>,
    progress: &dyn Progress,
) -> Result<Vec<u8>, SiteLutError> {
    let (bytes, name) = match path {
        Some(p) => (
            std::fs::read(p).map_err(|source| SiteLutError::Read {
                path: p.to_path_buf(),
                source,
            })?,
            p.display().to_string(),
        ),
        None => (
            generate(site, None, progress)
                .map_err(|source| SiteLutError::Encode {
                    site: site.path.clone(),
                    source,
                })?
                .0
                .bytes,
            site.path.display().to_string(),
        ),
    };
    let lut = match freespace_luts::LutStack::parse(&bytes) {
        Ok(stack) => stack.floor(),
        Err(source) => return Err(SiteLutError::Invalid { name, source }),
    };
    if (lut.cols(), lut.rows()) != (site.grid.cols, site.grid.rows)
        || lut.camera_count() != site.cameras.len()
    {
        return Err(SiteLutError::Mismatch {
            name,
            lut_cols: lut.cols(),
            lut_rows: lut.rows(),
            lut_cameras: lut.camera_count(),
            site_cols: site.grid.cols,
            site_rows: site.grid.rows,
            site_cameras: site.cameras.len(),
        });
    }
    Ok(bytes)
}

/// The record of the plane `z_mm` above the floor, for the heights of the long-term map: `K` is
/// the largest pixel count of a cell, so nothing spills and a plane cell's pixels are all in its
/// `L_M` slots.
pub fn plane_record(site: &Site, z_mm: i32) -> Result<Encoded, EncodeError> {
    let tables: Vec<CameraTable> = site
        .cameras
        .iter()
        .map(|c| camera_table(c, &site.grid, z_mm as f64, <dyn Progress>::none()).0)
        .collect();
    let mut per_cell = vec![0u32; site.grid.cell_count()];
    for t in &tables {
        for &c in t.cells.iter().filter(|&&c| c != NO_CELL) {
            per_cell[c as usize] += 1;
        }
    }
    let k = per_cell
        .iter()
        .copied()
        .max()
        .unwrap_or(1)
        .clamp(1, u16::MAX as u32) as u16;
    let mut e = encode(site.grid.cols, site.grid.rows, &tables, Some(k))?;
    e.set_plane_z(z_mm);
    Ok(e)
}

/// Generates the LUT file of a site with planes: the floor record ([`generate`]), then one
/// [`plane_record`] per height of `planes_mm` (increasing, above 0, at most
/// [`freespace_luts::MAX_PLANES`]), back to back as [`freespace_luts::LutStack`] reads them.
pub fn generate_stack(
    site: &Site,
    k: Option<u16>,
    planes_mm: &[i32],
    progress: &dyn Progress,
) -> Result<(Vec<u8>, LutReport), EncodeError> {
    let (floor, report) = generate(site, k, progress)?;
    let mut bytes = floor.bytes;
    for &z in planes_mm {
        bytes.extend(plane_record(site, z)?.bytes);
    }
    Ok((bytes, report))
}

fn report(
    cols: u32,
    rows: u32,
    tables: &[CameraTable],
    enc: &Encoded,
    cameras: Vec<CameraReport>,
) -> LutReport {
    let cells = cols as usize * rows as usize;
    let mut per_cell = vec![0u32; cells];
    let mut cams = vec![0u8; cells];
    for t in tables {
        let mut seen = vec![false; cells];
        for &c in t.cells.iter().filter(|&&c| c != NO_CELL) {
            per_cell[c as usize] += 1;
            if !seen[c as usize] {
                seen[c as usize] = true;
                cams[c as usize] += 1;
            }
        }
    }
    let mut cells_by_cameras = vec![0u64; tables.len() + 1];
    for &n in &cams {
        cells_by_cameras[n as usize] += 1;
    }
    let seen = cells as u64 - cells_by_cameras[0];
    LutReport {
        cols,
        rows,
        k: enc.k,
        mappings: enc.mappings,
        slot_coverage: enc.slot_coverage(),
        bytes: enc.bytes.len(),
        cells_by_cameras,
        max_pixels_per_cell: per_cell.iter().copied().max().unwrap_or(0),
        mean_pixels_per_seen_cell: if seen == 0 {
            0.0
        } else {
            enc.mappings as f64 / seen as f64
        },
        cameras,
    }
}
