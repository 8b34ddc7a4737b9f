//! Renders a checkerboard at a known pose through a calibrated camera, with the camera's
//! lens distortion: the ground truth for calibration tests and sim data sets.
//!
//! Per pixel centre `(i + ½, j + ½)` (the project's continuous pixel convention: pixel `i`
//! covers `[i, i + 1)`):
//!
//! 1. the undistorted normalized ray `d = (x', y', 1)` in the camera frame (the inverse of
//!    the OpenCV model of [`CameraModel`], computed once per camera);
//! 2. ray/plane intersection with the board plane `n·(X − o) = 0`, `X = s·d`,
//!    `s = (n·o)/(n·d)`, where `o` and `n = R·ẑ` are the board origin and normal in the
//!    camera frame (`T_cam_board = T_base_cam⁻¹ · T_base_board`);
//! 3. board coordinates `q = Rᵀ(s·d − o)` and the colour of [`Checkerboard::colour_at`].
//!
//! Anti-aliasing: the map pixel → board plane is smooth, so inside one pixel it is taken
//! as affine, `q(u) ≈ q(c) + J·(u − c)` with `J` the central difference of the
//! neighbouring pixel centres' board points; the pixel's value is the mean of `N × N`
//! samples of that map (box filter). Then a separable Gaussian blur (`σ` px) and
//! additive Gaussian noise (seeded; the same seed gives the same image).
//! The board's back side is drawn in a plain grey; a plain background elsewhere.

use nalgebra::{Isometry3, Point3, Translation3, Vector2, Vector3};
use rand::SeedableRng;
use rand::rngs::SmallRng;
use rand_distr::{Distribution, Normal};

use super::board::{BoardColour, Checkerboard};
use crate::vision::camera::CameraModel;
use crate::vision::frame::ImageFrame;

/// How a board image looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardRenderOptions {
    /// Samples per pixel along each axis (anti-aliasing); 1 = none.
    pub samples_per_axis: u32,
    /// Standard deviation of the Gaussian blur (px); 0 = none.
    pub blur_sigma_px: f64,
    /// Standard deviation of the additive noise (0–255 scale); 0 = none.
    pub noise_std: f64,
    /// Seed of the noise.
    pub seed: u64,
    /// Grey level of the black squares (0–255).
    pub black: f64,
    /// Grey level of the white squares and the margin.
    pub white: f64,
    /// Grey level of the background.
    pub background: f64,
    /// Grey level of the board's back side.
    pub back_side: f64,
}

impl Default for BoardRenderOptions {
    fn default() -> Self {
        BoardRenderOptions {
            samples_per_axis: 4,
            blur_sigma_px: 0.7,
            noise_std: 2.0,
            seed: 1,
            black: 35.0,
            white: 220.0,
            background: 110.0,
            back_side: 150.0,
        }
    }
}

/// Renders boards through one camera; the undistorted pixel rays are cached.
#[derive(Debug, Clone)]
pub struct BoardRenderer {
    camera: CameraModel,
    /// `(x', y')` of each pixel centre, row-major; NaN where undistortion failed.
    rays: Vec<[f64; 2]>,
}

/// The pose of the camera in the base frame, `T_base_cam` (camera → base).
pub fn camera_pose(camera: &CameraModel) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(camera.position), camera.rotation)
}

/// The exact pixels of the board's inner corners (corner order) seen by `camera` with the
/// board at `board_to_base`; `None` when a corner is behind the camera.
pub fn project_board_corners(
    camera: &CameraModel,
    board: &Checkerboard,
    board_to_base: &Isometry3<f64>,
) -> Option<Vec<Vector2<f64>>> {
    board
        .corners_3d()
        .iter()
        .map(|p| camera.project(&(board_to_base * Point3::from(*p)).coords))
        .collect()
}

