//! `graspd calibrate`: camera calibration with a checkerboard.
//!
//! - `graspd calibrate intrinsics --camera NAME --images DIR [--config FILE]
//!   [--board COLSxROWS] [--square M] [--out FRAGMENT.toml]`: finds the board in every
//!   PNG/PPM image of DIR (reports and skips the images where it is not found), runs
//!   Zhang's method ([`graspd::calibrate::zhang`]) and writes a `[[cameras]]` config
//!   fragment (with the camera's pose copied from `--config` when given) and a JSON
//!   summary on stdout.
//! - `graspd calibrate render-intrinsics --config FILE --camera NAME --views N --seed S
//!   --out DIR`: renders the board at N random poses through the configured camera (its
//!   intrinsics are the ground truth): `DIR/view_NNN.png` and `DIR/truth.json`.
//! - `graspd calibrate extrinsics` and `render-extrinsics`: the eye-to-hand pose of a fixed
//!   camera, in `calibrate_extrinsics.rs`.
//! - `graspd calibrate record`: takes the images (and joint angles) of a data set, in
//!   `calibrate_record.rs`.
//!
//! `--board` counts **inner corners** (`8x6` = paper B's 9 × 7-square board).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use graspd::calibrate::board_render::camera_pose;
use graspd::calibrate::least_squares::pose_to_params;
use graspd::calibrate::zhang::MIN_VIEWS;
use graspd::calibrate::{
    BoardRenderOptions, BoardRenderer, CalibrationOptions, Checkerboard, CornerOptions, PlanarView,
    calibrate, find_board_corners_in_file, project_board_corners,
};
use graspd::config::Config;
use graspd::vision::CameraModel;
use graspd::vision::config::CameraConfig;
use graspd::vision::image_io::write_image;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use serde_json::json;

/// The calibration subcommands.
#[derive(clap::Subcommand)]
pub enum CalibrateCommand {
    /// Intrinsics (fx, fy, cx, cy, distortion) of one camera from checkerboard images
    /// (Zhang's method); writes a [[cameras]] config fragment and a JSON summary.
    Intrinsics(IntrinsicsArgs),
    /// Render a simulated checkerboard data set through a configured camera (its
    /// intrinsics are the ground truth).
    RenderIntrinsics(RenderIntrinsicsArgs),
    /// Pose of a fixed camera in the robot base frame from images of a board on the flange
    /// at several arm poses (eye-to-hand); writes a [[cameras]] fragment and a JSON summary.
    Extrinsics(super::calibrate_extrinsics::ExtrinsicsArgs),
    /// Render a simulated eye-to-hand data set: board on the flange at N varied arm poses
    /// seen by a configured camera (its pose is the ground truth), with POSES.csv.
    RenderExtrinsics(super::calibrate_extrinsics::RenderExtrinsicsArgs),
    /// Record a calibration data set: one image per Enter on stdin into DIR/pose_NNN.png
    /// and, with --with-joints, the joint angles of the compliant arm into DIR/POSES.csv.
    Record(super::calibrate_record::RecordArgs),
}

/// The checkerboard flags shared by the calibration subcommands.
#[derive(clap::Args, Clone, Debug)]
pub struct BoardArgs {
    /// Checkerboard size in INNER CORNERS as COLSxROWS (a board of C x R squares has
    /// (C-1)x(R-1) inner corners). Default: paper B's 9 x 7-square board.
    #[arg(long, default_value = "8x6")]
    pub board: String,
    /// Side of one square (m). Default: paper B's 24.5 mm.
    #[arg(long, default_value_t = 0.0245)]
    pub square: f64,
}

impl BoardArgs {
    /// The board these flags describe.
    pub fn checkerboard(&self) -> Result<Checkerboard> {
        Checkerboard::parse(&self.board, self.square)
            .with_context(|| format!("--board {} --square {}", self.board, self.square))
    }
}

