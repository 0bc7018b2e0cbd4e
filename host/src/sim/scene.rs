//! The synthetic scene: a rectangular room (floor at `z = 0`, four walls, open above) with
//! box-shaped obstacles moving along closed paths, the camera noise level, and the bundled demo
//! site's cameras and map grid.
//!
//! The scene is the setting of the paper's figure 1 (A. Hoover and B. D. Olsen, "A real-time
//! occupancy map from multiple video streams"): a room watched by calibrated cameras, with
//! people, a chair and a robot moving about. Obstacles are axis-aligned boxes standing on the
//! floor ([`Aabb`]). Everything here is plain geometry and numbers: how a camera sees the scene
//! is [`super::render`], which cells the obstacles cover is [`super::truth`]. The demo site
//! files in `luts/demo/` are generated from [`Scene::demo`] and [`DEMO_CAMERAS`] (the ignored
//! test `generate_demo_site_files` below writes them).
//!
//! May use the core crate. The camera views ([`CameraView`], [`Rendered`]) and the ground truth
//! ([`ground_truth`], [`Coverage`], [`GroundTruth`]) are re-exported here, so a caller that
//! sets up a scene finds everything it renders and scores against in one place.

use freespace_core::camera::{Sensor, TsaiParams};
use freespace_core::map::Grid;

pub use super::render::{CameraView, Rendered};
pub use super::truth::{ground_truth, Coverage, GroundTruth};

/// Offsets added to an obstacle's base shade per face, in the order top, -x, +x, -y, +y (the
/// face's outward normal).
pub const FACE_SHADE_OFFSETS: [i16; 5] = [0, -6, -10, 5, 8];

/// The room: a rectangular floor at `z = 0` bounded by four vertical walls.
#[derive(Debug, Clone, PartialEq)]
pub struct Room {
    /// Lowest corner of the floor `(x, y)`, mm.
    pub min: [f64; 2],
    /// Highest corner of the floor `(x, y)`, mm.
    pub max: [f64; 2],
    /// Height of the walls, mm (the room is open above).
    pub wall_height: f64,
}

/// A box-shaped obstacle moving along a closed path at constant speed.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// A label, for reports.
    pub name: String,
    /// Extents in x and y of the footprint and the height, mm.
    pub size: [f64; 3],
    /// Base grey value; faces are shaded by [`FACE_SHADE_OFFSETS`]. Bases of at most 34 or at
    /// least 218 keep every face at least 38 grey levels from the background (80..=170).
    pub shade: u8,
    /// Waypoints of the footprint centre, mm, a closed loop (the last joins the first). One
    /// waypoint: the obstacle stands still; no waypoint: it stands at `(0, 0)`.
    pub path: Vec<[f64; 2]>,
    /// Speed along the path, mm per frame (negative: backwards).
    pub speed: f64,
    /// Distance along the path at frame 0, mm.
    pub start: f64,
}

impl Obstacle {
    /// The footprint centre at `frame`: `start + speed * frame` along the closed path.
    pub fn position(&self, frame: u32) -> [f64; 2] {
        let Some(&first) = self.path.first() else {
            return [0.0, 0.0];
        };
        let n = self.path.len();
        let seg = |k: usize| (self.path[k], self.path[(k + 1) % n]);
        let length = |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]).hypot(b[1] - a[1]);
        let perimeter: f64 = (0..n).map(|k| length(seg(k).0, seg(k).1)).sum();
        if perimeter.is_nan() || perimeter <= 0.0 {
            return first;
        }
        let mut d = (self.start + self.speed * frame as f64).rem_euclid(perimeter);
        for k in 0..n {
            let (a, b) = seg(k);
            let l = length(a, b);
            if d <= l && l > 0.0 {
                let s = d / l;
                return [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])];
            }
            d -= l;
        }
        first
    }

    /// The obstacle's box at `frame`: centred on [`Obstacle::position`], standing on the floor.
    pub fn aabb(&self, frame: u32) -> Aabb {
        let [x, y] = self.position(frame);
        let [sx, sy, h] = self.size;
        Aabb {
            min: [x - sx / 2.0, y - sy / 2.0, 0.0],
            max: [x + sx / 2.0, y + sy / 2.0, h],
        }
    }
}

