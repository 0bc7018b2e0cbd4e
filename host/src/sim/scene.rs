//! Deterministic synthetic scenes: grey-level images of a room seen by any Tsai cameras, with
//! box-shaped obstacles moving along paths, image noise and per-frame ground truth.
//!
//! The scene is the setting of the paper's figure 1: a rectangular room (textured floor, four
//! textured walls, open above the walls) watched by calibrated cameras, with people, a chair and
//! a robot moving about. Obstacles are axis-aligned boxes standing on the floor ([`Aabb`]).
//!
//! Rendering is by ray casting pixel centres: pixel `(i, j)` looks along
//! `camera.back_project((i, j))`. The static part (which surface each pixel's ray meets first,
//! floor or wall, and its grey value) does not change between frames and is cast once by
//! [`CameraView::new`]; a frame then only tests the boxes ([`CameraView::render`]), rows in
//! parallel. Everything is a pure function of the scene, the camera and the frame number:
//! textures are hashed from world coordinates, noise from `(scene.seed, camera, frame, pixel)`
//! with a counter-based generator, so results never depend on thread scheduling.
//!
//! # Grey values, and an honest caveat
//!
//! * Floor: tiles with grout, per-tile variation and a low-frequency swell, grey 80..=170.
//! * Walls: vertical panels with seams and a skirting board, grey 80..=170 (a different
//!   pattern from the floor).
//! * Rays that leave the room over the walls: a constant [`OUTSIDE_SHADE`] (also in 80..=170).
//! * Pixels outside the lens model's domain: [`INVALID_SHADE`], never covered by obstacles.
//! * Obstacles: a base [`Obstacle::shade`] with faces shaded by orientation
//!   ([`FACE_SHADE_OFFSETS`], -10..=+8). The demo obstacles are dark (34, 32) or bright
//!   (222, 230), so every face lies in 22..=42 or 212..=238, at least 38 grey levels from any
//!   background value. The demo's noise (`sigma = 3`) is bounded at `±3.47 sigma = ±10.4` by
//!   the generator below, so every box pixel differs from the background by more than 27,
//!   above the demo site's threshold of 25, in every frame.
//!
//! This contrast is chosen on purpose so that the synthetic demo separates what the freespace
//! algorithm does from how well a threshold separates objects from the floor. A real scene has
//! low-contrast objects too (a grey coat on a grey floor, shadows, reflections), where a fixed
//! threshold misses or invents differences; that trade-off is the paper's section 5 and is not
//! modelled here unless a caller picks an obstacle shade inside the background range.
//!
//! # Noise
//!
//! Additive, approximately Gaussian with standard deviation [`Scene::noise_sigma`]: the sum of
//! four independent uniform variates (Irwin-Hall, scaled to unit variance; bounded at
//! `±2·sqrt(3) ≈ ±3.46`), rounded and clamped to 0..=255.

use freespace_core::camera::{Camera, CameraModel, CameraParams, Sensor, TsaiParams};
use freespace_core::map::Grid;
use rayon::prelude::*;

/// Grey value of pixels whose ray leaves the room above the walls.
pub const OUTSIDE_SHADE: u8 = 150;

/// Grey value of pixels outside the lens model's domain (no ray).
pub const INVALID_SHADE: u8 = 0;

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
// Hashing and noise.

/// The splitmix64 finaliser: a bijective 64-bit mixer.
fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A hash of integer lattice coordinates, for textures.
fn hash2(a: i64, b: i64, salt: u64) -> u64 {
    mix64(mix64(a as u64 ^ salt.rotate_left(17)) ^ (b as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93))
}

/// An approximately standard normal variate from 64 random bits: the sum of four 16-bit
/// uniforms, centred and scaled to unit variance.
fn gauss_from_bits(h: u64) -> f64 {
    let sum = (h & 0xFFFF) + ((h >> 16) & 0xFFFF) + ((h >> 32) & 0xFFFF) + (h >> 48);
    // Each term is uniform on 0..=65535: mean 32767.5, variance (65536² - 1) / 12.
    const MEAN: f64 = 4.0 * 32767.5;
    const STD: f64 = 37837.2; // sqrt(4 * (65536² - 1) / 12)
    (sum as f64 - MEAN) / STD
}

