//! `graspd calibrate extrinsics`: the pose of a fixed camera in the robot base frame from
//! images of a checkerboard on the flange (eye-to-hand, paper B §5.7;
//! [`graspd::calibrate::extrinsics`]), and `graspd calibrate render-extrinsics`: a sim
//! data set for it with known ground truth.
//!
//! `extrinsics` reads `POSES.csv` (`image,q1,...,q7`), finds the board in every image,
//! measures its single-view pose, solves `A_i X = Z B_i` in closed form and refines by
//! Levenberg–Marquardt on the reprojection error with the config's intrinsics. It prints
//! one JSON object on stdout
//! (`{"camera", "poses_used", "rms_px", "position", "orientation", ...}`) and writes, with
//! `--out`, a `[[cameras]]` TOML fragment (the whole entry, the config's intrinsics and the
//! new pose) with the board offset and the errors in comments. Images without a board are
//! skipped with a warning on stderr; a missing image or a bad row is an error.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use graspd::calibrate::extrinsics::{
    BoardView, ExtrinsicsCalibration, ExtrinsicsOptions, board_half_turn, calibrate_extrinsics,
    resolve_half_turns,
};
use graspd::calibrate::pose_plan::{BoardGeometry, PosePlanOptions, plan_calibration_poses};
use graspd::calibrate::poses_file::{format_poses, read_poses};
use graspd::calibrate::{
    BoardRenderOptions, BoardRenderer, Checkerboard, CornerOptions, board_pose,
    find_board_corners_in_file,
};
use graspd::config::Config;
use graspd::model::{Frame, JointVector};
use graspd::vision::camera::CameraModel;
use graspd::vision::config::CameraConfig;
use graspd::vision::image_io::write_image;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use super::calibrate::{BoardArgs, configured_camera};
use super::common::load_model;

/// Arguments of `graspd calibrate extrinsics`.
#[derive(clap::Args)]
pub struct ExtrinsicsArgs {
    /// The TOML config with the camera's intrinsics (they are kept fixed).
    #[arg(long)]
    pub config: PathBuf,
    /// The `[[cameras]]` entry to calibrate.
    #[arg(long)]
    pub camera: String,
    /// Folder of the board images.
    #[arg(long)]
    pub images: PathBuf,
    /// CSV `image,q1,...,q7`: image file inside --images, joint angles (rad) at that image.
    #[arg(long)]
    pub poses: PathBuf,
    /// The board on the flange.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Write the `[[cameras]]` TOML fragment here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Views whose RMS reprojection error (px) stays above this are dropped.
    #[arg(long, default_value_t = 3.0)]
    pub max_view_error_px: f64,
}

/// Arguments of `graspd calibrate render-extrinsics`.
#[derive(clap::Args)]
pub struct RenderExtrinsicsArgs {
    /// The TOML config; the camera's configured pose is the ground truth.
    #[arg(long)]
    pub config: PathBuf,
    /// The `[[cameras]]` entry to render through.
    #[arg(long)]
    pub camera: String,
    /// Number of arm poses (images).
    #[arg(long, default_value_t = 12)]
    pub poses: usize,
    /// Seed of the pose sampler and the image noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder (images, POSES.csv, truth.json).
    #[arg(long)]
    pub out: PathBuf,
    /// The board on the flange.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Board pose on the flange `X,Y,Z,QX,QY,QZ,QW` (board frame → flange frame; m, unit
    /// quaternion). Default: the board centre 10 mm in front of the flange on its axis,
    /// printed side out, turned 0.3 rad about the flange axis.
    #[arg(long, allow_hyphen_values = true)]
    pub board_offset: Option<String>,
    /// Standard deviation of the image noise (grey levels 0–255).
    #[arg(long, default_value_t = 2.0)]
    pub noise: f64,
}

/// `[qx, qy, qz, qw]` with `qw ≥ 0`.
fn quaternion_xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.i, s * q.j, s * q.k, s * q.w]
}

fn vec3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

#[derive(Serialize)]
struct ViewJson<'a> {
    image: &'a str,
    rms_px: f64,
    max_px: f64,
    dropped: bool,
}

#[derive(Serialize)]
struct SkippedJson {
    image: String,
    reason: String,
}

#[derive(Serialize)]
struct PoseJson {
    position: [f64; 3],
    orientation: [f64; 4],
}

#[derive(Serialize)]
struct ExtrinsicsJson<'a> {
    camera: &'a str,
    poses_used: usize,
    poses_total: usize,
    rms_px: f64,
    initial_rms_px: f64,
    position: [f64; 3],
    orientation: [f64; 4],
    position_std_mm: [f64; 3],
    rotation_std_deg: [f64; 3],
    board_offset: PoseJson,
    /// The board looks the same after a half turn: `board_offset` may be the mount turned
    /// by 180° about the board's normal through its centre.
    board_offset_half_turn_ambiguous: bool,
    axis_spread_deg: f64,
    views: Vec<ViewJson<'a>>,
    skipped: Vec<SkippedJson>,
}

