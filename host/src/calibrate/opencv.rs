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

use std::path::{Path, PathBuf};

use freespace_core::camera::{rvec_from_rotation, BrownCamera, BrownParams};
use nalgebra::Matrix3;

use super::CalibrateError;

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
        parse_xml(text, file)
    } else {
        parse_yaml(text, file)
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

/// One YAML line: indentation, content without comment, 1-based number.
struct Line<'a> {
    indent: usize,
    text: &'a str,
    number: usize,
}

fn strip_comment(s: &str) -> &str {
    let mut quote = None;
    for (i, c) in s.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '#') if i == 0 || s[..i].ends_with([' ', '\t']) => return &s[..i],
            _ => {}
        }
    }
    s
}

struct Yaml<'a> {
    lines: Vec<Line<'a>>,
    pos: usize,
    file: &'a Path,
}

impl<'a> Yaml<'a> {
    fn err(&self, line: usize, message: impl Into<String>) -> CalibrateError {
        CalibrateError::Parse {
            file: self.file.to_path_buf(),
            line,
            message: message.into(),
        }
    }

    /// A map whose keys sit at exactly `indent`.
    fn map(&mut self, indent: usize) -> Result<Vec<(String, Node, usize)>, CalibrateError> {
        let mut out = Vec::new();
        while let Some(l) = self.lines.get(self.pos) {
            if l.indent < indent {
                break;
            }
            let (number, text, li) = (l.number, l.text, l.indent);
            if li > indent {
                return Err(self.err(number, "unexpected indentation"));
            }
            let Some((key, rest)) = split_key(text) else {
                return Err(self.err(number, format!("expected \"key: value\", found \"{text}\"")));
            };
            self.pos += 1;
            let value = self.value(rest, indent, number)?;
            out.push((key.to_string(), value, number));
        }
        Ok(out)
    }

    /// The value after `key:` on line `number` whose key sits at `indent`.
    fn value(&mut self, rest: &str, indent: usize, number: usize) -> Result<Node, CalibrateError> {
        let rest = rest.trim();
        let (tag, rest) = match rest.strip_prefix("!!") {
            Some(r) => {
                let (t, r) = r.split_once(char::is_whitespace).unwrap_or((r, ""));
                (Some(t), r.trim())
            }
            None => (None, rest),
        };
        let node = if rest.starts_with('[') {
            self.flow(rest, number, indent)?
        } else if rest.is_empty() {
            self.nested(indent, number)?
        } else {
            scalar(rest)
        };
        match tag {
            Some("opencv-matrix") => self.to_matrix(node, number),
            _ => Ok(node),
        }
    }

    /// A block under a key: a sequence (`- ` lines) or a map, more indented (a sequence may
    /// also sit at the key's own indentation).
    fn nested(&mut self, indent: usize, number: usize) -> Result<Node, CalibrateError> {
        let Some(next) = self.lines.get(self.pos) else {
            return Ok(Node::Text(String::new()));
        };
        let is_item = next.text == "-" || next.text.starts_with("- ");
        if is_item && next.indent >= indent {
            let at = next.indent;
            let mut items = Vec::new();
            while let Some(l) = self.lines.get(self.pos) {
                if l.indent != at || !(l.text == "-" || l.text.starts_with("- ")) {
                    break;
                }
                let (n, item) = (l.number, l.text[1..].trim());
                self.pos += 1;
                items.push(if item.starts_with('[') {
                    self.flow(item, n, at)?
                } else {
                    scalar(item)
                });
            }
            return Ok(Node::Seq(items));
        }
        if next.indent > indent {
            let at = next.indent;
            let m = self.map(at)?;
            return Ok(Node::Map(m.into_iter().map(|(k, v, _)| (k, v)).collect()));
        }
        let _ = number;
        Ok(Node::Text(String::new()))
    }

    /// A flow sequence starting on line `number` (its key at `indent`), possibly continued on
    /// following, more indented lines.
    fn flow(&mut self, first: &str, number: usize, indent: usize) -> Result<Node, CalibrateError> {
        let mut text = first.to_string();
        while !text.trim_end().ends_with(']') {
            let Some(l) = self.lines.get(self.pos).filter(|l| l.indent > indent) else {
                return Err(self.err(number, "unterminated sequence: no closing ']'"));
            };
            text.push(' ');
            text.push_str(l.text);
            self.pos += 1;
        }
        let inner = text.trim().trim_start_matches('[').trim_end_matches(']');
        Ok(Node::Seq(
            inner
                .split(',')
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .map(scalar)
                .collect(),
        ))
    }

