//! Inner corners of a printed checkerboard in grayscale images, sub-pixel refined.
//!
//! 1. **Candidates**: a ChESS-style response (Bennett and Lasenby 2014) on a ring of 16
//!    samples of radius 5 px around each pixel of the lightly blurred image: opposite samples
//!    of an X-junction agree and quarter-turned ones differ, while edges and blobs score low.
//!    Local maxima above a share of the strongest response are kept.
//! 2. **Sub-pixel refinement** (Förstner's corner operator, the method of OpenCV's
//!    `cornerSubPix`): the corner `q` is where every image gradient `g` at `p` in a window is
//!    orthogonal to `p - q`; `q = (Σ g gᵀ)⁻¹ Σ g gᵀ p`, iterated with Gaussian weights.
//! 3. **Grid**: from a seed candidate and its four nearest neighbours (two opposite pairs),
//!    the lattice is grown node by node, each neighbour predicted by linear extrapolation from
//!    the nodes already found; a board is accepted when exactly `cols x rows` nodes fill the
//!    lattice's bounding box (in either orientation).
//!
//! Corners are numbered row by row along the board's longer found axis; world coordinates are
//! `(i * square, j * square, 0)`.

use std::path::{Path, PathBuf};

use super::{CalibrateError, Correspondence};

/// A checkerboard: inner corners per row and column, square size (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pattern {
    /// Inner corners along the first axis.
    pub cols: usize,
    /// Inner corners along the second axis.
    pub rows: usize,
    /// Square size, mm.
    pub square: f64,
}

/// One view of the board: its image and the detected inner corners in board order.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// The image file's name.
    pub name: String,
    /// Image size, pixels.
    pub image_size: (u32, u32),
    /// Corner `k = j * cols + i` at board position `(i, j)`, pixels.
    pub corners: Vec<[f64; 2]>,
    /// The board.
    pub pattern: Pattern,
}

impl View {
    /// The board's world points (`z = 0`, mm) paired with the detected corners.
    pub fn correspondences(&self) -> Vec<Correspondence> {
        let p = &self.pattern;
        self.corners
            .iter()
            .enumerate()
            .map(|(k, c)| Correspondence {
                world: [
                    (k % p.cols) as f64 * p.square,
                    (k / p.cols) as f64 * p.square,
                    0.0,
                ],
                image: *c,
            })
            .collect()
    }
}

/// A grayscale image as floats.
struct Gray {
    w: usize,
    h: usize,
    v: Vec<f32>,
}

impl Gray {
    fn at(&self, x: usize, y: usize) -> f32 {
        self.v[y * self.w + x]
    }

    fn bilinear(&self, x: f64, y: f64) -> f32 {
        let x = x.clamp(0.0, (self.w - 1) as f64);
        let y = y.clamp(0.0, (self.h - 1) as f64);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let top = self.at(x0, y0) * (1.0 - fx) + self.at(x1, y0) * fx;
        let bottom = self.at(x0, y1) * (1.0 - fx) + self.at(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// Separable Gaussian blur.
    fn blur(&self, sigma: f32) -> Gray {
        let r = (3.0 * sigma).ceil() as i64;
        let k: Vec<f32> = (-r..=r)
            .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
            .collect();
        let sum: f32 = k.iter().sum();
        let k: Vec<f32> = k.iter().map(|v| v / sum).collect();
        let (w, h) = (self.w as i64, self.h as i64);
        let mut tmp = vec![0f32; self.v.len()];
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for (t, kv) in k.iter().enumerate() {
                    let xx = (x + t as i64 - r).clamp(0, w - 1);
                    acc += kv * self.v[(y * w + xx) as usize];
                }
                tmp[(y * w + x) as usize] = acc;
            }
        }
        let mut out = vec![0f32; self.v.len()];
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for (t, kv) in k.iter().enumerate() {
                    let yy = (y + t as i64 - r).clamp(0, h - 1);
                    acc += kv * tmp[(yy * w + x) as usize];
                }
                out[(y * w + x) as usize] = acc;
            }
        }
        Gray {
            w: self.w,
            h: self.h,
            v: out,
        }
    }
}

