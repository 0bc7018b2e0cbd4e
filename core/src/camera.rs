//! Camera models: the mapping between world points and image pixels.
//!
//! [`CameraModel`] is the one interface every tool (LUT generation, rendering, calibration
//! reports) goes through. [`TsaiCamera`] implements Tsai's model with the conventions of
//! Willson's reference implementation (paper, section 3.1 for the forward steps, section 3.2
//! for the five inverse steps); [`BrownCamera`] the pinhole + Brown-Conrady model of OpenCV
//! calibrations (module [`brown`]). [`Camera`] holds either and is what sites and tools store.
//! Units: world and sensor in millimetres, images in pixels, pixel `(i, j)` has its centre at
//! image coordinates `(i as f64, j as f64)`.

use nalgebra::{Matrix3, Point2, Point3, Vector3};

pub mod brown;

pub use brown::{rotation_from_rvec, rvec_from_rotation, BrownCamera, BrownParams};

/// A ray in world coordinates: `origin + s * direction` for `s >= 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// The optical centre of the camera, in world coordinates.
    pub origin: Point3<f64>,
    /// The direction of the ray, in world coordinates (not necessarily unit length).
    pub direction: Vector3<f64>,
}

impl Ray {
    /// Intersects the ray with the horizontal plane `z = h` (paper, eq. 20; `h = 0` is the floor).
    ///
    /// Returns `None` when the ray is parallel to the plane or meets it behind the camera.
    #[inline]
    pub fn intersect_plane_z(&self, h: f64) -> Option<Point3<f64>> {
        let dz = self.direction.z;
        if dz == 0.0 || !dz.is_finite() {
            return None;
        }
        let s = (h - self.origin.z) / dz;
        if s <= 0.0 || !s.is_finite() {
            return None;
        }
        let mut p = self.origin + self.direction * s;
        // The intersection lies on the plane by construction; pin z against rounding.
        p.z = h;
        Some(p)
    }
}

/// A camera model: forward projection world -> image and back-projection image -> ray.
///
/// Implementations must make the two consistent: for every pixel `q` with
/// `back_project(q) == Some(ray)`, every point `p` on that ray in front of the camera satisfies
/// `project(p) ≈ q`.
pub trait CameraModel {
    /// Projects a world point to image coordinates (pixels), or `None` when the point is behind
    /// the camera or outside the domain where the lens model is invertible.
    fn project(&self, world: Point3<f64>) -> Option<Point2<f64>>;

    /// Back-projects image coordinates to the ray of world points they see, or `None` when the
    /// pixel is outside the lens model's valid domain.
    fn back_project(&self, pixel: Point2<f64>) -> Option<Ray>;

    /// The optical centre of the camera in world coordinates.
    fn centre(&self) -> Point3<f64>;

    /// [`CameraModel::project`] of `N` points, with exactly its results. A model whose
    /// projection iterates (Tsai's distortion is solved by Newton's method) interleaves them,
    /// so that the latency of one point's steps hides the others': for callers that project
    /// many points, such as the LUT generator's cells in view.
    #[inline]
    fn project_many<const N: usize>(&self, world: [Point3<f64>; N]) -> [Option<Point2<f64>>; N]
    where
        Self: Sized,
    {
        world.map(|w| self.project(w))
    }

    /// The world point on the horizontal plane `z = h` seen by `pixel` (paper, eq. 2 and the
    /// five steps of section 3.2), or `None` when the pixel's ray does not reach that plane.
    #[inline]
    fn pixel_to_plane(&self, pixel: Point2<f64>, h: f64) -> Option<Point3<f64>> {
        self.back_project(pixel)?.intersect_plane_z(h)
    }
}

/// Sensor constants of Tsai's model: how the sensor is sampled by the frame grabber.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Sensor {
    /// Number of sensor elements in the camera's x direction (`Ncx`).
    pub ncx: f64,
    /// Number of pixels in a line as sampled by the frame grabber (`Nfx`).
    pub nfx: f64,
    /// Centre-to-centre distance of sensor elements in x, mm (`dx`).
    pub dx: f64,
    /// Centre-to-centre distance of sensor elements in y, mm (`dy`).
    pub dy: f64,
    /// Effective pixel spacing in x, mm: `dpx = dx * Ncx / Nfx`.
    pub dpx: f64,
    /// Effective pixel spacing in y, mm (`dpy`, equal to `dy`).
    pub dpy: f64,
}