    fn to_matrix(&self, node: Node, number: usize) -> Result<Node, CalibrateError> {
        let Node::Map(m) = node else {
            return Err(self.err(number, "opencv-matrix without rows, cols, dt and data"));
        };
        matrix_from_fields(&m)
            .map(Node::Matrix)
            .map_err(|e| self.err(number, e))
    }
}

fn split_key(text: &str) -> Option<(&str, &str)> {
    let (k, r) = text.split_once(':')?;
    // "key:value" is not YAML; "key: value" or "key:" is.
    if !(r.is_empty() || r.starts_with([' ', '\t'])) {
        return None;
    }
    let k = k.trim().trim_matches('"');
    (!k.is_empty() && !k.contains(' ')).then_some((k, r))
}

fn matrix_from_fields(m: &[(String, Node)]) -> Result<Mat, String> {
    let get = |k: &str| m.iter().find(|e| e.0 == k).map(|e| &e.1);
    let dim = |k: &str| match get(k) {
        Some(Node::Number(v)) if *v >= 0.0 && v.fract() == 0.0 => Ok(*v as usize),
        Some(other) => Err(format!(
            "opencv-matrix {k}: expected a count, found {other:?}"
        )),
        None => Err(format!("opencv-matrix without {k}")),
    };
    let (rows, cols) = (dim("rows")?, dim("cols")?);
    let data = match get("data") {
        Some(Node::Seq(items)) => items
            .iter()
            .enumerate()
            .map(|(i, n)| match n {
                Node::Number(v) => Ok(*v),
                other => Err(format!(
                    "opencv-matrix data item {}: not a number: {other:?}",
                    i + 1
                )),
            })
            .collect::<Result<Vec<f64>, String>>()?,
        Some(Node::Text(t)) => {
            numbers(t).map_err(|w| format!("opencv-matrix data: \"{w}\" is not a number"))?
        }
        Some(Node::Number(v)) => vec![*v],
        _ => return Err("opencv-matrix without data".into()),
    };
    if data.len() != rows * cols {
        return Err(format!(
            "opencv-matrix is {rows}x{cols} but has {} values",
            data.len()
        ));
    }
    Ok(Mat { rows, cols, data })
}

fn numbers(text: &str) -> Result<Vec<f64>, String> {
    text.split_whitespace()
        .map(|w| w.parse::<f64>().map_err(|_| w.to_string()))
        .collect()
}

fn parse_yaml(text: &str, file: &Path) -> Result<Storage, CalibrateError> {
    let mut lines = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let t = strip_comment(raw).trim_end();
        let body = t.trim_start();
        if body.is_empty() || body.starts_with('%') || body == "---" || body == "..." {
            continue;
        }
        if raw.contains('\t') && raw.trim_start().len() < raw.len() && raw.starts_with('\t') {
            return Err(CalibrateError::Parse {
                file: file.to_path_buf(),
                line: i + 1,
                message: "tab used for indentation".into(),
            });
        }
        lines.push(Line {
            indent: t.len() - body.len(),
            text: body,
            number: i + 1,
        });
    }
    let indent = lines.first().map_or(0, |l| l.indent);
    let mut y = Yaml {
        lines,
        pos: 0,
        file,
    };
    let entries = y.map(indent)?;
    if let Some(l) = y.lines.get(y.pos) {
        return Err(y.err(l.number, "unexpected line (indentation)"));
    }
    Ok(Storage {
        file: file.to_path_buf(),
        entries,
    })
}

