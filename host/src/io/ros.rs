//! ROS `map_server` maps (ROS 1's `map_server` and nav2's read the same files): a grey image
//! (binary PGM, through [`crate::io::pgm`]) and a YAML file beside it with `image`,
//! `resolution`, `origin`, `negate`, `occupied_thresh`, `free_thresh` and `mode`.
//!
//! The maps are written in `trinary` mode with `negate: 0`: `map_server` reads a pixel `v` as
//! the occupancy probability `p = (255 - v) / 255`, occupied above [`OCCUPIED_THRESH`], free
//! below [`FREE_THRESH`], unknown between. The grey values [`OCCUPIED`] (0), [`FREE`] (254) and
//! [`UNKNOWN`] (205) fall in those three bands.
//!
//! Rows. freespace numbers a map's rows from its origin up: row 0 is the lowest y (a [`Grid`]'s
//! `origin_y` is the low-y edge of row 0), and the cells are stored row 0 first. A ROS map image
//! has its top row at the highest y, and its `origin` is the world position of the lower-left
//! corner of the bottom-left pixel. So [`write_map`] writes the rows in reverse, row
//! `height - 1` first, and the origin is that of the grid (its low-x, low-y corner), in metres;
//! the yaw is 0 (the map's x axis is the world's).
//!
//! Depends on the core crate and [`crate::io::pgm`].

use crate::io::pgm::{self, PgmError};
use freespace_core::map::{Cell, Grid, OccupancyMap};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Grey value of an occupied cell.
pub const OCCUPIED: u8 = 0;
/// Grey value of a free cell.
pub const FREE: u8 = 254;
/// Grey value of a cell never seen.
pub const UNKNOWN: u8 = 205;
/// `occupied_thresh` of the maps written here.
pub const OCCUPIED_THRESH: f64 = 0.65;
/// `free_thresh` of the maps written here.
pub const FREE_THRESH: f64 = 0.196;

/// The YAML file of a `map_server` map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    /// Image file name, relative to the YAML file.
    pub image: String,
    /// Metres per cell.
    pub resolution: f64,
    /// Pose of the map's lower-left corner: x, y (metres), yaw (radians).
    pub origin: [f64; 3],
    /// 0: white is free, black occupied.
    pub negate: u8,
    /// A pixel is occupied above this probability.
    pub occupied_thresh: f64,
    /// A pixel is free below this probability.
    pub free_thresh: f64,
    /// How pixels are read; `trinary` here (free, occupied, unknown).
    pub mode: String,
}

impl MapYaml {
    /// The YAML text, one `key: value` line per field.
    pub fn to_text(&self) -> String {
        format!(
            "image: {}\nresolution: {}\norigin: [{}, {}, {:?}]\nnegate: {}\noccupied_thresh: {}\nfree_thresh: {}\nmode: {}\n",
            self.image,
            self.resolution,
            self.origin[0],
            self.origin[1],
            self.origin[2],
            self.negate,
            self.occupied_thresh,
            self.free_thresh,
            self.mode
        )
    }
}