/// A synthetic scene: the room, its moving obstacles and the camera noise.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The static room.
    pub room: Room,
    /// The moving obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Standard deviation of the additive image noise, grey levels.
    pub noise_sigma: f64,
    /// Seed of the noise.
    pub seed: u64,
}

/// An axis-aligned box in world coordinates, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lowest corner `(x, y, z)`.
    pub min: [f64; 3],
    /// Highest corner `(x, y, z)`.
    pub max: [f64; 3],
}

impl Aabb {
    /// The 8 corners.
    pub fn corners(&self) -> [[f64; 3]; 8] {
        let (a, b) = (self.min, self.max);
        core::array::from_fn(|k| {
            [
                if k & 1 == 0 { a[0] } else { b[0] },
                if k & 2 == 0 { a[1] } else { b[1] },
                if k & 4 == 0 { a[2] } else { b[2] },
            ]
        })
    }

    /// Slab test: the ray parameter `t > 0` where `origin + t * dir` enters the box, and the
    /// entry face (0 top or bottom, 1 -x, 2 +x, 3 -y, 4 +y), or `None` when the ray misses it
    /// or starts inside it.
    pub fn entry(&self, origin: [f64; 3], dir: [f64; 3]) -> Option<(f64, usize)> {
        let mut t_near = f64::NEG_INFINITY;
        let mut t_far = f64::INFINITY;
        let mut face = 0;
        for axis in 0..3 {
            let (o, d) = (origin[axis], dir[axis]);
            if d == 0.0 {
                if o < self.min[axis] || o > self.max[axis] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / d;
            let (t0, t1) = ((self.min[axis] - o) * inv, (self.max[axis] - o) * inv);
            // Entering through the min face when moving up the axis, else the max face.
            let (t_in, t_out, f_in) = if inv > 0.0 {
                (t0, t1, [1, 3, 0][axis])
            } else {
                (t1, t0, [2, 4, 0][axis])
            };
            if t_in > t_near {
                t_near = t_in;
                face = f_in;
            }
            t_far = t_far.min(t_out);
            if t_near > t_far {
                return None;
            }
        }
        (t_near > 0.0 && t_near.is_finite()).then_some((t_near, face))
    }
}

impl Scene {
    /// The bundled demo scene: an 8000 x 6000 mm room with 2500 mm walls, two people, a wheeled
    /// chair being pushed around and a small robot, all moving; noise `sigma = 3`, seed 1.
    pub fn demo() -> Scene {
        let obstacle = |name: &str, size, shade, path: &[[f64; 2]], speed, start| Obstacle {
            name: name.to_string(),
            size,
            shade,
            path: path.to_vec(),
            speed,
            start,
        };
        Scene {
            room: Room {
                min: [0.0, 0.0],
                max: [8000.0, 6000.0],
                wall_height: 2500.0,
            },
            obstacles: vec![
                obstacle(
                    "person A",
                    [500.0, 400.0, 1750.0],
                    34,
                    &[
                        [1500.0, 1500.0],
                        [6500.0, 1500.0],
                        [6500.0, 4500.0],
                        [1500.0, 4500.0],
                    ],
                    25.0,
                    0.0,
                ),
                obstacle(
                    "person B",
                    [450.0, 450.0, 1650.0],
                    222,
                    &[[2000.0, 4800.0], [6000.0, 3800.0], [4000.0, 1200.0]],
                    20.0,
                    3000.0,
                ),
                obstacle(
                    "wheeled chair",
                    [650.0, 650.0, 1000.0],
                    32,
                    &[
                        [5200.0, 2400.0],
                        [6800.0, 3000.0],
                        [5800.0, 4600.0],
                        [4200.0, 3600.0],
                    ],
                    12.0,
                    0.0,
                ),
                obstacle(
                    "robot",
                    [600.0, 500.0, 450.0],
                    230,
                    &[
                        [1200.0, 3000.0],
                        [3000.0, 5000.0],
                        [5000.0, 5000.0],
                        [3000.0, 1000.0],
                    ],
                    15.0,
                    1000.0,
                ),
            ],
            noise_sigma: 3.0,
            seed: 1,
        }
    }