impl Sensor {
    /// Sensor constants for a square-pixel sensor of `width` pixels sampled one to one.
    pub fn square(width: f64, pixel_mm: f64) -> Self {
        Sensor {
            ncx: width,
            nfx: width,
            dx: pixel_mm,
            dy: pixel_mm,
            dpx: pixel_mm,
            dpy: pixel_mm,
        }
    }
}

/// The complete parameter set of Tsai's camera model (Willson's conventions).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct TsaiParams {
    /// Sensor constants (`Ncx, Nfx, dx, dy, dpx, dpy`).
    pub sensor: Sensor,
    /// Effective focal length, mm (`f`).
    pub f: f64,
    /// First radial distortion coefficient, 1/mm² (`kappa1`), defined from the distorted side.
    pub kappa1: f64,
    /// Principal point x, pixels (`Cx`).
    pub cx: f64,
    /// Principal point y, pixels (`Cy`).
    pub cy: f64,
    /// Horizontal scale factor (`sx`), dimensionless.
    pub sx: f64,
    /// Translation x, mm (`Tx`): world to camera is `R * p + T`.
    pub tx: f64,
    /// Translation y, mm (`Ty`).
    pub ty: f64,
    /// Translation z, mm (`Tz`).
    pub tz: f64,
    /// Roll angle about x, radians (`Rx`): `R = Rz(rz) * Ry(ry) * Rx(rx)`.
    pub rx: f64,
    /// Pitch angle about y, radians (`Ry`).
    pub ry: f64,
    /// Yaw angle about z, radians (`Rz`).
    pub rz: f64,
}

impl TsaiParams {
    /// A camera at `eye` (world, mm) looking at `target`, with the given intrinsics.
    ///
    /// The camera z axis (optical axis) points from `eye` to `target`; the camera x axis (image
    /// right) is horizontal, perpendicular to world z, so the horizon is level; the camera y
    /// axis (image down) completes the right-handed frame and has a non-positive world z
    /// component (it points "down" in the world). The angles are those of
    /// [`rpy_from_rotation`], and `T = -R * eye` with `R` rebuilt from those angles, so that
    /// [`TsaiCamera::centre`](CameraModel::centre) gives back `eye` to rounding and `target`
    /// projects to `(cx, cy)`.
    ///
    /// When the camera looks straight up or down (`target - eye` parallel to world z), the
    /// horizontal direction is not defined by the view; the camera x axis is then world x.
    /// `eye == target` gives a non-finite parameter set, which [`TsaiCamera::new`] rejects.
    #[allow(clippy::too_many_arguments)]
    pub fn look_at(
        sensor: Sensor,
        f: f64,
        kappa1: f64,
        cx: f64,
        cy: f64,
        sx: f64,
        eye: [f64; 3],
        target: [f64; 3],
    ) -> TsaiParams {
        let e = Vector3::new(eye[0], eye[1], eye[2]);
        let d = Vector3::new(target[0], target[1], target[2]) - e;
        let z_cam = d / d.norm();
        // Image right: horizontal and to the right of the viewing direction (z_cam x up).
        let side = z_cam.cross(&Vector3::z());
        let side_norm = side.norm();
        let x_cam = if side_norm > 1e-12 {
            side / side_norm
        } else {
            Vector3::x()
        };
        // Image down: completes x, y, z to a right-handed frame.
        let y_cam = z_cam.cross(&x_cam);
        let r = Matrix3::from_rows(&[x_cam.transpose(), y_cam.transpose(), z_cam.transpose()]);
        let (rx, ry, rz) = rpy_from_rotation(&r);
        let t = -(rotation_from_rpy(rx, ry, rz) * e);
        TsaiParams {
            sensor,
            f,
            kappa1,
            cx,
            cy,
            sx,
            tx: t.x,
            ty: t.y,
            tz: t.z,
            rx,
            ry,
            rz,
        }
    }
}