/// The ring of 16 offsets of radius 5 (a digital circle, clockwise from the top).
const RING: [(i32, i32); 16] = [
    (0, -5),
    (2, -5),
    (4, -4),
    (5, -2),
    (5, 0),
    (5, 2),
    (4, 4),
    (2, 5),
    (0, 5),
    (-2, 5),
    (-4, 4),
    (-5, 2),
    (-5, 0),
    (-5, -2),
    (-4, -4),
    (-2, -5),
];

/// ChESS response at every pixel (zero within 6 px of the border).
fn response(img: &Gray) -> Vec<f32> {
    let (w, h) = (img.w, img.h);
    let mut out = vec![0f32; w * h];
    for y in 6..h.saturating_sub(6) {
        for x in 6..w.saturating_sub(6) {
            let mut s = [0f32; 16];
            for (k, (dx, dy)) in RING.iter().enumerate() {
                s[k] = img.at((x as i32 + dx) as usize, (y as i32 + dy) as usize);
            }
            let mut sum = 0.0;
            for n in 0..4 {
                sum += ((s[n] + s[n + 8]) - (s[n + 4] + s[n + 12])).abs();
            }
            let mut diff = 0.0;
            for n in 0..8 {
                diff += (s[n] - s[n + 8]).abs();
            }
            let ring_mean: f32 = s.iter().sum::<f32>() / 16.0;
            let local = (img.at(x, y)
                + img.at(x - 1, y)
                + img.at(x + 1, y)
                + img.at(x, y - 1)
                + img.at(x, y + 1))
                / 5.0;
            out[y * w + x] = sum - diff - 16.0 * (ring_mean - local).abs();
        }
    }
    out
}

/// Local maxima of the response above `share` of the largest, strongest first.
fn candidates(resp: &[f32], w: usize, h: usize, share: f32) -> Vec<(usize, usize, f32)> {
    let max = resp.iter().copied().fold(0f32, f32::max);
    if max <= 0.0 {
        return Vec::new();
    }
    let thr = share * max;
    let r = 4usize;
    let mut out = Vec::new();
    for y in r..h.saturating_sub(r) {
        for x in r..w.saturating_sub(r) {
            let v = resp[y * w + x];
            if v < thr {
                continue;
            }
            let mut is_max = true;
            'n: for yy in y - r..=y + r {
                for xx in x - r..=x + r {
                    let u = resp[yy * w + xx];
                    if u > v || (u == v && (yy, xx) < (y, x)) {
                        is_max = false;
                        break 'n;
                    }
                }
            }
            if is_max {
                out.push((x, y, v));
            }
        }
    }
    out.sort_by(|a, b| b.2.total_cmp(&a.2));
    out
}