/// Arguments of `graspd calibrate intrinsics`.
#[derive(clap::Args)]
pub struct IntrinsicsArgs {
    /// Name of the camera (`[[cameras]].name`); with --config it must be there.
    #[arg(long)]
    pub camera: String,
    /// Folder of the board images (.png or .ppm; other files are ignored).
    #[arg(long)]
    pub images: PathBuf,
    /// Config whose [[cameras]] entry gives the camera's pose (copied to the fragment)
    /// and the expected image size.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The board.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Write the [[cameras]] fragment here (TOML); without it the fragment goes to stderr.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep k3 = 0 instead of estimating it (for mild lenses with few views).
    #[arg(long)]
    pub fix_k3: bool,
    /// Fewest usable views accepted.
    #[arg(long, default_value_t = 5)]
    pub min_views: usize,
}

/// Arguments of `graspd calibrate render-intrinsics`.
#[derive(clap::Args)]
pub struct RenderIntrinsicsArgs {
    /// The config with the camera to render through.
    #[arg(long)]
    pub config: PathBuf,
    /// Name of the camera (`[[cameras]].name`).
    #[arg(long)]
    pub camera: String,
    /// Number of views (board poses).
    #[arg(long, default_value_t = 20)]
    pub views: usize,
    /// Seed of the poses and the image noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// The board.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Standard deviation of the image noise (0–255 scale).
    #[arg(long, default_value_t = 2.0)]
    pub noise: f64,
    /// Standard deviation of the image blur (px).
    #[arg(long, default_value_t = 0.7)]
    pub blur: f64,
}

/// Runs a calibration subcommand.
pub fn run(command: &CalibrateCommand) -> Result<()> {
    match command {
        CalibrateCommand::Intrinsics(a) => run_intrinsics(a),
        CalibrateCommand::RenderIntrinsics(a) => run_render_intrinsics(a),
        CalibrateCommand::Extrinsics(a) => super::calibrate_extrinsics::run_extrinsics(a),
        CalibrateCommand::RenderExtrinsics(a) => {
            super::calibrate_extrinsics::run_render_extrinsics(a)
        }
        CalibrateCommand::Record(a) => super::calibrate_record::run_record(a),
    }
}

/// The `[[cameras]]` entry named `name` in the config at `path`.
pub fn configured_camera(path: &Path, name: &str) -> Result<CameraConfig> {
    let config = Config::load(path)?;
    config
        .cameras
        .iter()
        .find(|c| c.name == name)
        .cloned()
        .with_context(|| {
            let names: Vec<&str> = config.cameras.iter().map(|c| c.name.as_str()).collect();
            format!(
                "camera `{name}` is not in {}; its [[cameras]] are: {}",
                path.display(),
                if names.is_empty() {
                    "(none)".to_string()
                } else {
                    names.join(", ")
                }
            )
        })
}

/// The .png/.ppm files of `dir`, sorted by name.
pub fn image_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the image folder {}", dir.display()))?;
    let mut files = Vec::new();
    for e in entries {
        let p = e
            .with_context(|| format!("cannot list {}", dir.display()))?
            .path();
        let ext = p
            .extension()
            .and_then(|x| x.to_str())
            .map(str::to_ascii_lowercase);
        if p.is_file() && matches!(ext.as_deref(), Some("png" | "ppm")) {
            files.push(p);
        }
    }
    files.sort();
    if files.is_empty() {
        bail!(
            "no .png or .ppm images in {}; put the checkerboard images there",
            dir.display()
        );
    }
    Ok(files)
}

/// One `[[cameras]]` entry as written to a fragment (pose only when known).
#[derive(Serialize)]
struct FragmentCamera {
    name: String,
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    distortion: [f64; 5],
    #[serde(skip_serializing_if = "Option::is_none")]
    position: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    orientation: Option<[f64; 4]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    fov_diagonal_deg: Option<f64>,
}

#[derive(Serialize)]
struct Fragment {
    cameras: Vec<FragmentCamera>,
}

