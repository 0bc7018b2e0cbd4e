//! LUT generation: every pixel of every camera traced to the floor cell it views (paper,
//! equations 2-3 and section 4), encoded in the format of [`freespace_luts`].
//!
//! A pixel maps to a cell when its centre back-projects through the camera model to a floor
//! point (`z = 0`) inside the grid and lies inside the camera's floor mask; otherwise it gets
//! the sentinel. The map-based table `L_M` keeps `K` pixel slots per cell with `K` chosen so
//! that at least 95% of all mappings fit (section 4.2); the rest are spilled.
//!
//! Far from a camera one pixel's footprint spans several cells, and only the cell under its
//! centre gets the pixel. So a camera also gets an *extra mapping* (see "Extra mappings" in
//! [`freespace_luts`]) for each cell it has in view ([`cells_in_view`]: the cell's centre
//! projects, rounded to the nearest pixel centre, into the image and inside the floor mask)
//! that none of its pixels maps to: the pixel the centre projects to. Every cell a camera has
//! in view then has a pixel of it ([`cells_without_pixel`] counts those that do not, on the
//! encoded LUT: 0). That holds for the floor record; the plane records, which the obstacle map
//! reads, keep only the extras of cells no pixel centre of any camera falls in
//! ([`plane_record`] says why).
//!
//! May use [`crate::setup::site`] and [`crate::progress`]; long steps report to a
//! [`Progress`] and nothing here writes to the terminal.

use crate::progress::Progress;
use crate::setup::limits;
use crate::setup::site::{Site, SiteCamera};
use freespace_core::camera::CameraModel;
use freespace_core::map::Grid;
use freespace_luts::{
    encode, encode_tables, CameraTable, CompactFigures, EncodeError, Encoded, Lut, Tables, NO_CELL,
};
use nalgebra::{Point2, Point3};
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
    /// Distinct cells this camera views, by its pixels' centres and its extra mappings.
    pub cells_viewed: u64,
    /// Extra mappings: cells in view that no pixel centre falls in, each given the pixel its
    /// centre projects to (the cells in view without a pixel before the extras).
    pub extra_mappings: u64,
    /// Cells in view that have no pixel of this camera in the encoded LUT (target 0), counted
    /// by [`cells_without_pixel`].
    pub in_view_without_pixel: u64,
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
    /// All pixel-to-cell mappings, the extra mappings included.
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
    /// Cameras that map very few pixels, one line each.
    pub warnings: Vec<String>,
    /// The tables the file holds.
    pub tables: String,
    /// The compact `L_I` against the plain one.
    pub compact: CompactReport,
}

/// The compact `L_I` of a LUT in figures ([`CompactFigures`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CompactReport {
    /// Pixels whose `L_I` entry is a cell.
    pub mapped_pixels: u64,
    /// Bytes of the compact `L_I` per mapped pixel.
    pub bytes_per_mapped_pixel: f64,
    /// Bytes of the plain `L_I` per mapped pixel (every pixel of every image).
    pub plain_bytes_per_mapped_pixel: f64,
    /// Entropy of the step from one mapped pixel to the next along a row, bits per pixel.
    pub step_entropy_bits: f64,
    /// Share of the blocks stored raw.
    pub raw_block_share: f64,
}

impl From<CompactFigures> for CompactReport {
    fn from(f: CompactFigures) -> Self {
        CompactReport {
            mapped_pixels: f.mapped_pixels,
            bytes_per_mapped_pixel: f.bytes_per_mapped_pixel(),
            plain_bytes_per_mapped_pixel: f.plain_bytes_per_mapped_pixel(),
            step_entropy_bits: f.step_entropy_bits,
            raw_block_share: f.raw_blocks as f64 / f.blocks.max(1) as f64,
        }
    }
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
        let c = &self.compact;
        let _ = writeln!(
            s,
            "L_I: {} mapped pixels; compact {:.3} bytes per mapped pixel ({:.1}% of its blocks \
             raw), plain {:.3}; the step to the next pixel carries {:.2} bits; tables: {}",
            c.mapped_pixels,
            c.bytes_per_mapped_pixel,
            100.0 * c.raw_block_share,
            c.plain_bytes_per_mapped_pixel,
            c.step_entropy_bits,
            self.tables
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
            let _ = writeln!(
                s,
                "  {}: {} cells in view with no pixel (target 0); {} extra mappings (cells in \
                 view that no pixel centre falls in)",
                c.name, c.in_view_without_pixel, c.extra_mappings
            );
        }
        s
    }
}

