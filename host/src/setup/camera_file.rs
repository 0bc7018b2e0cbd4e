//! Camera calibration files: reading and writing [`CameraParams`] (Tsai or pinhole +
//! Brown-Conrady).
//!
//! Two formats are supported, chosen by file extension in [`load_camera`]:
//!
//! * **Native TOML** (`.toml`). The key `model` names the camera model: `"tsai"` or `"brown"`.
//!   A file without `model` is a Tsai file (the form of the first releases, e.g. the files of
//!   `luts/demo/`). A Tsai file holds exactly the serde form of [`TsaiParams`]: top-level keys
//!   `f kappa1 cx cy sx tx ty tz rx ry rz` and a `[sensor]` table `ncx nfx dx dy dpx dpy`.
//!   [`write_toml`] writes `model` and puts a comment header above it stating the units and
//!   conventions:
//!
//!   ```toml
//!   # freespace camera calibration: Tsai's camera model, Willson's conventions.
//!   # ...
//!   model = "tsai"
//!   f = 4.2
//!   kappa1 = 0.006
//!   cx = 381.0
//!   cy = 290.0
//!   sx = 1.05
//!   tx = 500.0
//!   ty = -2000.0
//!   tz = 25000.0
//!   rx = 2.1
//!   ry = -0.7
//!   rz = -0.3
//!
//!   [sensor]
//!   ncx = 800.0
//!   nfx = 768.0
//!   dx = 0.005
//!   dy = 0.005
//!   dpx = 0.0052083333333
//!   dpy = 0.005
//!   ```
//!
//!   A Brown file holds the serde form of [`BrownParams`] (OpenCV's conventions; `fx fy cx cy`
//!   in pixels, `rvec` a Rodrigues vector in radians, `tvec` in mm):
//!
//!   ```toml
//!   model = "brown"
//!   fx = 535.9
//!   fy = 535.9
//!   cx = 342.3
//!   cy = 235.6
//!   k1 = -0.266
//!   k2 = -0.0386
//!   p1 = 0.00178
//!   p2 = -0.000281
//!   k3 = 0.238
//!   rvec = [0.1687, 0.2757, 0.0135]
//!   tvec = [-75.2, -109.0, 399.7]
//!   ```
//!
//! * **Tsai XML** (`.xml`), the schema of the PETS 2009 and EPFL calibrations:
//!
//!   ```xml
//!   <Camera name="Example_01">
//!     <Geometry width="768" height="576" ncx="800" nfx="768" dx="0.005" dy="0.005"
//!               dpx="0.0052083333333" dpy="0.005"/>
//!     <Intrinsic focal="4.2" kappa1="0.006" cx="381" cy="290" sx="1.05"/>
//!     <Extrinsic tx="500" ty="-2000" tz="25000" rx="2.1" ry="-0.7" rz="-0.3"/>
//!   </Camera>
//!   ```
//!
//!   The XML file also carries the image size (`width`, `height` of `<Geometry>`), which the
//!   native file does not.
//!
//! Units in both: millimetres for `f`, the sensor spacings and the translation; pixels for
//! `cx, cy`; 1/mm² for `kappa1`; radians for the roll-pitch-yaw angles `rx, ry, rz`
//! (`R = Rz(rz) Ry(ry) Rx(rx)`, world to camera `R p + T`). See [`freespace_core::camera`].
//!
//! Every reader validates the parameters with [`Camera::new`]. Every error is a
//! [`CalibError`] whose `Display` is one line naming the file, the field and what was expected.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use freespace_core::camera::{BrownParams, Camera, CameraError, CameraParams, Sensor, TsaiParams};
use serde::{Deserialize, Serialize};