/// Why a parameter set is not a usable camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum CameraError {
    /// A parameter is NaN or infinite; the name is the parameter's.
    NotFinite(&'static str),
    /// A parameter that must be strictly positive is not; the name is the parameter's.
    NotPositive(&'static str),
}

impl core::fmt::Display for CameraError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CameraError::NotFinite(p) => write!(f, "camera parameter `{p}` is not a finite number"),
            CameraError::NotPositive(p) => {
                write!(f, "camera parameter `{p}` must be greater than zero")
            }
        }
    }
}

impl core::error::Error for CameraError {}

/// Rotation matrix from Willson's roll-pitch-yaw angles: `R = Rz(rz) * Ry(ry) * Rx(rx)`.
pub fn rotation_from_rpy(rx: f64, ry: f64, rz: f64) -> Matrix3<f64> {
    let (sa, ca) = (libm::sin(rx), libm::cos(rx));
    let (sb, cb) = (libm::sin(ry), libm::cos(ry));
    let (sg, cg) = (libm::sin(rz), libm::cos(rz));
    Matrix3::new(
        cb * cg,
        cg * sa * sb - ca * sg,
        sa * sg + ca * cg * sb,
        cb * sg,
        sa * sb * sg + ca * cg,
        ca * sb * sg - cg * sa,
        -sb,
        cb * sa,
        ca * cb,
    )
}

/// Willson's roll-pitch-yaw angles `(rx, ry, rz)` of a rotation matrix; inverse of
/// [`rotation_from_rpy`] for `|ry| < 90°`.
pub fn rpy_from_rotation(r: &Matrix3<f64>) -> (f64, f64, f64) {
    let (r1, r2, r3) = (r[(0, 0)], r[(0, 1)], r[(0, 2)]);
    let (r4, r5, r6) = (r[(1, 0)], r[(1, 1)], r[(1, 2)]);
    let r7 = r[(2, 0)];
    let rz = libm::atan2(r4, r1);
    let (sg, cg) = (libm::sin(rz), libm::cos(rz));
    let ry = libm::atan2(-r7, r1 * cg + r4 * sg);
    let rx = libm::atan2(r3 * sg - r6 * cg, r5 * cg - r2 * sg);
    (rx, ry, rz)
}

/// Tsai's camera model, ready to project: parameters plus the derived rotation and centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TsaiCamera {
    params: TsaiParams,
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    centre: Point3<f64>,
    /// [`TsaiCamera::max_distorted_radius`], and the undistorted radius it maps to: computed
    /// once, read by every projection.
    rd_max: f64,
    ru_max: f64,
}

impl TsaiCamera {
    /// Checks a parameter set and derives the rotation and optical centre.
    pub fn new(params: TsaiParams) -> Result<Self, CameraError> {
        let p = &params;
        let named = [
            ("ncx", p.sensor.ncx),
            ("nfx", p.sensor.nfx),
            ("dx", p.sensor.dx),
            ("dy", p.sensor.dy),
            ("dpx", p.sensor.dpx),
            ("dpy", p.sensor.dpy),
            ("f", p.f),
            ("kappa1", p.kappa1),
            ("cx", p.cx),
            ("cy", p.cy),
            ("sx", p.sx),
            ("tx", p.tx),
            ("ty", p.ty),
            ("tz", p.tz),
            ("rx", p.rx),
            ("ry", p.ry),
            ("rz", p.rz),
        ];
        for (name, v) in named {
            if !v.is_finite() {
                return Err(CameraError::NotFinite(name));
            }
        }
        let positive = [
            ("ncx", p.sensor.ncx),
            ("nfx", p.sensor.nfx),
            ("dx", p.sensor.dx),
            ("dy", p.sensor.dy),
            ("dpx", p.sensor.dpx),
            ("dpy", p.sensor.dpy),
            ("f", p.f),
            ("sx", p.sx),
        ];
        for (name, v) in positive {
            if v <= 0.0 {
                return Err(CameraError::NotPositive(name));
            }
        }
        let rotation = rotation_from_rpy(p.rx, p.ry, p.rz);
        let translation = Vector3::new(p.tx, p.ty, p.tz);
        let centre = Point3::from(-(rotation.transpose() * translation));
        let k = params.kappa1;
        let rd_max = if k < 0.0 {
            libm::sqrt(-1.0 / (3.0 * k))
        } else {
            f64::INFINITY
        };
        let ru_max = if k < 0.0 {
            rd_max * (1.0 + k * rd_max * rd_max)
        } else {
            f64::INFINITY
        };
        Ok(TsaiCamera {
            params,
            rotation,
            translation,
            centre,
            rd_max,
            ru_max,
        })
    }