/// The cells of `grid` that `cam` has in view on the horizontal plane `z` mm above the floor,
/// each with a pixel that views it: a cell whose centre projects ([`CameraModel::project`])
/// to image coordinates whose nearest pixel centre (coordinates rounded) is inside the image
/// and inside the camera's floor mask. `(cell, pixel offset y * width + x)`, by cell; grid
/// rows run in parallel.
pub fn cells_in_view(cam: &SiteCamera, grid: &Grid, z: f64) -> Vec<(u32, u32)> {
    in_view_among(cam, grid, z, &[])
}

/// [`cells_in_view`] for the cells `known` does not mark (`known[cell]` false, or past its
/// end): those a camera's pixel centres already map to need no projection of their own.
fn in_view_among(cam: &SiteCamera, grid: &Grid, z: f64, known: &[bool]) -> Vec<(u32, u32)> {
    /// Cells projected together.
    const LANES: usize = 4;
    let (w, h) = (cam.width, cam.height);
    // The pixel of cell `cell` projected to `q`, if it is one of the image inside the mask.
    let pixel_of = move |cell: u32, q: Option<Point2<f64>>| {
        let q = q?;
        let (px, py) = (q.x.round(), q.y.round());
        let inside = px >= 0.0 && py >= 0.0 && px < f64::from(w) && py < f64::from(h);
        if !inside || !cam.mask.contains(px as u32, py as u32) {
            return None;
        }
        Some((cell, py as u32 * w + px as u32))
    };
    (0..grid.rows)
        .into_par_iter()
        .flat_map_iter(|row| {
            let mut found = Vec::new();
            // `LANES` cells at a time: the camera solves their projections side by side.
            let mut held = [(0u32, Point3::origin()); LANES];
            let mut n = 0;
            for col in 0..grid.cols {
                let cell = row * grid.cols + col;
                if known.get(cell as usize).copied().unwrap_or(false) {
                    continue;
                }
                let (x, y) = grid.cell_centre(col, row);
                held[n] = (cell, Point3::new(x, y, z));
                n += 1;
                if n == LANES {
                    let q = cam.camera.project_many(held.map(|(_, p)| p));
                    found.extend(held.iter().zip(q).filter_map(|(&(c, _), q)| pixel_of(c, q)));
                    n = 0;
                }
            }
            for &(cell, p) in &held[..n] {
                found.extend(pixel_of(cell, cam.camera.project(p)));
            }
            found
        })
        .collect()
}

/// How many of `in_view` (camera `camera`'s cells in view, as [`cells_in_view`] gives them)
/// no pixel of that camera maps to in `lut`, by its `L_I` (plain or compact) and its extras:
/// the cells in view that the camera would leave unknown. Any table selection of a LUT gives
/// the same count ([`freespace_luts::Lut::parse`] proved `L_M` and the spill list the same
/// mappings).
pub fn cells_without_pixel(lut: &Lut<'_>, camera: usize, in_view: &[(u32, u32)]) -> u64 {
    let cells = lut.image_cells(camera).into_iter().flatten();
    without_pixel(
        lut,
        in_view.iter().map(|&(cell, _)| cell),
        cells.chain(extra_cells(lut, camera)),
    )
}

/// How many of the cells `in_view` are not among the cells `mapped` (cells of `lut`).
fn without_pixel(
    lut: &Lut<'_>,
    in_view: impl Iterator<Item = u32>,
    mapped: impl Iterator<Item = u32>,
) -> u64 {
    let mut has = vec![false; lut.cell_count() + 1];
    for cell in mapped {
        if let Some(h) = has.get_mut(cell as usize) {
            *h = true;
        }
    }
    in_view
        .filter(|&cell| !has.get(cell as usize).copied().unwrap_or(false))
        .count() as u64
}

/// The cells of camera `camera`'s extra mappings in `lut`.
fn extra_cells<'a>(lut: &'a Lut<'_>, camera: usize) -> impl Iterator<Item = u32> + 'a {
    lut.extras(camera)
        .into_iter()
        .flat_map(|x| x.iter())
        .map(|(_, cell)| cell)
}