/// Why a calibration file could not be read or written. `Display` is a single line that starts
/// with the file's path.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// The file could not be read.
    #[error("{}: cannot read the file: {source}", .file.display())]
    Read {
        /// The file.
        file: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The file could not be written.
    #[error("{}: cannot write the file: {source}", .file.display())]
    Write {
        /// The file.
        file: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// The extension is neither `.toml` nor `.xml`.
    #[error(
        "{}: unknown calibration format {}, expected a .toml (native) or .xml (Tsai XML) file",
        .file.display(),
        match .extension { Some(e) => format!("\".{e}\""), None => "(no extension)".to_string() }
    )]
    UnknownFormat {
        /// The file.
        file: PathBuf,
        /// Its extension, if any.
        extension: Option<String>,
    },
    /// The native TOML file is malformed (syntax, missing or unknown key, wrong type).
    #[error("{}: {message}", .file.display())]
    Toml {
        /// The file.
        file: PathBuf,
        /// toml's message (it names the key), with the line and column where known.
        message: String,
    },
    /// The XML file is not well-formed XML.
    #[error("{}: not well-formed XML: {message}", .file.display())]
    Xml {
        /// The file.
        file: PathBuf,
        /// roxmltree's message, with the position.
        message: String,
    },
    /// The XML root element is not `<Camera>`.
    #[error("{}: root element is <{found}>, expected <Camera>", .file.display())]
    WrongRoot {
        /// The file.
        file: PathBuf,
        /// The name of the root element found.
        found: String,
    },
    /// A required child element of `<Camera>` is missing.
    #[error("{}: missing element <{element}> inside <Camera>", .file.display())]
    MissingElement {
        /// The file.
        file: PathBuf,
        /// The missing element.
        element: &'static str,
    },
    /// A child element of `<Camera>` appears more than once.
    #[error("{}: element <{element}> appears {count} times inside <Camera>, expected once", .file.display())]
    DuplicateElement {
        /// The file.
        file: PathBuf,
        /// The repeated element.
        element: &'static str,
        /// How many times it appears.
        count: usize,
    },
    /// A required attribute is missing.
    #[error("{}: <{element}> attribute \"{attribute}\": missing", .file.display())]
    MissingAttribute {
        /// The file.
        file: PathBuf,
        /// The element.
        element: &'static str,
        /// The missing attribute.
        attribute: &'static str,
    },
    /// An attribute's value is not of the expected kind (a finite number, a positive integer).
    #[error(
        "{}: <{element}> attribute \"{attribute}\": expected {expected}, found \"{found}\"",
        .file.display()
    )]
    BadValue {
        /// The file.
        file: PathBuf,
        /// The element.
        element: &'static str,
        /// The attribute.
        attribute: &'static str,
        /// What was expected, e.g. "a number".
        expected: &'static str,
        /// The attribute's text.
        found: String,
    },
    /// The parameters were read but do not make a usable camera (e.g. `f <= 0`).
    #[error("{}: {source}", .file.display())]
    Camera {
        /// The file.
        file: PathBuf,
        /// What [`Camera::new`] rejected.
        source: CameraError,
    },
    /// The calibration is of a model the operation cannot handle (e.g. a Brown camera
    /// written as Tsai XML).
    #[error("{}: {message}", .file.display())]
    WrongModel {
        /// The file.
        file: PathBuf,
        /// What was expected and found.
        message: String,
    },
}

/// The content of a Tsai XML calibration: the camera's name, its parameters and the image
/// size from `<Geometry>`.
#[derive(Debug, Clone, PartialEq)]
pub struct TsaiXml {
    /// The `name` attribute of `<Camera>` (the file stem when the attribute is absent).
    pub name: String,
    /// The Tsai parameters.
    pub params: TsaiParams,
    /// Image width in pixels (`<Geometry width>`).
    pub width: u32,
    /// Image height in pixels (`<Geometry height>`).
    pub height: u32,
}

/// A calibration loaded by [`load_camera`], in either format, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedCamera {
    /// The camera's name: the XML `name` attribute, or the file stem for a TOML file.
    pub name: String,
    /// The parameters, of either model.
    pub params: CameraParams,
    /// The camera built from `params`.
    pub camera: Camera,
    /// The image size `(width, height)` when the file states it (Tsai XML), `None` for TOML.
    pub image_size: Option<(u32, u32)>,
}

/// Loads a calibration file, choosing the format by extension: `.toml` (native) or `.xml`
/// (Tsai XML), case-insensitive. Any other extension is a [`CalibError::UnknownFormat`].
pub fn load_camera(path: &Path) -> Result<LoadedCamera, CalibError> {
    let extension = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match extension.as_deref() {
        Some("toml") => {
            let params = read_toml(path)?;
            Ok(LoadedCamera {
                name: file_stem(path),
                params,
                camera: validate(params, path)?,
                image_size: None,
            })
        }
        Some("xml") => {
            let xml = read_tsai_xml(path)?;
            let params = CameraParams::Tsai(xml.params);
            Ok(LoadedCamera {
                name: xml.name,
                params,
                camera: validate(params, path)?,
                image_size: Some((xml.width, xml.height)),
            })
        }
        _ => Err(CalibError::UnknownFormat {
            file: path.to_path_buf(),
            extension: path.extension().map(|e| e.to_string_lossy().into_owned()),
        }),
    }
}

/// Reads and validates a native TOML calibration file.
pub fn read_toml(path: &Path) -> Result<CameraParams, CalibError> {
    parse_toml(&read_text(path)?, path)
}

/// Only the `model` key of a native file, to choose the model before reading the rest.
#[derive(Deserialize)]
struct ModelProbe {
    model: Option<String>,
}

/// The native Tsai form: [`TsaiParams`] plus the optional `model = "tsai"`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TsaiFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    model: Option<String>,
    f: f64,
    kappa1: f64,
    cx: f64,
    cy: f64,
    sx: f64,
    tx: f64,
    ty: f64,
    tz: f64,
    rx: f64,
    ry: f64,
    rz: f64,
    sensor: Sensor,
}

/// The native Brown form: `model = "brown"` plus [`BrownParams`].
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BrownFile {
    model: String,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    k1: f64,
    k2: f64,
    p1: f64,
    p2: f64,
    k3: f64,
    rvec: [f64; 3],
    tvec: [f64; 3],
}