    /// The obstacles' boxes at `frame`, one per obstacle in the order of [`Scene::obstacles`].
    pub fn boxes(&self, frame: u32) -> Vec<Aabb> {
        self.obstacles.iter().map(|o| o.aabb(frame)).collect()
    }
}

// ---------------------------------------------------------------------------------------------
// The demo site.

/// One camera of the bundled demo site (`luts/demo/`): where it is, where it looks, its lens.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemoCamera {
    /// Camera name, also the calibration file's stem (`cam0` -> `cam0.toml`).
    pub name: &'static str,
    /// Optical centre, world mm.
    pub eye: [f64; 3],
    /// The floor point on the optical axis, world mm.
    pub target: [f64; 3],
    /// Effective focal length, mm.
    pub f: f64,
    /// Radial distortion coefficient, 1/mm² (Tsai's convention, from the distorted side).
    pub kappa1: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

/// Image width of the demo cameras, pixels.
pub const DEMO_WIDTH: u32 = 640;
/// Image height of the demo cameras, pixels.
pub const DEMO_HEIGHT: u32 = 480;

/// The four demo cameras: near the room's corners (inset 250 mm, 2800 mm up), each looking
/// across the room at a floor point 1.4 m from the room centre on its own side (the paper's
/// figure 1).
///
/// The aim is tuned so that every 50 mm cell of [`demo_grid`] is seen by the pixel centres of
/// at least two cameras (2.2 % by two, 10.3 % by three, 87.5 % by all four): the floor under
/// and behind a camera is seen by the opposite camera and, because each aim is turned about
/// 7.5° from the room centre towards the neighbouring corner along the short (6 m) wall, by
/// that neighbour. Aiming straight at the centre leaves a few hundred cells near the corners
/// seen by one camera only, and a few far cells (sampled coarser than 50 mm at 8-10 m) by none.
///
/// Lens: `f = 2.4 mm` (about 90° horizontal field of view on the 4.8 mm sensor) and
/// `kappa1 = -0.004 / mm²`: 3.6 % radial distortion at the image corner (`Rd = 3 mm`), well
/// inside the model's domain (`Rd < 9.1 mm`). In Tsai's convention
/// (`Ru = Rd (1 + kappa1 Rd²)`) a negative `kappa1` stretches the image outwards (pincushion);
/// a barrel lens has `kappa1 > 0`.
pub const DEMO_CAMERAS: [DemoCamera; 4] = [
    DemoCamera {
        name: "cam0",
        eye: [250.0, 250.0, 2800.0],
        target: [2600.0, 2500.0, 0.0],
        f: 2.4,
        kappa1: -0.004,
        cx: 321.4,
        cy: 238.2,
    },
    DemoCamera {
        name: "cam1",
        eye: [7750.0, 250.0, 2800.0],
        target: [5400.0, 2500.0, 0.0],
        f: 2.4,
        kappa1: -0.004,
        cx: 318.7,
        cy: 241.1,
    },
    DemoCamera {
        name: "cam2",
        eye: [7750.0, 5750.0, 2800.0],
        target: [5400.0, 3500.0, 0.0],
        f: 2.4,
        kappa1: -0.004,
        cx: 320.2,
        cy: 240.6,
    },
    DemoCamera {
        name: "cam3",
        eye: [250.0, 5750.0, 2800.0],
        target: [2600.0, 3500.0, 0.0],
        f: 2.4,
        kappa1: -0.004,
        cx: 319.1,
        cy: 238.9,
    },
];

/// The demo cameras' sensor: 1/3" (4.8 x 3.6 mm), 640 x 480 square 7.5 µm pixels sampled one
/// to one.
pub fn demo_sensor() -> Sensor {
    Sensor::square(DEMO_WIDTH as f64, 0.0075)
}

impl DemoCamera {
    /// The camera's Tsai parameters ([`TsaiParams::look_at`] with the demo sensor, `sx = 1`).
    pub fn params(&self) -> TsaiParams {
        TsaiParams::look_at(
            demo_sensor(),
            self.f,
            self.kappa1,
            self.cx,
            self.cy,
            1.0,
            self.eye,
            self.target,
        )
    }
}

/// The demo site's map grid: 50 mm cells covering the 8000 x 6000 mm room.
pub fn demo_grid() -> Grid {
    Grid {
        origin_x: 0.0,
        origin_y: 0.0,
        cell_size: 50.0,
        cols: 160,
        rows: 120,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use freespace_core::camera::{CameraModel, TsaiCamera};
    use std::path::PathBuf;

    fn demo_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../luts/demo")
    }

    /// The serde/TOML form of a demo camera's parameters, with a comment header.
    fn camera_toml(c: &DemoCamera) -> String {
        let p = c.params();
        let s = p.sensor;
        format!(
            "# Demo camera {name}: Tsai parameters (Willson's conventions).\n\
             # Units: millimetres (world, sensor), pixels (cx, cy), radians (rx, ry, rz),\n\
             # 1/mm^2 (kappa1). World to camera: R(rx, ry, rz) * p + (tx, ty, tz).\n\
             # Eye (optical centre) {eye:?} mm, looking at the floor point {target:?} mm.\n\
             # Generated by TsaiParams::look_at (host/src/sim/scene.rs, DEMO_CAMERAS).\n\
             f = {:?}\nkappa1 = {:?}\ncx = {:?}\ncy = {:?}\nsx = {:?}\n\
             tx = {:?}\nty = {:?}\ntz = {:?}\nrx = {:?}\nry = {:?}\nrz = {:?}\n\n\
             [sensor]\nncx = {:?}\nnfx = {:?}\ndx = {:?}\ndy = {:?}\ndpx = {:?}\ndpy = {:?}\n",
            p.f,
            p.kappa1,
            p.cx,
            p.cy,
            p.sx,
            p.tx,
            p.ty,
            p.tz,
            p.rx,
            p.ry,
            p.rz,
            s.ncx,
            s.nfx,
            s.dx,
            s.dy,
            s.dpx,
            s.dpy,
            name = c.name,
            eye = c.eye,
            target = c.target,
        )
    }

    fn site_toml() -> String {
        let g = demo_grid();
        let mut s = format!(
            "# The bundled demo site: an 8000 x 6000 mm room, four cameras near the corners.\n\
             # Scene and camera placement: host/src/sim/scene.rs (Scene::demo, DEMO_CAMERAS).\n\
             name = \"demo\"\n\n[grid]\norigin_x = {:?}\norigin_y = {:?}\ncell_size = {:?}\n\
             cols = {}\nrows = {}\n",
            g.origin_x, g.origin_y, g.cell_size, g.cols, g.rows
        );
        for c in &DEMO_CAMERAS {
            s += &format!(
                "\n[[camera]]\nname = \"{0}\"\ncalibration = \"{0}.toml\"\nwidth = {1}\n\
                 height = {2}\nthreshold = 25\n",
                c.name, DEMO_WIDTH, DEMO_HEIGHT
            );
        }
        s
    }

    /// Prints the demo site files; with `FREESPACE_WRITE_DEMO=1` also writes them to
    /// `luts/demo/`. Run: `cargo test -p freespace-host --lib sim::scene -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn generate_demo_site_files() {
        let write = std::env::var_os("FREESPACE_WRITE_DEMO").is_some();
        let mut files: Vec<(String, String)> = DEMO_CAMERAS
            .iter()
            .map(|c| (format!("{}.toml", c.name), camera_toml(c)))
            .collect();
        files.push(("site.toml".into(), site_toml()));
        for (name, text) in files {
            println!("=== {name}\n{text}");
            if write {
                std::fs::write(demo_dir().join(&name), text).unwrap();
            }
        }
    }