/// Traces every pixel of `cam` to its cell in `grid` on the horizontal plane `z` mm above the
/// floor (equations 2-3; `z = 0` is the floor); rows run in parallel. For a plane, the cell is
/// where the pixel's ray crosses it: the camera and the grid are inside the room, so whatever
/// the ray meets beyond lies past the plane, and a pixel that shows no difference frees the
/// plane cell it crosses. Then every cell in view ([`cells_in_view`]) that no pixel maps to
/// gets its extra mapping.
pub fn camera_table(
    cam: &SiteCamera,
    grid: &Grid,
    z: f64,
    progress: &dyn Progress,
) -> (CameraTable, CameraReport) {
    let (w, h) = (cam.width, cam.height);
    // Every entry is written: the zeros are only the allocation's.
    let mut cells = vec![0u32; w as usize * h as usize];
    let counts = cells
        .par_chunks_mut(w.max(1) as usize)
        .zip(0..h)
        .map(|(out, y)| {
            let mut counts = [0u64; 4];
            for (x, entry) in (0..w).zip(out) {
                *entry = if !cam.mask.contains(x, y) {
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
            }
            progress.advance(1);
            counts
        })
        .reduce(
            || [0u64; 4],
            |a, b| [a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]],
        );
    let mut seen = vec![false; grid.cell_count()];
    for &c in cells.iter().filter(|&&c| c != NO_CELL) {
        seen[c as usize] = true;
    }
    // The cells in view that no pixel centre maps to. Such a cell is not the cell of its
    // pixel (it has none), so the pair is a valid extra.
    let mut extra = in_view_among(cam, grid, z, &seen);
    for e in &mut extra {
        *e = (e.1, e.0);
    }
    for &(_, cell) in &extra {
        seen[cell as usize] = true;
    }
    let report = CameraReport {
        name: cam.name.clone(),
        mapped: counts[0],
        masked: counts[1],
        no_floor: counts[2],
        off_grid: counts[3],
        cells_viewed: seen.iter().filter(|&&s| s).count() as u64,
        extra_mappings: extra.len() as u64,
        // Counted on the encoded LUT by `generate`.
        in_view_without_pixel: 0,
    };
    let table = CameraTable {
        width: w,
        height: h,
        threshold: cam.threshold,
        cells,
        extra,
    };
    (table, report)
}

/// The tables of every camera of a site before encoding, and their reports.
fn site_tables(site: &Site, progress: &dyn Progress) -> (Vec<CameraTable>, Vec<CameraReport>) {
    progress.set_length(site.cameras.iter().map(|c| c.height as u64).sum());
    site.cameras
        .iter()
        .map(|c| camera_table(c, &site.grid, 0.0, progress))
        .unzip()
}

/// Below this share of its pixels mapped, a camera is reported in [`LutReport::warnings`].
pub const FEW_MAPPED_SHARE: f64 = 0.01;