#[derive(Serialize)]
struct Fragment<'a> {
    cameras: [&'a CameraConfig; 1],
}

/// The `[[cameras]]` entry with the calibrated pose, comments first.
fn fragment(
    camera: &CameraConfig,
    c: &ExtrinsicsCalibration,
    total: usize,
    board: &Checkerboard,
) -> Result<String> {
    let mut entry = camera.clone();
    entry.position = vec3(&c.base_camera.translation.vector);
    entry.orientation = quaternion_xyzw(&c.base_camera.rotation);
    let u = &c.uncertainty;
    let x = &c.flange_board;
    let mut out = String::new();
    writeln!(
        out,
        "# Eye-to-hand calibration of camera `{}` (graspd calibrate extrinsics):",
        camera.name
    )?;
    writeln!(
        out,
        "# {} of {total} poses used, RMS reprojection error {:.3} px (closed-form start {:.3} px);",
        c.views_used, c.rms_px, c.initial_rms_px
    )?;
    writeln!(
        out,
        "# standard deviations: position {:.3}, {:.3}, {:.3} mm (base x, y, z), \
         rotation {:.4}, {:.4}, {:.4} deg (camera x, y, z).",
        u.camera_position_m[0] * 1e3,
        u.camera_position_m[1] * 1e3,
        u.camera_position_m[2] * 1e3,
        u.camera_rotation_deg[0],
        u.camera_rotation_deg[1],
        u.camera_rotation_deg[2]
    )?;
    let t = x.translation.vector;
    let q = quaternion_xyzw(&x.rotation);
    writeln!(
        out,
        "# Board {} ({} m squares) on the flange, board frame -> flange frame: position \
         [{:.5}, {:.5}, {:.5}] m, orientation [{:.6}, {:.6}, {:.6}, {:.6}] (qx, qy, qz, qw).",
        board.size_text(),
        board.square_m(),
        t.x,
        t.y,
        t.z,
        q[0],
        q[1],
        q[2],
        q[3]
    )?;
    if board.is_half_turn_symmetric() {
        writeln!(
            out,
            "# (The board looks the same after a half turn, so this offset may be the mount turned \
             by 180 deg about the board normal through its centre; the camera pose is not affected.)"
        )?;
    }
    writeln!(
        out,
        "# Intrinsics as in the config; position/orientation: camera origin in the base frame, \
         rotation camera -> base."
    )?;
    out.push_str(&toml::to_string(&Fragment { cameras: [&entry] })?);
    Ok(out)
}

/// Runs `graspd calibrate extrinsics`.
pub fn run_extrinsics(args: &ExtrinsicsArgs) -> Result<()> {
    let config = Config::load(&args.config)?;
    let camera_config = configured_camera(&args.config, &args.camera)?;
    let camera = CameraModel::from_config(&camera_config)?;
    let intrinsics = camera.intrinsics;
    let model = load_model(&config)?;
    let board = args.board.checkerboard()?;
    let rows = read_poses(&args.poses, model.limits())?;
    if !args.images.is_dir() {
        bail!(
            "--images {}: not a folder; give the folder that holds the images of {}",
            args.images.display(),
            args.poses.display()
        );
    }

    let mut views = Vec::new();
    let mut skipped = Vec::new();
    for row in &rows {
        let path = args.images.join(&row.image);
        if !path.is_file() {
            bail!(
                "{}:{}: image `{}` is not in {}",
                args.poses.display(),
                row.line,
                row.image,
                args.images.display()
            );
        }
        let seen = find_board_corners_in_file(&path, &board, &CornerOptions::default())
            .map_err(anyhow::Error::from)
            .and_then(|corners| {
                let pose = board_pose(&intrinsics, &board, &corners.points)?;
                Ok((corners.points, pose.target_to_camera))
            });
        match seen {
            Ok((corners, board_in_camera)) => views.push(BoardView {
                label: row.image.clone(),
                flange: model.pose(&row.q, Frame::Flange),
                board_in_camera,
                corners,
            }),
            Err(e) => {
                eprintln!(
                    "warning: {}:{}: skipping `{}`: {e:#}",
                    args.poses.display(),
                    row.line,
                    row.image
                );
                skipped.push(SkippedJson {
                    image: row.image.clone(),
                    reason: format!("{e:#}"),
                });
            }
        }
    }
    if board.is_half_turn_symmetric() {
        resolve_half_turns(&mut views, &board_half_turn(&board));
    }
    let options = ExtrinsicsOptions {
        max_view_rms_px: args.max_view_error_px,
        ..ExtrinsicsOptions::default()
    };
    let c = calibrate_extrinsics(&camera, &board.corners_3d(), &views, &options).with_context(
        || {
            format!(
                "camera `{}`: board found in {} of {} images of {}",
                args.camera,
                views.len(),
                rows.len(),
                args.poses.display()
            )
        },
    )?;
    for v in c.views.iter().filter(|v| v.dropped) {
        eprintln!(
            "warning: `{}` dropped: RMS reprojection error {:.2} px (> {} px); its joint angles \
             do not match the image",
            v.label, v.rms_px, args.max_view_error_px
        );
    }

    if let Some(out) = &args.out {
        let text = fragment(&camera_config, &c, rows.len(), &board)?;
        std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
    }
    let u = &c.uncertainty;
    let summary = ExtrinsicsJson {
        camera: &args.camera,
        poses_used: c.views_used,
        poses_total: rows.len(),
        rms_px: c.rms_px,
        initial_rms_px: c.initial_rms_px,
        position: vec3(&c.base_camera.translation.vector),
        orientation: quaternion_xyzw(&c.base_camera.rotation),
        position_std_mm: u.camera_position_m.map(|s| s * 1e3),
        rotation_std_deg: u.camera_rotation_deg,
        board_offset: PoseJson {
            position: vec3(&c.flange_board.translation.vector),
            orientation: quaternion_xyzw(&c.flange_board.rotation),
        },
        board_offset_half_turn_ambiguous: board.is_half_turn_symmetric(),
        axis_spread_deg: c.initial.axis_spread_deg,
        views: c
            .views
            .iter()
            .map(|v| ViewJson {
                image: &v.label,
                rms_px: v.rms_px,
                max_px: v.max_px,
                dropped: v.dropped,
            })
            .collect(),
        skipped,
    };
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}