/// Parses and validates the text of a native TOML calibration of either model (chosen by the
/// `model` key, Tsai when absent); `file` names it in errors.
pub fn parse_toml(text: &str, file: &Path) -> Result<CameraParams, CalibError> {
    let toml_err = |e: toml::de::Error| CalibError::Toml {
        file: file.to_path_buf(),
        message: toml_error_line(text, &e),
    };
    let probe: ModelProbe = toml::from_str(text).map_err(toml_err)?;
    let params = match probe.model.as_deref() {
        None | Some("tsai") => {
            let t: TsaiFile = toml::from_str(text).map_err(toml_err)?;
            CameraParams::Tsai(TsaiParams {
                sensor: t.sensor,
                f: t.f,
                kappa1: t.kappa1,
                cx: t.cx,
                cy: t.cy,
                sx: t.sx,
                tx: t.tx,
                ty: t.ty,
                tz: t.tz,
                rx: t.rx,
                ry: t.ry,
                rz: t.rz,
            })
        }
        Some("brown") => {
            let b: BrownFile = toml::from_str(text).map_err(toml_err)?;
            CameraParams::Brown(BrownParams {
                fx: b.fx,
                fy: b.fy,
                cx: b.cx,
                cy: b.cy,
                k1: b.k1,
                k2: b.k2,
                p1: b.p1,
                p2: b.p2,
                k3: b.k3,
                rvec: b.rvec,
                tvec: b.tvec,
            })
        }
        Some(other) => {
            let line = text
                .lines()
                .position(|l| l.trim_start().starts_with("model"))
                .map_or_else(String::new, |i| format!("line {}: ", i + 1));
            return Err(CalibError::Toml {
                file: file.to_path_buf(),
                message: format!(
                    "{line}unknown camera model \"{other}\" (key \"model\"), expected \"tsai\" or \"brown\""
                ),
            });
        }
    };
    validate(params, file)?;
    Ok(params)
}

/// The native TOML text for `params`, with `model` and a comment header stating units and
/// conventions. `name`, when given, is recorded in the header (the format has no name key).
pub fn toml_string(params: &CameraParams, name: Option<&str>) -> String {
    let mut out = String::new();
    let header = match params {
        CameraParams::Tsai(_) => {
            "# freespace camera calibration: Tsai's camera model, Willson's conventions.\n"
        }
        CameraParams::Brown(_) => {
            "# freespace camera calibration: pinhole + Brown-Conrady model, OpenCV's conventions.\n"
        }
    };
    out.push_str(header);
    if let Some(name) = name {
        // Keep the header one comment line even if the name holds a line break.
        let name: String = name.chars().filter(|c| !c.is_control()).collect();
        let _ = writeln!(out, "# Camera: {name}");
    }
    let body = match params {
        CameraParams::Tsai(p) => {
            out.push_str(
                "# Units: f, sensor spacings (dx dy dpx dpy) and translation (tx ty tz) in mm;\n\
                 # cx, cy in pixels; kappa1 in 1/mm^2; rx, ry, rz in radians.\n\
                 # World to camera: R p + T with R = Rz(rz) Ry(ry) Rx(rx) (roll-pitch-yaw).\n\
                 # Distortion from the distorted side: Xu = Xd (1 + kappa1 Rd^2), Yu likewise.\n\
                 # Image: Xf = sx Xd / dpx + cx, Yf = Yd / dpy + cy, with dpx = dx ncx / nfx.\n\n",
            );
            toml::to_string(&TsaiFile {
                model: Some("tsai".into()),
                f: p.f,
                kappa1: p.kappa1,
                cx: p.cx,
                cy: p.cy,
                sx: p.sx,
                tx: p.tx,
                ty: p.ty,
                tz: p.tz,
                rx: p.rx,
                ry: p.ry,
                rz: p.rz,
                sensor: p.sensor,
            })
        }
        CameraParams::Brown(p) => {
            out.push_str(
                "# Units: fx, fy, cx, cy in pixels; k1 k2 p1 p2 k3 on normalised coordinates;\n\
                 # rvec a Rodrigues vector (axis * angle, radians); tvec in mm.\n\
                 # World to camera: R(rvec) p + tvec; x = X/Z, y = Y/Z, r^2 = x^2 + y^2,\n\
                 # xd = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2), yd likewise;\n\
                 # u = fx xd + cx, v = fy yd + cy.\n\n",
            );
            toml::to_string(&BrownFile {
                model: "brown".into(),
                fx: p.fx,
                fy: p.fy,
                cx: p.cx,
                cy: p.cy,
                k1: p.k1,
                k2: p.k2,
                p1: p.p1,
                p2: p.p2,
                k3: p.k3,
                rvec: p.rvec,
                tvec: p.tvec,
            })
        }
    };
    // Serialising plain f64 fields cannot fail; fall back to a message rather than panic.
    match body {
        Ok(body) => out.push_str(&body),
        Err(e) => {
            let _ = writeln!(out, "# serialisation failed: {e}");
        }
    }
    out
}

/// Writes `params` as a native TOML calibration file (see [`toml_string`]).
pub fn write_toml(
    path: &Path,
    params: &CameraParams,
    name: Option<&str>,
) -> Result<(), CalibError> {
    write_text(path, &toml_string(params, name))
}

/// Reads and validates a Tsai XML calibration file.
pub fn read_tsai_xml(path: &Path) -> Result<TsaiXml, CalibError> {
    parse_tsai_xml(&read_text(path)?, path)
}

