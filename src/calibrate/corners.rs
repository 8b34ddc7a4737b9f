//! Checkerboard inner-corner detection with sub-pixel refinement (own implementation).
//!
//! 1. **Saddle response.** The grey image is smoothed with a Gaussian (`σ` px) and the
//!    Hessian `H` taken by central differences; an inner corner of a checkerboard (an
//!    "X-junction") is a saddle of the intensity, where `det H < 0`. The response is
//!    `R = I_xy² − I_xx·I_yy` (positive at saddles, ≈ 0 on straight edges, negative on
//!    blobs), kept at local maxima (7 × 7) above a fraction of the strongest.
//! 2. **X-junction test.** On a circle of radius `ρ` around a candidate, the intensity
//!    thresholded at the mid level must change sign exactly 4 times, with the changes in
//!    two antipodal pairs (two straight edges crossing) and a contrast of at least
//!    `min_contrast`; this removes the board's outer corners (2 changes) and texture.
//! 3. **Grid growth.** From a seed, its two grid neighbours are the nearest candidates
//!    that pass an *edge test*: beside the midpoint of the segment between two adjacent
//!    inner corners lie two squares of different colours (for a diagonal neighbour the
//!    midpoint is inside one square). The lattice then grows breadth-first: the position of
//!    the neighbour `(i + 1, j)` of `(i, j)` is predicted by linear extrapolation
//!    (`2·p(i, j) − p(i − 1, j)`, or the local step), the nearest unused candidate within
//!    `0.35·|step|` that passes the edge test is taken. The largest lattice over a few seeds
//!    wins; it must be a full `cols × rows` (or `rows × cols`) rectangle.
//! 4. **Ordering** (corner `k = j·cols + i` is board point `(i·s, j·s)`, see
//!    [`super::board`]): the lattice axis with `cols` corners is board x; board y is chosen
//!    so that `z = x × y` points towards the camera (in the image, with v down:
//!    `det[ex, ey] < 0`); of the two remaining candidates (a half turn apart) the one whose
//!    square `(0, 0)` is black is taken (decided by the sign of
//!    `Σ (−1)^(a+b)·I(square centre)` over all inner squares). When `cols + rows` is even a
//!    half turn keeps every colour (paper B's 9 × 7-square board), so the corner order is
//!    fixed by an image rule instead: board x points to the image right (`u` grows from
//!    corner 0 to corner `cols − 1`; if it does not change, `v` grows) and
//!    [`BoardCorners::half_turn_ambiguous`] is set. OpenCV's `findChessboardCorners` has
//!    the same ambiguity for such boards.
//! 5. **Sub-pixel refinement**, the gradient-orthogonality condition of OpenCV's
//!    `cornerSubPix` (Förstner & Gülch 1987): for every pixel `p` near the corner `q`, the
//!    gradient `g_p` is orthogonal to `p − q` (zero on flat areas, perpendicular to the
//!    edge on an edge through `q`), so `q = (Σ w g gᵀ)⁻¹ Σ w g gᵀ p`, iterated with Gaussian
//!    weights `w` centred at the current `q` over a window of about a third of the local
//!    square size.
//!
//! Corners are returned in the project's continuous pixel convention (pixel `i` covers
//! `[i, i + 1)`, so the centre of pixel `(i, j)` is `(i + ½, j + ½)`).

use std::collections::{HashMap, VecDeque};
use std::path::Path;

use nalgebra::{Matrix2, Vector2};

use super::board::Checkerboard;
use super::board_render::gaussian_blur;
use crate::vision::frame::{ImageFrame, PixelFormat};
use crate::vision::image_io::{ImageError, RgbImage, read_image};

/// Why no board corners came out of an image.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CornerError {
    /// The image could not be read or decoded.
    #[error("{0}")]
    Read(#[from] ImageError),
    /// The pixel buffer does not match its size, or the image is too small.
    #[error("image {image}: {what}")]
    BadImage {
        /// The image.
        image: String,
        /// What is wrong.
        what: String,
    },
    /// No lattice of at least 2 × 2 checkerboard corners was found.
    #[error(
        "image {image}: no checkerboard found ({candidates} corner-like points, no grid of \
         them); expected {expected} inner corners — is the whole board in view, sharp and \
         lit evenly?"
    )]
    NoBoard {
        /// The image.
        image: String,
        /// Candidates that passed the X-junction test.
        candidates: usize,
        /// Expected inner corners, `COLSxROWS`.
        expected: String,
    },
    /// A lattice was found but not of the board's size (partial view, occlusion or a
    /// different board).
    #[error(
        "image {image}: found a grid of {found_cols}x{found_rows} inner corners ({missing} \
         of them missing), expected {expected} — the board is partly outside the image or \
         hidden, or --board is wrong"
    )]
    WrongGrid {
        /// The image.
        image: String,
        /// Corners found along the lattice's first axis.
        found_cols: usize,
        /// Corners found along its second axis.
        found_rows: usize,
        /// Holes inside that lattice.
        missing: usize,
        /// Expected inner corners, `COLSxROWS`.
        expected: String,
    },
}

