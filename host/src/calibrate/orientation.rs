//! Where a calibration puts the floor, and calibrations made in another world frame.
//!
//! The project's world frame is right-handed with `z` up and the floor at `z = 0`; a camera
//! sees the floor in front of it (positive depth). Calibrations made elsewhere may not: a
//! Unity-made data set has a left-handed world, and its OpenCV files then give cameras whose
//! every floor point has a negative depth. OpenCV's projection divides by the depth and does not
//! look at its sign, so such files project correctly there, but nothing maps here.
//!
//! [`floor_view`] samples a camera's pixel rays and says whether the floor is in front of it, or
//! in front only with the depth negated (a mirrored, left-handed world), or not at all.
//! [`WorldAxes`] converts a calibration from the frame it was made in: the project's axes
//! named as signed axes of that frame (`x,-y,z` mirrors `y`), with the camera frame negated
//! when the conversion is a mirror, so that the rotation stays proper and the depths positive.
//!
//! May use `freespace_core::camera` only.

use std::fmt;
use std::str::FromStr;

use freespace_core::camera::{
    rotation_from_rpy, rotation_from_rvec, rpy_from_rotation, rvec_from_rotation, Camera,
    CameraModel, CameraParams,
};
use nalgebra::{Matrix3, Point2, Vector3};

/// The project's `x`, `y` and `z` axes as signed axes of the frame a calibration was made in:
/// `x,-y,z` means project `x` = file `x`, project `y` = file `-y`, project `z` = file `z`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WorldAxes {
    /// Per project axis: the file's axis (0 = x, 1 = y, 2 = z) and its sign.
    axes: [(usize, i8); 3],
}

impl WorldAxes {
    /// The project's own frame: `x,y,z`.
    pub const IDENTITY: WorldAxes = WorldAxes {
        axes: [(0, 1), (1, 1), (2, 1)],
    };

    /// `P` with `file = P * project` for points.
    fn matrix(&self) -> Matrix3<f64> {
        let mut p = Matrix3::zeros();
        for (row_proj, &(file_axis, sign)) in self.axes.iter().enumerate() {
            p[(file_axis, row_proj)] = f64::from(sign);
        }
        p
    }

    /// Whether the conversion is a mirror (determinant -1): the file's world had the other
    /// handedness.
    pub fn is_mirror(&self) -> bool {
        self.matrix().determinant() < 0.0
    }

    /// A point of the file's frame in the project's frame.
    pub fn point_to_project(&self, file: [f64; 3]) -> [f64; 3] {
        let v = self.matrix().transpose() * Vector3::from(file);
        [v.x, v.y, v.z]
    }

    /// The camera's world-to-camera rotation and translation for project coordinates:
    /// `R' = s R P`, `t' = s t`, `s = det P`. With `s = -1` the camera frame is negated, which
    /// projects every point to the same pixel (the projection divides by the depth) and makes
    /// the depths of the mirrored world positive again.
    fn convert(&self, r: &Matrix3<f64>, t: Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
        let p = self.matrix();
        let s = p.determinant().signum();
        (r * p * s, t * s)
    }

    /// The calibration `params` (made in the file's frame) in the project's frame.
    pub fn apply(&self, params: &CameraParams) -> CameraParams {
        if *self == Self::IDENTITY {
            return *params;
        }
        match *params {
            CameraParams::Brown(mut b) => {
                let (r, t) = self.convert(&rotation_from_rvec(b.rvec), Vector3::from(b.tvec));
                b.rvec = rvec_from_rotation(&r);
                b.tvec = [t.x, t.y, t.z];
                CameraParams::Brown(b)
            }
            CameraParams::Tsai(mut p) => {
                let (r, t) = self.convert(
                    &rotation_from_rpy(p.rx, p.ry, p.rz),
                    Vector3::new(p.tx, p.ty, p.tz),
                );
                (p.rx, p.ry, p.rz) = rpy_from_rotation(&r);
                (p.tx, p.ty, p.tz) = (t.x, t.y, t.z);
                CameraParams::Tsai(p)
            }
        }
    }
}

impl Default for WorldAxes {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl fmt::Display for WorldAxes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, &(axis, sign)) in self.axes.iter().enumerate() {
            let sep = if i == 0 { "" } else { "," };
            let sign = if sign < 0 { "-" } else { "" };
            write!(f, "{sep}{sign}{}", ["x", "y", "z"][axis])?;
        }
        Ok(())
    }
}

/// Why a `--world-axes` value was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}`: expected three signed axes naming x, y and z once each, such as x,-y,z")]
pub struct WorldAxesError(String);