fn parse_xml(text: &str, file: &Path) -> Result<Storage, CalibrateError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| CalibrateError::Format {
        file: file.to_path_buf(),
        message: format!("not well-formed XML: {e}"),
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "opencv_storage" {
        return Err(CalibrateError::Format {
            file: file.to_path_buf(),
            message: format!(
                "root element is <{}>, expected <opencv_storage>",
                root.tag_name().name()
            ),
        });
    }
    let line_of = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row as usize;
    fn node_of(n: roxmltree::Node) -> Result<Node, String> {
        let children: Vec<_> = n.children().filter(|c| c.is_element()).collect();
        if n.attribute("type_id") == Some("opencv-matrix") {
            let fields: Vec<(String, Node)> = children
                .iter()
                .map(|c| {
                    let t = c.text().unwrap_or("").trim();
                    let v = if c.tag_name().name() == "data" || c.tag_name().name() == "dt" {
                        Node::Text(t.to_string())
                    } else {
                        scalar(t)
                    };
                    (c.tag_name().name().to_string(), v)
                })
                .collect();
            return matrix_from_fields(&fields).map(Node::Matrix);
        }
        if !children.is_empty() {
            // `_` elements are sequence items.
            if children.iter().all(|c| c.tag_name().name() == "_") {
                return children
                    .iter()
                    .map(|c| node_of(*c))
                    .collect::<Result<_, _>>()
                    .map(Node::Seq);
            }
            return children
                .iter()
                .map(|c| Ok((c.tag_name().name().to_string(), node_of(*c)?)))
                .collect::<Result<_, String>>()
                .map(Node::Map);
        }
        let t = n.text().unwrap_or("").trim();
        let words: Vec<&str> = t.split_whitespace().collect();
        if words.len() > 1 {
            if let Ok(v) = numbers(t) {
                return Ok(Node::Seq(v.into_iter().map(Node::Number).collect()));
            }
            return Ok(Node::Seq(words.into_iter().map(scalar).collect()));
        }
        Ok(scalar(t))
    }
    let mut entries = Vec::new();
    for c in root.children().filter(|c| c.is_element()) {
        let line = line_of(c);
        let node = node_of(c).map_err(|message| CalibrateError::Parse {
            file: file.to_path_buf(),
            line,
            message: format!("<{}>: {message}", c.tag_name().name()),
        })?;
        entries.push((c.tag_name().name().to_string(), node, line));
    }
    Ok(Storage {
        file: file.to_path_buf(),
        entries,
    })
}

/// An imported OpenCV calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Imported {
    /// The camera parameters (validated by [`BrownCamera::new`]).
    pub params: BrownParams,
    /// `image_width`, `image_height` when a file states them.
    pub image_size: Option<(u32, u32)>,
}

/// Options of [`import`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImportOptions {
    /// Millimetres per world unit of the files (1 for mm, 10 for cm, 1000 for m): `tvec` is
    /// multiplied by it.
    pub world_unit_mm: f64,
    /// Which row of `extrinsic_parameters` to use when the files have no `rvec` / `tvec`
    /// (0-based view number).
    pub view: Option<usize>,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            world_unit_mm: 1.0,
            view: None,
        }
    }
}