/// A grey image (levels 0–255) for the detector.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Row-major grey levels, `width × height`.
    pub data: Vec<f64>,
}

impl GrayImage {
    /// Grey image of interleaved RGB8 pixels (`(R + G + B) / 3`).
    pub fn from_rgb8(
        width: u32,
        height: u32,
        rgb: &[u8],
        image: &str,
    ) -> Result<Self, CornerError> {
        let n = width as usize * height as usize;
        if n == 0 || rgb.len() != n * 3 {
            return Err(CornerError::BadImage {
                image: image.to_string(),
                what: format!(
                    "{} bytes of pixels for {width}x{height} RGB8 (need {})",
                    rgb.len(),
                    n * 3
                ),
            });
        }
        let data = rgb
            .chunks_exact(3)
            .map(|p| (f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])) / 3.0)
            .collect();
        Ok(GrayImage {
            width,
            height,
            data,
        })
    }

    /// Grey image of a camera frame.
    pub fn from_frame(frame: &ImageFrame) -> Result<Self, CornerError> {
        match frame.format {
            PixelFormat::Rgb8 => {
                GrayImage::from_rgb8(frame.width, frame.height, &frame.data, &frame.camera)
            }
        }
    }

    /// Grey image of a decoded file.
    pub fn from_rgb_image(img: &RgbImage, image: &str) -> Result<Self, CornerError> {
        GrayImage::from_rgb8(img.width, img.height, &img.data, image)
    }
}

/// Tuning of the detector; the defaults suit 640×480 to 1920×1080 images of boards whose
/// squares are at least ~10 px.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerOptions {
    /// Gaussian smoothing before the response and the refinement (px).
    pub smoothing_sigma_px: f64,
    /// Radius of the X-junction test circle (px).
    pub ring_radius_px: f64,
    /// Smallest dark/bright difference around a corner (grey levels 0–255).
    pub min_contrast: f64,
    /// Candidates with a response below this fraction of the strongest are dropped.
    pub response_fraction: f64,
    /// Largest sub-pixel window half-size (px).
    pub max_window_px: f64,
}

impl Default for CornerOptions {
    fn default() -> Self {
        CornerOptions {
            smoothing_sigma_px: 1.0,
            ring_radius_px: 3.5,
            min_contrast: 25.0,
            response_fraction: 0.02,
            max_window_px: 8.0,
        }
    }
}

/// The inner corners of a board in one image.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardCorners {
    /// Pixels (continuous convention), in the board's corner order
    /// ([`Checkerboard::corner_xy`]).
    pub points: Vec<Vector2<f64>>,
    /// Inner corners along board x.
    pub cols: u32,
    /// Inner corners along board y.
    pub rows: u32,
    /// The board looks the same after a half turn, so corner 0 was chosen by the image
    /// rule of the module docs, not by the colours.
    pub half_turn_ambiguous: bool,
}

/// Reads an image file and finds the board's corners in it.
pub fn find_board_corners_in_file(
    path: &Path,
    board: &Checkerboard,
    options: &CornerOptions,
) -> Result<BoardCorners, CornerError> {
    let img = read_image(path)?;
    let name = path.display().to_string();
    find_board_corners(
        &GrayImage::from_rgb_image(&img, &name)?,
        board,
        &name,
        options,
    )
}

/// Smoothed image with bilinear sampling (pixel-index coordinates: centre of pixel `i`
/// at `i`).
struct Smoothed {
    w: usize,
    h: usize,
    v: Vec<f64>,
}

impl Smoothed {
    #[inline]
    fn at(&self, i: usize, j: usize) -> f64 {
        self.v[j * self.w + i]
    }

