//! Synthetic calibration data with known truth: calibration targets, their projections with
//! Gaussian pixel noise from a seeded generator, and the truth of Willson's coplanar set.

use freespace_core::camera::{CameraModel, Sensor, TsaiCamera, TsaiParams};
use nalgebra::Point3;

use super::tsai::Setup;
use super::Correspondence;

/// The true camera of Willson's coplanar synthetic set (`csyn.c`'s constants, from the
/// PROVENANCE of `tsai-willson-cc-regenerated`).
pub fn willson_cc_truth() -> TsaiParams {
    let deg = std::f64::consts::PI / 180.0;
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

/// A `cols x rows` grid of points on the plane `z`, pitch `step` mm, first point at
/// `(start, start)`.
pub fn plane_grid(cols: usize, rows: usize, step: f64, start: f64, z: f64) -> Vec<[f64; 3]> {
    let mut out = Vec::with_capacity(cols * rows);
    for i in 0..cols {
        for j in 0..rows {
            out.push([start + step * i as f64, start + step * j as f64, z]);
        }
    }
    out
}

/// A deterministic generator of standard normal numbers (SplitMix64 and Box-Muller).
#[derive(Debug, Clone)]
pub struct Gauss {
    state: u64,
    spare: Option<f64>,
}

impl Gauss {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Gauss {
        Gauss {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            spare: None,
        }
    }

    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        // In (0, 1]: never zero, so the logarithm below is finite.
        ((z >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// The next standard normal number.
    pub fn sample(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u, v) = (self.uniform(), self.uniform());
        let r = (-2.0 * u.ln()).sqrt();
        let a = 2.0 * std::f64::consts::PI * v;
        self.spare = Some(r * a.sin());
        r * a.cos()
    }
}

/// Projects `world` points with `truth` and adds Gaussian noise of `sigma` pixels to each
/// image coordinate; points that do not project are left out.
pub fn project_grid(
    truth: &TsaiParams,
    world: &[[f64; 3]],
    sigma: f64,
    seed: u64,
) -> Vec<Correspondence> {
    let cam = TsaiCamera::new(*truth).expect("a valid truth camera");
    let mut g = Gauss::new(seed);
    world
        .iter()
        .filter_map(|&w| {
            let q = cam.project(Point3::from(w))?;
            Some(Correspondence {
                world: w,
                image: [q.x + sigma * g.sample(), q.y + sigma * g.sample()],
            })
        })
        .collect()
}

/// Standard deviation of the target's dimensions in Willson's `csyn.c`, mm.
pub const CSYN_TARGET_SIGMA_MM: f64 = 0.04;
/// Standard deviation of the image measurements in Willson's `csyn.c`, pixels.
pub const CSYN_SENSOR_SIGMA_PX: f64 = 0.02;

/// A coplanar set made as Willson's `csyn.c` makes his: the 10 x 10 grid of 20 mm pitch from
/// (10, 10) on `zw = 0`, each point projected by [`willson_cc_truth`] from a position perturbed
/// by [`CSYN_TARGET_SIGMA_MM`] in `xw yw zw` (target dimensions), then the image coordinates
/// perturbed by [`CSYN_SENSOR_SIGMA_PX`]; the world coordinates stay nominal. Another seed gives
/// another realisation of the same noise (this generator is not Willson's `gasdev`).
pub fn willson_cc_like(seed: u64) -> Vec<Correspondence> {
    let cam = TsaiCamera::new(willson_cc_truth()).expect("a valid truth camera");
    let mut g = Gauss::new(seed);
    plane_grid(10, 10, 20.0, 10.0, 0.0)
        .into_iter()
        .filter_map(|w| {
            let moved = [
                w[0] + CSYN_TARGET_SIGMA_MM * g.sample(),
                w[1] + CSYN_TARGET_SIGMA_MM * g.sample(),
                w[2] + CSYN_TARGET_SIGMA_MM * g.sample(),
            ];
            let q = cam.project(Point3::from(moved))?;
            Some(Correspondence {
                world: w,
                image: [
                    q.x + CSYN_SENSOR_SIGMA_PX * g.sample(),
                    q.y + CSYN_SENSOR_SIGMA_PX * g.sample(),
                ],
            })
        })
        .collect()
}

/// A synthetic calibration set: truth, setup (sensor constants, initial principal point at
/// the image centre) and noisy correspondences.
#[derive(Debug, Clone)]
pub struct SyntheticSet {
    /// A short description.
    pub name: &'static str,
    /// The true camera.
    pub truth: TsaiParams,
    /// What a user would know before calibrating.
    pub setup: Setup,
    /// The correspondences.
    pub points: Vec<Correspondence>,
    /// Image size, pixels.
    pub image_size: (u32, u32),
}

/// Points on `planes` parallel planes `z = k * dz`, each a `n x n` grid of pitch `step`.
fn stacked(n: usize, step: f64, planes: usize, dz: f64) -> Vec<[f64; 3]> {
    (0..planes)
        .flat_map(|k| plane_grid(n, n, step, 0.0, k as f64 * dz))
        .collect()
}

/// The points of a calibration box: 10 x 10 points at a 40 mm pitch on each of three
/// orthogonal faces (the floor, the x-z and the y-z planes).
fn calibration_box() -> Vec<[f64; 3]> {
    let mut points = Vec::with_capacity(300);
    for i in 0..10 {
        for j in 0..10 {
            let (a, b) = (20.0 + 40.0 * i as f64, 20.0 + 40.0 * j as f64);
            points.push([a, b, 0.0]); // floor face
            points.push([a, 0.0, b]); // x-z face
            points.push([0.0, a, b]); // y-z face
        }
    }
    points
}

/// Three synthetic non-coplanar sets (points on several planes) with known truth and
/// `sigma` pixels of noise: a telephoto Willson-like camera over a stack of planes, a PETS-like
/// camera (`sx != 1`, `Ncx != Nfx`) and a wide-angle 640x480 camera over a calibration box of
/// three orthogonal faces.
pub fn noncoplanar_sets(sigma: f64, seed: u64) -> Vec<SyntheticSet> {
    let deg = std::f64::consts::PI / 180.0;
    let mut sets = Vec::new();

    // 1: Willson-like sensor, f = 16 mm, 4 planes of 10 x 10 points, 300 mm cube, 1 m away.
    let t1 = TsaiParams::look_at(
        Sensor::square(576.0, 0.023),
        16.0,
        8.0e-4,
        270.0,
        195.0,
        1.0,
        [-450.0, -550.0, 800.0],
        [150.0, 150.0, 100.0],
    );
    sets.push((
        "willson-like f=16mm, 4 planes",
        t1,
        stacked(10, 30.0, 4, 70.0),
        (576, 384),
    ));

    // 2: PETS-like 768x576 from an 800-element sensor, sx = 1.02.
    let mut s2 = Sensor::square(800.0, 0.005);
    s2.nfx = 768.0;
    s2.dpx = s2.dx * s2.ncx / s2.nfx;
    let mut t2 = TsaiParams::look_at(
        s2,
        4.5,
        8.0e-3,
        395.0,
        280.0,
        1.02,
        [1800.0, -1400.0, 1500.0],
        [450.0, 450.0, 300.0],
    );
    t2.rz += 2.0 * deg; // not exactly level
    sets.push((
        "PETS-like 768x576 sx=1.02, 3 planes",
        t2,
        stacked(10, 100.0, 3, 300.0),
        (768, 576),
    ));

    // 3: wide angle 640x480, barrel distortion, a box of three orthogonal faces.
    let t3 = TsaiParams::look_at(
        Sensor::square(640.0, 0.0075),
        3.2,
        -8.0e-3,
        322.0,
        236.0,
        1.0,
        [1100.0, 900.0, 700.0],
        [0.0, 0.0, 100.0],
    );
    sets.push((
        "wide-angle 640x480, box of 3 faces",
        t3,
        calibration_box(),
        (640, 480),
    ));

    sets.into_iter()
        .enumerate()
        .map(|(k, (name, truth, world, size))| {
            let setup = Setup {
                sensor: truth.sensor,
                cx: f64::from(size.0) / 2.0,
                cy: f64::from(size.1) / 2.0,
                sx: 1.0,
            };
            SyntheticSet {
                name,
                truth,
                setup,
                points: project_grid(&truth, &world, sigma, seed.wrapping_add(k as u64)),
                image_size: size,
            }
        })
        .collect()
}