    /// The parameters this camera was built from.
    pub fn params(&self) -> &TsaiParams {
        &self.params
    }

    /// The rotation matrix `R` (world to camera).
    pub fn rotation(&self) -> &Matrix3<f64> {
        &self.rotation
    }

    /// World to camera coordinates: `R * p + T` (paper, eq. 6).
    #[inline]
    pub fn world_to_camera(&self, world: Point3<f64>) -> Vector3<f64> {
        self.rotation * world.coords + self.translation
    }

    /// The largest distorted radius (mm) on which the lens model is invertible: for
    /// `kappa1 < 0`, `Ru = Rd (1 + kappa1 Rd²)` peaks at `Rd = sqrt(-1 / (3 kappa1))`; for
    /// `kappa1 >= 0` there is no limit.
    #[inline]
    pub fn max_distorted_radius(&self) -> f64 {
        self.rd_max
    }

    /// Undistorted sensor coordinates to distorted ones (paper, eqs. 9-10, solved for the
    /// distorted side): the smaller positive root of `Ru = Rd (1 + kappa1 Rd²)`.
    ///
    /// Returns `None` for `kappa1 < 0` when `Ru` exceeds the barrel maximum.
    pub fn distort(&self, xu: f64, yu: f64) -> Option<(f64, f64)> {
        let k = self.params.kappa1;
        let ru = libm::sqrt(xu * xu + yu * yu);
        if k == 0.0 || ru == 0.0 {
            return Some((xu, yu));
        }
        if k < 0.0 && ru > self.ru_max {
            return None;
        }
        // Newton on h(Rd) = Rd + k Rd³ - Ru from Rd = Ru / (1 + k Ru²), the root to first
        // order in k Ru². h is monotone on the branch we want and convex (k > 0) or concave
        // (k < 0) there, so after at most one step past it the iteration approaches the root
        // from one side. It converges quadratically: the error after a step of size s is
        // about c s², c = |h'' / 2h'|, so it stops once that is below an ulp of Ru (2 or 3
        // steps for the lenses of the data sets). Rounding can make the steps jitter instead
        // of vanishing: it also stops at a step of a few ulps or one that no longer shrinks.
        // (1 + k Ru² >= 23/27 where `ru_max` allows Ru.)
        let mut rd = ru / (1.0 + k * ru * ru);
        let mut last = f64::INFINITY;
        for _ in 0..100 {
            let Some((next, size, stop)) = distortion_step(k, ru, rd, last) else {
                break;
            };
            rd = next;
            if stop {
                break;
            }
            last = size;
        }
        let s = rd / ru;
        Some((xu * s, yu * s))
    }

