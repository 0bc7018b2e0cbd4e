//! Rendering the scene ([`super::scene`]): grey-level images of the room and its obstacles
//! as any calibrated camera sees them, with image noise.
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
//!
//! May use [`super::scene`], [`crate::setup::site`] and the core crate.

use super::scene::{Aabb, Obstacle, Room, Scene, FACE_SHADE_OFFSETS};
use freespace_core::camera::{Camera, CameraModel, CameraParams};
use rayon::prelude::*;

/// Grey value of pixels whose ray leaves the room above the walls.
pub const OUTSIDE_SHADE: u8 = 150;

/// Grey value of pixels outside the lens model's domain (no ray).
pub const INVALID_SHADE: u8 = 0;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::{DEMO_CAMERAS, DEMO_HEIGHT, DEMO_WIDTH};
    use freespace_core::camera::{Sensor, TsaiCamera, TsaiParams};
    use std::path::PathBuf;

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

    /// Saves frame 30 of every demo camera and its background as PNG, for looking at:
    /// `cargo test -p freespace-host --lib sim::render -- --ignored save_demo_frames`; the directory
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

    /// Render speed of the demo: `cargo test --release -p freespace-host --lib sim::render --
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