    fn bilinear(&self, x: f64, y: f64) -> f64 {
        let x = x.clamp(0.0, (self.w - 1) as f64);
        let y = y.clamp(0.0, (self.h - 1) as f64);
        let (i, j) = (x.floor() as usize, y.floor() as usize);
        let (i1, j1) = ((i + 1).min(self.w - 1), (j + 1).min(self.h - 1));
        let (fx, fy) = (x - i as f64, y - j as f64);
        let top = self.at(i, j) * (1.0 - fx) + self.at(i1, j) * fx;
        let bot = self.at(i, j1) * (1.0 - fx) + self.at(i1, j1) * fx;
        top * (1.0 - fy) + bot * fy
    }
}

/// A corner candidate (pixel-index coordinates).
#[derive(Debug, Clone, Copy)]
struct Candidate {
    p: Vector2<f64>,
    response: f64,
    contrast: f64,
}

/// Finds the inner corners of `board` in `image`; `image_name` names it in errors.
pub fn find_board_corners(
    image: &GrayImage,
    board: &Checkerboard,
    image_name: &str,
    options: &CornerOptions,
) -> Result<BoardCorners, CornerError> {
    let (w, h) = (image.width as usize, image.height as usize);
    if image.data.len() != w * h {
        return Err(CornerError::BadImage {
            image: image_name.to_string(),
            what: format!("{} grey levels for {w}x{h}", image.data.len()),
        });
    }
    if w < 16 || h < 16 {
        return Err(CornerError::BadImage {
            image: image_name.to_string(),
            what: format!("{w}x{h} is too small to hold a checkerboard"),
        });
    }
    let mut v = image.data.clone();
    if options.smoothing_sigma_px > 0.0 {
        gaussian_blur(&mut v, w, h, options.smoothing_sigma_px);
    }
    let img = Smoothed { w, h, v };
    let candidates = candidates(&img, options);
    let expected = board.size_text();

    let lattice = best_lattice(&img, &candidates);
    let Some(lattice) = lattice else {
        return Err(CornerError::NoBoard {
            image: image_name.to_string(),
            candidates: candidates.len(),
            expected,
        });
    };
    let (ni, nj) = (lattice.len(), lattice.first().map_or(0, Vec::len));
    let (cols, rows) = (board.cols() as usize, board.rows() as usize);
    let missing = lattice.iter().flatten().filter(|k| k.is_none()).count();
    let full: Option<Vec<Vec<usize>>> = lattice
        .iter()
        .map(|c| c.iter().copied().collect())
        .collect();
    // grid[x][y]: candidate index, x along board x.
    let grid: Vec<Vec<usize>> = match full {
        Some(l) if (ni, nj) == (cols, rows) => l,
        Some(l) if (ni, nj) == (rows, cols) => (0..cols)
            .map(|x| (0..rows).map(|y| l[y][x]).collect())
            .collect(),
        _ => {
            return Err(CornerError::WrongGrid {
                image: image_name.to_string(),
                found_cols: ni,
                found_rows: nj,
                missing,
                expected,
            });
        }
    };
    let mut pts: Vec<Vec<Vector2<f64>>> = grid
        .iter()
        .map(|col| col.iter().map(|&k| candidates[k].p).collect())
        .collect();

    // Handedness: z = x × y towards the camera ⇔ det[ex, ey] < 0 in (u right, v down).
    let (xm, ym) = (cols / 2, rows / 2);
    let ex = pts[cols - 1][ym] - pts[0][ym];
    let ey = pts[xm][rows - 1] - pts[xm][0];
    if ex.x * ey.y - ex.y * ey.x > 0.0 {
        for col in &mut pts {
            col.reverse();
        }
    }
    let half_turn = |pts: &mut Vec<Vec<Vector2<f64>>>| {
        pts.reverse();
        for col in pts.iter_mut() {
            col.reverse();
        }
    };
    let ambiguous = board.is_half_turn_symmetric();
    if ambiguous {
        let ex = pts[cols - 1][ym] - pts[0][ym];
        let flip = if ex.x.abs() > 1e-6 * ex.norm() {
            ex.x < 0.0
        } else {
            ex.y < 0.0
        };
        if flip {
            half_turn(&mut pts);
        }
    } else {
        // Σ (−1)^(a+b) I(centre of square (a, b)) < 0 ⇔ square (0, 0) is dark.
        let mut score = 0.0;
        for a in 0..cols - 1 {
            for b in 0..rows - 1 {
                let c = (pts[a][b] + pts[a + 1][b] + pts[a][b + 1] + pts[a + 1][b + 1]) / 4.0;
                let sign = if (a + b) % 2 == 0 { 1.0 } else { -1.0 };
                score += sign * img.bilinear(c.x, c.y);
            }
        }
        if score > 0.0 {
            half_turn(&mut pts);
        }
    }

    // Sub-pixel refinement with a window of about a third of the local square size.
    let mut points = Vec::with_capacity(cols * rows);
    for y in 0..rows {
        for x in 0..cols {
            let p = pts[x][y];
            let mut spacing = f64::INFINITY;
            for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                if xx >= 0 && yy >= 0 && (xx as usize) < cols && (yy as usize) < rows {
                    spacing = spacing.min((pts[xx as usize][yy as usize] - p).norm());
                }
            }
            let half = (0.3 * spacing).clamp(2.0, options.max_window_px);
            let q = refine_subpixel(&img, p, half);
            points.push(q + Vector2::new(0.5, 0.5));
        }
    }
    Ok(BoardCorners {
        points,
        cols: board.cols(),
        rows: board.rows(),
        half_turn_ambiguous: ambiguous,
    })
}