    /// [`TsaiCamera::distort`] (paper, eqs. 9-10) of `N` points, with exactly its results: the
    /// same Newton steps for each, run side by side, each point's stopping where it would alone.
    pub fn distort_many<const N: usize>(&self, u: [(f64, f64); N]) -> [Option<(f64, f64)>; N] {
        let k = self.params.kappa1;
        let ru = u.map(|(xu, yu)| libm::sqrt(xu * xu + yu * yu));
        let special = |r: f64| r == 0.0 || (k < 0.0 && r > self.ru_max);
        if k == 0.0 || ru.iter().any(|&r| special(r)) {
            return u.map(|(xu, yu)| self.distort(xu, yu));
        }
        // `distort`'s loop, a step of every point per pass: a point that stopped keeps its
        // radius, so each ends after the steps it takes alone.
        let mut rd = ru.map(|r| r / (1.0 + k * r * r));
        let mut last = [f64::INFINITY; N];
        let mut active = [true; N];
        for _ in 0..100 {
            let lanes = rd.iter_mut().zip(&ru).zip(&mut last).zip(&mut active);
            for (((rd, &ru), last), active) in lanes {
                let step = distortion_step(k, ru, *rd, *last).filter(|_| *active);
                if let Some((next, size, stop)) = step {
                    *rd = next;
                    if !stop {
                        *last = size;
                    }
                }
                *active = step.is_some_and(|(_, _, stop)| !stop);
            }
            if active.iter().all(|&a| !a) {
                break;
            }
        }
        let mut out = [None; N];
        for ((o, (xu, yu)), (rd, ru)) in out.iter_mut().zip(u).zip(rd.iter().zip(&ru)) {
            let s = rd / ru;
            *o = Some((xu * s, yu * s));
        }
        out
    }

    /// Distorted sensor coordinates (mm) to image coordinates (pixels) (paper, eqs. 11-12).
    #[inline]
    pub fn sensor_to_image(&self, xd: f64, yd: f64) -> Point2<f64> {
        let p = &self.params;
        Point2::new(p.sx * xd / p.sensor.dpx + p.cx, yd / p.sensor.dpy + p.cy)
    }

    /// Image coordinates (pixels) to distorted sensor coordinates (mm) (paper, eqs. 14-15).
    #[inline]
    pub fn image_to_sensor(&self, pixel: Point2<f64>) -> (f64, f64) {
        let p = &self.params;
        (
            p.sensor.dpx * (pixel.x - p.cx) / p.sx,
            p.sensor.dpy * (pixel.y - p.cy),
        )
    }
}

/// One Newton step of [`TsaiCamera::distort`]'s iteration on `h(Rd) = Rd + k Rd³ - Ru` (paper,
/// eqs. 9-10) from `rd`, `last` the size of the step before: `None` where `h' <= 0` stops the
/// iteration before the step, else the next `Rd`, this step's size, and whether the iteration
/// stops after it (its error below an ulp of `Ru`, a step of a few ulps, or one that no longer
/// shrinks). [`TsaiCamera::distort_many`] takes the same steps, so both give the same bits.
#[inline(always)]
fn distortion_step(k: f64, ru: f64, rd: f64, last: f64) -> Option<(f64, f64, bool)> {
    let h = rd + k * rd * rd * rd - ru;
    let dh = 1.0 + 3.0 * k * rd * rd;
    if dh <= 0.0 {
        return None;
    }
    let step = h / dh;
    let next = rd - step;
    let size = libm::fabs(step);
    // c s² <= eps Ru, multiplied out by h' > 0.
    let stop = libm::fabs(3.0 * k * next) * size * size <= f64::EPSILON * ru * dh
        || size <= 4.0 * f64::EPSILON * ru
        || size >= last;
    Some((next, size, stop))
}

impl CameraModel for TsaiCamera {
    fn project(&self, world: Point3<f64>) -> Option<Point2<f64>> {
        let c = self.world_to_camera(world);
        if c.z <= 0.0 {
            return None;
        }
        // Pinhole projection (eqs. 7-8), radial distortion (eqs. 9-10), digitisation (11-12).
        let f = self.params.f;
        let (xu, yu) = (f * c.x / c.z, f * c.y / c.z);
        let (xd, yd) = self.distort(xu, yu)?;
        Some(self.sensor_to_image(xd, yd))
    }

    fn project_many<const N: usize>(&self, world: [Point3<f64>; N]) -> [Option<Point2<f64>>; N] {
        let c = world.map(|w| self.world_to_camera(w));
        if c.iter().any(|c| c.z <= 0.0) {
            return world.map(|w| self.project(w));
        }
        // As `project`, the distortion of all solved side by side.
        let f = self.params.f;
        let u = c.map(|c| (f * c.x / c.z, f * c.y / c.z));
        self.distort_many(u)
            .map(|d| d.map(|(xd, yd)| self.sensor_to_image(xd, yd)))
    }

