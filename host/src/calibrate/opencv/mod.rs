//! OpenCV calibrations: `cv::FileStorage` files (YAML or XML) to a pinhole + Brown-Conrady
//! camera.
//!
//! The reader understands the subset `cv::FileStorage` writes: a `%YAML:1.0` (or `%YAML 1.0`)
//! header, top-level `key: value` pairs, `!!opencv-matrix` blocks (`rows`, `cols`, `dt`,
//! `data: [ ... ]`, possibly over several lines), flow sequences `[a, b]`, block sequences
//! (`- item`), nested maps and `#` comments; and the XML form, an `<opencv_storage>` root whose
//! children are scalars, whitespace-separated numbers or `type_id="opencv-matrix"` elements.
//!
//! [`import`] takes one or more such files (multi-camera data sets often keep intrinsics and
//! extrinsics apart) and reads `camera_matrix` (3x3, no skew), `distortion_coefficients`
//! (`k1 k2 p1 p2 [k3]`; further coefficients must be zero), `rvec` and `tvec` (or a 3x3 `R`
//! instead of `rvec`, or one row of `extrinsic_parameters` as `calibrateCamera`'s sample
//! writes), and `image_width` / `image_height` when present. `tvec` is scaled by the world unit
//! in millimetres (1000 for metres).
//!
//! Here live the parsed values ([`Storage`], [`Node`], [`Mat`]) and [`read_file`]; the YAML
//! form is read in `yaml`, the XML form in `xml`, the calibration taken from the values in
//! `import`. Uses `roxmltree` and the camera models of `freespace_core`.

use std::path::{Path, PathBuf};

use super::CalibrateError;

mod import;
mod xml;
mod yaml;

pub use import::{import, ImportOptions, Imported};

/// A matrix of a storage file (`!!opencv-matrix`), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Mat {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// `rows * cols` values, row-major.
    pub data: Vec<f64>,
}

/// A value of a storage file.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// A number.
    Number(f64),
    /// Any other scalar, quotes removed.
    Text(String),
    /// An `opencv-matrix`.
    Matrix(Mat),
    /// A sequence.
    Seq(Vec<Node>),
    /// A map, in file order.
    Map(Vec<(String, Node)>),
}

/// A parsed storage file: its top-level entries with their line numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Storage {
    /// The file.
    pub file: PathBuf,
    /// `(key, value, 1-based line)` in file order.
    pub entries: Vec<(String, Node, usize)>,
}

impl Storage {
    /// The value of a top-level key.
    pub fn get(&self, key: &str) -> Option<&Node> {
        self.entries.iter().find(|e| e.0 == key).map(|e| &e.1)
    }

    /// The line of a top-level key.
    pub fn line(&self, key: &str) -> usize {
        self.entries.iter().find(|e| e.0 == key).map_or(0, |e| e.2)
    }

    /// A top-level number.
    pub fn number(&self, key: &str) -> Option<f64> {
        match self.get(key)? {
            Node::Number(v) => Some(*v),
            _ => None,
        }
    }

    /// A top-level matrix; a plain sequence of numbers is a column.
    pub fn matrix(&self, key: &str) -> Option<Mat> {
        match self.get(key)? {
            Node::Matrix(m) => Some(m.clone()),
            Node::Number(v) => Some(Mat {
                rows: 1,
                cols: 1,
                data: vec![*v],
            }),
            Node::Seq(items) => {
                let data: Option<Vec<f64>> = items
                    .iter()
                    .map(|n| match n {
                        Node::Number(v) => Some(*v),
                        _ => None,
                    })
                    .collect();
                let data = data?;
                Some(Mat {
                    rows: data.len(),
                    cols: 1,
                    data,
                })
            }
            _ => None,
        }
    }

    /// A top-level sequence of scalars as strings (e.g. an image list).
    pub fn strings(&self, key: &str) -> Vec<String> {
        match self.get(key) {
            Some(Node::Seq(items)) => items
                .iter()
                .filter_map(|n| match n {
                    Node::Text(s) => Some(s.clone()),
                    Node::Number(v) => Some(v.to_string()),
                    _ => None,
                })
                .collect(),
            Some(Node::Text(s)) => vec![s.clone()],
            _ => Vec::new(),
        }
    }
}