// ---------------------------------------------------------------------------------------------
// Textures.

/// Grey value of the floor at `(x, y)`: 600 mm tiles with 10 mm grout, per-tile variation, a
/// chequer, a low-frequency swell and a 25 mm speckle; 80..=170.
fn floor_shade(x: f64, y: f64) -> u8 {
    const TILE: f64 = 600.0;
    let (tx, ty) = ((x / TILE).floor(), (y / TILE).floor());
    let (u, v) = (x - tx * TILE, y - ty * TILE);
    let (tx, ty) = (tx as i64, ty as i64);
    let swell = 8.0 * (x / 1300.0 + 0.7).sin() * (y / 1700.0 - 0.3).cos();
    let speckle = (hash2((x / 25.0).floor() as i64, (y / 25.0).floor() as i64, 7) % 9) as f64 - 4.0;
    let base = if u < 10.0 || v < 10.0 {
        95.0
    } else {
        let chequer = if (tx + ty).rem_euclid(2) == 0 {
            12.0
        } else {
            -12.0
        };
        125.0 + chequer + (hash2(tx, ty, 1) % 25) as f64 - 12.0
    };
    (base + swell + speckle).round().clamp(80.0, 170.0) as u8
}

/// Grey value of wall `wall` (0..4) at horizontal position `s` along it and height `z`:
/// 1000 mm panels with 8 mm seams, a 120 mm skirting board and a vertical gradient; 80..=170.
fn wall_shade(wall: usize, s: f64, z: f64) -> u8 {
    const PANEL: f64 = 1000.0;
    let p = (s / PANEL).floor();
    let u = s - p * PANEL;
    let value = if z < 120.0 {
        100.0
    } else if u < 8.0 {
        118.0
    } else {
        let panel = (hash2(p as i64, wall as i64, 3) % 21) as f64 - 10.0;
        let grain = (hash2(
            (s / 40.0).floor() as i64,
            (z / 40.0).floor() as i64,
            11 + wall as u64,
        ) % 5) as f64
            - 2.0;
        145.0 + panel + grain + 12.0 * (z / 2500.0)
    };
    value.round().clamp(80.0, 170.0) as u8
}

/// What a pixel's ray meets in the empty room.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Surface {
    /// The pixel is outside the lens model's domain.
    Invalid,
    /// The floor inside the room.
    Floor,
    /// One of the walls.
    Wall,
    /// Nothing: the ray leaves over the walls.
    Outside,
}

/// First hit of a ray with the empty room: `(t, surface, shade)`, `t = inf` when it leaves.
fn cast_room(room: &Room, o: [f64; 3], d: [f64; 3]) -> (f64, Surface, u8) {
    let mut best = (f64::INFINITY, Surface::Outside, OUTSIDE_SHADE);
    let inside = |v: f64, lo: f64, hi: f64| v >= lo && v <= hi;
    if d[2] < 0.0 && o[2] > 0.0 {
        let t = -o[2] / d[2];
        let (x, y) = (o[0] + t * d[0], o[1] + t * d[1]);
        if inside(x, room.min[0], room.max[0]) && inside(y, room.min[1], room.max[1]) {
            best = (t, Surface::Floor, floor_shade(x, y));
        }
    }
    // Walls 0, 1 at x = min, max (position along them: y); walls 2, 3 at y = min, max (x).
    for wall in 0..4 {
        let axis = wall / 2;
        let other = 1 - axis;
        let plane = if wall % 2 == 0 {
            room.min[axis]
        } else {
            room.max[axis]
        };
        if d[axis] == 0.0 {
            continue;
        }
        let t = (plane - o[axis]) / d[axis];
        if !(t > 0.0 && t < best.0) {
            continue;
        }
        let s = o[other] + t * d[other];
        let z = o[2] + t * d[2];
        if inside(s, room.min[other], room.max[other]) && inside(z, 0.0, room.wall_height) {
            best = (t, Surface::Wall, wall_shade(wall, s - room.min[other], z));
        }
    }
    best
}

// ---------------------------------------------------------------------------------------------
// Rendering.

/// The static scene as one camera sees it: per pixel its ray and the first surface of the empty
/// room it meets, so that a frame only has to test the obstacles' boxes.
#[derive(Debug, Clone)]
pub struct CameraView {
    camera: Camera,
    width: u32,
    height: u32,
    origin: [f64; 3],
    /// Per pixel, row-major.
    rays: Vec<PixelRay>,
    noise_key: u64,
}

