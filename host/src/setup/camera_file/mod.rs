//! Camera calibration files: reading and writing [`CameraParams`] (Tsai or pinhole +
//! Brown-Conrady).
//!
//! Two formats are supported, chosen by file extension in [`load_camera`]:
//!
//! * **Native TOML** (`.toml`). The key `model` names the camera model: `"tsai"` or `"brown"`.
//!   A file without `model` is a Tsai file (the form of the first releases, e.g. the files of
//!   `luts/demo/`). A Tsai file holds exactly the serde form of
//!   [`TsaiParams`](freespace_core::camera::TsaiParams): top-level keys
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
//!   A Brown file holds the serde form of
//!   [`BrownParams`](freespace_core::camera::BrownParams) (OpenCV's conventions; `fx fy cx cy`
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
//! [`CalibError`] whose `Display` is one line naming the file, the field and what was expected
//! (an I/O error is its `source`, printed after it by whoever reports the chain).
//!
//! Here live the errors and [`load_camera`]; the native TOML form is in `native`, the Tsai XML
//! form in `tsai_xml`. Uses `toml`, `roxmltree` and the camera models of `freespace_core`.

use std::path::{Path, PathBuf};

use freespace_core::camera::{Camera, CameraError, CameraParams};

mod native;
mod tsai_xml;

pub(crate) use native::toml_error_line;
pub use native::{parse_toml, read_toml, toml_string, write_toml};
pub use tsai_xml::{parse_tsai_xml, read_tsai_xml, tsai_xml_string, write_tsai_xml, TsaiXml};

/// Why a calibration file could not be read or written. `Display` is a single line that starts
/// with the file's path; an I/O error is the `source`.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// The file could not be read.
    #[error("{}: cannot read the file", .file.display())]
    Read {
        /// The file.
        file: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file could not be written.
    #[error("{}: cannot write the file", .file.display())]
    Write {
        /// The file.
        file: PathBuf,
        /// The underlying I/O error.
        #[source]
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
    #[error("{}: {reason}", .file.display())]
    Camera {
        /// The file.
        file: PathBuf,
        /// What [`Camera::new`] rejected (a plain reason with no cause of its own, so it is
        /// part of this message rather than a `source`).
        reason: CameraError,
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

fn validate(params: CameraParams, file: &Path) -> Result<Camera, CalibError> {
    Camera::new(params).map_err(|reason| CalibError::Camera {
        file: file.to_path_buf(),
        reason,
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

#[cfg(test)]
mod tests;