/// Reads a storage file, YAML or XML (chosen by content: XML starts with `<`).
pub fn read_file(path: &Path) -> Result<Storage, CalibrateError> {
    let text = std::fs::read_to_string(path).map_err(|source| CalibrateError::Read {
        file: path.to_path_buf(),
        source,
    })?;
    parse(&text, path)
}

/// Parses the text of a storage file; `file` names it in errors.
pub fn parse(text: &str, file: &Path) -> Result<Storage, CalibrateError> {
    if text.trim_start().starts_with('<') {
        xml::parse_xml(text, file)
    } else {
        yaml::parse_yaml(text, file)
    }
}

fn scalar(s: &str) -> Node {
    let t = s.trim();
    let unq = t
        .strip_prefix('"')
        .and_then(|x| x.strip_suffix('"'))
        .or_else(|| t.strip_prefix('\'').and_then(|x| x.strip_suffix('\'')));
    if let Some(u) = unq {
        return Node::Text(u.to_string());
    }
    match t.parse::<f64>() {
        Ok(v) => Node::Number(v),
        Err(_) => match t {
            ".nan" | ".NaN" => Node::Number(f64::NAN),
            ".inf" | ".Inf" => Node::Number(f64::INFINITY),
            "-.inf" | "-.Inf" => Node::Number(f64::NEG_INFINITY),
            _ => Node::Text(t.to_string()),
        },
    }
}

/// Why the fields of an `opencv-matrix` do not make a matrix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValueError {
    /// `rows` or `cols` is not a count.
    #[error("opencv-matrix {key}: expected a count, found {found}")]
    BadCount {
        /// `rows` or `cols`.
        key: &'static str,
        /// What was found instead.
        found: String,
    },
    /// A field is missing.
    #[error("opencv-matrix without {0}")]
    Missing(&'static str),
    /// An item of `data` is not a number.
    #[error("opencv-matrix data item {index}: not a number: {found}")]
    DataItem {
        /// 1-based item.
        index: usize,
        /// What was found instead.
        found: String,
    },
    /// A word of `data` is not a number.
    #[error("opencv-matrix data: \"{0}\" is not a number")]
    DataWord(String),
    /// `data` has the wrong number of values.
    #[error("opencv-matrix is {rows}x{cols} but has {values} values")]
    Size {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// Values in `data`.
        values: usize,
    },
}

/// The matrix of an `opencv-matrix` node's fields (`rows`, `cols`, `data`).
fn matrix_from_fields(m: &[(String, Node)]) -> Result<Mat, ValueError> {
    let get = |k: &str| m.iter().find(|e| e.0 == k).map(|e| &e.1);
    // A count is a whole number that fits a u32; the product is checked against the data
    // before anything is sized by it.
    let dim = |k: &'static str| match get(k) {
        Some(Node::Number(v)) if *v >= 0.0 && v.fract() == 0.0 && *v <= u32::MAX as f64 => {
            Ok(*v as usize)
        }
        Some(other) => Err(ValueError::BadCount {
            key: k,
            found: format!("{other:?}"),
        }),
        None => Err(ValueError::Missing(k)),
    };
    let (rows, cols) = (dim("rows")?, dim("cols")?);
    let data = match get("data") {
        Some(Node::Seq(items)) => items
            .iter()
            .enumerate()
            .map(|(i, n)| match n {
                Node::Number(v) => Ok(*v),
                other => Err(ValueError::DataItem {
                    index: i + 1,
                    found: format!("{other:?}"),
                }),
            })
            .collect::<Result<Vec<f64>, ValueError>>()?,
        Some(Node::Text(t)) => numbers(t)?,
        Some(Node::Number(v)) => vec![*v],
        _ => return Err(ValueError::Missing("data")),
    };
    if rows.checked_mul(cols) != Some(data.len()) {
        return Err(ValueError::Size {
            rows,
            cols,
            values: data.len(),
        });
    }
    Ok(Mat { rows, cols, data })
}

/// Whitespace-separated numbers; the first word that is not one is the error.
fn numbers(text: &str) -> Result<Vec<f64>, ValueError> {
    text.split_whitespace()
        .map(|w| {
            w.parse::<f64>()
                .map_err(|_| ValueError::DataWord(w.to_string()))
        })
        .collect()
}

#[cfg(test)]
mod tests;