/// The default board mount: centre on the flange axis, 10 mm out, printed side out, turned
/// 0.3 rad about the axis.
fn default_mount(board: &Checkerboard) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3);
    let c = board.centre_xy();
    let centre = rotation * Vector3::new(c.x, c.y, 0.0);
    Isometry3::from_parts(
        Translation3::from(Vector3::new(0.0, 0.0, 0.01) - centre),
        rotation,
    )
}

#[derive(Serialize)]
struct TruthJson<'a> {
    camera: &'a str,
    position: [f64; 3],
    orientation: [f64; 4],
    board: String,
    square_m: f64,
    board_offset: PoseJson,
    poses: usize,
    seed: u64,
}

/// Runs `graspd calibrate render-extrinsics`.
pub fn run_render_extrinsics(args: &RenderExtrinsicsArgs) -> Result<()> {
    let config = Config::load(&args.config)?;
    let camera = CameraModel::from_config(&configured_camera(&args.config, &args.camera)?)?;
    let model = load_model(&config)?;
    let board = args.board.checkerboard()?;
    let mount = match &args.board_offset {
        Some(text) => {
            let p = super::dmp::parse_pose("--board-offset", text)?;
            Isometry3::from_parts(Translation3::from(p.position), p.orientation)
        }
        None => default_mount(&board),
    };
    if args.poses == 0 {
        bail!("--poses 0: ask for at least 3 poses (10-20 are usual)");
    }
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        bail!("--noise {}: must be a finite number >= 0", args.noise);
    }
    let geometry = BoardGeometry::of_checkerboard(&board);
    let poses = plan_calibration_poses(
        &model,
        &camera,
        &geometry,
        &mount,
        args.poses,
        args.seed,
        &PosePlanOptions::default(),
    )?;

    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let renderer = BoardRenderer::new(&camera);
    let mut names = Vec::with_capacity(poses.len());
    for (i, q) in poses.iter().enumerate() {
        let name = format!("pose_{i:02}.png");
        let board_to_base = model.pose(q, Frame::Flange) * mount;
        let options = BoardRenderOptions {
            noise_std: args.noise,
            seed: args.seed.wrapping_mul(1000).wrapping_add(i as u64),
            ..BoardRenderOptions::default()
        };
        let frame = renderer.render(&board, &board_to_base, &options);
        write_image(
            &args.out.join(&name),
            frame.width,
            frame.height,
            &frame.data,
        )?;
        names.push(name);
    }
    let rows: Vec<(&str, &JointVector)> = names.iter().map(String::as_str).zip(&poses).collect();
    write_file(&args.out.join("POSES.csv"), &format_poses(rows))?;
    let truth = TruthJson {
        camera: &camera.name,
        position: vec3(&camera.position),
        orientation: quaternion_xyzw(&camera.rotation),
        board: board.size_text(),
        square_m: board.square_m(),
        board_offset: PoseJson {
            position: vec3(&mount.translation.vector),
            orientation: quaternion_xyzw(&mount.rotation),
        },
        poses: poses.len(),
        seed: args.seed,
    };
    write_file(
        &args.out.join("truth.json"),
        &(serde_json::to_string_pretty(&truth)? + "\n"),
    )?;
    println!(
        "{}",
        serde_json::json!({
            "camera": camera.name,
            "poses": poses.len(),
            "out": args.out.display().to_string(),
            "board": board.size_text(),
        })
    );
    Ok(())
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