impl FromStr for WorldAxes {
    type Err = WorldAxesError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || WorldAxesError(s.to_string());
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        if parts.len() != 3 {
            return Err(bad());
        }
        let mut axes = [(0usize, 1i8); 3];
        let mut used = [false; 3];
        for (slot, part) in axes.iter_mut().zip(&parts) {
            let (sign, name) = match part.strip_prefix('-') {
                Some(rest) => (-1, rest),
                None => (1, part.strip_prefix('+').unwrap_or(part)),
            };
            let axis = match name {
                "x" | "X" => 0,
                "y" | "Y" => 1,
                "z" | "Z" => 2,
                _ => return Err(bad()),
            };
            if used[axis] {
                return Err(bad());
            }
            used[axis] = true;
            *slot = (axis, sign);
        }
        Ok(WorldAxes { axes })
    }
}

/// What a camera's pixel rays make of the floor (`z = 0`), from a sample of its pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FloorView {
    /// At least as many rays meet the floor in front of the camera as behind it: `share` of
    /// the sampled pixels meet it in front.
    InFront {
        /// Share of the sampled pixels whose ray meets the floor.
        share: f64,
    },
    /// More rays meet the floor behind the camera than in front of it: the depths are negative,
    /// as in a calibration made in a world of the other handedness.
    Behind {
        /// The camera centre's height, mm (negative: below the floor).
        centre_z_mm: f64,
    },
    /// No ray meets the floor on either side: the camera looks level or away from it.
    Never {
        /// The camera centre's height, mm.
        centre_z_mm: f64,
    },
}

impl FloorView {
    /// What is wrong and what to try, for an error message; `None` when the floor is in view.
    pub fn problem(&self) -> Option<String> {
        match *self {
            FloorView::InFront { .. } => None,
            FloorView::Behind { centre_z_mm } => {
                let hint = if centre_z_mm < 0.0 {
                    "x,y,-z (a z-down world)"
                } else {
                    "x,-y,z (mirrors y) or y,x,z (swaps x and y)"
                };
                Some(format!(
                    "the floor (z = 0) is behind the camera for most pixels (negative depth; \
                     centre at z = {centre_z_mm:.0} mm): the calibration was made in a world of \
                     the other handedness, as Unity-made data sets are; import it with \
                     --world-axes {hint}"
                ))
            }
            FloorView::Never { centre_z_mm } => Some(format!(
                "no pixel's ray meets the floor (z = 0) (centre at z = {centre_z_mm:.0} mm): the \
                 camera looks level or away from the floor; if its world has z down, import it \
                 with --world-axes x,y,-z"
            )),
        }
    }
}