/// Parses and validates the text of a Tsai XML calibration; `file` names it in errors and
/// gives the default camera name (its stem) when `<Camera>` has no `name` attribute.
///
/// Unknown elements and attributes are ignored; each of `<Geometry>`, `<Intrinsic>` and
/// `<Extrinsic>` must appear exactly once, with all of its attributes.
pub fn parse_tsai_xml(text: &str, file: &Path) -> Result<TsaiXml, CalibError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| CalibError::Xml {
        file: file.to_path_buf(),
        message: e.to_string(),
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "Camera" {
        return Err(CalibError::WrongRoot {
            file: file.to_path_buf(),
            found: root.tag_name().name().to_string(),
        });
    }
    let x = XmlReader { file };
    let geometry = x.child(root, "Geometry")?;
    let intrinsic = x.child(root, "Intrinsic")?;
    let extrinsic = x.child(root, "Extrinsic")?;

    let width = x.size(geometry, "Geometry", "width")?;
    let height = x.size(geometry, "Geometry", "height")?;
    let g = |a| x.number(geometry, "Geometry", a);
    let sensor = Sensor {
        ncx: g("ncx")?,
        nfx: g("nfx")?,
        dx: g("dx")?,
        dy: g("dy")?,
        dpx: g("dpx")?,
        dpy: g("dpy")?,
    };
    let i = |a| x.number(intrinsic, "Intrinsic", a);
    let e = |a| x.number(extrinsic, "Extrinsic", a);
    let params = TsaiParams {
        sensor,
        f: i("focal")?,
        kappa1: i("kappa1")?,
        cx: i("cx")?,
        cy: i("cy")?,
        sx: i("sx")?,
        tx: e("tx")?,
        ty: e("ty")?,
        tz: e("tz")?,
        rx: e("rx")?,
        ry: e("ry")?,
        rz: e("rz")?,
    };
    validate(CameraParams::Tsai(params), file)?;
    let name = root
        .attribute("name")
        .map(str::to_string)
        .unwrap_or_else(|| file_stem(file));
    Ok(TsaiXml {
        name,
        params,
        width,
        height,
    })
}

/// The Tsai XML text for a calibration (the schema [`parse_tsai_xml`] reads). Numbers are
/// written in the shortest form that reads back to the same `f64`, so a round trip is exact.
pub fn tsai_xml_string(xml: &TsaiXml) -> String {
    let p = &xml.params;
    let s = &p.sensor;
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(out, "<Camera name=\"{}\">", escape_attr(&xml.name));
    let _ = writeln!(
        out,
        "\t<Geometry width=\"{}\" height=\"{}\" ncx=\"{:e}\" nfx=\"{:e}\" dx=\"{:e}\" dy=\"{:e}\" dpx=\"{:e}\" dpy=\"{:e}\"/>",
        xml.width, xml.height, s.ncx, s.nfx, s.dx, s.dy, s.dpx, s.dpy
    );
    let _ = writeln!(
        out,
        "\t<Intrinsic focal=\"{:e}\" kappa1=\"{:e}\" cx=\"{:e}\" cy=\"{:e}\" sx=\"{:e}\"/>",
        p.f, p.kappa1, p.cx, p.cy, p.sx
    );
    let _ = writeln!(
        out,
        "\t<Extrinsic tx=\"{:e}\" ty=\"{:e}\" tz=\"{:e}\" rx=\"{:e}\" ry=\"{:e}\" rz=\"{:e}\"/>",
        p.tx, p.ty, p.tz, p.rx, p.ry, p.rz
    );
    out.push_str("</Camera>\n");
    out
}

/// Writes a Tsai XML calibration file (see [`tsai_xml_string`]).
pub fn write_tsai_xml(path: &Path, xml: &TsaiXml) -> Result<(), CalibError> {
    write_text(path, &tsai_xml_string(xml))
}

/// One line for a toml deserialisation error: toml's message and, when the error points into
/// the text, its line and column, plus the key when the error points at a `key = value`
/// line's value (toml's type and range messages do not name it).
pub(crate) fn toml_error_line(text: &str, err: &toml::de::Error) -> String {
    let message = err.message().trim().replace('\n', " ");
    let Some(span) = err.span() else {
        return message;
    };
    // A missing key of the top-level table points at the start of the document: no location.
    if span.start == 0 && message.starts_with("missing field") {
        return message;
    }
    let (line, column) = line_column(text, span.start);
    let key = key_at(text, span.start)
        .map(|k| format!(" (key \"{k}\")"))
        .unwrap_or_default();
    format!("line {line}, column {column}{key}: {message}")
}

/// The key of the `key = value` line holding byte offset `at`, when `at` is in the value.
fn key_at(text: &str, at: usize) -> Option<&str> {
    let before = text.get(..at)?;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let head = &before[line_start..];
    let (key, _) = head.split_once('=')?;
    let key = key.trim();
    let bare = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '"' | ' ');
    (!key.is_empty() && !key.starts_with('#') && key.chars().all(bare)).then_some(key)
}