impl BoardRenderer {
    /// Caches the rays of every pixel centre of `camera`.
    pub fn new(camera: &CameraModel) -> Self {
        let (w, h) = (
            camera.intrinsics.width as usize,
            camera.intrinsics.height as usize,
        );
        let mut rays = Vec::with_capacity(w * h);
        for j in 0..h {
            let mut guess = None;
            for i in 0..w {
                let px = Vector2::new(i as f64 + 0.5, j as f64 + 0.5);
                match camera.undistort_from(&px, guess) {
                    Ok(n) => {
                        rays.push([n.x, n.y]);
                        guess = Some(n);
                    }
                    Err(_) => {
                        rays.push([f64::NAN, f64::NAN]);
                        guess = None;
                    }
                }
            }
        }
        BoardRenderer {
            camera: camera.clone(),
            rays,
        }
    }

    /// The camera this renderer draws through.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// Grey levels (0–255, row-major, before quantization) of the board at
    /// `board_to_base` (board frame → base frame).
    pub fn render_gray(
        &self,
        board: &Checkerboard,
        board_to_base: &Isometry3<f64>,
        options: &BoardRenderOptions,
    ) -> Vec<f64> {
        let (w, h) = (
            self.camera.intrinsics.width as usize,
            self.camera.intrinsics.height as usize,
        );
        let cam_board = camera_pose(&self.camera).inverse() * board_to_base;
        let o = cam_board.translation.vector;
        let rot = cam_board.rotation.to_rotation_matrix().into_inner();
        let n = rot.column(2).into_owned();
        let no = n.dot(&o);

        // Board-plane point of each pixel centre; NaN where the ray misses the plane.
        // `front`: whether the printed side faces the camera.
        let front = no < 0.0;
        let mut q = vec![[f64::NAN; 2]; w * h];
        for (qk, ray) in q.iter_mut().zip(&self.rays) {
            let d = Vector3::new(ray[0], ray[1], 1.0);
            let nd = n.dot(&d);
            if !nd.is_finite() || nd.abs() < 1e-12 {
                continue;
            }
            let s = no / nd;
            if !(s.is_finite() && s > 0.0) {
                continue;
            }
            let p = rot.transpose() * (d * s - o);
            *qk = [p.x, p.y];
        }

        let spp = options.samples_per_axis.clamp(1, 16) as usize;
        let offsets: Vec<f64> = (0..spp)
            .map(|k| (k as f64 + 0.5) / spp as f64 - 0.5)
            .collect();
        let level = |c: BoardColour| match c {
            BoardColour::Black if front => options.black,
            BoardColour::White if front => options.white,
            BoardColour::Black | BoardColour::White => options.back_side,
            BoardColour::Off => options.background,
        };
        let at = |i: usize, j: usize| -> Option<Vector2<f64>> {
            let v = q[j * w + i];
            (v[0].is_finite() && v[1].is_finite()).then(|| Vector2::new(v[0], v[1]))
        };
        // Central (or one-sided) difference of the board point along one image axis.
        let diff =
            |c: Vector2<f64>, lo: Option<Vector2<f64>>, hi: Option<Vector2<f64>>| match (lo, hi) {
                (Some(a), Some(b)) => (b - a) / 2.0,
                (None, Some(b)) => b - c,
                (Some(a), None) => c - a,
                (None, None) => Vector2::zeros(),
            };
        let mut img = vec![options.background; w * h];
        for j in 0..h {
            for i in 0..w {
                let Some(c) = at(i, j) else { continue };
                let ju = diff(
                    c,
                    i.checked_sub(1).and_then(|i| at(i, j)),
                    (i + 1 < w).then(|| at(i + 1, j)).flatten(),
                );
                let jv = diff(
                    c,
                    j.checked_sub(1).and_then(|j| at(i, j)),
                    (j + 1 < h).then(|| at(i, j + 1)).flatten(),
                );
                let mut sum = 0.0;
                for &dv in &offsets {
                    for &du in &offsets {
                        let p = c + ju * du + jv * dv;
                        sum += level(board.colour_at(p.x, p.y));
                    }
                }
                img[j * w + i] = sum / (spp * spp) as f64;
            }
        }
        if options.blur_sigma_px > 0.0 {
            gaussian_blur(&mut img, w, h, options.blur_sigma_px);
        }
        if options.noise_std > 0.0
            && let Ok(normal) = Normal::new(0.0, options.noise_std)
        {
            let mut rng = SmallRng::seed_from_u64(options.seed);
            for v in &mut img {
                *v += normal.sample(&mut rng);
            }
        }
        img
    }