/// Imports an OpenCV calibration from one or more storage files (see the module
/// documentation). A key found in several files is taken from the first.
pub fn import(files: &[PathBuf], opts: &ImportOptions) -> Result<Imported, CalibrateError> {
    let stores = files
        .iter()
        .map(|f| read_file(f))
        .collect::<Result<Vec<_>, _>>()?;
    let names = files
        .iter()
        .map(|f| f.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    let first = files.first().cloned().unwrap_or_default();
    let missing = |what: &str| CalibrateError::Format {
        file: first.clone(),
        message: format!("no {what} in {names}"),
    };
    let find = |keys: &[&'static str]| -> Option<(&Storage, &'static str, Mat)> {
        for s in &stores {
            for k in keys {
                if let Some(m) = s.matrix(k) {
                    return Some((s, *k, m));
                }
            }
        }
        None
    };
    let bad = |s: &Storage, key: &str, message: String| CalibrateError::Parse {
        file: s.file.clone(),
        line: s.line(key),
        message: format!("{key}: {message}"),
    };

    let (s, key, k) = find(&["camera_matrix", "cameraMatrix", "intrinsic_matrix", "K"])
        .ok_or_else(|| missing("camera_matrix"))?;
    if (k.rows, k.cols) != (3, 3) {
        return Err(bad(
            s,
            key,
            format!("expected a 3x3 matrix, found {}x{}", k.rows, k.cols),
        ));
    }
    let kd = &k.data;
    if kd.iter().any(|v| !v.is_finite()) {
        return Err(bad(s, key, "not all entries are finite numbers".into()));
    }
    if kd[1].abs() > 1e-9 * kd[0].abs()
        || kd[3] != 0.0
        || kd[6] != 0.0
        || kd[7] != 0.0
        || kd[8] != 1.0
    {
        return Err(bad(
            s,
            key,
            "expected [fx 0 cx; 0 fy cy; 0 0 1] (skew is not supported)".into(),
        ));
    }

    let (dist, dist_keys) = match find(&[
        "distortion_coefficients",
        "distCoeffs",
        "dist_coeffs",
        "D",
    ]) {
        Some((s, key, d)) => {
            if d.data.iter().any(|v| !v.is_finite()) {
                return Err(bad(
                    s,
                    key,
                    "not all coefficients are finite numbers".into(),
                ));
            }
            if d.data.len() < 4 {
                return Err(bad(
                    s,
                    key,
                    format!(
                        "expected 4 or 5 coefficients (k1 k2 p1 p2 [k3]), found {}",
                        d.data.len()
                    ),
                ));
            }
            if d.data.len() > 5 && d.data[5..].iter().any(|v| *v != 0.0) {
                return Err(bad(
                    s,
                    key,
                    format!(
                        "{} coefficients with non-zero terms beyond k3 (rational or thin-prism model): only k1 k2 p1 p2 k3 are supported",
                        d.data.len()
                    ),
                ));
            }
            let mut c = [0.0; 5];
            for (i, v) in d.data.iter().take(5).enumerate() {
                c[i] = *v;
            }
            (c, true)
        }
        None => ([0.0; 5], false),
    };
    if !dist_keys {
        return Err(missing("distortion_coefficients"));
    }

    let three = |s: &Storage, key: &str, m: &Mat| -> Result<[f64; 3], CalibrateError> {
        if m.data.len() != 3 || m.data.iter().any(|v| !v.is_finite()) {
            return Err(bad(
                s,
                key,
                format!("expected 3 finite numbers, found {} values", m.data.len()),
            ));
        }
        Ok([m.data[0], m.data[1], m.data[2]])
    };
    let rvec = match find(&["rvec", "rotation_vector"]) {
        Some((s, key, m)) => Some(three(s, key, &m)?),
        None => match find(&["R", "rotation_matrix"]) {
            Some((s, key, m)) => {
                if (m.rows, m.cols) != (3, 3) {
                    return Err(bad(
                        s,
                        key,
                        format!("expected a 3x3 rotation, found {}x{}", m.rows, m.cols),
                    ));
                }
                let r = Matrix3::from_row_slice(&m.data);
                if (r * r.transpose() - Matrix3::identity()).norm() > 1e-6 || r.determinant() < 0.0
                {
                    return Err(bad(s, key, "not a rotation matrix".into()));
                }
                Some(rvec_from_rotation(&r))
            }
            None => None,
        },
    };
    let tvec = match find(&["tvec", "translation_vector", "T"]) {
        Some((s, key, m)) => Some(three(s, key, &m)?),
        None => None,
    };
    let (rvec, tvec) =
        match (rvec, tvec, opts.view) {
            (Some(r), Some(t), _) => (r, t),
            (None, None, Some(view)) => {
                let (s, key, m) = find(&["extrinsic_parameters"])
                    .ok_or_else(|| missing("rvec / tvec or extrinsic_parameters"))?;
                if m.cols != 6 || view >= m.rows {
                    return Err(bad(
                        s,
                        key,
                        format!(
                            "has {} views of {} values, view {view} asked (0-based, 6 values each)",
                            m.rows, m.cols
                        ),
                    ));
                }
                let row = &m.data[view * 6..view * 6 + 6];
                ([row[0], row[1], row[2]], [row[3], row[4], row[5]])
            }
            (None, None, None) => return Err(missing(
                "extrinsics (rvec and tvec, or R and tvec; or pass a view of extrinsic_parameters)",
            )),
            (None, Some(_), _) => return Err(missing("rvec (or R)")),
            (Some(_), None, _) => return Err(missing("tvec")),
        };
    let size = stores.iter().find_map(|s| {
        let (w, h) = (s.number("image_width")?, s.number("image_height")?);
        (w >= 1.0 && h >= 1.0 && w.fract() == 0.0 && h.fract() == 0.0)
            .then_some((w as u32, h as u32))
    });
    if !(opts.world_unit_mm.is_finite() && opts.world_unit_mm > 0.0) {
        return Err(CalibrateError::Format {
            file: first,
            message: format!(
                "world unit must be a positive number of mm, found {}",
                opts.world_unit_mm
            ),
        });
    }
    let params = BrownParams {
        fx: kd[0],
        fy: kd[4],
        cx: kd[2],
        cy: kd[5],
        k1: dist[0],
        k2: dist[1],
        p1: dist[2],
        p2: dist[3],
        k3: dist[4],
        rvec,
        tvec: tvec.map(|v| v * opts.world_unit_mm),
    };
    BrownCamera::new(params).map_err(|e| CalibrateError::Format {
        file: first,
        message: e.to_string(),
    })?;
    Ok(Imported {
        params,
        image_size: size,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const INTR_XML: &str = r#"<?xml version="1.0"?>
<opencv_storage>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1.7433e+03 0. 9.3418e+02 0. 1.7361e+03 4.4455e+02 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    -0.0665 0.0213 0.0012 -0.0004 0.</data></distortion_coefficients>
</opencv_storage>
"#;

    const EXTR_XML: &str = r#"<?xml version="1.0"?>
<opencv_storage>
<rvec>1.759 0.467 -0.331</rvec>
<tvec>-525.89 45.41 986.72</tvec>
</opencv_storage>
"#;

    #[test]
    fn yaml_of_opencv_sample_parses() {
        let Some(dir) = crate::reference_data::data_dir("opencv-chessboard") else {
            return;
        };
        let s = read_file(&dir.join("left_intrinsics.yml")).unwrap();
        let k = s.matrix("camera_matrix").unwrap();
        assert_eq!((k.rows, k.cols), (3, 3));
        assert!((k.data[0] - 535.915_733_961_632).abs() < 1e-9);
        assert_eq!(s.matrix("extrinsic_parameters").unwrap().rows, 13);
        assert_eq!(s.number("image_width"), Some(640.0));
        let l = read_file(&dir.join("calibration.yml")).unwrap();
        assert_eq!(l.strings("images").len(), 13);
        let imp = import(
            &[dir.join("left_intrinsics.yml")],
            &ImportOptions {
                world_unit_mm: 1000.0,
                view: Some(0),
            },
        )
        .unwrap();
        assert_eq!(imp.image_size, Some((640, 480)));
        assert!((imp.params.tvec[2] - 399.702_069_499).abs() < 1e-6);
        let e = import(
            &[dir.join("left_intrinsics.yml")],
            &ImportOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("no extrinsics"), "{e}");
    }

    #[test]
    fn separate_xml_files_import() {
        let d = tempfile::tempdir().unwrap();
        let (i, e) = (d.path().join("intr.xml"), d.path().join("extr.xml"));
        std::fs::write(&i, INTR_XML).unwrap();
        std::fs::write(&e, EXTR_XML).unwrap();
        let imp = import(
            &[i.clone(), e.clone()],
            &ImportOptions {
                world_unit_mm: 10.0,
                view: None,
            },
        )
        .unwrap();
        assert_eq!(imp.params.fx, 1743.3);
        assert_eq!(imp.params.k1, -0.0665);
        assert_eq!(imp.params.rvec, [1.759, 0.467, -0.331]);
        assert!((imp.params.tvec[2] - 9867.2).abs() < 1e-9);
        // Missing extrinsics, bad matrices: errors naming file and line.
        let msg = import(std::slice::from_ref(&i), &ImportOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("intr.xml") && msg.contains("no extrinsics"),
            "{msg}"
        );
        std::fs::write(&i, INTR_XML.replace("<rows>3</rows>", "<rows>2</rows>")).unwrap();
        let msg = import(&[i.clone(), e.clone()], &ImportOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("intr.xml:3:") && msg.contains("is 2x3 but has 9 values"),
            "{msg}"
        );
        std::fs::write(&i, INTR_XML.replace("0.0213", "abc")).unwrap();
        let msg = import(&[i, e], &ImportOptions::default())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("\"abc\" is not a number"), "{msg}");
    }

    #[test]
    fn yaml_errors_name_the_line() {
        let f = Path::new("c.yml");
        let good = "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 500., 0., 320., 0.,\n       500., 240., 0., 0., 1. ]\nrvec: [0.1, 0.2, 0.3]\n";
        let s = parse(good, f).unwrap();
        assert_eq!(s.matrix("camera_matrix").unwrap().data[4], 500.0);
        assert_eq!(s.matrix("rvec").unwrap().data, vec![0.1, 0.2, 0.3]);
        let e = parse(&good.replace("rows: 3", "rows: 4"), f)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "c.yml:3: opencv-matrix is 4x3 but has 9 values");
        let e = parse(&good.replace("1. ]", "1."), f)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("c.yml:7: unterminated sequence"), "{e}");
        let e = parse("a: 1\nb 2\n", f).unwrap_err().to_string();
        assert!(e.starts_with("c.yml:2: expected \"key: value\""), "{e}");
        let e = parse(&good.replace("500., 240.", "500., x"), f)
            .unwrap_err()
            .to_string();
        assert!(e.contains("c.yml:3:") && e.contains("not a number"), "{e}");
    }
}