    #[test]
    fn demo_files_match_look_at() {
        for c in &DEMO_CAMERAS {
            let path = demo_dir().join(format!("{}.toml", c.name));
            let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
            let got: TsaiParams = toml::from_str(&text).unwrap();
            let want = c.params();
            let (g, w) = (got.sensor, want.sensor);
            let pairs = [
                (got.f, want.f),
                (got.kappa1, want.kappa1),
                (got.cx, want.cx),
                (got.cy, want.cy),
                (got.sx, want.sx),
                (got.tx, want.tx),
                (got.ty, want.ty),
                (got.tz, want.tz),
                (got.rx, want.rx),
                (got.ry, want.ry),
                (got.rz, want.rz),
                (g.ncx, w.ncx),
                (g.nfx, w.nfx),
                (g.dx, w.dx),
                (g.dy, w.dy),
                (g.dpx, w.dpx),
                (g.dpy, w.dpy),
            ];
            for (k, (a, b)) in pairs.iter().enumerate() {
                assert!((a - b).abs() <= 1e-9, "{}: field {k}: {a} vs {b}", c.name);
            }
            let cam = TsaiCamera::new(got).unwrap();
            let e = cam.centre();
            let err = (e.x - c.eye[0]).abs() + (e.y - c.eye[1]).abs() + (e.z - c.eye[2]).abs();
            assert!(err < 1e-6, "{}: centre {e:?} vs eye {:?}", c.name, c.eye);
        }
        // The site file: the grid and the cameras as documented.
        let text = std::fs::read_to_string(demo_dir().join("site.toml")).unwrap();
        let site: toml::Table = toml::from_str(&text).unwrap();
        assert_eq!(site["name"].as_str(), Some("demo"));
        let grid: Grid = site["grid"].clone().try_into().unwrap();
        assert_eq!(grid, demo_grid());
        let cams = site["camera"].as_array().unwrap();
        assert_eq!(cams.len(), DEMO_CAMERAS.len());
        for (t, c) in cams.iter().zip(&DEMO_CAMERAS) {
            assert_eq!(t["name"].as_str(), Some(c.name));
            assert_eq!(
                t["calibration"].as_str(),
                Some(format!("{}.toml", c.name).as_str())
            );
            assert_eq!(t["width"].as_integer(), Some(DEMO_WIDTH as i64));
            assert_eq!(t["height"].as_integer(), Some(DEMO_HEIGHT as i64));
            assert_eq!(t["threshold"].as_integer(), Some(25));
        }
    }