/// A map that cannot be written, or a YAML file that cannot be read as a map's.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    /// The cells do not fill the map.
    #[error("{got} cells for a {width}x{height} map")]
    CellCount {
        /// Cells given.
        got: usize,
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// The occupancy map and its grid differ in size.
    #[error("the map has {map_cols}x{map_rows} cells, its grid {grid_cols}x{grid_rows}")]
    GridSize {
        /// The map's columns.
        map_cols: u32,
        /// The map's rows.
        map_rows: u32,
        /// The grid's columns.
        grid_cols: u32,
        /// The grid's rows.
        grid_rows: u32,
    },
    /// A resolution that is not a positive number of metres.
    #[error("resolution {0} m: not a positive size")]
    Resolution(f64),
    /// The image cannot be written.
    #[error(transparent)]
    Image(#[from] PgmError),
    /// The YAML file cannot be written.
    #[error("{}: cannot write the file", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A YAML line that is not `key: value`.
    #[error("YAML line {line} without a key: {text}")]
    YamlLine {
        /// Line number, from 1.
        line: usize,
        /// The line.
        text: String,
    },
    /// A field the map needs is missing.
    #[error("YAML lacks `{0}`")]
    Missing(&'static str),
    /// A field whose value cannot be parsed.
    #[error("YAML `{key}: {value}`: not a valid value")]
    Value {
        /// The field.
        key: &'static str,
        /// Its text.
        value: String,
    },
}

/// The grey value of a cell state: occupied [`OCCUPIED`], free [`FREE`], unknown [`UNKNOWN`].
pub fn grey(cell: Cell) -> u8 {
    match cell {
        Cell::Free => FREE,
        Cell::Occupied => OCCUPIED,
        Cell::Unknown => UNKNOWN,
    }
}

/// The grey values of `map`'s cells, in its order (row 0, the lowest y, first): the input of
/// [`write_map`].
pub fn grey_cells<S: AsRef<[u8]> + AsMut<[u8]>>(map: &OccupancyMap<S>) -> Vec<u8> {
    map.cells().map(grey).collect()
}

/// `stem` with `.ext` appended (a dot in the stem's name stays).
fn with_extension(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Writes a `map_server` map as `<path_stem>.pgm` and `<path_stem>.yaml`; returns both paths
/// (PGM, YAML).
///
/// `cells_row0_first` holds `width * height` grey values ([`OCCUPIED`], [`FREE`], [`UNKNOWN`],
/// or any grey in between), row-major in freespace's order: row 0 is the lowest y. The image's
/// top row is therefore row `height - 1` (see the module documentation). `resolution_m` is the
/// side of a cell and `origin_xy_m` the world position of the map's low-x, low-y corner, both
/// in metres.
pub fn write_map(
    path_stem: &Path,
    width: u32,
    height: u32,
    cells_row0_first: &[u8],
    resolution_m: f64,
    origin_xy_m: (f64, f64),
) -> Result<(PathBuf, PathBuf), RosError> {
    let cols = width as usize;
    if cells_row0_first.len() != cols * height as usize {
        return Err(RosError::CellCount {
            got: cells_row0_first.len(),
            width,
            height,
        });
    }
    if !(resolution_m.is_finite() && resolution_m > 0.0) {
        return Err(RosError::Resolution(resolution_m));
    }
    let mut image = Vec::with_capacity(cells_row0_first.len());
    if cols > 0 {
        for row in cells_row0_first.chunks_exact(cols).rev() {
            image.extend_from_slice(row);
        }
    }
    let pgm_path = with_extension(path_stem, "pgm");
    pgm::write(&pgm_path, width, height, &image)?;
    let yaml = MapYaml {
        image: pgm_path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        resolution: resolution_m,
        origin: [origin_xy_m.0, origin_xy_m.1, 0.0],
        negate: 0,
        occupied_thresh: OCCUPIED_THRESH,
        free_thresh: FREE_THRESH,
        mode: "trinary".into(),
    };
    let yaml_path = with_extension(path_stem, "yaml");
    std::fs::write(&yaml_path, yaml.to_text()).map_err(|source| RosError::Write {
        path: yaml_path.clone(),
        source,
    })?;
    Ok((pgm_path, yaml_path))
}

/// Writes the occupancy map `map` on `grid_mm` (a site's grid: world millimetres) as a
/// `map_server` map at `path_stem` ([`write_map`]): occupied cells occupied, free free,
/// unknown unknown; resolution and origin are the grid's in metres. Returns (PGM, YAML).
pub fn write_occupancy<S: AsRef<[u8]> + AsMut<[u8]>>(
    path_stem: &Path,
    grid_mm: &Grid,
    map: &OccupancyMap<S>,
) -> Result<(PathBuf, PathBuf), RosError> {
    if (map.cols(), map.rows()) != (grid_mm.cols, grid_mm.rows) {
        return Err(RosError::GridSize {
            map_cols: map.cols(),
            map_rows: map.rows(),
            grid_cols: grid_mm.cols,
            grid_rows: grid_mm.rows,
        });
    }
    write_map(
        path_stem,
        grid_mm.cols,
        grid_mm.rows,
        &grey_cells(map),
        grid_mm.cell_size / 1000.0,
        (grid_mm.origin_x / 1000.0, grid_mm.origin_y / 1000.0),
    )
}

/// Parses a `map_server` YAML file (flat `key: value` lines, `#` comments, `origin` a list of
/// three numbers).
pub fn parse_yaml(text: &str) -> Result<MapYaml, RosError> {
    let mut fields = HashMap::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let Some((k, v)) = line.split_once(':') else {
            return Err(RosError::YamlLine {
                line: n + 1,
                text: line.to_string(),
            });
        };
        fields.insert(k.trim().to_string(), v.trim().to_string());
    }
    let field = |key: &'static str| fields.get(key).cloned().ok_or(RosError::Missing(key));
    fn value<T: std::str::FromStr>(key: &'static str, v: String) -> Result<T, RosError> {
        v.parse().map_err(|_| RosError::Value { key, value: v })
    }
    let origin_text = field("origin")?;
    let origin: Vec<f64> = origin_text
        .trim_start_matches('[')
        .trim_end_matches(']')
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| RosError::Value {
            key: "origin",
            value: origin_text.clone(),
        })?;
    let [ox, oy, yaw] = origin[..] else {
        return Err(RosError::Value {
            key: "origin",
            value: origin_text,
        });
    };
    Ok(MapYaml {
        image: field("image")?,
        resolution: value("resolution", field("resolution")?)?,
        origin: [ox, oy, yaw],
        negate: value("negate", field("negate")?)?,
        occupied_thresh: value("occupied_thresh", field("occupied_thresh")?)?,
        free_thresh: value("free_thresh", field("free_thresh")?)?,
        mode: field("mode")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `map_server`'s trinary reading of grey `v` under `meta`: 100 occupied, 0 free, -1
    /// unknown.
    fn class(meta: &MapYaml, v: u8) -> i8 {
        let p = (255.0 - v as f64) / 255.0;
        if p > meta.occupied_thresh {
            100
        } else if p < meta.free_thresh {
            0
        } else {
            -1
        }
    }

    #[test]
    fn yaml_fields_pixels_and_row_order() {
        let dir = tempfile::tempdir().unwrap();
        // 3 x 2 cells, row 0 (lowest y) first: occupied, free, unknown / free, free, occupied.
        let cells = [OCCUPIED, FREE, UNKNOWN, FREE, FREE, OCCUPIED];
        let (pgm_path, yaml_path) = write_map(
            &dir.path().join("site.v2"),
            3,
            2,
            &cells,
            0.05,
            (-1.5, 0.25),
        )
        .unwrap();
        assert_eq!(pgm_path, dir.path().join("site.v2.pgm"));
        assert_eq!(yaml_path, dir.path().join("site.v2.yaml"));
        let text = std::fs::read_to_string(&yaml_path).unwrap();
        let meta = parse_yaml(&text).unwrap();
        assert_eq!(
            meta,
            MapYaml {
                image: "site.v2.pgm".into(),
                resolution: 0.05,
                origin: [-1.5, 0.25, 0.0],
                negate: 0,
                occupied_thresh: 0.65,
                free_thresh: 0.196,
                mode: "trinary".into(),
            }
        );
        for key in [
            "image:",
            "resolution:",
            "origin:",
            "negate:",
            "occupied_thresh:",
            "free_thresh:",
            "mode:",
        ] {
            assert_eq!(text.matches(key).count(), 1, "{key} in {text}");
        }
        let img = pgm::read(&dir.path().join(&meta.image)).unwrap();
        assert_eq!((img.width, img.height), (3, 2));
        // The image's top row is the map's highest row.
        assert_eq!(img.pixels, [FREE, FREE, OCCUPIED, OCCUPIED, FREE, UNKNOWN]);
        // An independent decoder sees the same.
        let other = image::open(&pgm_path).unwrap().to_luma8();
        assert_eq!(other.as_raw(), &img.pixels);
        assert_eq!(
            (
                class(&meta, OCCUPIED),
                class(&meta, FREE),
                class(&meta, UNKNOWN)
            ),
            (100, 0, -1)
        );
    }

    #[test]
    fn occupancy_map_on_a_site_grid() {
        let dir = tempfile::tempdir().unwrap();
        let grid = Grid {
            origin_x: -1000.0,
            origin_y: 2000.0,
            cell_size: 12.5,
            cols: 2,
            rows: 3,
        };
        // Row 0: free, occupied; row 1: unknown, free; row 2: occupied, occupied.
        let map = OccupancyMap::from_storage(2, 3, vec![0, 1, 2, 0, 1, 1, 2]).unwrap();
        let (pgm_path, yaml_path) = write_occupancy(&dir.path().join("m"), &grid, &map).unwrap();
        let meta = parse_yaml(&std::fs::read_to_string(yaml_path).unwrap()).unwrap();
        assert_eq!(meta.resolution, 0.0125);
        assert_eq!(meta.origin, [-1.0, 2.0, 0.0]);
        let img = pgm::read(&pgm_path).unwrap();
        assert_eq!(
            img.pixels,
            [OCCUPIED, OCCUPIED, UNKNOWN, FREE, FREE, OCCUPIED]
        );
        let small = OccupancyMap::from_storage(1, 3, vec![0; 4]).unwrap();
        assert!(matches!(
            write_occupancy(&dir.path().join("x"), &grid, &small),
            Err(RosError::GridSize { map_cols: 1, .. })
        ));
    }

    #[test]
    fn bad_input_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let stem = dir.path().join("m");
        assert!(matches!(
            write_map(&stem, 2, 2, &[FREE; 3], 0.05, (0.0, 0.0)),
            Err(RosError::CellCount { got: 3, .. })
        ));
        assert!(matches!(
            write_map(&stem, 1, 1, &[FREE], 0.0, (0.0, 0.0)),
            Err(RosError::Resolution(_))
        ));
        assert!(matches!(
            parse_yaml("image: a.pgm\n"),
            Err(RosError::Missing(_))
        ));
        assert!(matches!(
            parse_yaml("image a.pgm\n"),
            Err(RosError::YamlLine { line: 1, .. })
        ));
        let text = "image: a.pgm\nresolution: 0.05\norigin: [1, 2]\nnegate: 0\n\
                    occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n";
        assert!(matches!(
            parse_yaml(text),
            Err(RosError::Value { key: "origin", .. })
        ));
    }
}