/// Samples a grid of `width x height` pixels (33 x 33 points, corners included) and says where
/// the floor is for `camera`.
pub fn floor_view(camera: &Camera, width: u32, height: u32) -> FloorView {
    const N: u32 = 33;
    let (mut front, mut behind, mut sampled) = (0u32, 0u32, 0u32);
    for j in 0..N {
        for i in 0..N {
            let px = Point2::new(
                f64::from(i) * f64::from(width.saturating_sub(1)) / f64::from(N - 1),
                f64::from(j) * f64::from(height.saturating_sub(1)) / f64::from(N - 1),
            );
            let Some(ray) = camera.back_project(px) else {
                continue;
            };
            sampled += 1;
            let dz = ray.direction.z;
            if dz == 0.0 || !dz.is_finite() {
                continue;
            }
            // The ray's parameter at the floor: positive in front of the camera.
            let s = -ray.origin.z / dz;
            if s > 0.0 {
                front += 1;
            } else if s < 0.0 {
                behind += 1;
            }
        }
    }
    let centre_z_mm = camera.centre().z;
    // A camera over a floor sees it in most of its image: when more rays meet the floor
    // behind the camera than in front, its depths have the wrong sign (the pixels that meet it
    // "in front" are then the sky's, mirrored).
    if front > 0 && front >= behind {
        FloorView::InFront {
            share: f64::from(front) / f64::from(sampled.max(1)),
        }
    } else if behind > 0 {
        FloorView::Behind { centre_z_mm }
    } else {
        FloorView::Never { centre_z_mm }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use freespace_core::camera::{BrownParams, Sensor, TsaiParams};
    use nalgebra::Point3;

    fn brown_looking_down() -> BrownParams {
        // A camera 2.5 m up at (1, 2), looking down at 45 degrees along +y.
        let eye = Vector3::new(1000.0, 2000.0, 2500.0);
        let fwd = Vector3::new(0.0, 1.0, -1.0).normalize();
        let right = Vector3::new(1.0, 0.0, 0.0);
        let down = fwd.cross(&right);
        let r = Matrix3::from_rows(&[right.transpose(), down.transpose(), fwd.transpose()]);
        let t = -(r * eye);
        BrownParams {
            fx: 800.0,
            fy: 800.0,
            cx: 320.0,
            cy: 240.0,
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
            k3: 0.0,
            rvec: rvec_from_rotation(&r),
            tvec: [t.x, t.y, t.z],
        }
    }

    #[test]
    fn axes_parse_print_and_refuse() {
        let a: WorldAxes = "x,-y,z".parse().unwrap();
        assert_eq!(a.to_string(), "x,-y,z");
        assert!(a.is_mirror());
        assert!(!"x,y,z".parse::<WorldAxes>().unwrap().is_mirror());
        assert!(!"x,-y,-z".parse::<WorldAxes>().unwrap().is_mirror());
        assert_eq!(a.point_to_project([1.0, 2.0, 3.0]), [1.0, -2.0, 3.0]);
        let s: WorldAxes = "y,x,z".parse().unwrap();
        assert_eq!(s.point_to_project([1.0, 2.0, 3.0]), [2.0, 1.0, 3.0]);
        for bad in ["x,y", "x,x,z", "x,y,w", "", "x,y,z,x"] {
            assert!(bad.parse::<WorldAxes>().is_err(), "{bad}");
        }
    }

    #[test]
    fn a_normal_camera_sees_the_floor_in_front() {
        let cam = Camera::new(CameraParams::Brown(brown_looking_down())).unwrap();
        let v = floor_view(&cam, 640, 480);
        assert!(
            matches!(v, FloorView::InFront { share } if share > 0.3),
            "{v:?}"
        );
        assert!(v.problem().is_none());
    }

    /// A calibration of the same camera made in a mirrored world (file y = -project y, the
    /// camera frame negated as a left-handed tool leaves it): the floor is behind, the message
    /// says so, and converting back restores the original projection of every point.
    #[test]
    fn a_mirrored_calibration_is_detected_and_converted() {
        let good = brown_looking_down();
        let mirror: WorldAxes = "x,-y,z".parse().unwrap();
        // Build the file's calibration: points in file coordinates are (x, -y, z); the file
        // keeps a proper rotation by negating the camera frame.
        let r = rotation_from_rvec(good.rvec);
        let p = mirror.matrix();
        let r_file = -(r * p.transpose());
        let t_file = -Vector3::from(good.tvec);
        let mut file = good;
        file.rvec = rvec_from_rotation(&r_file);
        file.tvec = [t_file.x, t_file.y, t_file.z];
        let file_cam = Camera::new(CameraParams::Brown(file)).unwrap();
        let v = floor_view(&file_cam, 640, 480);
        assert!(matches!(v, FloorView::Behind { .. }), "{v:?}");
        let msg = v.problem().unwrap();
        assert!(msg.contains("--world-axes x,-y,z"), "{msg}");

        let fixed = Camera::new(mirror.apply(&CameraParams::Brown(file))).unwrap();
        assert!(matches!(
            floor_view(&fixed, 640, 480),
            FloorView::InFront { .. }
        ));
        let orig = Camera::new(CameraParams::Brown(good)).unwrap();
        for w in [[1000.0, 4500.0, 0.0], [1500.0, 4000.0, 1200.0]] {
            let a = orig.project(Point3::from(w)).unwrap();
            let b = fixed.project(Point3::from(w)).unwrap();
            assert!((a - b).norm() < 1e-6, "{a:?} vs {b:?}");
        }
    }

    /// The file's rotation and translation of a camera whose project ones are `r`, `t`: the
    /// inverse of [`WorldAxes::convert`].
    fn to_file(
        axes: &WorldAxes,
        r: &Matrix3<f64>,
        t: Vector3<f64>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let p = axes.matrix();
        let s = p.determinant().signum();
        (r * p.transpose() * s, t * s)
    }

    #[test]
    fn tsai_parameters_convert_like_brown_ones() {
        let good = TsaiParams::look_at(
            Sensor::square(640.0, 0.0075),
            2.6,
            0.0,
            320.0,
            240.0,
            1.0,
            [250.0, 250.0, 2800.0],
            [4000.0, 3000.0, 0.0],
        );
        for axes in ["y,x,z", "x,y,-z", "-x,y,z"] {
            let axes: WorldAxes = axes.parse().unwrap();
            let (r, t) = to_file(
                &axes,
                &rotation_from_rpy(good.rx, good.ry, good.rz),
                Vector3::new(good.tx, good.ty, good.tz),
            );
            let mut file = good;
            (file.rx, file.ry, file.rz) = rpy_from_rotation(&r);
            (file.tx, file.ty, file.tz) = (t.x, t.y, t.z);
            let orig = Camera::new(CameraParams::Tsai(good)).unwrap();
            let conv = Camera::new(axes.apply(&CameraParams::Tsai(file))).unwrap();
            for w in [[3000.0, 2000.0, 0.0], [3500.0, 3000.0, 900.0]] {
                let a = orig.project(Point3::from(w)).unwrap();
                let b = conv.project(Point3::from(w)).unwrap();
                assert!((a - b).norm() < 1e-6, "{axes}: {a:?} vs {b:?}");
            }
        }
    }
}