/// One pixel's ray and what it meets in the empty room.
#[derive(Debug, Clone, Copy)]
struct PixelRay {
    /// Direction in world coordinates (zero when invalid).
    dir: [f64; 3],
    /// Direction in camera coordinates divided by its z (the pinhole image point), for culling
    /// boxes; NaN when invalid.
    pinhole: [f64; 2],
    /// Ray parameter of the static hit (`inf` when the ray leaves the room).
    t: f64,
    /// Grey value of the static hit.
    shade: u8,
    /// The surface hit.
    surface: Surface,
}

/// One rendered frame of one camera.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rendered {
    /// Grey values, row-major, `width * height`.
    pub pixels: Vec<u8>,
    /// Per pixel: the ray reaches the floor before any box or wall (the pixel truly sees empty
    /// floor).
    pub sees_floor: Vec<bool>,
    /// Per pixel: 0 when no obstacle is in front of the static scene, else `k + 1` for
    /// obstacle `k` of [`Scene::obstacles`] (the one hit first).
    pub obstacle: Vec<u16>,
}

/// A box prepared for one frame of one camera.
struct FrameBox {
    aabb: Aabb,
    /// Face shades: top, -x, +x, -y, +y.
    shades: [u8; 5],
    /// Bounding rectangle of the box's pinhole image `(min_u, min_v, max_u, max_v)`, or `None`
    /// when part of the box is not in front of the camera (then every pixel is tested).
    cull: Option<[f64; 4]>,
}

impl CameraView {
    /// Casts the empty room of `scene` for every pixel of a `width x height` image of `camera`.
    ///
    /// Only `scene.room` is used; obstacles, noise and seed are taken from the scene given to
    /// [`CameraView::render`].
    pub fn new(camera: &Camera, width: u32, height: u32, scene: &Scene) -> CameraView {
        let c = camera.centre();
        let origin = [c.x, c.y, c.z];
        let rot = camera.rotation();
        let n = width as usize * height as usize;
        let rays: Vec<PixelRay> = (0..n)
            .into_par_iter()
            .map(|k| {
                let (i, j) = (k % width as usize, k / width as usize);
                match camera.back_project([i as f64, j as f64].into()) {
                    Some(ray) => {
                        let d = [ray.direction.x, ray.direction.y, ray.direction.z];
                        let dc = rot * ray.direction;
                        let pin = [dc.x / dc.z, dc.y / dc.z];
                        let (t, surface, shade) = cast_room(&scene.room, origin, d);
                        PixelRay {
                            dir: d,
                            pinhole: pin,
                            t,
                            shade,
                            surface,
                        }
                    }
                    None => PixelRay {
                        dir: [0.0; 3],
                        pinhole: [f64::NAN; 2],
                        t: f64::INFINITY,
                        shade: INVALID_SHADE,
                        surface: Surface::Invalid,
                    },
                }
            })
            .collect();
        // The noise stream of this camera: a hash of its parameters and image size.
        let key_values: Vec<f64> = match camera.params() {
            CameraParams::Tsai(p) => {
                let s = &p.sensor;
                vec![
                    s.ncx, s.nfx, s.dx, s.dy, s.dpx, s.dpy, p.f, p.kappa1, p.cx, p.cy, p.sx, p.tx,
                    p.ty, p.tz, p.rx, p.ry, p.rz,
                ]
            }
            CameraParams::Brown(p) => {
                let mut v = vec![p.fx, p.fy, p.cx, p.cy, p.k1, p.k2, p.p1, p.p2, p.k3];
                v.extend(p.rvec);
                v.extend(p.tvec);
                v
            }
        };
        let noise_key = key_values
            .iter()
            .fold(mix64(((width as u64) << 32) | height as u64), |h, v| {
                mix64(h ^ v.to_bits())
            });
        CameraView {
            camera: *camera,
            width,
            height,
            origin,
            rays,
            noise_key,
        }
    }

