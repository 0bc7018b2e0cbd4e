//! Annotated people positions in the JSON layout of the MultiviewX and Wildtrack data sets:
//! one file per instant (`00001.json`, ...), an array of people, each with a `positionID` on
//! the data set's ground grid and a box per view (`-1` when the person is not in that view).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::calibrate::orientation::WorldAxes;

/// Why annotations could not be read.
#[derive(Debug, thiserror::Error)]
pub enum AnnotationError {
    /// A folder or file could not be read.
    #[error("{}: cannot read", .path.display())]
    Read {
        /// The folder or file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A file is not the expected JSON.
    #[error("{}: not an annotation file (an array of people with positionID and views)", .path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        #[source]
        source: serde_json::Error,
    },
    /// The folder holds no `NNNNN.json` file.
    #[error("{}: no annotation files (NNNNN.json)", .0.display())]
    Empty(PathBuf),
}

/// How a data set's `positionID` becomes a floor position: `x = origin_x + (id % cols) *
/// cell`, `y = origin_y + (id / cols) * cell` in the data set's world (millimetres), then into
/// the project's frame by `axes`. MultiviewX: 1000 columns of 25 mm from (0, 0); Wildtrack: 480
/// columns of 25 mm from (-3000, -9000).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionGrid {
    /// Columns of the ground grid.
    pub cols: u32,
    /// Cell size, mm.
    pub cell_mm: f64,
    /// The grid's origin in the data set's world, mm.
    pub origin_mm: [f64; 2],
    /// The data set's world axes, as given to `freespace import-calib --world-axes`.
    pub axes: WorldAxes,
}

impl PositionGrid {
    /// The floor position of `position_id` in the project's frame, mm.
    pub fn position(&self, position_id: u64) -> [f64; 2] {
        let cols = u64::from(self.cols.max(1));
        let x = self.origin_mm[0] + (position_id % cols) as f64 * self.cell_mm;
        let y = self.origin_mm[1] + (position_id / cols) as f64 * self.cell_mm;
        let p = self.axes.point_to_project([x, y, 0.0]);
        [p[0], p[1]]
    }
}

/// One annotated person at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Person {
    /// The data set's person id.
    pub id: i64,
    /// Floor position in the project's frame, mm.
    pub position: [f64; 2],
    /// Number of views the person is annotated in.
    pub views: usize,
}

#[derive(serde::Deserialize)]
struct RawPerson {
    #[serde(rename = "personID")]
    person_id: i64,
    #[serde(rename = "positionID")]
    position_id: u64,
    #[serde(default)]
    views: Vec<RawView>,
}

#[derive(serde::Deserialize)]
struct RawView {
    xmin: f64,
    xmax: f64,
}

/// Reads every `NNNNN.json` of `dir`: people per instant number.
pub fn read_dir(
    dir: &Path,
    grid: &PositionGrid,
) -> Result<BTreeMap<u64, Vec<Person>>, AnnotationError> {
    let read_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| AnnotationError::Read { path, source }
    };
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir).map_err(read_err(dir))? {
        let path = e.map_err(read_err(dir))?.path();
        let Some(n) = path
            .file_stem()
            .and_then(|s| s.to_str())
            .filter(|_| path.extension().is_some_and(|x| x == "json"))
            .and_then(|s| s.parse::<u64>().ok())
        else {
            continue;
        };
        let text = std::fs::read_to_string(&path).map_err(read_err(&path))?;
        let raw: Vec<RawPerson> =
            serde_json::from_str(&text).map_err(|source| AnnotationError::Json {
                path: path.clone(),
                source,
            })?;
        let people = raw
            .into_iter()
            .map(|p| Person {
                id: p.person_id,
                position: grid.position(p.position_id),
                views: p
                    .views
                    .iter()
                    .filter(|v| v.xmin >= 0.0 && v.xmax > v.xmin)
                    .count(),
            })
            .collect();
        out.insert(n, people);
    }
    if out.is_empty() {
        return Err(AnnotationError::Empty(dir.to_path_buf()));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_positions_and_visible_views() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("00003.json"),
            r#"[{"personID": 7, "positionID": 569316, "views": [
                {"viewNum": 0, "xmin": -1, "ymin": -1, "xmax": -1, "ymax": -1},
                {"viewNum": 1, "xmin": 1302, "ymin": 442, "xmax": 1345, "ymax": 566}]}]"#,
        )
        .unwrap();
        std::fs::write(dir.path().join("notes.txt"), "x").unwrap();
        let grid = PositionGrid {
            cols: 1000,
            cell_mm: 25.0,
            origin_mm: [0.0, 0.0],
            axes: "x,-y,z".parse().unwrap(),
        };
        let a = read_dir(dir.path(), &grid).unwrap();
        let p = &a[&3][0];
        assert_eq!((p.id, p.views), (7, 1));
        // 569316 = 569 * 1000 + 316: x = 316 cells, y = 569 cells, y mirrored.
        assert_eq!(p.position, [316.0 * 25.0, -569.0 * 25.0]);
        std::fs::write(dir.path().join("00004.json"), "{").unwrap();
        let e = crate::error_chain(&read_dir(dir.path(), &grid).unwrap_err());
        assert!(e.contains("00004.json: not an annotation file"), "{e}");
    }
}