/// Why a site's LUT was not generated.
#[derive(Debug, thiserror::Error)]
pub enum LutgenError {
    /// The tables could not be encoded.
    #[error("cannot encode the LUT")]
    Encode(#[from] EncodeError),
    /// The site's LUT would exceed a limit of the format or of this machine.
    #[error(transparent)]
    Limit(#[from] limits::LimitError),
    /// The encoded LUT fails its own check (a fault of the encoder).
    #[error("the encoded LUT does not pass its check")]
    Check(#[source] freespace_luts::LutError),
    /// A camera maps no pixel to the map: a LUT without it would silently leave its view unknown.
    #[error(
        "camera {camera}: no pixel maps to the map ({masked} masked, {no_floor} see no floor, \
         {off_grid} see the floor off the grid){hint}"
    )]
    NoPixelMapped {
        /// The camera's name.
        camera: String,
        /// Pixels outside the floor mask.
        masked: u64,
        /// Pixels whose ray never reaches the floor.
        no_floor: u64,
        /// Pixels that see the floor outside the grid.
        off_grid: u64,
        /// What the calibration's orientation suggests, with a leading `: `, or empty.
        hint: String,
    },
}

/// Checks every camera of `reports` maps pixels: an error for the first that maps none, a
/// warning for each that maps fewer than [`FEW_MAPPED_SHARE`] of its pixels.
fn check_cameras(site: &Site, reports: &[CameraReport]) -> Result<Vec<String>, LutgenError> {
    let mut warnings = Vec::new();
    for (cam, r) in site.cameras.iter().zip(reports) {
        let pixels = u64::from(cam.width) * u64::from(cam.height);
        if r.mapped == 0 {
            let view =
                crate::calibrate::orientation::floor_view(&cam.camera, cam.width, cam.height);
            let hint = view
                .problem()
                .map_or_else(String::new, |p| format!(": {p}"));
            let hint = if hint.is_empty() && r.off_grid > 0 {
                ": the grid does not cover the floor this camera sees".to_string()
            } else {
                hint
            };
            return Err(LutgenError::NoPixelMapped {
                camera: r.name.clone(),
                masked: r.masked,
                no_floor: r.no_floor,
                off_grid: r.off_grid,
                hint,
            });
        }
        if (r.mapped as f64) < FEW_MAPPED_SHARE * pixels as f64 {
            warnings.push(format!(
                "camera {}: only {} of its {} pixels ({:.2}%) map to the map",
                r.name,
                r.mapped,
                pixels,
                100.0 * r.mapped as f64 / pixels as f64
            ));
        }
    }
    Ok(warnings)
}

/// Generates and encodes the LUT of a site; `k = None` chooses `K` for 95% of the mappings.
/// A camera that maps no pixel is an error ([`LutgenError::NoPixelMapped`]); one that maps
/// very few is a warning in the report.
pub fn generate(
    site: &Site,
    k: Option<u16>,
    progress: &dyn Progress,
) -> Result<(Encoded, LutReport), LutgenError> {
    generate_tables(site, k, Tables::HOST, progress)
}

/// [`generate`] writing only `tables`: [`Tables::DEVICE`] for a capture board (the compact
/// `L_I` alone, see `freespace_luts::compact`).
pub fn generate_tables(
    site: &Site,
    k: Option<u16>,
    tables_written: Tables,
    progress: &dyn Progress,
) -> Result<(Encoded, LutReport), LutgenError> {
    limits::check_generation(site, k)?;
    let (tables, mut cameras) = site_tables(site, progress);
    // The size check chose `K` as the encoder would (95% of the mappings): it is passed on,
    // so the mappings per cell are counted once.
    let size = limits::lut_size(site.grid.cols, site.grid.rows, &tables, k)?;
    let warnings = check_cameras(site, &cameras)?;
    let encoded = encode_tables(
        site.grid.cols,
        site.grid.rows,
        &tables,
        Some(size.k),
        tables_written,
    )?;
    let lut = Lut::parse(&encoded.bytes).map_err(LutgenError::Check)?;
    // The cells in view that no pixel centre maps to (the cells of the extras), each checked
    // for a pixel of the camera in the encoded LUT (the others have theirs in `L_I`). No pixel
    // centre of the camera maps to these, so `L_I` has none of them: the encoded extras alone
    // are read.
    for (c, (r, t)) in cameras.iter_mut().zip(&tables).enumerate() {
        let in_view = t.extra.iter().map(|&(_, cell)| cell);
        r.in_view_without_pixel = without_pixel(&lut, in_view, extra_cells(&lut, c));
    }
    let mut report = report(site.grid.cols, site.grid.rows, &tables, &encoded, cameras);
    report.warnings = warnings;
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
    #[error("{}: cannot generate the LUT", .site.display())]
    Encode {
        /// The site file.
        site: PathBuf,
        /// The generator's error.
        #[source]
        source: LutgenError,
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
    /// A camera of the LUT has another image size than the site's camera.
    #[error(
        "{name}: the LUT is for camera {camera} at {lut_width}x{lut_height} pixels, the site \
         says {site_width}x{site_height}: regenerate it with `freespace lutgen`"
    )]
    CameraSize {
        /// The LUT file.
        name: String,
        /// The camera's name in the site.
        camera: String,
        /// The LUT's width.
        lut_width: u32,
        /// The LUT's height.
        lut_height: u32,
        /// The site's width.
        site_width: u32,
        /// The site's height.
        site_height: u32,
    },
    /// A camera's difference threshold in the LUT is not the site's: the device would map with
    /// the LUT's, so the host refuses rather than map with another.
    #[error(
        "{name}: camera {camera} has threshold {lut} in the LUT and {site} in the site file: \
         regenerate the LUT with `freespace lutgen` (a device maps with the LUT's)"
    )]
    Threshold {
        /// The LUT file.
        name: String,
        /// The camera's name in the site.
        camera: String,
        /// The LUT's threshold.
        lut: u8,
        /// The site's threshold.
        site: u8,
    },
}