/// Saddle-response maxima that pass the X-junction test.
fn candidates(img: &Smoothed, options: &CornerOptions) -> Vec<Candidate> {
    let (w, h) = (img.w, img.h);
    let mut resp = vec![0.0; w * h];
    for j in 1..h - 1 {
        for i in 1..w - 1 {
            let c = img.at(i, j);
            let ixx = img.at(i + 1, j) - 2.0 * c + img.at(i - 1, j);
            let iyy = img.at(i, j + 1) - 2.0 * c + img.at(i, j - 1);
            let ixy = (img.at(i + 1, j + 1) - img.at(i + 1, j - 1) - img.at(i - 1, j + 1)
                + img.at(i - 1, j - 1))
                / 4.0;
            resp[j * w + i] = ixy * ixy - ixx * iyy;
        }
    }
    let max = resp.iter().copied().fold(0.0, f64::max);
    if max <= 0.0 {
        return Vec::new();
    }
    let threshold = max * options.response_fraction;
    let margin = (options.ring_radius_px.ceil() as usize + 2).max(3);
    let mut peaks = Vec::new();
    for j in margin..h.saturating_sub(margin) {
        for i in margin..w.saturating_sub(margin) {
            let r = resp[j * w + i];
            if r <= threshold {
                continue;
            }
            let mut is_max = true;
            'window: for jj in j - 3..=j + 3 {
                for ii in i - 3..=i + 3 {
                    let o = resp[jj * w + ii];
                    // Ties go to the first pixel in raster order.
                    if o > r || (o == r && (jj, ii) < (j, i)) {
                        is_max = false;
                        break 'window;
                    }
                }
            }
            if is_max {
                peaks.push((i, j, r));
            }
        }
    }
    peaks.sort_by(|a, b| b.2.total_cmp(&a.2));
    peaks.truncate(4000);
    peaks
        .into_iter()
        .filter_map(|(i, j, r)| {
            let p = Vector2::new(i as f64, j as f64);
            x_junction_contrast(img, p, options.ring_radius_px, options.min_contrast).map(
                |contrast| Candidate {
                    p,
                    response: r,
                    contrast,
                },
            )
        })
        .collect()
}

/// The contrast around `p` if the circle of radius `radius` sees an X-junction: 4 sign
/// changes about the mid level, in two antipodal pairs.
fn x_junction_contrast(
    img: &Smoothed,
    p: Vector2<f64>,
    radius: f64,
    min_contrast: f64,
) -> Option<f64> {
    const N: usize = 32;
    let mut s = [0.0; N];
    for (k, sk) in s.iter_mut().enumerate() {
        let a = k as f64 * std::f64::consts::TAU / N as f64;
        *sk = img.bilinear(p.x + radius * a.cos(), p.y + radius * a.sin());
    }
    let (lo, hi) = s
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let contrast = hi - lo;
    if contrast < min_contrast {
        return None;
    }
    let mid = (lo + hi) / 2.0;
    let mut changes = Vec::new();
    for k in 0..N {
        let (a, b) = (s[k] - mid, s[(k + 1) % N] - mid);
        if (a >= 0.0) != (b >= 0.0) {
            // Linear interpolation of the crossing, in units of samples.
            let f = if (a - b).abs() > 0.0 {
                a / (a - b)
            } else {
                0.5
            };
            changes.push(k as f64 + f);
        }
    }
    if changes.len() != 4 {
        return None;
    }
    let half = N as f64 / 2.0;
    let tolerance = N as f64 * 0.09; // ≈ 32°
    for (a, b) in [(changes[0], changes[2]), (changes[1], changes[3])] {
        if ((b - a) - half).abs() > tolerance {
            return None;
        }
    }
    Some(contrast)
}