fn run_intrinsics(args: &IntrinsicsArgs) -> Result<()> {
    let board = args.board.checkerboard()?;
    let configured = match &args.config {
        Some(path) => Some(configured_camera(path, &args.camera)?),
        None => None,
    };
    let files = image_files(&args.images)?;
    let options = CornerOptions::default();
    let mut size: Option<(u32, u32)> = configured.as_ref().map(|c| (c.width, c.height));
    let mut views = Vec::new();
    let mut used = Vec::new();
    let mut skipped = Vec::new();
    for f in &files {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let dims = match graspd::vision::image_io::read_image(f) {
            Ok(img) => (img.width, img.height),
            Err(e) => {
                eprintln!("skip {name}: {e}");
                skipped.push(json!({"image": name, "reason": e.to_string()}));
                continue;
            }
        };
        match (size, &configured) {
            (Some(s), Some(c)) if s != dims => bail!(
                "image {} is {}x{} but camera `{}` in the config is {}x{}; wrong folder or camera?",
                f.display(),
                dims.0,
                dims.1,
                c.name,
                c.width,
                c.height
            ),
            (Some(s), None) if s != dims => {
                let reason = format!(
                    "{}x{} differs from the first image's {}x{}",
                    dims.0, dims.1, s.0, s.1
                );
                eprintln!("skip {name}: {reason}");
                skipped.push(json!({"image": name, "reason": reason}));
                continue;
            }
            _ => size = Some(dims),
        }
        match find_board_corners_in_file(f, &board, &options) {
            Ok(corners) => {
                views.push(PlanarView {
                    plane: board.corners_xy(),
                    image: corners.points,
                });
                used.push(name);
            }
            Err(e) => {
                eprintln!("skip {name}: {e}");
                skipped.push(json!({"image": name, "reason": e.to_string()}));
            }
        }
    }
    let minimum = args.min_views.max(MIN_VIEWS);
    if views.len() < minimum {
        bail!(
            "{} usable views of {} images in {} (the board was found in {}); need at least {minimum} — \
             take more images of the whole board at different tilts and distances",
            views.len(),
            files.len(),
            args.images.display(),
            views.len()
        );
    }
    let (width, height) = size.context("no readable image")?;
    let cal = calibrate(
        &views,
        width,
        height,
        &CalibrationOptions {
            fix_k3: args.fix_k3,
            ..Default::default()
        },
    )
    .with_context(|| format!("calibrating camera `{}`", args.camera))?;
    let k = cal.intrinsics;

    let fragment = fragment_text(args, &board, &cal, &used, files.len(), configured.as_ref())?;
    match &args.out {
        Some(p) => std::fs::write(p, &fragment)
            .with_context(|| format!("cannot write the fragment {}", p.display()))?,
        None => eprint!("{fragment}"),
    }
    let per_view: Vec<_> = used
        .iter()
        .zip(&cal.view_rms_px)
        .map(|(n, e)| json!({"image": n, "rms_px": e}))
        .collect();
    let std = cal.std.map(
        |s| json!({"fx": s.fx, "fy": s.fy, "cx": s.cx, "cy": s.cy, "distortion": s.distortion}),
    );
    let summary = json!({
        "camera": args.camera,
        "views_used": views.len(),
        "images": files.len(),
        "rms_px": cal.rms_px,
        "width": width,
        "height": height,
        "fx": k.fx,
        "fy": k.fy,
        "cx": k.cx,
        "cy": k.cy,
        "distortion": k.distortion,
        "std": std,
        "converged": cal.converged,
        "board": board.size_text(),
        "square_m": board.square_m(),
        "per_view": per_view,
        "skipped": skipped,
        "out": args.out.as_ref().map(|p| p.display().to_string()),
    });
    println!("{summary}");
    Ok(())
}