/// The LUT file a tool works with: `path` if given (a file from `freespace lutgen`, with or
/// without plane records), else the site's LUT generated now (`progress` shows it). The
/// floor record is checked to match the site's grid, cameras, camera sizes and thresholds
/// (the site's `threshold` is the one used: a LUT made with another is refused); errors name
/// the file.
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
    for (c, cam) in site.cameras.iter().enumerate() {
        let Some(info) = lut.camera(c) else { continue };
        if (info.width, info.height) != (cam.width, cam.height) {
            return Err(SiteLutError::CameraSize {
                name,
                camera: cam.name.clone(),
                lut_width: info.width,
                lut_height: info.height,
                site_width: cam.width,
                site_height: cam.height,
            });
        }
        if info.threshold != cam.threshold {
            return Err(SiteLutError::Threshold {
                name,
                camera: cam.name.clone(),
                lut: info.threshold,
                site: cam.threshold,
            });
        }
    }
    Ok(bytes)
}

/// The record of the plane `z_mm` above the floor, for the obstacle map and the heights of the
/// long-term map: `K` is the largest pixel count of a cell, so nothing spills and a plane cell's
/// pixels are all in its `L_M` slots.
///
/// A plane record's extra mappings are only those of cells no pixel centre of any camera falls
/// in ([`fallback_extras`]), where the floor record gives each camera every cell it has in view.
/// A plane cell is read for occupancy (an obstacle is where every plane over it is occupied),
/// and an unchanged pixel frees every cell it is mapped to. That proof holds only when the
/// pixel sees the floor; a pixel that sees static structure in the background (a pillar, a
/// tree trunk, a wall) shows no difference while the floor behind it is hidden, and frees the
/// cells its ray crosses behind the structure, where a person may stand. With its centre alone a
/// pixel frees one cell; with extras, every cell of its footprint: at a grazing ray a pixel of a
/// far camera spans many cells of a plane (about 8 cells of 25 mm at 1 m above the floor
/// 16 m from a camera 2.5 m up), and the camera frees the whole region hidden behind the
/// structure instead of a sparse sample of it, which the other cameras' pixels in between
/// decide. Where some camera's pixel centre decides a cell, the cell has a verdict without the
/// coarse pixel's; where none does, the extras still give it one.
pub fn plane_record(site: &Site, z_mm: i32) -> Result<Encoded, EncodeError> {
    let mut tables: Vec<CameraTable> = site
        .cameras
        .iter()
        .map(|c| camera_table(c, &site.grid, z_mm as f64, <dyn Progress>::none()).0)
        .collect();
    fallback_extras(&mut tables, site.grid.cell_count());
    let mut per_cell = vec![0u32; site.grid.cell_count()];
    for t in &tables {
        for c in mapped_cells(t) {
            per_cell[c as usize] += 1;
        }
    }
    let k = per_cell
        .iter()
        .copied()
        .max()
        .unwrap_or(1)
        .clamp(1, u16::MAX as u32) as u16;
    limits::lut_size(site.grid.cols, site.grid.rows, &tables, Some(k))
        .map_err(|_| EncodeError::TooLarge)?;
    let mut e = encode(site.grid.cols, site.grid.rows, &tables, Some(k))?;
    e.set_plane_z(z_mm);
    Ok(e)
}

/// Keeps of each table's extra mappings those of cells that no table's `L_I` names (no pixel
/// centre of any camera falls in them): what a plane record holds, see [`plane_record`].
pub fn fallback_extras(tables: &mut [CameraTable], cells: usize) {
    let mut centred = vec![false; cells];
    for t in tables.iter() {
        for &c in t.cells.iter().filter(|&&c| c != NO_CELL) {
            if let Some(v) = centred.get_mut(c as usize) {
                *v = true;
            }
        }
    }
    for t in tables.iter_mut() {
        t.extra
            .retain(|&(_, c)| !centred.get(c as usize).copied().unwrap_or(false));
    }
}

/// `lut` (any record) encoded again with only the extra mappings of [`fallback_extras`]: the
/// floor as the obstacle rule reads it (see [`plane_record`] for why), from the floor record
/// that gives every camera all the cells it has in view. `K` stays the record's.
pub fn fallback_record(lut: &Lut<'_>) -> Result<Encoded, EncodeError> {
    let mut tables = tables_of(lut);
    fallback_extras(&mut tables, lut.cell_count());
    encode_like(lut, &tables)
}

