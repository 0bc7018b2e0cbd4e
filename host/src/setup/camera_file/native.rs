//! The native TOML calibration file: reading, validating and writing [`CameraParams`] of
//! either model, and the one-line form of toml's errors (also used for site files).

use std::fmt::Write as _;
use std::path::Path;

use freespace_core::camera::{BrownParams, CameraParams, Sensor, TsaiParams};
use serde::{Deserialize, Serialize};

use super::{read_text, validate, write_text, CalibError};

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