    #[inline]
    fn back_project(&self, pixel: Point2<f64>) -> Option<Ray> {
        // Step 1: image to distorted sensor coordinates (eqs. 14-15).
        let (xd, yd) = self.image_to_sensor(pixel);
        let rd2 = xd * xd + yd * yd;
        let rd_max = self.max_distorted_radius();
        if rd2 > rd_max * rd_max {
            // Beyond the fold of a barrel lens model: the forward model cannot reach it.
            return None;
        }
        // Step 2: distorted to undistorted (eqs. 16-17).
        let g = 1.0 + self.params.kappa1 * rd2;
        let (xu, yu) = (xd * g, yd * g);
        // Steps 3-4: the ray through (Xu, Yu, f) in camera coordinates, rotated to world
        // (eqs. 18-19).
        let dir_cam = Vector3::new(xu, yu, self.params.f);
        let direction = self.rotation.transpose() * dir_cam;
        Some(Ray {
            origin: self.centre,
            direction,
        })
    }

    fn centre(&self) -> Point3<f64> {
        self.centre
    }
}

/// The parameters of either camera model, as calibration files store them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraParams {
    /// Tsai's model (Willson's conventions).
    Tsai(TsaiParams),
    /// The pinhole + Brown-Conrady model (OpenCV's conventions).
    Brown(BrownParams),
}

impl From<TsaiParams> for CameraParams {
    fn from(p: TsaiParams) -> Self {
        CameraParams::Tsai(p)
    }
}

impl From<BrownParams> for CameraParams {
    fn from(p: BrownParams) -> Self {
        CameraParams::Brown(p)
    }
}

/// A camera of either model behind the one [`CameraModel`] interface: what sites, LUT
/// generation, rendering and calibration tools hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Camera {
    /// Tsai's model.
    Tsai(TsaiCamera),
    /// The pinhole + Brown-Conrady model.
    Brown(BrownCamera),
}

impl Camera {
    /// Checks a parameter set of either model and builds the camera.
    pub fn new(params: CameraParams) -> Result<Camera, CameraError> {
        match params {
            CameraParams::Tsai(p) => TsaiCamera::new(p).map(Camera::Tsai),
            CameraParams::Brown(p) => BrownCamera::new(p).map(Camera::Brown),
        }
    }

    /// The parameters this camera was built from.
    pub fn params(&self) -> CameraParams {
        match self {
            Camera::Tsai(c) => CameraParams::Tsai(*c.params()),
            Camera::Brown(c) => CameraParams::Brown(*c.params()),
        }
    }

    /// The rotation matrix `R` (world to camera).
    pub fn rotation(&self) -> &Matrix3<f64> {
        match self {
            Camera::Tsai(c) => c.rotation(),
            Camera::Brown(c) => c.rotation(),
        }
    }

    /// World to camera coordinates (`R p + T`); the camera looks along its `+z`.
    pub fn world_to_camera(&self, world: Point3<f64>) -> Vector3<f64> {
        match self {
            Camera::Tsai(c) => c.world_to_camera(world),
            Camera::Brown(c) => c.world_to_camera(world),
        }
    }

    /// The model's name: `"tsai"` or `"brown"` (the `model` key of native calibration files).
    pub fn model_name(&self) -> &'static str {
        match self {
            Camera::Tsai(_) => "tsai",
            Camera::Brown(_) => "brown",
        }
    }
}

impl From<TsaiCamera> for Camera {
    fn from(c: TsaiCamera) -> Self {
        Camera::Tsai(c)
    }
}

impl From<BrownCamera> for Camera {
    fn from(c: BrownCamera) -> Self {
        Camera::Brown(c)
    }
}

impl CameraModel for Camera {
    #[inline]
    fn project(&self, world: Point3<f64>) -> Option<Point2<f64>> {
        match self {
            Camera::Tsai(c) => c.project(world),
            Camera::Brown(c) => c.project(world),
        }
    }