/// `lut` (any record) encoded again without extra mappings: every pixel maps to the cell under
/// its centre alone, as in the paper's LUT (section 4), and cells between those centres are
/// unknown. For measuring what the extras cost (`freespace bench`); `K` stays the record's.
pub fn centres_only_record(lut: &Lut<'_>) -> Result<Encoded, EncodeError> {
    let mut tables = tables_of(lut);
    for t in &mut tables {
        t.extra.clear();
    }
    encode_like(lut, &tables)
}

/// The camera tables of `lut` read back: `L_I` (the sentinel as [`NO_CELL`]) and the extra
/// mappings of each camera.
fn tables_of(lut: &Lut<'_>) -> Vec<CameraTable> {
    let sentinel = lut.cell_sentinel();
    lut.cameras()
        .enumerate()
        .map(|(c, cam)| CameraTable {
            width: cam.width,
            height: cam.height,
            threshold: cam.threshold,
            cells: lut.image_cells(c).map_or_else(Vec::new, |cells| {
                cells
                    .map(|v| if v == sentinel { NO_CELL } else { v })
                    .collect()
            }),
            extra: lut.extras(c).map_or_else(Vec::new, |x| x.iter().collect()),
        })
        .collect()
}

/// `tables` encoded as a record of `lut`'s grid, `K` and plane height.
fn encode_like(lut: &Lut<'_>, tables: &[CameraTable]) -> Result<Encoded, EncodeError> {
    let k = u16::try_from(lut.slots_per_cell().max(1)).unwrap_or(u16::MAX);
    let mut e = encode(lut.cols(), lut.rows(), tables, Some(k))?;
    e.set_plane_z(lut.plane_z_mm());
    Ok(e)
}

/// Every cell `t` maps a pixel to: its `L_I` entries, then its extra mappings.
fn mapped_cells(t: &CameraTable) -> impl Iterator<Item = u32> + '_ {
    let extra = t.extra.iter().map(|&(_, c)| c);
    t.cells
        .iter()
        .copied()
        .filter(|&c| c != NO_CELL)
        .chain(extra)
}

/// Generates the LUT file of a site with planes: the floor record ([`generate`]), then one
/// [`plane_record`] per height of `planes_mm` (increasing, above 0, at most
/// [`freespace_luts::MAX_PLANES`]), back to back as [`freespace_luts::LutStack`] reads them.
pub fn generate_stack(
    site: &Site,
    k: Option<u16>,
    planes_mm: &[i32],
    progress: &dyn Progress,
) -> Result<(Vec<u8>, LutReport), LutgenError> {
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
        for c in mapped_cells(t) {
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
        warnings: Vec::new(),
        tables: table_names(enc.tables),
        compact: enc.compact.into(),
    }
}