    #[test]
    fn demo_site_sees_every_cell() {
        let grid = demo_grid();
        let mut seen_by = vec![0u8; grid.cell_count()];
        for c in &DEMO_CAMERAS {
            let cam = TsaiCamera::new(c.params()).unwrap();
            // The whole image is inside the lens model's domain, with margin.
            let far = [
                (-0.5, -0.5),
                (DEMO_WIDTH as f64 - 0.5, -0.5),
                (-0.5, DEMO_HEIGHT as f64 - 0.5),
                (DEMO_WIDTH as f64 - 0.5, DEMO_HEIGHT as f64 - 0.5),
            ]
            .iter()
            .map(|&(i, j)| {
                let (x, y) = cam.image_to_sensor([i, j].into());
                x.hypot(y)
            })
            .fold(0.0, f64::max);
            assert!(
                far < 0.8 * cam.max_distorted_radius(),
                "{}: image corner radius {far} mm vs domain {} mm",
                c.name,
                cam.max_distorted_radius()
            );
            let mine = coverage_counts(&[c.params()], &grid);
            for (k, &m) in mine.iter().enumerate() {
                seen_by[k] += m;
            }
            let n = mine.iter().filter(|&&m| m > 0).count();
            println!(
                "{}: sees {n} of {} cells ({:.1} %)",
                c.name,
                grid.cell_count(),
                100.0 * n as f64 / grid.cell_count() as f64
            );
        }
        let total = grid.cell_count() as f64;
        for m in 0..=4u8 {
            let n = seen_by.iter().filter(|&&s| s == m).count();
            println!(
                "cells seen by exactly {m} cameras: {n} ({:.2} %)",
                100.0 * n as f64 / total
            );
        }
        if std::env::var_os("FREESPACE_COVERAGE_MAP").is_some() {
            for r in (0..grid.rows).step_by(3).rev() {
                let line: String = (0..grid.cols)
                    .step_by(2)
                    .map(|c| {
                        let m = (r..(r + 3).min(grid.rows))
                            .flat_map(|rr| (c..c + 2).map(move |cc| (rr * grid.cols + cc) as usize))
                            .map(|k| seen_by[k])
                            .min()
                            .unwrap();
                        (b'0' + m) as char
                    })
                    .collect();
                println!("{line}");
            }
        }
        let unseen: Vec<_> = (0..seen_by.len()).filter(|&k| seen_by[k] == 0).collect();
        assert!(unseen.is_empty(), "unseen cells: {unseen:?}");
        let once = seen_by.iter().filter(|&&s| s == 1).count();
        assert_eq!(once, 0, "cells seen by one camera only");
        assert_eq!(
            seen_by,
            coverage_counts(&DEMO_CAMERAS.map(|c| c.params()), &grid)
        );
    }