/// Förstner / `cornerSubPix` refinement of a corner near `(x, y)` with a window of half-size
/// `half`; `None` when it wanders more than `half` pixels or the gradients are degenerate.
fn refine(img: &Gray, x: f64, y: f64, half: i32) -> Option<[f64; 2]> {
    let (mut qx, mut qy) = (x, y);
    let sigma = f64::from(half) * 0.6;
    for _ in 0..30 {
        let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for dy in -half..=half {
            for dx in -half..=half {
                let (px, py) = (qx + f64::from(dx), qy + f64::from(dy));
                if px < 1.0 || py < 1.0 || px > (img.w - 2) as f64 || py > (img.h - 2) as f64 {
                    continue;
                }
                let gx = f64::from(img.bilinear(px + 1.0, py) - img.bilinear(px - 1.0, py)) * 0.5;
                let gy = f64::from(img.bilinear(px, py + 1.0) - img.bilinear(px, py - 1.0)) * 0.5;
                let wgt = (-(f64::from(dx * dx + dy * dy)) / (2.0 * sigma * sigma)).exp();
                let (gxx, gxy, gyy) = (gx * gx * wgt, gx * gy * wgt, gy * gy * wgt);
                a11 += gxx;
                a12 += gxy;
                a22 += gyy;
                b1 += gxx * px + gxy * py;
                b2 += gxy * px + gyy * py;
            }
        }
        let det = a11 * a22 - a12 * a12;
        if det.is_nan() || det <= 1e-9 * (a11 + a22).powi(2) {
            return None;
        }
        let nx = (a22 * b1 - a12 * b2) / det;
        let ny = (a11 * b2 - a12 * b1) / det;
        let step = (nx - qx).hypot(ny - qy);
        (qx, qy) = (nx, ny);
        if (qx - x).hypot(qy - y) > f64::from(half) {
            return None;
        }
        if step < 1e-3 {
            break;
        }
    }
    Some([qx, qy])
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// Grows the lattice from seed `s`; returns `(i, j) -> point index` or `None`.
fn grow(points: &[[f64; 2]], s: usize, pattern: &Pattern) -> Option<Vec<Vec<usize>>> {
    let (u, v) = seed_axes(points, s)?;
    let at = flood(points, s, u, v, 4 * pattern.cols * pattern.rows)?;
    lattice_grid(&at, pattern)
}

fn len(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}

/// The lattice's two axes at seed `s`: its four nearest neighbours must form two opposite
/// pairs, roughly perpendicular.
fn seed_axes(points: &[[f64; 2]], s: usize) -> Option<([f64; 2], [f64; 2])> {
    let p0 = points[s];
    let mut near: Vec<(f64, usize)> = points
        .iter()
        .enumerate()
        .filter(|(k, _)| *k != s)
        .map(|(k, q)| (dist2(*q, p0), k))
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    if near.len() < 4 {
        return None;
    }
    let n4: Vec<[f64; 2]> = near[..4]
        .iter()
        .map(|(_, k)| [points[*k][0] - p0[0], points[*k][1] - p0[1]])
        .collect();
    // Pair the four neighbours into two opposite pairs.
    let cos = |a: [f64; 2], b: [f64; 2]| (a[0] * b[0] + a[1] * b[1]) / (len(a) * len(b));
    let opposite = (1..4).min_by(|&a, &b| cos(n4[0], n4[a]).total_cmp(&cos(n4[0], n4[b])))?;
    if cos(n4[0], n4[opposite]) > -0.8 {
        return None;
    }
    let rest: Vec<usize> = (1..4).filter(|k| *k != opposite).collect();
    if cos(n4[rest[0]], n4[rest[1]]) > -0.8 || cos(n4[0], n4[rest[0]]).abs() > 0.6 {
        return None;
    }
    Some((n4[0], n4[rest[0]]))
}

/// Lattice position -> point index.
type Lattice = std::collections::HashMap<(i64, i64), usize>;

/// Breadth-first from the seed: each free neighbour position is predicted from the lattice
/// so far and takes the nearest unused point within 30% of a step. `None` when the lattice
/// grows past `max_nodes` (not a board).
fn flood(
    points: &[[f64; 2]],
    s: usize,
    u: [f64; 2],
    v: [f64; 2],
    max_nodes: usize,
) -> Option<Lattice> {
    let mut at = Lattice::new();
    let mut used = vec![false; points.len()];
    at.insert((0, 0), s);
    used[s] = true;
    let mut queue = std::collections::VecDeque::from([(0i64, 0i64)]);
    while let Some((i, j)) = queue.pop_front() {
        if at.len() > max_nodes {
            return None;
        }
        let here = points[at[&(i, j)]];
        for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            let key = (i + di, j + dj);
            if at.contains_key(&key) {
                continue;
            }
            let step = lattice_step(points, &at, (i, j), (di, dj), u, v);
            let pred = [here[0] + step[0], here[1] + step[1]];
            let radius2 = (0.3 * len(step)).powi(2);
            let best = points
                .iter()
                .enumerate()
                .filter(|(k, _)| !used[*k])
                .map(|(k, q)| (dist2(*q, pred), k))
                .filter(|(d, _)| *d <= radius2)
                .min_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((_, k)) = best {
                used[k] = true;
                at.insert(key, k);
                queue.push_back(key);
            }
        }
    }
    Some(at)
}