/// The tables of a LUT file by name, as the report prints them.
pub fn table_names(t: Tables) -> String {
    let names = [
        (t.image, "L_I"),
        (t.compact, "compact L_I"),
        (t.map, "L_M and spill"),
    ];
    let names: Vec<&str> = names.iter().filter(|x| x.0).map(|x| x.1).collect();
    names.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use freespace_core::camera::{Sensor, TsaiParams};
    use freespace_core::kernel::{compute, FrameSet, Variant};
    use freespace_core::map::{Cell, OccupancyMap};

    /// A camera 7 m away at a grazing angle over a 1 x 1 m floor on a 1 cm grid: a pixel's
    /// footprint there is several cells long.
    fn distant_site() -> Site {
        let text = r#"
name = "far"
[grid]
origin_x = 0.0
origin_y = 0.0
cell_size = 10.0
cols = 100
rows = 100
[[camera]]
name = "far"
calibration = "far.toml"
width = 160
height = 120
"#;
        let dir = tempfile::tempdir().unwrap();
        let params = TsaiParams::look_at(
            Sensor::square(160.0, 0.01),
            4.0,
            0.0,
            79.5,
            59.5,
            1.0,
            [500.0, -6000.0, 2500.0],
            [500.0, 500.0, 0.0],
        );
        let calib = dir.path().join("far.toml");
        std::fs::write(&calib, toml::to_string(&params).unwrap()).unwrap();
        let path = dir.path().join("site.toml");
        std::fs::write(&path, text).unwrap();
        Site::load(&path).unwrap()
    }

    /// A plane record keeps only the extras of cells no camera's pixel centre falls in, and
    /// `fallback_record` makes the same of an encoded record.
    #[test]
    fn fallback_extras_only_where_no_pixel_centre_falls() {
        // 2 x 2 pixels per camera over 4 cells; camera 0's centres fall in cells 0 and 1,
        // camera 1's in cell 2. Extras: camera 0 on cells 2 and 3, camera 1 on cells 0 and 3.
        let tables = vec![
            CameraTable {
                width: 2,
                height: 2,
                threshold: 25,
                cells: vec![0, 1, NO_CELL, NO_CELL],
                extra: vec![(1, 2), (1, 3)],
            },
            CameraTable {
                width: 2,
                height: 2,
                threshold: 20,
                cells: vec![2, NO_CELL, NO_CELL, NO_CELL],
                extra: vec![(0, 0), (0, 3)],
            },
        ];
        let mut kept = tables.clone();
        fallback_extras(&mut kept, 4);
        assert_eq!(kept[0].extra, vec![(1, 3)]);
        assert_eq!(kept[1].extra, vec![(0, 3)]);
        assert_eq!(
            (kept[0].cells.clone(), kept[1].cells.clone()),
            (tables[0].cells.clone(), tables[1].cells.clone())
        );
        let full = encode(2, 2, &tables, Some(2)).unwrap();
        let lut = Lut::parse(&full.bytes).unwrap();
        assert_eq!(lut.coverage(), &[2, 1, 2, 2]);
        let fb = fallback_record(&lut).unwrap();
        assert_eq!(fb.bytes, encode(2, 2, &kept, Some(2)).unwrap().bytes);
        let fb = Lut::parse(&fb.bytes).unwrap();
        assert_eq!(fb.coverage(), &[1, 1, 1, 2]);
        assert_eq!(fb.camera(1).unwrap().threshold, 20);
    }

    #[test]
    fn every_cell_in_view_gets_a_pixel() {
        let site = distant_site();
        let (cam, grid) = (&site.cameras[0], &site.grid);
        let in_view = cells_in_view(cam, grid, 0.0);
        assert!(in_view.len() > 9000, "{} cells in view", in_view.len());
        // Before: a LUT of the pixel centres alone leaves cells in view without a pixel.
        let (mut table, camera) = camera_table(cam, grid, 0.0, <dyn Progress>::none());
        table.extra.clear();
        let before = encode(grid.cols, grid.rows, &[table], None).unwrap();
        let before = Lut::parse(&before.bytes).unwrap();
        let holes = cells_without_pixel(&before, 0, &in_view);
        assert!(holes > 1000, "{holes} cells in view without a pixel");
        assert_eq!(camera.extra_mappings, holes);
        // After: none, and the report says so.
        let (enc, report) = generate(&site, None, <dyn Progress>::none()).unwrap();
        let lut = Lut::parse(&enc.bytes).unwrap();
        assert_eq!(cells_without_pixel(&lut, 0, &in_view), 0);
        let r = &report.cameras[0];
        assert_eq!((r.in_view_without_pixel, r.extra_mappings), (0, holes));
        assert_eq!(r.cells_viewed, in_view.len() as u64);
        assert_eq!(enc.extras, holes);
        // The same on a device LUT, which has no `L_M`.
        let (dev, dev_report) =
            generate_tables(&site, None, Tables::DEVICE, <dyn Progress>::none()).unwrap();
        let dev = Lut::parse(&dev.bytes).unwrap();
        assert!(!dev.tables().map);
        assert_eq!(cells_without_pixel(&dev, 0, &in_view), 0);
        assert_eq!(dev_report.cameras[0].in_view_without_pixel, 0);
        assert!(report
            .to_text()
            .contains("far: 0 cells in view with no pixel"));
        // An empty scene: every cell in view is free, by every kernel variant.
        let bg = vec![90u8; 160 * 120];
        let (live, bgs) = ([bg.as_slice()], [bg.as_slice()]);
        let frames = FrameSet::new(&lut, &live, &bgs).unwrap();
        for v in Variant::ALL {
            let mut map = OccupancyMap::new(100, 100, vec![0u8; 100 * 100 + 1]).unwrap();
            compute(&frames, v, &mut map).unwrap();
            let free = in_view
                .iter()
                .filter(|&&(cell, _)| map.cell(cell as usize) == Some(Cell::Free))
                .count();
            assert_eq!(free, in_view.len(), "variant {}", v.name());
        }
    }
}