    fn coverage_counts(params: &[TsaiParams], grid: &Grid) -> Vec<u8> {
        let mut seen_by = vec![0u8; grid.cell_count()];
        for p in params {
            let cam = TsaiCamera::new(*p).unwrap();
            let mut mine = vec![false; grid.cell_count()];
            for j in 0..DEMO_HEIGHT {
                for i in 0..DEMO_WIDTH {
                    let Some(ray) = cam.back_project([i as f64, j as f64].into()) else {
                        continue;
                    };
                    if let Some(q) = ray.intersect_plane_z(0.0) {
                        if let Some(k) = grid.index_of(q.x, q.y) {
                            mine[k as usize] = true;
                        }
                    }
                }
            }
            for (k, &m) in mine.iter().enumerate() {
                seen_by[k] += m as u8;
            }
        }
        seen_by
    }

    #[test]
    fn obstacles_move_along_their_paths() {
        let o = Obstacle {
            name: "square".into(),
            size: [100.0, 100.0, 100.0],
            shade: 30,
            path: vec![[0.0, 0.0], [1000.0, 0.0], [1000.0, 1000.0], [0.0, 1000.0]],
            speed: 250.0,
            start: 500.0,
        };
        assert_eq!(o.position(0), [500.0, 0.0]);
        assert_eq!(o.position(2), [1000.0, 0.0]);
        assert_eq!(o.position(4), [1000.0, 500.0]);
        assert_eq!(o.position(6), [1000.0, 1000.0]);
        assert_eq!(o.position(14), [0.0, 0.0]);
        assert_eq!(o.position(16), [500.0, 0.0]);
        let b = o.aabb(6);
        assert_eq!(b.min, [950.0, 950.0, 0.0]);
        assert_eq!(b.max, [1050.0, 1050.0, 100.0]);
        // The demo obstacles stay inside the room and all move.
        let scene = Scene::demo();
        for (k, o) in scene.obstacles.iter().enumerate() {
            assert_ne!(o.position(0), o.position(50), "{}", o.name);
            for frame in 0..400 {
                let b = scene.boxes(frame)[k];
                assert!(b.min[0] > 300.0 && b.min[1] > 300.0, "{} {frame}", o.name);
                assert!(b.max[0] < 7700.0 && b.max[1] < 5700.0, "{} {frame}", o.name);
            }
        }
    }
}