/// The step from `(i, j)` in direction `(di, dj)`: from the node behind (linear
/// extrapolation), else a neighbour's step in the same direction, else the seed's axes.
fn lattice_step(
    points: &[[f64; 2]],
    at: &Lattice,
    (i, j): (i64, i64),
    (di, dj): (i64, i64),
    u: [f64; 2],
    v: [f64; 2],
) -> [f64; 2] {
    let here = points[at[&(i, j)]];
    if let Some(&k) = at.get(&(i - di, j - dj)) {
        let b = points[k];
        return [here[0] - b[0], here[1] - b[1]];
    }
    let side = [(dj, di), (-dj, -di)].iter().find_map(|(si, sj)| {
        let a = at.get(&(i + si, j + sj))?;
        let b = at.get(&(i + si + di, j + sj + dj))?;
        Some([points[*b][0] - points[*a][0], points[*b][1] - points[*a][1]])
    });
    side.unwrap_or(match (di, dj) {
        (1, 0) => u,
        (-1, 0) => [-u[0], -u[1]],
        (0, 1) => v,
        _ => [-v[0], -v[1]],
    })
}

/// The lattice as rows of point indices when it is exactly the board (either way round).
fn lattice_grid(at: &Lattice, pattern: &Pattern) -> Option<Vec<Vec<usize>>> {
    let (imin, imax) = at
        .keys()
        .fold((i64::MAX, i64::MIN), |a, k| (a.0.min(k.0), a.1.max(k.0)));
    let (jmin, jmax) = at
        .keys()
        .fold((i64::MAX, i64::MIN), |a, k| (a.0.min(k.1), a.1.max(k.1)));
    let (ni, nj) = ((imax - imin + 1) as usize, (jmax - jmin + 1) as usize);
    if at.len() != pattern.cols * pattern.rows {
        return None;
    }
    let grid = |transpose: bool| -> Vec<Vec<usize>> {
        let (nc, nr) = if transpose { (nj, ni) } else { (ni, nj) };
        (0..nr)
            .map(|r| {
                (0..nc)
                    .map(|c| {
                        let (i, j) = if transpose {
                            (imin + r as i64, jmin + c as i64)
                        } else {
                            (imin + c as i64, jmin + r as i64)
                        };
                        at[&(i, j)]
                    })
                    .collect()
            })
            .collect()
    };
    if (ni, nj) == (pattern.cols, pattern.rows) {
        Some(grid(false))
    } else if (nj, ni) == (pattern.cols, pattern.rows) {
        Some(grid(true))
    } else {
        None
    }
}

/// Finds the board's inner corners in a grayscale image (`width * height` bytes, row-major).
/// `None` when no complete board is found.
pub fn detect(pixels: &[u8], width: u32, height: u32, pattern: &Pattern) -> Option<Vec<[f64; 2]>> {
    let (w, h) = (width as usize, height as usize);
    if w < 16 || h < 16 || pixels.len() != w * h || pattern.cols < 2 || pattern.rows < 2 {
        return None;
    }
    let raw = Gray {
        w,
        h,
        v: pixels.iter().map(|&p| f32::from(p)).collect(),
    };
    let smooth = raw.blur(1.0);
    let resp = response(&smooth);
    let need = pattern.cols * pattern.rows;
    for share in [0.15f32, 0.08, 0.04] {
        let cands = candidates(&resp, w, h, share);
        if cands.len() < need {
            continue;
        }
        let cands = &cands[..cands.len().min(6 * need)];
        let mut pts: Vec<[f64; 2]> = Vec::new();
        for &(x, y, _) in cands {
            if let Some(q) = refine(&raw, x as f64, y as f64, 5) {
                // Two candidates refining to one corner: keep the first.
                if pts.iter().all(|p| dist2(*p, q) > 4.0) {
                    pts.push(q);
                }
            }
        }
        // Seeds: strongest first.
        for s in 0..pts.len().min(3 * need) {
            if let Some(grid) = grow(&pts, s, pattern) {
                return Some(grid.iter().flatten().map(|&k| pts[k]).collect());
            }
        }
    }
    None
}