    /// An RGB8 frame (grey) of the board at `board_to_base`.
    pub fn render(
        &self,
        board: &Checkerboard,
        board_to_base: &Isometry3<f64>,
        options: &BoardRenderOptions,
    ) -> ImageFrame {
        let gray = self.render_gray(board, board_to_base, options);
        let mut frame = ImageFrame::new_rgb8(
            &self.camera.name,
            self.camera.intrinsics.width,
            self.camera.intrinsics.height,
        );
        for (px, g) in frame.data.chunks_exact_mut(3).zip(&gray) {
            let v = g.round().clamp(0.0, 255.0) as u8;
            px.copy_from_slice(&[v, v, v]);
        }
        frame
    }
}

/// Renders one board image (builds a [`BoardRenderer`]; reuse one for many views).
pub fn render_board(
    camera: &CameraModel,
    board: &Checkerboard,
    board_to_base: &Isometry3<f64>,
    options: &BoardRenderOptions,
) -> ImageFrame {
    BoardRenderer::new(camera).render(board, board_to_base, options)
}

/// In-place separable Gaussian blur with clamped borders (kernel radius `⌈3σ⌉`).
pub(crate) fn gaussian_blur(img: &mut [f64], w: usize, h: usize, sigma: f64) {
    let radius = (3.0 * sigma).ceil().max(1.0) as isize;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    let kernel: Vec<f64> = kernel.iter().map(|k| k / total).collect();
    let mut tmp = vec![0.0; w * h];
    // Rows, then columns: one 1-D pass with strides.
    convolve_lines(img, &mut tmp, &kernel, radius, (h, w), (w, 1));
    convolve_lines(&tmp, img, &kernel, radius, (w, h), (1, w));
}