/// 1-based line and column (in characters) of byte offset `at` in `text`.
fn line_column(text: &str, at: usize) -> (usize, usize) {
    let at = at.min(text.len());
    let before = text.get(..at).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

fn validate(params: CameraParams, file: &Path) -> Result<Camera, CalibError> {
    Camera::new(params).map_err(|source| CalibError::Camera {
        file: file.to_path_buf(),
        source,
    })
}

fn read_text(path: &Path) -> Result<String, CalibError> {
    std::fs::read_to_string(path).map_err(|source| CalibError::Read {
        file: path.to_path_buf(),
        source,
    })
}

fn write_text(path: &Path, text: &str) -> Result<(), CalibError> {
    std::fs::write(path, text).map_err(|source| CalibError::Write {
        file: path.to_path_buf(),
        source,
    })
}

fn file_stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn escape_attr(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\n' => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            '\t' => out.push_str("&#9;"),
            c => out.push(c),
        }
    }
    out
}

/// Attribute access with errors that name the file, element and attribute.
struct XmlReader<'f> {
    file: &'f Path,
}

impl XmlReader<'_> {
    fn child<'a, 'i>(
        &self,
        parent: roxmltree::Node<'a, 'i>,
        element: &'static str,
    ) -> Result<roxmltree::Node<'a, 'i>, CalibError> {
        let mut found = parent
            .children()
            .filter(|n| n.is_element() && n.tag_name().name() == element);
        let first = found.next().ok_or_else(|| CalibError::MissingElement {
            file: self.file.to_path_buf(),
            element,
        })?;
        let more = found.count();
        if more > 0 {
            return Err(CalibError::DuplicateElement {
                file: self.file.to_path_buf(),
                element,
                count: more + 1,
            });
        }
        Ok(first)
    }

    fn text<'a>(
        &self,
        node: roxmltree::Node<'a, '_>,
        element: &'static str,
        attribute: &'static str,
    ) -> Result<&'a str, CalibError> {
        node.attribute(attribute)
            .ok_or_else(|| CalibError::MissingAttribute {
                file: self.file.to_path_buf(),
                element,
                attribute,
            })
    }

    fn bad(
        &self,
        element: &'static str,
        attribute: &'static str,
        expected: &'static str,
        found: &str,
    ) -> CalibError {
        CalibError::BadValue {
            file: self.file.to_path_buf(),
            element,
            attribute,
            expected,
            found: found.to_string(),
        }
    }

    fn number(
        &self,
        node: roxmltree::Node<'_, '_>,
        element: &'static str,
        attribute: &'static str,
    ) -> Result<f64, CalibError> {
        let text = self.text(node, element, attribute)?;
        let v: f64 = text
            .trim()
            .parse()
            .map_err(|_| self.bad(element, attribute, "a number", text))?;
        if !v.is_finite() {
            return Err(self.bad(element, attribute, "a finite number", text));
        }
        Ok(v)
    }

    /// An image dimension: a positive integer, also accepted in float notation ("7.68e+02")
    /// when its value is integral.
    fn size(
        &self,
        node: roxmltree::Node<'_, '_>,
        element: &'static str,
        attribute: &'static str,
    ) -> Result<u32, CalibError> {
        const EXPECTED: &str = "a positive integer";
        let text = self.text(node, element, attribute)?;
        let t = text.trim();
        if let Ok(v) = t.parse::<u32>() {
            return if v > 0 {
                Ok(v)
            } else {
                Err(self.bad(element, attribute, EXPECTED, text))
            };
        }
        match t.parse::<f64>() {
            Ok(v) if v >= 1.0 && v <= u32::MAX as f64 && v.fract() == 0.0 => Ok(v as u32),
            _ => Err(self.bad(element, attribute, EXPECTED, text)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use freespace_core::camera::{CameraModel, TsaiCamera};

    fn pets_dir() -> Option<PathBuf> {
        crate::reference_data::data_dir("pets2009-tsai-calib")
    }

    fn pets_files(dir: &Path) -> Vec<PathBuf> {
        (1..=8)
            .map(|i| dir.join(format!("View_{i:03}.xml")))
            .collect()
    }

    const EXAMPLE_01: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<Camera name="Example_01">
	<Geometry width="768" height="576" ncx="8.0000000000e+02" nfx="7.6800000000e+02" dx="5.0000000000e-03" dy="5.0000000000e-03" dpx="5.2083333333e-03" dpy="5.0000000000e-03"/>
	<Intrinsic focal="4.2000000000e+00" kappa1="6.0000000000e-03" cx="3.8100000000e+02" cy="2.9000000000e+02" sx="1.0500000000e+00"/>
	<Extrinsic tx="5.0000000000e+02" ty="-2.0000000000e+03" tz="2.5000000000e+04" rx="2.1000000000e+00" ry="-7.0000000000e-01" rz="-3.0000000000e-01"/>
 </Camera>
"#;

    fn example_01() -> TsaiXml {
        parse_tsai_xml(EXAMPLE_01, Path::new("Example_01.xml")).expect("embedded Example_01 parses")
    }

    #[test]
    fn parses_embedded_example_01() {
        let xml = example_01();
        assert_eq!(xml.name, "Example_01");
        assert_eq!((xml.width, xml.height), (768, 576));
        let p = xml.params;
        assert_eq!(p.sensor.ncx, 800.0);
        assert_eq!(p.sensor.dpx, 5.2083333333e-03);
        assert_eq!(p.f, 4.2);
        assert_eq!(p.kappa1, 6.0000000000e-03);
        assert_eq!(p.sx, 1.05);
        assert_eq!(p.tz, 2.5000000000e+04);
        assert_eq!(p.rz, -3.0000000000e-01);
    }

    #[test]
    fn parses_all_pets_files() {
        let Some(dir) = pets_dir() else { return };
        for path in pets_files(&dir) {
            let xml = read_tsai_xml(&path).unwrap_or_else(|e| panic!("{e}"));
            let stem = file_stem(&path);
            assert_eq!(xml.name, stem);
            assert!(
                xml.width == 768 || xml.width == 720,
                "{stem}: width {}",
                xml.width
            );
            assert_eq!(xml.height, 576);
            // The files are consistent with dpx = dx Ncx / Nfx.
            let s = xml.params.sensor;
            assert!((s.dpx - s.dx * s.ncx / s.nfx).abs() < 1e-12, "{stem}");
            let loaded = load_camera(&path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(loaded.params, CameraParams::Tsai(xml.params));
            assert_eq!(loaded.image_size, Some((xml.width, xml.height)));
        }
    }

    /// Every pixel of every PETS view that sees the floor projects back onto itself.
    #[test]
    fn pets_pixel_floor_round_trip() {
        let Some(dir) = pets_dir() else { return };
        for path in pets_files(&dir) {
            let xml = read_tsai_xml(&path).unwrap_or_else(|e| panic!("{e}"));
            let cam = TsaiCamera::new(xml.params).expect("validated");
            let (mut checked, mut above_horizon, mut outside_lens) = (0u64, 0u64, 0u64);
            let mut max_err = 0.0f64;
            let mut worst = (0, 0);
            for y in 0..xml.height {
                for x in 0..xml.width {
                    let (qx, qy) = (f64::from(x), f64::from(y));
                    let Some(ray) = cam.back_project([qx, qy].into()) else {
                        outside_lens += 1;
                        continue;
                    };
                    let Some(p) = ray.intersect_plane_z(0.0) else {
                        above_horizon += 1;
                        continue;
                    };
                    // The two steps above are pixel_to_plane's.
                    assert_eq!(cam.pixel_to_plane([qx, qy].into(), 0.0), Some(p));
                    let back = cam.project(p).unwrap_or_else(|| {
                        panic!(
                            "{}: pixel ({x}, {y}) -> floor {p:?} does not project",
                            xml.name
                        )
                    });
                    let err = (back.x - qx).hypot(back.y - qy);
                    if err > max_err || err.is_nan() {
                        max_err = err;
                        worst = (x, y);
                    }
                    checked += 1;
                }
            }
            eprintln!(
                "{}: {}x{} px, kappa1 {:e}: {checked} checked, {above_horizon} above the horizon, \
                 {outside_lens} outside the lens model's domain, max error {max_err:.3e} px at {worst:?}",
                xml.name, xml.width, xml.height, xml.params.kappa1
            );
            assert!(
                max_err <= 1e-6,
                "{}: round trip error {max_err:e} px at pixel {worst:?}",
                xml.name
            );
            assert_eq!(
                checked + above_horizon + outside_lens,
                u64::from(xml.width) * u64::from(xml.height)
            );
        }
    }

    #[test]
    fn xml_toml_xml_round_trip_is_exact() {
        let Some(dir) = pets_dir() else { return };
        let tmp = tempfile::tempdir().expect("tempdir");
        for path in pets_files(&dir) {
            let xml = read_tsai_xml(&path).unwrap_or_else(|e| panic!("{e}"));
            let toml_path = tmp.path().join(format!("{}.toml", xml.name));
            write_toml(&toml_path, &xml.params.into(), Some(&xml.name)).expect("write toml");
            let text = std::fs::read_to_string(&toml_path).expect("read back");
            assert!(text.starts_with("# freespace camera calibration"));
            assert!(text.contains("radians") && text.contains("mm"));
            let loaded = load_camera(&toml_path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(loaded.params, CameraParams::Tsai(xml.params));
            assert_eq!(loaded.name, xml.name);
            assert_eq!(loaded.image_size, None);
            let xml_path = tmp.path().join(format!("{}.xml", xml.name));
            let CameraParams::Tsai(params) = loaded.params else {
                panic!("a Tsai file loads as Tsai");
            };
            let again = TsaiXml {
                name: loaded.name,
                params,
                width: xml.width,
                height: xml.height,
            };
            write_tsai_xml(&xml_path, &again).expect("write xml");
            let back = read_tsai_xml(&xml_path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(back, xml);
        }
    }

    #[test]
    fn toml_form_is_the_serde_form() {
        let params = CameraParams::Tsai(example_01().params);
        let text = toml_string(&params, None);
        let table: toml::Table = toml::from_str(&text).expect("valid toml");
        let mut keys: Vec<&str> = table.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "cx", "cy", "f", "kappa1", "model", "rx", "ry", "rz", "sensor", "sx", "tx", "ty",
                "tz"
            ]
        );
        assert_eq!(table["model"].as_str(), Some("tsai"));
        let sensor = table["sensor"].as_table().expect("[sensor] table");
        let mut skeys: Vec<&str> = sensor.keys().map(String::as_str).collect();
        skeys.sort_unstable();
        assert_eq!(skeys, ["dpx", "dpy", "dx", "dy", "ncx", "nfx"]);
        assert_eq!(
            parse_toml(&text, Path::new("x.toml")).expect("parses"),
            params
        );
    }

    fn brown_example() -> BrownParams {
        BrownParams {
            fx: 535.915_733_961_632,
            fy: 535.915_733_961_632,
            cx: 342.283_154_733_083_73,
            cy: 235.570_829_097_881_73,
            k1: -0.266_372_609_096_606_8,
            k2: -0.038_588_898_922_304_65,
            p1: 0.001_783_194_704_285_296_4,
            p2: -0.000_281_221_004_411_154_7,
            k3: 0.238_391_530_808_784_86,
            rvec: [0.168_666_730_977, 0.275_671_953_837, 0.013_463_666_678],
            tvec: [-75.217_911_266_9, -108.959_439_26, 399.702_069_499],
        }
    }

    #[test]
    fn brown_toml_round_trip_is_exact() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let params = CameraParams::Brown(brown_example());
        let path = tmp.path().join("left.toml");
        write_toml(&path, &params, Some("left")).expect("write");
        let text = std::fs::read_to_string(&path).expect("read back");
        assert!(text.contains("model = \"brown\""), "{text}");
        let loaded = load_camera(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(loaded.params, params);
        assert_eq!(loaded.camera.model_name(), "brown");
        assert_eq!(loaded.camera.params(), params);
        // The loaded camera is usable through the one interface.
        let q = loaded
            .camera
            .project([50.0, 25.0, 0.0].into())
            .expect("in view");
        let p = loaded
            .camera
            .pixel_to_plane(q, 0.0)
            .expect("sees the plane");
        assert!((p - nalgebra::Point3::new(50.0, 25.0, 0.0)).norm() < 1e-6);
    }

    #[test]
    fn model_key_errors() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let d = tmp.path();
        let good = toml_string(&CameraParams::Brown(brown_example()), None);
        let msg = load_err(d, "m.toml", &good.replace("\"brown\"", "\"fisheye\""));
        assert!(
            msg.contains("unknown camera model \"fisheye\"") && msg.contains("line "),
            "{msg}"
        );
        let msg = load_err(d, "k.toml", &good.replace("\nk2 = ", "\nkappa2 = "));
        assert!(msg.contains("kappa2"), "{msg}");
        let msg = load_err(d, "f.toml", &good.replace("\nfx = ", "\nfx = -3.0 #"));
        assert!(
            msg.ends_with("camera parameter `fx` must be greater than zero"),
            "{msg}"
        );
        // A Tsai file without the model key (the first form) still loads.
        let tsai = toml_string(&example_01().params.into(), None).replace("model = \"tsai\"\n", "");
        let path = write(d, "old.toml", &tsai);
        assert_eq!(
            load_camera(&path).expect("loads").params,
            CameraParams::Tsai(example_01().params)
        );
    }

    #[test]
    fn xml_name_is_escaped_and_read_back() {
        let mut xml = example_01();
        xml.name = "a \"b\" <c> & d".to_string();
        let back = parse_tsai_xml(&tsai_xml_string(&xml), Path::new("n.xml")).expect("parses");
        assert_eq!(back, xml);
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write test file");
        path
    }

    fn load_err(dir: &Path, name: &str, text: &str) -> String {
        let path = write(dir, name, text);
        let e = load_camera(&path).expect_err("should fail");
        let msg = e.to_string();
        eprintln!("{msg}");
        assert!(!msg.contains('\n'), "one line: {msg}");
        assert!(
            msg.starts_with(&path.display().to_string()),
            "names the file: {msg}"
        );
        msg
    }

    #[test]
    fn xml_errors() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let d = tmp.path();

        let msg = load_err(d, "bad.xml", &EXAMPLE_01.replace("6.0000000000e-03", "abc"));
        assert!(
            msg.ends_with(
                "bad.xml: <Intrinsic> attribute \"kappa1\": expected a number, found \"abc\""
            ),
            "{msg}"
        );

        let msg = load_err(d, "inf.xml", &EXAMPLE_01.replace("3.8100000000e+02", "inf"));
        assert!(
            msg.contains("<Intrinsic> attribute \"cx\": expected a finite number, found \"inf\""),
            "{msg}"
        );
        let msg = load_err(d, "nan.xml", &EXAMPLE_01.replace("5.0000000000e+02", "NaN"));
        assert!(
            msg.contains("<Extrinsic> attribute \"tx\": expected a finite number"),
            "{msg}"
        );

        let msg = load_err(
            d,
            "noattr.xml",
            &EXAMPLE_01.replace(" sx=\"1.0500000000e+00\"", ""),
        );
        assert!(
            msg.contains("<Intrinsic> attribute \"sx\": missing"),
            "{msg}"
        );

        let no_extrinsic: String = EXAMPLE_01
            .lines()
            .filter(|l| !l.contains("<Extrinsic"))
            .collect::<Vec<_>>()
            .join("\n");
        let msg = load_err(d, "noelem.xml", &no_extrinsic);
        assert!(
            msg.contains("missing element <Extrinsic> inside <Camera>"),
            "{msg}"
        );

        let twice = EXAMPLE_01.replace("</Camera>", "<Extrinsic tx=\"1\"/></Camera>");
        let msg = load_err(d, "dup.xml", &twice);
        assert!(msg.contains("<Extrinsic> appears 2 times"), "{msg}");

        let msg = load_err(
            d,
            "root.xml",
            &EXAMPLE_01
                .replace("<Camera name", "<Cam name")
                .replace("</Camera>", "</Cam>"),
        );
        assert!(
            msg.contains("root element is <Cam>, expected <Camera>"),
            "{msg}"
        );

        let msg = load_err(d, "broken.xml", &EXAMPLE_01.replace("</Camera>", ""));
        assert!(msg.contains("not well-formed XML"), "{msg}");

        let msg = load_err(
            d,
            "width.xml",
            &EXAMPLE_01.replace("width=\"768\"", "width=\"-3\""),
        );
        assert!(
            msg.contains(
                "<Geometry> attribute \"width\": expected a positive integer, found \"-3\""
            ),
            "{msg}"
        );
        let msg = load_err(
            d,
            "height.xml",
            &EXAMPLE_01.replace("height=\"576\"", "height=\"57.5\""),
        );
        assert!(
            msg.contains("attribute \"height\": expected a positive integer"),
            "{msg}"
        );

        // Well-formed numbers that do not make a camera: TsaiCamera::new's error, with the file.
        let msg = load_err(
            d,
            "focal.xml",
            &EXAMPLE_01.replace("4.2000000000e+00", "-1"),
        );
        assert!(
            msg.contains("camera parameter `f` must be greater than zero"),
            "{msg}"
        );
    }

    #[test]
    fn xml_float_sizes_and_missing_name() {
        let text = EXAMPLE_01
            .replace("width=\"768\"", "width=\"7.68e+02\"")
            .replace("<Camera name=\"Example_01\">", "<Camera>");
        let xml = parse_tsai_xml(&text, Path::new("dir/terrace-c0.xml")).expect("parses");
        assert_eq!(xml.width, 768);
        assert_eq!(xml.name, "terrace-c0");
    }

    #[test]
    fn toml_errors() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let d = tmp.path();
        let good = toml_string(&example_01().params.into(), None);

        let missing: String = good
            .lines()
            .filter(|l| !l.starts_with("kappa1"))
            .map(|l| format!("{l}\n"))
            .collect();
        let msg = load_err(d, "cam0.toml", &missing);
        assert!(
            msg.contains("cam0.toml: ") && msg.contains("missing field `kappa1`"),
            "{msg}"
        );

        let wrong_type = good.replacen("cx = ", "cx = \"abc\" #", 1);
        let msg = load_err(d, "type.toml", &wrong_type);
        assert!(
            msg.contains(
                "line 11, column 6 (key \"cx\"): invalid type: string \"abc\", expected f64"
            ),
            "{msg}"
        );

        let unknown = format!("kapa2 = 1.0\n{good}");
        let msg = load_err(d, "unknown.toml", &unknown);
        assert!(msg.contains("line 1") && msg.contains("kapa2"), "{msg}");

        let msg = load_err(d, "syntax.toml", &format!("{good}\nf = = 3\n"));
        assert!(msg.contains("line "), "{msg}");

        let no_sensor = good
            .split("[sensor]")
            .next()
            .unwrap_or_default()
            .to_string();
        let msg = load_err(d, "nosensor.toml", &no_sensor);
        assert!(msg.contains("missing field `sensor`"), "{msg}");

        let nan = good.replacen("kappa1 = ", "kappa1 = nan #", 1);
        let msg = load_err(d, "nan.toml", &nan);
        assert!(
            msg.ends_with("camera parameter `kappa1` is not a finite number"),
            "{msg}"
        );

        let zero_f = good.replacen("\nf = ", "\nf = 0.0 #", 1);
        let msg = load_err(d, "f.toml", &zero_f);
        assert!(
            msg.ends_with("camera parameter `f` must be greater than zero"),
            "{msg}"
        );
    }

    #[test]
    fn load_errors() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let d = tmp.path();
        let msg = load_err(d, "cam.json", "{}");
        assert!(
            msg.contains("unknown calibration format \".json\""),
            "{msg}"
        );
        let msg = load_err(d, "cam", "");
        assert!(msg.contains("(no extension)"), "{msg}");

        let absent = d.join("absent.toml");
        let msg = load_camera(&absent).expect_err("absent").to_string();
        assert!(msg.starts_with(&absent.display().to_string()), "{msg}");
        assert!(msg.contains("cannot read the file"), "{msg}");
        let msg = read_tsai_xml(&d.join("absent.xml"))
            .expect_err("absent")
            .to_string();
        assert!(msg.contains("absent.xml: cannot read the file"), "{msg}");

        // Upper-case extensions are accepted.
        let path = write(d, "UP.XML", EXAMPLE_01);
        assert_eq!(load_camera(&path).expect("loads").name, "Example_01");

        let msg = write_toml(
            &d.join("no/such/dir/x.toml"),
            &example_01().params.into(),
            None,
        )
        .expect_err("cannot write")
        .to_string();
        assert!(msg.contains("cannot write the file"), "{msg}");
    }
}