/// The TOML fragment: comments with the quality, then the `[[cameras]]` entry.
fn fragment_text(
    args: &IntrinsicsArgs,
    board: &Checkerboard,
    cal: &graspd::calibrate::Calibration,
    used: &[String],
    images: usize,
    configured: Option<&CameraConfig>,
) -> Result<String> {
    let k = cal.intrinsics;
    let mut s = String::new();
    writeln!(
        s,
        "# Intrinsics of camera `{}` by `graspd calibrate intrinsics` (Zhang's method).",
        args.camera
    )?;
    writeln!(
        s,
        "# Board {} inner corners, {} m squares; views used: {} of {} images in {}.",
        board.size_text(),
        board.square_m(),
        used.len(),
        images,
        args.images.display()
    )?;
    let (lo, hi) = cal
        .view_rms_px
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &e| (a.min(e), b.max(e)));
    writeln!(
        s,
        "# RMS reprojection error: {:.4} px (views: {lo:.4} to {hi:.4} px).",
        cal.rms_px
    )?;
    if let Some(sd) = cal.std {
        writeln!(
            s,
            "# 1-sigma: fx {:.3}, fy {:.3}, cx {:.3}, cy {:.3} px; distortion {:?}.",
            sd.fx, sd.fy, sd.cx, sd.cy, sd.distortion
        )?;
    }
    writeln!(
        s,
        "# Pixel convention: continuous (pixel i covers [i, i+1)); OpenCV's cx, cy are 0.5 px smaller."
    )?;
    match (configured, &args.config) {
        (Some(_), Some(p)) => writeln!(
            s,
            "# position, orientation and fov_diagonal_deg copied from {}.",
            p.display()
        )?,
        _ => writeln!(
            s,
            "# No --config: add `position` and `orientation` (e.g. from `graspd calibrate extrinsics`) before use."
        )?,
    }
    let entry = FragmentCamera {
        name: args.camera.clone(),
        width: k.width,
        height: k.height,
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        distortion: k.distortion,
        position: configured.map(|c| c.position),
        orientation: configured.map(|c| c.orientation),
        fov_diagonal_deg: configured.map(|c| c.fov_diagonal_deg),
    };
    s.push_str(&toml::to_string(&Fragment {
        cameras: vec![entry],
    })?);
    Ok(s)
}

/// A random board pose (board → camera) with the whole board inside the image: board
/// centre along the ray of a pixel in cell `cell` of a 3×3 grid over the image, at a
/// distance where the board spans 35–80 % of the image width, tilted up to ±40° about the
/// camera's x and y axes, turned about its normal at random, then moved to the image
/// border when the cell is on the border.
fn random_board_pose(
    camera: &CameraModel,
    board: &Checkerboard,
    cell: usize,
    rng: &mut SmallRng,
) -> Option<Isometry3<f64>> {
    let k = &camera.intrinsics;
    let (w, h) = (f64::from(k.width), f64::from(k.height));
    let ([x0, y0], [x1, y1]) = board.outer_extent();
    let span = (x1 - x0).max(y1 - y0);
    let facing = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let c = board.centre_xy();
    for _ in 0..500 {
        let (ci, cj) = ((cell % 3) as f64, ((cell / 3) % 3) as f64);
        let u = (ci + rng.random_range(0.0..1.0)) * w / 3.0;
        let v = (cj + rng.random_range(0.0..1.0)) * h / 3.0;
        let Ok(n) = camera.undistort(&Vector2::new(u, v)) else {
            continue;
        };
        let frac = rng.random_range(0.35..0.8);
        let depth = k.fx * span / (frac * w);
        let tilt = 40f64.to_radians();
        let r = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rng.random_range(-tilt..tilt))
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), rng.random_range(-tilt..tilt))
            * facing
            * UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            );
        let centre = Vector3::new(n.x, n.y, 1.0) * depth;
        let t = centre - r * Vector3::new(c.x, c.y, 0.0);
        let mut pose = Isometry3::from_parts(Translation3::from(t), r);
        let Some(mut bbox) = outline_box(camera, board, &pose) else {
            continue;
        };
        // Boards in the border cells are pushed to the border (3–10 px clear of it), so
        // the corners of the image, where the lens bends most, are seen too.
        let push = |c: f64, lo: f64, hi: f64, size: f64, gap: f64| match c as usize {
            0 => gap - lo,
            2 => size - gap - hi,
            _ => 0.0,
        };
        for _ in 0..6 {
            let gap = rng.random_range(3.5..10.0);
            let du = push(ci, bbox[0], bbox[2], w, gap);
            let dv = push(cj, bbox[1], bbox[3], h, gap);
            let z = (pose * Point3::new(c.x, c.y, 0.0)).z;
            let mut moved = pose;
            moved.translation.vector += Vector3::new(du * z / k.fx, dv * z / k.fy, 0.0);
            match outline_box(camera, board, &moved) {
                Some(b) => {
                    pose = moved;
                    bbox = b;
                }
                None => break,
            }
        }
        if bbox[0] > 3.0 && bbox[1] > 3.0 && bbox[2] < w - 3.0 && bbox[3] < h - 3.0 {
            return Some(pose);
        }
    }
    None
}