    /// The views of every camera of `site` (in site order) of the empty room of `scene`, cast
    /// in parallel.
    pub fn for_site(site: &crate::setup::site::Site, scene: &Scene) -> Vec<CameraView> {
        use rayon::prelude::*;
        site.cameras
            .par_iter()
            .map(|c| CameraView::new(&c.camera, c.width, c.height, scene))
            .collect()
    }

    /// Image width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The camera this view was cast for.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The empty room without noise (what the median of many empty frames would give): the
    /// background image of the paper's section 3.
    pub fn background(&self) -> Vec<u8> {
        self.rays.iter().map(|r| r.shade).collect()
    }

    /// Per pixel: the pixel's ray meets the floor of the empty room (before any wall).
    pub fn floor_mask(&self) -> Vec<bool> {
        self.rays
            .iter()
            .map(|r| r.surface == Surface::Floor)
            .collect()
    }

    /// Renders `frame`: the static room, `scene`'s obstacles at that frame and noise seeded by
    /// `(scene.seed, this camera, frame)`.
    pub fn render(&self, scene: &Scene, frame: u32) -> Rendered {
        let boxes: Vec<FrameBox> = scene
            .obstacles
            .iter()
            .map(|o| self.prepare_box(o, frame))
            .collect();
        let w = self.width as usize;
        let n = w * self.height as usize;
        let mut out = Rendered {
            pixels: vec![0; n],
            sees_floor: vec![false; n],
            obstacle: vec![0; n],
        };
        let sigma = scene.noise_sigma;
        let frame_key = mix64(mix64(scene.seed ^ self.noise_key).wrapping_add(frame as u64));
        out.pixels
            .par_chunks_mut(w)
            .zip(out.sees_floor.par_chunks_mut(w))
            .zip(out.obstacle.par_chunks_mut(w))
            .enumerate()
            .for_each(|(j, ((pixels, floor), obstacle))| {
                for i in 0..w {
                    let k = j * w + i;
                    let ray = &self.rays[k];
                    let surface = ray.surface;
                    let mut t_best = ray.t;
                    let mut shade = ray.shade;
                    let mut hit = 0u16;
                    if surface != Surface::Invalid {
                        let [u, v] = ray.pinhole;
                        for (b, fb) in boxes.iter().enumerate() {
                            if let Some([u0, v0, u1, v1]) = fb.cull {
                                if !(u >= u0 && u <= u1 && v >= v0 && v <= v1) {
                                    continue;
                                }
                            }
                            if let Some((t, face)) = fb.aabb.entry(self.origin, ray.dir) {
                                if t < t_best {
                                    t_best = t;
                                    shade = fb.shades[face];
                                    hit = b as u16 + 1;
                                }
                            }
                        }
                    }
                    floor[i] = hit == 0 && surface == Surface::Floor;
                    obstacle[i] = hit;
                    pixels[i] = if sigma > 0.0 && surface != Surface::Invalid {
                        let h = mix64(frame_key ^ (k as u64).wrapping_mul(0xA24B_AED4_963E_E407));
                        (shade as f64 + sigma * gauss_from_bits(h))
                            .round()
                            .clamp(0.0, 255.0) as u8
                    } else {
                        shade
                    };
                }
            });
        out
    }

    fn prepare_box(&self, o: &Obstacle, frame: u32) -> FrameBox {
        let aabb = o.aabb(frame);
        let shades = FACE_SHADE_OFFSETS.map(|d| (o.shade as i16 + d).clamp(0, 255) as u8);
        let mut rect = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut in_front = true;
        for c in aabb.corners() {
            let pc = self.camera.world_to_camera(c.into());
            if pc.z.is_nan() || pc.z <= 1e-6 {
                in_front = false;
                break;
            }
            let (u, v) = (pc.x / pc.z, pc.y / pc.z);
            rect = [
                rect[0].min(u),
                rect[1].min(v),
                rect[2].max(u),
                rect[3].max(v),
            ];
        }
        // A convex box entirely in front of the camera has its pinhole image inside the hull of
        // its corners' images; a small margin covers rounding.
        let m = 1e-9 * (1.0 + rect.iter().fold(0.0f64, |a, v| a.max(v.abs())));
        let cull = in_front.then_some([rect[0] - m, rect[1] - m, rect[2] + m, rect[3] + m]);
        FrameBox { aabb, shades, cull }
    }
}

// ---------------------------------------------------------------------------------------------
// Ground truth.