/// Whether the segment between candidates `a` and `b` is a square edge: the two points
/// beside its midpoint differ by at least half the corners' contrast.
fn is_edge(img: &Smoothed, a: &Candidate, b: &Candidate) -> bool {
    let e = b.p - a.p;
    let len = e.norm();
    if len < 3.0 {
        return false;
    }
    let n = Vector2::new(-e.y, e.x) / len * (0.25 * len);
    let m = (a.p + b.p) / 2.0;
    let d = (img.bilinear(m.x + n.x, m.y + n.y) - img.bilinear(m.x - n.x, m.y - n.y)).abs();
    d > 0.5 * a.contrast.min(b.contrast)
}

/// The largest lattice grown from a few seeds: `lattice[i][j]` = candidate index (`None`:
/// a hole), `None` when no seed has two grid neighbours.
fn best_lattice(img: &Smoothed, cands: &[Candidate]) -> Option<Vec<Vec<Option<usize>>>> {
    if cands.len() < 4 {
        return None;
    }
    // Seeds: the strongest candidates, and those nearest the centroid (a board fills
    // the middle more often than the edges).
    let mut order: Vec<usize> = (0..cands.len()).collect();
    order.sort_by(|&a, &b| cands[b].response.total_cmp(&cands[a].response));
    let mut seeds: Vec<usize> = order.iter().copied().take(6).collect();
    let centroid = cands.iter().map(|c| c.p).sum::<Vector2<f64>>() / cands.len() as f64;
    let mut by_centre: Vec<usize> = (0..cands.len()).collect();
    by_centre.sort_by(|&a, &b| {
        (cands[a].p - centroid)
            .norm_squared()
            .total_cmp(&(cands[b].p - centroid).norm_squared())
    });
    seeds.extend(by_centre.into_iter().take(6));

    let mut best: Option<HashMap<(i64, i64), usize>> = None;
    let mut tried = Vec::new();
    for seed in seeds {
        if tried.contains(&seed) {
            continue;
        }
        tried.push(seed);
        if let Some(l) = grow(img, cands, seed)
            && best.as_ref().is_none_or(|b| l.len() > b.len())
        {
            best = Some(l);
        }
    }
    let lattice = best?;
    let (imin, imax, jmin, jmax) = lattice.keys().fold(
        (i64::MAX, i64::MIN, i64::MAX, i64::MIN),
        |(a, b, c, d), &(i, j)| (a.min(i), b.max(i), c.min(j), d.max(j)),
    );
    let (ni, nj) = ((imax - imin + 1) as usize, (jmax - jmin + 1) as usize);
    if ni < 2 || nj < 2 {
        return None;
    }
    let mut out = vec![vec![None; nj]; ni];
    for (&(i, j), &k) in &lattice {
        out[(i - imin) as usize][(j - jmin) as usize] = Some(k);
    }
    Some(out)
}