/// Bounding box `[u_min, v_min, u_max, v_max]` (px) of the board's outline (margin
/// included) in the image; `None` when part of it is behind the camera.
fn outline_box(
    camera: &CameraModel,
    board: &Checkerboard,
    pose: &Isometry3<f64>,
) -> Option<[f64; 4]> {
    let ([x0, y0], [x1, y1]) = board.outer_extent();
    let outline = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for k in 0..=40 {
        let f = f64::from(k) / 40.0;
        for e in 0..4 {
            let (a, c) = (outline[e], outline[(e + 1) % 4]);
            let p = pose * Point3::new(a[0] + f * (c[0] - a[0]), a[1] + f * (c[1] - a[1]), 0.0);
            let px = camera.project_camera(&p.coords)?;
            b = [
                b[0].min(px.x),
                b[1].min(px.y),
                b[2].max(px.x),
                b[3].max(px.y),
            ];
        }
    }
    Some(b)
}

fn run_render_intrinsics(args: &RenderIntrinsicsArgs) -> Result<()> {
    let board = args.board.checkerboard()?;
    let cfg = configured_camera(&args.config, &args.camera)?;
    let camera = CameraModel::from_config(&cfg)?;
    if args.views == 0 {
        bail!("--views 0: render at least 1 view");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let renderer = BoardRenderer::new(&camera);
    let base_cam = camera_pose(&camera);
    let mut rng = SmallRng::seed_from_u64(args.seed);
    let mut views = Vec::new();
    for i in 0..args.views {
        let cell = (i * 4) % 9; // visits all 9 cells, not in raster order
        let pose = random_board_pose(&camera, &board, cell, &mut rng).with_context(|| {
            format!(
                "camera `{}`: no board pose inside the image found; is the board ({}) too large for this camera?",
                camera.name,
                board.size_text()
            )
        })?;
        let board_to_base = base_cam * pose;
        let options = BoardRenderOptions {
            noise_std: args.noise,
            blur_sigma_px: args.blur,
            seed: args.seed.wrapping_mul(1000).wrapping_add(i as u64),
            ..Default::default()
        };
        let frame = renderer.render(&board, &board_to_base, &options);
        let name = format!("view_{i:03}.png");
        write_image(
            &args.out.join(&name),
            frame.width,
            frame.height,
            &frame.data,
        )?;
        let corners = project_board_corners(&camera, &board, &board_to_base)
            .context("a board corner is behind the camera")?;
        let p = pose_to_params(&pose);
        views.push(json!({
            "image": name,
            "board_to_camera": {"rotation_vector": [p[0], p[1], p[2]], "translation": [p[3], p[4], p[5]]},
            "corners": corners.iter().map(|c| [c.x, c.y]).collect::<Vec<_>>(),
        }));
        eprintln!("wrote {}", args.out.join(&name).display());
    }
    let k = camera.intrinsics;
    let truth = json!({
        "camera": {"name": camera.name, "width": k.width, "height": k.height,
                   "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "distortion": k.distortion},
        "board": {"cols": board.cols(), "rows": board.rows(), "square_m": board.square_m()},
        "seed": args.seed,
        "noise": args.noise,
        "blur_px": args.blur,
        "views": views,
    });
    let path = args.out.join("truth.json");
    std::fs::write(&path, serde_json::to_string_pretty(&truth)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    println!(
        "{}",
        json!({"camera": camera.name, "views": args.views, "out": args.out.display().to_string()})
    );
    Ok(())
}