/// How much of a map cell lies under obstacle footprints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Coverage {
    /// No part of the cell (of positive area) is under a footprint.
    Empty,
    /// Some but not all of the cell is under footprints.
    Partial,
    /// All of the cell is under footprints (possibly of several obstacles together).
    Full,
}

/// The true occupancy of the floor grid at one frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GroundTruth {
    /// Number of columns of the grid.
    pub cols: u32,
    /// Number of rows of the grid.
    pub rows: u32,
    /// Per cell, row-major (`row * cols + col`): the share under obstacle footprints.
    pub coverage: Vec<Coverage>,
}

impl GroundTruth {
    /// The coverage of cell `(col, row)`, or `None` outside the grid.
    pub fn get(&self, col: u32, row: u32) -> Option<Coverage> {
        if col >= self.cols || row >= self.rows {
            return None;
        }
        self.coverage
            .get(row as usize * self.cols as usize + col as usize)
            .copied()
    }

    /// Number of cells with coverage `c`.
    pub fn count(&self, c: Coverage) -> usize {
        self.coverage.iter().filter(|&&x| x == c).count()
    }
}

/// Exact coverage of every cell of `grid` by the footprints of `scene`'s obstacles at `frame`:
/// rectangle intersection of the cell with each footprint, and for several footprints meeting
/// in one cell an exact union test (no area arithmetic, so no rounding decides `Full`).
/// Footprints that only touch a cell's edge do not cover it.
pub fn ground_truth(grid: &Grid, scene: &Scene, frame: u32) -> GroundTruth {
    let (cols, rows) = (grid.cols as usize, grid.rows as usize);
    let mut pieces: Vec<Vec<[f64; 4]>> = vec![Vec::new(); cols * rows];
    let cell_rect = |c: usize, r: usize| {
        let x0 = grid.origin_x + c as f64 * grid.cell_size;
        let y0 = grid.origin_y + r as f64 * grid.cell_size;
        [x0, y0, x0 + grid.cell_size, y0 + grid.cell_size]
    };
    for b in scene.boxes(frame) {
        if !(b.max[0] > b.min[0] && b.max[1] > b.min[1]) {
            continue;
        }
        let span = |lo: f64, hi: f64, origin: f64, n: usize| {
            let a = ((lo - origin) / grid.cell_size).floor().max(0.0);
            let z = ((hi - origin) / grid.cell_size).ceil().min(n as f64);
            (a as usize, z.max(a) as usize)
        };
        let (c0, c1) = span(b.min[0], b.max[0], grid.origin_x, cols);
        let (r0, r1) = span(b.min[1], b.max[1], grid.origin_y, rows);
        for r in r0..r1 {
            for c in c0..c1 {
                let [x0, y0, x1, y1] = cell_rect(c, r);
                let piece = [
                    b.min[0].max(x0),
                    b.min[1].max(y0),
                    b.max[0].min(x1),
                    b.max[1].min(y1),
                ];
                if piece[2] > piece[0] && piece[3] > piece[1] {
                    pieces[r * cols + c].push(piece);
                }
            }
        }
    }
    let coverage = pieces
        .iter()
        .enumerate()
        .map(|(k, p)| {
            if p.is_empty() {
                Coverage::Empty
            } else if union_covers(cell_rect(k % cols, k / cols), p) {
                Coverage::Full
            } else {
                Coverage::Partial
            }
        })
        .collect();
    GroundTruth {
        cols: grid.cols,
        rows: grid.rows,
        coverage,
    }
}