/// Detects the board in every image; an image that cannot be decoded or shows no complete
/// board is reported through `warn` (naming it) and skipped.
pub fn detect_all(
    images: &[PathBuf],
    pattern: &Pattern,
    warn: &mut dyn FnMut(String),
) -> Result<Vec<View>, CalibrateError> {
    let mut views = Vec::new();
    for path in images {
        match load_gray(path) {
            Ok((w, h, px)) => match detect(&px, w, h, pattern) {
                Some(corners) => views.push(View {
                    name: name_of(path),
                    image_size: (w, h),
                    corners,
                    pattern: *pattern,
                }),
                None => warn(format!(
                    "{}: no complete {}x{} checkerboard found; image skipped",
                    path.display(),
                    pattern.cols,
                    pattern.rows
                )),
            },
            Err(e) => warn(format!("{}; image skipped", crate::error_chain(&e))),
        }
    }
    Ok(views)
}

fn name_of(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Reads an image file as 8-bit grayscale: `(width, height, pixels)`.
pub fn load_gray(path: &Path) -> Result<(u32, u32, Vec<u8>), CalibrateError> {
    let img = image::ImageReader::open(path)
        .map_err(|source| CalibrateError::Read {
            file: path.to_path_buf(),
            source,
        })?
        .with_guessed_format()
        .map_err(|source| CalibrateError::Read {
            file: path.to_path_buf(),
            source,
        })?
        .decode()
        .map_err(|source| CalibrateError::Image {
            file: path.to_path_buf(),
            source,
        })?
        .to_luma8();
    Ok((img.width(), img.height(), img.into_raw()))
}

/// Rendered board images for tests.
#[cfg(test)]
pub(crate) mod test_images {
    use nalgebra::{Matrix3, Rotation3, Vector3};

    /// A `w x h` image of a board of `cols x rows` inner corners, 10 mm squares, seen by a
    /// distortion-free pinhole (f = 400 px, centre of the image) from the pose `rvec` (rad)
    /// with the board's centre 200 mm in front; anti-aliased by 4 x 4 supersampling.
    pub fn board_view(w: u32, h: u32, cols: usize, rows: usize, rvec: [f64; 3]) -> Vec<u8> {
        let k = Matrix3::new(
            400.0,
            0.0,
            f64::from(w) / 2.0,
            0.0,
            400.0,
            f64::from(h) / 2.0,
            0.0,
            0.0,
            1.0,
        );
        let r = Rotation3::new(Vector3::from(rvec)).into_inner();
        let centre = Vector3::new(5.0 * (cols as f64 - 1.0), 5.0 * (rows as f64 - 1.0), 0.0);
        let t = Vector3::new(0.0, 0.0, 200.0) - r * centre;
        let homography = k * Matrix3::from_columns(&[r.column(0).into(), r.column(1).into(), t]);
        let inv = homography
            .try_inverse()
            .expect("a board in front of the camera");
        let mut px = vec![0u8; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let q = inv
                            * Vector3::new(
                                f64::from(x) + (f64::from(sx) + 0.5) / 4.0 - 0.5,
                                f64::from(y) + (f64::from(sy) + 0.5) / 4.0 - 0.5,
                                1.0,
                            );
                        let (u, v) = (q.x / q.z / 10.0, q.y / q.z / 10.0);
                        let inside = u >= -1.0 && v >= -1.0 && u < cols as f64 && v < rows as f64;
                        let dark = inside && (u.floor() as i64 + v.floor() as i64) % 2 == 0;
                        acc += if dark { 30.0 } else { 220.0 };
                    }
                }
                px[(y * w + x) as usize] = (acc / 16.0) as u8;
            }
        }
        px
    }

    /// Writes 8-bit grayscale pixels as a PNG file.
    pub fn write_png(path: &std::path::Path, w: u32, h: u32, px: Vec<u8>) {
        image::GrayImage::from_raw(w, h, px)
            .expect("w x h pixels")
            .save(path)
            .expect("a writable PNG");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rendered board: squares of `s` px, origin `(ox, oy)`, anti-aliased by supersampling.
    fn render(w: u32, h: u32, cols: usize, rows: usize, s: f64, ox: f64, oy: f64) -> Vec<u8> {
        let mut px = vec![200u8; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let (fx, fy) = (
                            (f64::from(x) + (f64::from(sx) + 0.5) / 4.0 - 0.5 - ox) / s,
                            (f64::from(y) + (f64::from(sy) + 0.5) / 4.0 - 0.5 - oy) / s,
                        );
                        // Squares from -1 to cols (inner corners at 0..cols-1).
                        let inside =
                            fx >= -1.0 && fy >= -1.0 && fx < cols as f64 && fy < rows as f64;
                        let dark = inside && (fx.floor() as i64 + fy.floor() as i64) % 2 == 0;
                        acc += if dark { 30.0 } else { 220.0 };
                    }
                }
                px[(y * w + x) as usize] = (acc / 16.0) as u8;
            }
        }
        px
    }

    #[test]
    fn finds_a_rendered_board_to_sub_pixel() {
        let (w, h) = (320, 240);
        let pattern = Pattern {
            cols: 7,
            rows: 5,
            square: 10.0,
        };
        let (s, ox, oy) = (24.0, 70.3, 60.7);
        let px = render(w, h, 7, 5, s, ox, oy);
        let c = detect(&px, w, h, &pattern).expect("board found");
        assert_eq!(c.len(), 35);
        // Every detected corner is at a true inner corner, to a small fraction of a pixel.
        for q in &c {
            let (i, j) = ((q[0] - ox) / s, (q[1] - oy) / s);
            let err = ((i - i.round()) * s).hypot((j - j.round()) * s);
            assert!(err < 0.05, "corner {q:?} off by {err} px");
        }
        // The board order walks the lattice: neighbours one square apart.
        assert!((dist2(c[0], c[1]).sqrt() - s).abs() < 0.1);
        let blank = vec![128u8; (w * h) as usize];
        assert!(detect(&blank, w, h, &pattern).is_none());
    }

    /// An image without the board is named, skipped, and the other views are kept.
    #[test]
    fn image_without_the_board_is_skipped() {
        let d = tempfile::tempdir().unwrap();
        let (w, h) = (320, 240);
        let mut images = Vec::new();
        for (k, r) in [[0.3, 0.0, 0.0], [0.0, 0.35, 0.1], [-0.3, 0.2, 0.0]]
            .into_iter()
            .enumerate()
        {
            let p = d.path().join(format!("board{k}.png"));
            test_images::write_png(&p, w, h, test_images::board_view(w, h, 7, 5, r));
            images.push(p);
        }
        let blank = d.path().join("blank.png");
        test_images::write_png(&blank, w, h, vec![128; (w * h) as usize]);
        images.insert(1, blank);
        let pattern = Pattern {
            cols: 7,
            rows: 5,
            square: 10.0,
        };
        let mut warnings = Vec::new();
        let views = detect_all(&images, &pattern, &mut |m| warnings.push(m)).unwrap();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(
            warnings[0].ends_with("blank.png: no complete 7x5 checkerboard found; image skipped"),
            "{warnings:?}"
        );
        let names: Vec<&str> = views.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(names, ["board0.png", "board1.png", "board2.png"]);
        assert!(views.iter().all(|v| v.corners.len() == 35));
    }

    #[test]
    fn opencv_sample_views() {
        let Some(dir) = crate::reference_data::data_dir("opencv-chessboard") else {
            return;
        };
        let pattern = Pattern {
            cols: 9,
            rows: 6,
            square: 25.0,
        };
        let images: Vec<PathBuf> = [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14]
            .iter()
            .map(|i| dir.join(format!("left{i:02}.jpg")))
            .chain([dir.join("missing.jpg"), dir.join("calibration.yml")])
            .collect();
        let mut warnings = Vec::new();
        let views = detect_all(&images, &pattern, &mut |w| warnings.push(w)).unwrap();
        eprintln!("{warnings:#?}");
        assert_eq!(views.len(), 13, "{warnings:?}");
        assert_eq!(warnings.len(), 2);
        assert!(warnings[0].contains("missing.jpg") && warnings[0].contains("skipped"));
    }
}