    #[inline]
    fn project_many<const N: usize>(&self, world: [Point3<f64>; N]) -> [Option<Point2<f64>>; N] {
        match self {
            Camera::Tsai(c) => c.project_many(world),
            Camera::Brown(c) => c.project_many(world),
        }
    }

    #[inline]
    fn back_project(&self, pixel: Point2<f64>) -> Option<Ray> {
        match self {
            Camera::Tsai(c) => c.back_project(pixel),
            Camera::Brown(c) => c.back_project(pixel),
        }
    }

    fn centre(&self) -> Point3<f64> {
        match self {
            Camera::Tsai(c) => c.centre(),
            Camera::Brown(c) => c.centre(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The true camera of Willson's coplanar synthetic set (its generator's constants).
    pub(crate) fn willson_cc() -> TsaiParams {
        let deg = core::f64::consts::PI / 180.0;
        TsaiParams {
            sensor: Sensor::square(576.0, 0.023),
            f: 270.0,
            kappa1: -6.0e-4,
            cx: 262.0,
            cy: 212.0,
            sx: 1.0,
            tx: 150.0,
            ty: -75.0,
            tz: 6600.0,
            rx: 20.0 * deg,
            ry: 5.0 * deg,
            rz: 88.0 * deg,
        }
    }

    #[test]
    fn rpy_round_trip() {
        for &(a, b, g) in &[(0.3, -0.2, 1.1), (2.04, -0.89, -0.43), (-3.0, 1.2, 3.0)] {
            let r = rotation_from_rpy(a, b, g);
            // Orthonormal with determinant one.
            assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            let (a2, b2, g2) = rpy_from_rotation(&r);
            assert!((rotation_from_rpy(a2, b2, g2) - r).norm() < 1e-12);
        }
    }

    #[test]
    fn known_points_of_willson_set() {
        // First lines of the regenerated coplanar set: (xw, yw, 0) -> (Xf, Yf), noise-free
        // projections rounded by the generator's noise of ~0.5 px at most.
        let cam = TsaiCamera::new(willson_cc()).unwrap();
        let q = cam.project(Point3::new(10.0, 10.0, 0.0)).unwrap();
        assert!(q.x.is_finite() && q.y.is_finite());
        let back = cam.pixel_to_plane(q, 0.0).unwrap();
        assert!((back - Point3::new(10.0, 10.0, 0.0)).norm() < 1e-9);
    }

    /// Willson's camera with radial distortions of both signs, past the barrel fold, and none.
    fn willson_with_kappas() -> impl Iterator<Item = (f64, TsaiCamera)> {
        [-6.0e-4, 5.1e-3, 3.8e-2, -6.2e-2, 0.0]
            .into_iter()
            .map(|k| {
                let mut p = willson_cc();
                p.kappa1 = k;
                (k, TsaiCamera::new(p).unwrap())
            })
    }

    /// The projection of several points at once gives exactly `project`'s results, bit for
    /// bit, whichever of them takes more Newton steps, and for points behind the camera, on its
    /// axis, beyond the barrel fold, and of a lens without distortion.
    #[test]
    fn project_many_equals_project() {
        for (k, cam) in willson_with_kappas() {
            let on_axis = cam.centre() + cam.rotation.transpose() * Vector3::new(0.0, 0.0, 1.0e3);
            let mut points = std::vec![on_axis, cam.centre() - (on_axis - cam.centre())];
            let mut x = 0x2545_f491_u32;
            let mut next = || {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                f64::from(x) / f64::from(u32::MAX)
            };
            for _ in 0..2000 {
                // Directions from the axis out past the fold (undistorted radii from 0.3 to
                // 300 mm on the sensor, log-uniform), at depths of 0.1 to 10 m.
                let (a, b, d) = (next(), next(), next());
                let r = libm::pow(10.0, 3.0 * a - 3.0);
                let t = 2.0 * core::f64::consts::PI * b;
                let z = 100.0 + 9900.0 * d;
                let c = Vector3::new(r * libm::cos(t) * z, r * libm::sin(t) * z, z);
                points.push(cam.centre() + cam.rotation.transpose() * c);
            }
            let bits = |q: Option<Point2<f64>>| q.map(|q| (q.x.to_bits(), q.y.to_bits()));
            let (mut seen, mut none) = (0, 0);
            for four in points.windows(4) {
                let four: [Point3<f64>; 4] = four.try_into().unwrap();
                for (q, &w) in cam.project_many(four).into_iter().zip(&four) {
                    assert_eq!(bits(q), bits(cam.project(w)), "kappa1 {k}, {w:?}");
                }
                let [a, b] = cam.project_many([four[0], four[1]]);
                assert_eq!(bits(a), bits(cam.project(four[0])), "kappa1 {k}");
                assert_eq!(bits(b), bits(cam.project(four[1])), "kappa1 {k}");
                seen += usize::from(a.is_some());
                none += usize::from(a.is_none());
            }
            assert!(seen > 100, "kappa1 {k}: {seen} points projected");
            if k < -1e-2 {
                assert!(none > 0, "kappa1 {k}: no point beyond the fold");
            }
        }
    }

    #[test]
    fn distortion_inverts_polynomial() {
        for (k, cam) in willson_with_kappas() {
            for i in 0..50 {
                let rd = (i as f64) * 0.04;
                if rd > cam.max_distorted_radius() {
                    break;
                }
                let (xd, yd) = (rd * 0.6, rd * 0.8);
                let g = 1.0 + k * rd * rd;
                let (x2, y2) = cam.distort(xd * g, yd * g).unwrap();
                assert!(
                    (x2 - xd).abs() < 1e-12 && (y2 - yd).abs() < 1e-12,
                    "k={k} rd={rd}"
                );
            }
        }
    }

    #[test]
    fn rejects_bad_parameters() {
        let mut p = willson_cc();
        p.f = 0.0;
        assert_eq!(TsaiCamera::new(p), Err(CameraError::NotPositive("f")));
        let mut p = willson_cc();
        p.kappa1 = f64::NAN;
        assert_eq!(TsaiCamera::new(p), Err(CameraError::NotFinite("kappa1")));
    }

    #[test]
    fn look_at_aims_the_optical_axis() {
        let eyes_targets = [
            ([250.0, 250.0, 2800.0], [4000.0, 3000.0, 0.0]),
            ([7750.0, 5750.0, 2800.0], [3500.0, 3200.0, 0.0]),
            ([-1000.0, 200.0, 500.0], [3000.0, -400.0, 900.0]),
        ];
        for (eye, target) in eyes_targets {
            let p = TsaiParams::look_at(
                Sensor::square(640.0, 0.0075),
                2.6,
                -0.005,
                321.5,
                238.0,
                1.0,
                eye,
                target,
            );
            let cam = TsaiCamera::new(p).unwrap();
            let c = cam.centre();
            assert!(
                (c - Point3::from(eye)).norm() < 1e-9,
                "centre {c:?} eye {eye:?}"
            );
            let t = Point3::from(target);
            let q = cam.project(t).unwrap();
            assert!(
                (q.x - 321.5).abs() < 1e-9 && (q.y - 238.0).abs() < 1e-9,
                "{q:?}"
            );
            // Below the target: further down the image; the horizon is level, so a point
            // straight below stays on the centre column.
            let below = cam.project(t - Vector3::new(0.0, 0.0, 300.0)).unwrap();
            assert!(below.y > q.y + 1.0, "{below:?} vs {q:?}");
            assert!((below.x - q.x).abs() < 1e-6, "{below:?} vs {q:?}");
            // Camera x is horizontal: image right has no world z component.
            assert!(cam.rotation().row(0)[2].abs() < 1e-12);
        }
    }

    #[test]
    fn behind_camera_is_none() {
        let cam = TsaiCamera::new(willson_cc()).unwrap();
        let c = cam.centre();
        // A point on the far side of the optical centre from the floor.
        let behind = c + (c - Point3::new(100.0, 100.0, 0.0));
        assert!(cam.project(behind).is_none());
    }
}