/// Grows a lattice from `seed`; `None` when the seed has no two grid neighbours.
fn grow(img: &Smoothed, cands: &[Candidate], seed: usize) -> Option<HashMap<(i64, i64), usize>> {
    let s = &cands[seed];
    let mut near: Vec<usize> = (0..cands.len()).filter(|&k| k != seed).collect();
    near.sort_by(|&a, &b| {
        (cands[a].p - s.p)
            .norm_squared()
            .total_cmp(&(cands[b].p - s.p).norm_squared())
    });
    near.truncate(12);
    let a = *near.iter().find(|&&k| is_edge(img, s, &cands[k]))?;
    let va = cands[a].p - s.p;
    let b = *near.iter().find(|&&k| {
        let v = cands[k].p - s.p;
        k != a && (v.dot(&va) / (v.norm() * va.norm())).abs() < 0.7 && is_edge(img, s, &cands[k])
    })?;
    let vb = cands[b].p - s.p;

    let mut at: HashMap<(i64, i64), usize> = HashMap::new();
    let mut used = vec![false; cands.len()];
    // Local steps along i and j at each lattice point.
    let mut steps: HashMap<(i64, i64), [Vector2<f64>; 2]> = HashMap::new();
    for (key, k, st) in [
        ((0, 0), seed, [va, vb]),
        ((1, 0), a, [va, vb]),
        ((0, 1), b, [va, vb]),
    ] {
        at.insert(key, k);
        used[k] = true;
        steps.insert(key, st);
    }
    let mut queue: VecDeque<(i64, i64)> = [(0, 0), (1, 0), (0, 1)].into();
    let limit = 2 * 65;
    while let Some((i, j)) = queue.pop_front() {
        let here = at[&(i, j)];
        let p = cands[here].p;
        let st = steps[&(i, j)];
        for (di, dj, axis, sign) in [
            (1, 0, 0, 1.0),
            (-1, 0, 0, -1.0),
            (0, 1, 1, 1.0),
            (0, -1, 1, -1.0),
        ] {
            let key = (i + di, j + dj);
            if at.contains_key(&key) || key.0.abs() > limit || key.1.abs() > limit {
                continue;
            }
            let step = match at.get(&(i - di, j - dj)) {
                Some(&prev) => p - cands[prev].p,
                None => st[axis] * sign,
            };
            let predicted = p + step;
            let radius = 0.35 * step.norm();
            let mut found: Option<(usize, f64)> = None;
            for (k, c) in cands.iter().enumerate() {
                if used[k] {
                    continue;
                }
                let d = (c.p - predicted).norm();
                if d < radius && found.is_none_or(|(_, fd)| d < fd) {
                    found = Some((k, d));
                }
            }
            let Some((k, _)) = found else { continue };
            if !is_edge(img, &cands[here], &cands[k]) {
                continue;
            }
            used[k] = true;
            at.insert(key, k);
            let mut new_steps = st;
            new_steps[axis] = (cands[k].p - p) * sign;
            steps.insert(key, new_steps);
            queue.push_back(key);
        }
    }
    Some(at)
}

