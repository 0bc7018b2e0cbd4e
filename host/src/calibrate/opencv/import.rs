//! An OpenCV calibration from storage files to a validated [`BrownParams`]: the camera matrix,
//! the distortion coefficients, the extrinsics (as `rvec` / `tvec`, `R` / `tvec` or one row of
//! `extrinsic_parameters`) and the image size.

use std::path::PathBuf;

use freespace_core::camera::{rvec_from_rotation, BrownCamera, BrownParams};
use nalgebra::Matrix3;

use super::{read_file, Mat, Storage};
use crate::calibrate::CalibrateError;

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
    /// The frame the calibration was made in, converted to the project's when imported
    /// (see [`crate::calibrate::orientation`]).
    pub world_axes: crate::calibrate::orientation::WorldAxes,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            world_unit_mm: 1.0,
            view: None,
            world_axes: crate::calibrate::orientation::WorldAxes::IDENTITY,
        }
    }
}

/// Imports an OpenCV calibration from one or more storage files (see the module
/// documentation). A key found in several files is taken from the first.
pub fn import(files: &[PathBuf], opts: &ImportOptions) -> Result<Imported, CalibrateError> {
    let stores = Stores {
        stores: files
            .iter()
            .map(|f| read_file(f))
            .collect::<Result<_, _>>()?,
        names: files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        first: files.first().cloned().unwrap_or_default(),
    };
    let kd = stores.camera_matrix()?;
    let dist = stores.distortion()?;
    let (rvec, tvec) = stores.extrinsics(opts.view)?;
    let size = stores.stores.iter().find_map(|s| {
        let (w, h) = (s.number("image_width")?, s.number("image_height")?);
        (w >= 1.0 && h >= 1.0 && w.fract() == 0.0 && h.fract() == 0.0)
            .then_some((w as u32, h as u32))
    });
    if !(opts.world_unit_mm.is_finite() && opts.world_unit_mm > 0.0) {
        return Err(CalibrateError::Format {
            file: stores.first,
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
        file: stores.first,
        message: e.to_string(),
    })?;
    Ok(Imported {
        params,
        image_size: size,
    })
}

/// The storage files of one calibration, searched in order.
struct Stores {
    stores: Vec<Storage>,
    /// The files' names, for "no ... in ..." messages.
    names: String,
    /// The first file, which names errors that belong to no one file.
    first: PathBuf,
}

impl Stores {
    /// Nothing called `what` in any of the files.
    fn missing(&self, what: &str) -> CalibrateError {
        CalibrateError::Format {
            file: self.first.clone(),
            message: format!("no {what} in {}", self.names),
        }
    }

    /// The first matrix under one of `keys`, with its file and key.
    fn find(&self, keys: &[&'static str]) -> Option<(&Storage, &'static str, Mat)> {
        for s in &self.stores {
            for k in keys {
                if let Some(m) = s.matrix(k) {
                    return Some((s, *k, m));
                }
            }
        }
        None
    }

    /// The 3x3 camera matrix `[fx 0 cx; 0 fy cy; 0 0 1]`, row-major.
    fn camera_matrix(&self) -> Result<Vec<f64>, CalibrateError> {
        let (s, key, k) = self
            .find(&["camera_matrix", "cameraMatrix", "intrinsic_matrix", "K"])
            .ok_or_else(|| self.missing("camera_matrix"))?;
        if (k.rows, k.cols) != (3, 3) {
            return Err(bad(
                s,
                key,
                format!("expected a 3x3 matrix, found {}x{}", k.rows, k.cols),
            ));
        }
        let kd = k.data;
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
        Ok(kd)
    }

    /// `k1 k2 p1 p2 k3` (`k3` zero when only four are given; further ones must be zero).
    fn distortion(&self) -> Result<[f64; 5], CalibrateError> {
        let Some((s, key, d)) =
            self.find(&["distortion_coefficients", "distCoeffs", "dist_coeffs", "D"])
        else {
            return Err(self.missing("distortion_coefficients"));
        };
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
        Ok(c)
    }

    /// `rvec` (or the rotation matrix `R`), if any file has it.
    fn rvec(&self) -> Result<Option<[f64; 3]>, CalibrateError> {
        if let Some((s, key, m)) = self.find(&["rvec", "rotation_vector"]) {
            return three(s, key, &m).map(Some);
        }
        let Some((s, key, m)) = self.find(&["R", "rotation_matrix"]) else {
            return Ok(None);
        };
        if (m.rows, m.cols) != (3, 3) {
            return Err(bad(
                s,
                key,
                format!("expected a 3x3 rotation, found {}x{}", m.rows, m.cols),
            ));
        }
        let r = Matrix3::from_row_slice(&m.data);
        if (r * r.transpose() - Matrix3::identity()).norm() > 1e-6 || r.determinant() < 0.0 {
            return Err(bad(s, key, "not a rotation matrix".into()));
        }
        Ok(Some(rvec_from_rotation(&r)))
    }

    /// `(rvec, tvec)` in the files' unit: from `rvec` / `R` and `tvec`, or from row `view` of
    /// `extrinsic_parameters` when the files have neither.
    fn extrinsics(&self, view: Option<usize>) -> Result<([f64; 3], [f64; 3]), CalibrateError> {
        let rvec = self.rvec()?;
        let tvec = match self.find(&["tvec", "translation_vector", "T"]) {
            Some((s, key, m)) => Some(three(s, key, &m)?),
            None => None,
        };
        match (rvec, tvec, view) {
            (Some(r), Some(t), _) => Ok((r, t)),
            (None, None, Some(view)) => {
                let (s, key, m) = self
                    .find(&["extrinsic_parameters"])
                    .ok_or_else(|| self.missing("rvec / tvec or extrinsic_parameters"))?;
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
                Ok(([row[0], row[1], row[2]], [row[3], row[4], row[5]]))
            }
            (None, None, None) => Err(self.missing(
                "extrinsics (rvec and tvec, or R and tvec; or pass a view of extrinsic_parameters)",
            )),
            (None, Some(_), _) => Err(self.missing("rvec (or R)")),
            (Some(_), None, _) => Err(self.missing("tvec")),
        }
    }
}

/// A bad value of `key` in `s`: an error naming the file and the key's line.
fn bad(s: &Storage, key: &str, message: String) -> CalibrateError {
    CalibrateError::Parse {
        file: s.file.clone(),
        line: s.line(key),
        message: format!("{key}: {message}"),
    }
}

/// Three finite numbers (a vector).
fn three(s: &Storage, key: &str, m: &Mat) -> Result<[f64; 3], CalibrateError> {
    if m.data.len() != 3 || m.data.iter().any(|v| !v.is_finite()) {
        return Err(bad(
            s,
            key,
            format!("expected 3 finite numbers, found {} values", m.data.len()),
        ));
    }
    Ok([m.data[0], m.data[1], m.data[2]])
}