/// Whether rectangles `pieces` (each inside `cell`, `[x0, y0, x1, y1]`) cover all of `cell`:
/// every elementary rectangle of the arrangement of their edges must lie inside one of them.
fn union_covers(cell: [f64; 4], pieces: &[[f64; 4]]) -> bool {
    if pieces.contains(&cell) {
        return true;
    }
    let edges = |a: usize, b: usize| {
        let mut v: Vec<f64> = pieces.iter().flat_map(|p| [p[a], p[b]]).collect();
        v.extend([cell[a], cell[b]]);
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let (xs, ys) = (edges(0, 2), edges(1, 3));
    xs.windows(2).all(|wx| {
        ys.windows(2).all(|wy| {
            let (mx, my) = ((wx[0] + wx[1]) / 2.0, (wy[0] + wy[1]) / 2.0);
            pieces
                .iter()
                .any(|p| mx > p[0] && mx < p[2] && my > p[1] && my < p[3])
        })
    })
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
    use freespace_core::camera::TsaiCamera;
    use std::path::PathBuf;

    fn demo_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../luts/demo")
    }

    fn demo_views(scene: &Scene, width: u32, height: u32) -> Vec<CameraView> {
        DEMO_CAMERAS
            .iter()
            .map(|c| {
                let mut p = c.params();
                // Smaller images for the fast tests: scale the principal point and pixel pitch.
                let s = DEMO_WIDTH as f64 / width as f64;
                p.sensor = Sensor::square(width as f64, 0.0075 * s);
                p.cx = (p.cx + 0.5) / s - 0.5;
                p.cy = (p.cy + 0.5) / s - 0.5;
                CameraView::new(
                    &Camera::Tsai(TsaiCamera::new(p).unwrap()),
                    width,
                    height,
                    scene,
                )
            })
            .collect()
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
    fn deterministic_from_seed() {
        let scene = Scene::demo();
        let views = demo_views(&scene, 160, 120);
        let a: Vec<_> = views.iter().map(|v| v.render(&scene, 17)).collect();
        let b: Vec<_> = views.iter().map(|v| v.render(&scene, 17)).collect();
        assert_eq!(a, b);
        // Rendered on one thread: the same bytes.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let c: Vec<_> = pool.install(|| views.iter().map(|v| v.render(&scene, 17)).collect());
        assert_eq!(a, c);
        let mut other = scene.clone();
        other.seed = 2;
        for (v, r) in views.iter().zip(&a) {
            let d = v.render(&other, 17);
            assert_ne!(d.pixels, r.pixels);
            assert_eq!(d.sees_floor, r.sees_floor);
        }
        // Different cameras and frames have different noise.
        assert_ne!(
            noise_of(&views[0], &scene, 3),
            noise_of(&views[0], &scene, 4)
        );
        let empty = Scene {
            obstacles: vec![],
            ..scene.clone()
        };
        let n0 = noise_of(&views[0], &empty, 3);
        let n1 = noise_of(&views[1], &empty, 3);
        assert_ne!(n0, n1);
    }

    fn noise_of(view: &CameraView, scene: &Scene, frame: u32) -> Vec<i16> {
        let r = view.render(scene, frame);
        r.pixels
            .iter()
            .zip(view.background())
            .map(|(&p, b)| p as i16 - b as i16)
            .collect()
    }

    #[test]
    fn noise_is_roughly_gaussian() {
        let scene = Scene {
            obstacles: vec![],
            ..Scene::demo()
        };
        let view = &demo_views(&scene, 160, 120)[2];
        let mut d = Vec::new();
        for frame in 0..10 {
            d.extend(noise_of(view, &scene, frame));
        }
        let n = d.len() as f64;
        let mean = d.iter().map(|&x| x as f64).sum::<f64>() / n;
        let var = d.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.05, "mean {mean}");
        // Rounding adds 1/12 to the variance.
        assert!((var.sqrt() - 3.0).abs() < 0.1, "std {}", var.sqrt());
        assert!(d.iter().all(|&x| x.abs() <= 11));
    }

    #[test]
    fn background_is_empty_noise_free_render() {
        let scene = Scene::demo();
        let empty = Scene {
            obstacles: vec![],
            noise_sigma: 0.0,
            ..scene.clone()
        };
        for view in demo_views(&scene, 160, 120) {
            let r = view.render(&empty, 5);
            assert_eq!(r.pixels, view.background());
            assert_eq!(r.sees_floor, view.floor_mask());
            assert!(r.obstacle.iter().all(|&o| o == 0));
            // The floor is most of the picture and all grey values are in range.
            let floor = r.sees_floor.iter().filter(|&&f| f).count();
            assert!(floor > r.pixels.len() / 2, "{floor} of {}", r.pixels.len());
            assert!(r.pixels.iter().all(|&p| (80..=170).contains(&p)));
        }
    }

    #[test]
    fn box_pixels_stand_out_and_hide_the_floor() {
        let scene = Scene::demo();
        // The guarantee behind the test below: every face far from the background's 80..=170.
        for o in &scene.obstacles {
            for d in FACE_SHADE_OFFSETS {
                let face = o.shade as i16 + d;
                assert!(face <= 42 || face >= 208, "{}: face shade {face}", o.name);
            }
        }
        let views = demo_views(&scene, 320, 240);
        let mut seen = vec![0usize; scene.obstacles.len()];
        for frame in [0, 40, 99] {
            for view in &views {
                let r = view.render(&scene, frame);
                let bg = view.background();
                for k in 0..r.pixels.len() {
                    if r.obstacle[k] != 0 {
                        seen[r.obstacle[k] as usize - 1] += 1;
                        assert!(!r.sees_floor[k]);
                        let diff = (r.pixels[k] as i16 - bg[k] as i16).abs();
                        assert!(diff > 25, "pixel {k} frame {frame}: diff {diff}");
                    } else {
                        let diff = (r.pixels[k] as i16 - bg[k] as i16).abs();
                        assert!(diff <= 11, "pixel {k} frame {frame}: diff {diff}");
                    }
                }
            }
        }
        assert!(seen.iter().all(|&n| n > 100), "{seen:?}");
    }

    #[test]
    fn sees_floor_matches_box_geometry() {
        // One camera looking straight down from 3000 mm over a 1000 mm cube at the origin.
        let scene = Scene {
            room: Room {
                min: [-2000.0, -2000.0],
                max: [2000.0, 2000.0],
                wall_height: 2500.0,
            },
            obstacles: vec![Obstacle {
                name: "cube".into(),
                size: [1000.0, 1000.0, 1000.0],
                shade: 30,
                path: vec![[0.0, 0.0]],
                speed: 0.0,
                start: 0.0,
            }],
            noise_sigma: 0.0,
            seed: 9,
        };
        let p = TsaiParams::look_at(
            Sensor::square(200.0, 0.01),
            1.0,
            0.0,
            99.5,
            99.5,
            1.0,
            [0.0, 0.0, 3000.0],
            [0.0, 0.0, 0.0],
        );
        let cam = TsaiCamera::new(p).unwrap();
        let view = CameraView::new(&Camera::Tsai(cam), 200, 200, &scene);
        let r = view.render(&scene, 0);
        let mut hits = 0;
        for j in 0..200u32 {
            for i in 0..200u32 {
                let k = (j * 200 + i) as usize;
                let ray = cam.back_project([i as f64, j as f64].into()).unwrap();
                let q = ray.intersect_plane_z(0.0).unwrap();
                let on_floor = q.x.abs() <= 2000.0 && q.y.abs() <= 2000.0;
                // The cube top at z = 1000 seen from z = 3000.
                let top = ray.intersect_plane_z(1000.0).unwrap();
                let in_cube = top.x.abs() < 500.0 && top.y.abs() < 500.0;
                // Seen from straight above the cube, a ray meets it only through its top.
                if in_cube {
                    hits += 1;
                    assert_eq!(r.obstacle[k], 1);
                    assert_eq!(r.pixels[k], 30, "top face shade");
                } else {
                    assert_eq!(r.obstacle[k], 0);
                }
                assert_eq!(r.sees_floor[k], on_floor && !in_cube, "pixel {i},{j}");
            }
        }
        assert!(hits > 100);
    }

    #[test]
    fn ground_truth_hand_made() {
        let grid = Grid {
            origin_x: 0.0,
            origin_y: 0.0,
            cell_size: 100.0,
            cols: 6,
            rows: 5,
        };
        let still = |name: &str, centre: [f64; 2], size: [f64; 2]| Obstacle {
            name: name.into(),
            size: [size[0], size[1], 1000.0],
            shade: 30,
            path: vec![centre],
            speed: 0.0,
            start: 0.0,
        };
        let mut scene = Scene {
            room: Room {
                min: [0.0, 0.0],
                max: [600.0, 500.0],
                wall_height: 2500.0,
            },
            // x 50..350, y 75..325: cells (1..=2, 1..=2) fully, the ring around them partly.
            obstacles: vec![still("a", [200.0, 200.0], [300.0, 250.0])],
            noise_sigma: 0.0,
            seed: 0,
        };
        let gt = ground_truth(&grid, &scene, 0);
        use Coverage::*;
        let expect = |rows: [[Coverage; 6]; 5]| rows.iter().flatten().copied().collect::<Vec<_>>();
        assert_eq!(
            gt.coverage,
            expect([
                [Partial, Partial, Partial, Partial, Empty, Empty],
                [Partial, Full, Full, Partial, Empty, Empty],
                [Partial, Full, Full, Partial, Empty, Empty],
                [Partial, Partial, Partial, Partial, Empty, Empty],
                [Empty; 6],
            ])
        );
        // Exactly 2 x 2 cells, edges on cell borders: neighbours only touch, stay empty.
        scene.obstacles = vec![still("b", [300.0, 200.0], [200.0, 200.0])];
        let gt = ground_truth(&grid, &scene, 0);
        assert_eq!(gt.count(Full), 4);
        assert_eq!(gt.count(Partial), 0);
        assert_eq!(gt.get(2, 1), Some(Full));
        assert_eq!(gt.get(3, 2), Some(Full));
        assert_eq!(gt.get(4, 2), Some(Empty));
        // 2 x 2 full plus partial neighbours.
        scene.obstacles = vec![still("c", [300.0, 200.0], [260.0, 200.0])];
        let gt = ground_truth(&grid, &scene, 0);
        assert_eq!(gt.count(Full), 4);
        assert_eq!(gt.count(Partial), 4);
        assert_eq!(gt.get(1, 1), Some(Partial));
        assert_eq!(gt.get(4, 2), Some(Partial));
        // Two boxes that only together cover cell (0, 4), and one partly outside the grid.
        scene.obstacles = vec![
            still("left", [25.0, 450.0], [50.0, 100.0]),
            still("right", [75.0, 450.0], [50.0, 100.0]),
            still("out", [600.0, 0.0], [100.0, 100.0]),
        ];
        let gt = ground_truth(&grid, &scene, 0);
        assert_eq!(gt.get(0, 4), Some(Full));
        assert_eq!(gt.get(5, 0), Some(Partial));
        assert_eq!(gt.count(Full), 1);
        assert_eq!(gt.count(Partial), 1);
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

    /// Saves frame 30 of every demo camera and its background as PNG, for looking at:
    /// `cargo test -p freespace-host --lib sim::scene -- --ignored save_demo_frames`; the directory
    /// is `$FREESPACE_FRAMES_DIR` or the system's temporary directory.
    #[test]
    #[ignore]
    fn save_demo_frames() {
        let dir = std::env::var_os("FREESPACE_FRAMES_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(std::env::temp_dir);
        let scene = Scene::demo();
        for (c, view) in DEMO_CAMERAS
            .iter()
            .zip(demo_views(&scene, DEMO_WIDTH, DEMO_HEIGHT))
        {
            let save = |name: String, pixels: Vec<u8>| {
                let img = image::GrayImage::from_raw(DEMO_WIDTH, DEMO_HEIGHT, pixels).unwrap();
                let path = dir.join(name);
                img.save(&path).unwrap();
                println!("wrote {}", path.display());
            };
            save(format!("{}_background.png", c.name), view.background());
            save(
                format!("{}_frame030.png", c.name),
                view.render(&scene, 30).pixels,
            );
        }
    }

    /// Render speed of the demo: `cargo test --release -p freespace-host --lib sim::scene --
    /// --ignored --nocapture render_speed`.
    #[test]
    #[ignore]
    fn render_speed() {
        let scene = Scene::demo();
        let t0 = std::time::Instant::now();
        let views = demo_views(&scene, DEMO_WIDTH, DEMO_HEIGHT);
        let setup = t0.elapsed();
        let t1 = std::time::Instant::now();
        let mut sum = 0u64;
        let frames = 100;
        for frame in 0..frames {
            for v in &views {
                sum += v.render(&scene, frame).pixels[1000] as u64;
            }
        }
        let dt = t1.elapsed();
        println!(
            "setup {setup:?}; {frames} frames x 4 cameras x {DEMO_WIDTH}x{DEMO_HEIGHT} in \
             {dt:?}: {:.1} frame sets/s on {} threads (checksum {sum})",
            frames as f64 / dt.as_secs_f64(),
            rayon::current_num_threads()
        );
    }
}