/// Convolves `lines.0` lines of `lines.1` samples each; line `l`, sample `k` is at
/// `l·stride.0 + k·stride.1` (clamped at the line's ends).
fn convolve_lines(
    src: &[f64],
    dst: &mut [f64],
    kernel: &[f64],
    radius: isize,
    lines: (usize, usize),
    stride: (usize, usize),
) {
    let n = lines.1 as isize;
    for l in 0..lines.0 {
        for k in 0..lines.1 {
            let mut s = 0.0;
            for (t, kv) in kernel.iter().enumerate() {
                let kk = (k as isize + t as isize - radius).clamp(0, n - 1) as usize;
                s += kv * src[l * stride.0 + kk * stride.1];
            }
            dst[l * stride.0 + k * stride.1] = s;
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    /// A 640×480 camera at the base origin looking along base +z (camera = base frame).
    pub(crate) fn camera(distortion: [f64; 5]) -> CameraModel {
        crate::calibrate::zhang::Intrinsics {
            width: 640,
            height: 480,
            fx: 500.0,
            fy: 502.0,
            cx: 318.5,
            cy: 242.0,
            distortion,
        }
        .camera_model("test")
        .expect("valid camera")
    }

    /// A board facing the camera (its z towards the camera) with its centre at `centre`
    /// (camera frame), turned by `tilt` (roll, pitch, yaw) from facing straight on.
    pub(crate) fn facing_pose(
        board: &Checkerboard,
        centre: Vector3<f64>,
        tilt: (f64, f64, f64),
    ) -> Isometry3<f64> {
        // Facing: board x = camera x, board y = −camera y, board z = −camera z.
        let facing = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let r = UnitQuaternion::from_euler_angles(tilt.0, tilt.1, tilt.2) * facing;
        let c = board.centre_xy();
        let t = centre - r * Vector3::new(c.x, c.y, 0.0);
        Isometry3::from_parts(Translation3::from(t), r)
    }

    #[test]
    fn straight_on_board_has_the_documented_colours_at_the_projected_squares() {
        let cam = camera([0.0; 5]);
        let board = Checkerboard::default();
        let pose = facing_pose(&board, Vector3::new(0.0, 0.0, 0.6), (0.0, 0.0, 0.0));
        let opts = BoardRenderOptions {
            noise_std: 0.0,
            ..Default::default()
        };
        let img = BoardRenderer::new(&cam).render_gray(&board, &pose, &opts);
        let value_at = |x: f64, y: f64| {
            let p = cam
                .project(&(pose * Point3::new(x, y, 0.0)).coords)
                .expect("in front");
            img[p.y as usize * 640 + p.x as usize]
        };
        let s = board.square_m();
        assert!((value_at(0.5 * s, 0.5 * s) - opts.black).abs() < 1.0);
        assert!((value_at(1.5 * s, 0.5 * s) - opts.white).abs() < 1.0);
        assert!(
            (value_at(-1.5 * s, 0.5 * s) - opts.white).abs() < 1.0,
            "margin"
        );
        assert!((value_at(-3.0 * s, 0.5 * s) - opts.background).abs() < 1.0);
        // Board y runs up in the image when it faces the camera (z towards the camera).
        let c0 = cam.project(&pose.translation.vector).expect("front");
        let c1 = cam
            .project(&(pose * Point3::new(0.0, s, 0.0)).coords)
            .expect("front");
        assert!(c1.y < c0.y);
    }

    #[test]
    fn same_seed_same_image_other_seed_other_noise() {
        let cam = camera([0.1, -0.05, 0.0, 0.0, 0.0]);
        let board = Checkerboard::default();
        let pose = facing_pose(&board, Vector3::new(0.02, 0.01, 0.5), (0.3, -0.2, 0.4));
        let r = BoardRenderer::new(&cam);
        let opts = BoardRenderOptions::default();
        let a = r.render(&board, &pose, &opts);
        let b = r.render(&board, &pose, &opts);
        let c = r.render(&board, &pose, &BoardRenderOptions { seed: 2, ..opts });
        assert_eq!(a, b);
        assert_ne!(a.data, c.data);
        assert!(a.is_consistent());
    }

    #[test]
    fn anti_aliasing_gives_intermediate_levels_on_edges() {
        let cam = camera([0.0; 5]);
        let board = Checkerboard::default();
        let pose = facing_pose(&board, Vector3::new(0.0, 0.0, 0.6), (0.0, 0.0, 0.3));
        let opts = BoardRenderOptions {
            noise_std: 0.0,
            blur_sigma_px: 0.0,
            ..Default::default()
        };
        let img = BoardRenderer::new(&cam).render_gray(&board, &pose, &opts);
        let mid = img
            .iter()
            .filter(|&&v| {
                v > opts.black + 20.0 && v < opts.white - 20.0 && (v - opts.background).abs() > 5.0
            })
            .count();
        assert!(mid > 500, "{mid} intermediate pixels");
    }

    #[test]
    fn back_side_is_plain() {
        let cam = camera([0.0; 5]);
        let board = Checkerboard::default();
        let pose = facing_pose(
            &board,
            Vector3::new(0.0, 0.0, 0.6),
            (0.0, std::f64::consts::PI, 0.0),
        );
        let opts = BoardRenderOptions {
            noise_std: 0.0,
            blur_sigma_px: 0.0,
            ..Default::default()
        };
        let img = BoardRenderer::new(&cam).render_gray(&board, &pose, &opts);
        assert!(img.iter().all(|&v| v == opts.back_side
            || v == opts.background
            || (v > opts.background && v < opts.back_side)));
        assert!(img.contains(&opts.back_side));
    }
}