/// Gradient-orthogonality refinement of a corner near `p` (pixel-index coordinates) with a
/// window of half-size `half` px; returns `p` when the iteration leaves the window.
fn refine_subpixel(img: &Smoothed, p: Vector2<f64>, half: f64) -> Vector2<f64> {
    let sigma = half / 1.5;
    let r = half.ceil() as i64;
    let mut q = p;
    for _ in 0..30 {
        let (ci, cj) = (q.x.round() as i64, q.y.round() as i64);
        let mut a = Matrix2::zeros();
        let mut bv = Vector2::zeros();
        for jj in cj - r..=cj + r {
            for ii in ci - r..=ci + r {
                if ii < 1 || jj < 1 || ii >= img.w as i64 - 1 || jj >= img.h as i64 - 1 {
                    continue;
                }
                let (iu, ju) = (ii as usize, jj as usize);
                let gx = (img.at(iu + 1, ju) - img.at(iu - 1, ju)) / 2.0;
                let gy = (img.at(iu, ju + 1) - img.at(iu, ju - 1)) / 2.0;
                let x = Vector2::new(ii as f64, jj as f64);
                let d2 = (x - q).norm_squared();
                if d2 > half * half {
                    continue;
                }
                let wgt = (-d2 / (2.0 * sigma * sigma)).exp();
                let g = Vector2::new(gx, gy);
                let ggt = g * g.transpose() * wgt;
                a += ggt;
                bv += ggt * x;
            }
        }
        let Some(inv) = a.try_inverse() else { return p };
        let next = inv * bv;
        if !(next.x.is_finite() && next.y.is_finite()) || (next - p).norm() > half {
            return p;
        }
        let moved = (next - q).norm();
        q = next;
        if moved < 1e-4 {
            break;
        }
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::board_render::tests::{camera, facing_pose};
    use crate::calibrate::board_render::{
        BoardRenderOptions, BoardRenderer, project_board_corners,
    };
    use nalgebra::Vector3;

    fn detect(
        distortion: [f64; 5],
        board: &Checkerboard,
        centre: Vector3<f64>,
        tilt: (f64, f64, f64),
        seed: u64,
    ) -> (Result<BoardCorners, CornerError>, Vec<Vector2<f64>>) {
        let cam = camera(distortion);
        let pose = facing_pose(board, centre, tilt);
        let frame = BoardRenderer::new(&cam).render(
            board,
            &pose,
            &BoardRenderOptions {
                seed,
                ..Default::default()
            },
        );
        let truth = project_board_corners(&cam, board, &pose).expect("in front");
        let gray = GrayImage::from_frame(&frame).expect("consistent");
        (
            find_board_corners(&gray, board, "test.png", &CornerOptions::default()),
            truth,
        )
    }

    #[test]
    fn finds_every_corner_in_order_with_sub_pixel_accuracy() {
        let board = Checkerboard::default();
        let views = [
            (Vector3::new(0.0, 0.0, 0.55), (0.0, 0.0, 0.0)),
            (Vector3::new(0.05, -0.03, 0.5), (0.5, -0.3, 0.4)),
            (Vector3::new(-0.1, 0.06, 0.7), (-0.6, 0.2, 2.0)),
            (Vector3::new(0.08, 0.05, 0.45), (0.2, 0.65, -1.0)),
            (Vector3::new(0.0, 0.0, 0.9), (0.3, 0.3, 3.0)),
        ];
        let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0);
        for (k, (centre, tilt)) in views.iter().enumerate() {
            let (found, truth) = detect(
                [0.08, -0.12, 0.001, -0.0005, 0.0],
                &board,
                *centre,
                *tilt,
                k as u64,
            );
            let found = found.unwrap_or_else(|e| panic!("view {k}: {e}"));
            assert_eq!(found.points.len(), 48);
            assert!(found.half_turn_ambiguous);
            // This board is half-turn symmetric: the documented image rule decides
            // (board x points to the image right in the middle row).
            let (cols, ym) = (8, 3);
            let ex = truth[ym * cols + cols - 1] - truth[ym * cols];
            let mut expected = truth.clone();
            if ex.x < 0.0 {
                expected.reverse();
            }
            let errors: Vec<f64> = found
                .points
                .iter()
                .zip(&expected)
                .map(|(a, b)| (a - b).norm())
                .collect();
            let worst = errors.iter().copied().fold(0.0f64, f64::max);
            assert!(worst < 0.25, "view {k}: max error {worst} px");
            sum += errors.iter().sum::<f64>();
            max = max.max(worst);
            n += errors.len();
        }
        eprintln!(
            "corner error on rendered boards: mean {:.4} px, max {:.4} px over {n} corners",
            sum / n.max(1) as f64,
            max
        );
    }

    #[test]
    fn asymmetric_board_is_ordered_by_its_colours() {
        let board = Checkerboard::new(9, 6, 0.02).expect("valid");
        for (k, roll) in [0.0, 1.2, 2.5, -2.0, 3.1].iter().enumerate() {
            let (found, truth) = detect(
                [0.0; 5],
                &board,
                Vector3::new(0.0, 0.0, 0.5),
                (0.2, -0.3, *roll),
                k as u64,
            );
            let found = found.unwrap_or_else(|e| panic!("roll {roll}: {e}"));
            assert!(!found.half_turn_ambiguous);
            let e = found
                .points
                .iter()
                .zip(&truth)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0f64, f64::max);
            assert!(e < 0.25, "roll {roll}: max error {e} px (wrong order?)");
        }
    }

    #[test]
    fn no_board_and_partial_board_are_named_errors() {
        let blank = GrayImage {
            width: 320,
            height: 240,
            data: vec![128.0; 320 * 240],
        };
        let board = Checkerboard::default();
        let e =
            find_board_corners(&blank, &board, "blank.png", &CornerOptions::default()).unwrap_err();
        assert!(matches!(e, CornerError::NoBoard { .. }), "{e}");
        assert!(e.to_string().contains("blank.png"));

        // Board shifted half out of the image.
        let (found, _) = detect(
            [0.0; 5],
            &board,
            Vector3::new(0.28, 0.0, 0.5),
            (0.0, 0.0, 0.0),
            3,
        );
        let e = found.unwrap_err();
        assert!(matches!(e, CornerError::WrongGrid { .. }), "{e}");
        assert!(e.to_string().contains("test.png"));

        let e = GrayImage::from_rgb8(4, 4, &[0; 5], "short.ppm").unwrap_err();
        assert!(matches!(e, CornerError::BadImage { .. }));
        let tiny = GrayImage {
            width: 4,
            height: 4,
            data: vec![0.0; 16],
        };
        assert!(matches!(
            find_board_corners(&tiny, &board, "tiny", &CornerOptions::default()),
            Err(CornerError::BadImage { .. })
        ));
    }
}
