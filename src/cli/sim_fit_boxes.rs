//! `graspd sim-fit-boxes [--config FILE] [--scenes N] [--border-scenes N] [--seed S]`:
//! measures how the configured detector's boxes err on renders of the simulated world and
//! fits the batch camera model's per-class box error ([`graspd::sim::camera_error`]), and
//! how it treats objects cut by the image border.
//!
//! For N random scenes (`sim::render::scene::random_world`, the detector's own training
//! distribution) rendered through every configured camera, each required label (the
//! rendered silhouette's box, not cut by the image border) is matched to the detection of
//! its class with the highest IoU (at least 0.3); its four edge errors (outward positive)
//! are collected per class; a label without a match is a miss. Prints the fitted
//! `[world.perception.box_error.<class>]` tables (TOML, to paste into config/sim.toml) with
//! the measured RMS, 99th percentile and maximum, and the miss rates as comments.
//!
//! Objects cut by the image border: for `--border-scenes` scenes with one object of a random
//! class on the belt anywhere along its length (entering and leaving the cameras' views), each
//! label that touches the border gives a sample (the fraction of the object's outline points
//! inside the image, whether a detection of its class matches it). Prints the fitted
//! `border_min_visible` ([`fit_border_visibility`]) and how far the detected boxes' cut edges
//! lie from the border (what `[localization] border_margin_px` must cover to refuse them).

use std::path::PathBuf;

use anyhow::{Result, bail};
use graspd::control::stats::unit_quaternion_xyzw;
use graspd::object::ObjectClass;
use graspd::sim::camera_error::{fit_border_visibility, fit_box_errors, quantile};
use graspd::sim::camera_model::fraction_in_image;
use graspd::sim::render::scene::{Label, random_world, render_labelled};
use graspd::sim::render::{RenderOptions, SimRenderer};
use graspd::sim::world::{SimObject, World};
use graspd::vision::detect::{self, Detection};
use graspd::vision::{BoundingBox, CameraModel};
use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use super::common::load_config;

/// Arguments of `graspd sim-fit-boxes`.
#[derive(clap::Args)]
pub struct SimFitBoxesArgs {
    /// Config file (default: the embedded config/sim.toml): cameras, detector, render noise.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Random scenes to render (each through every camera).
    #[arg(long, default_value_t = 200)]
    pub scenes: usize,
    /// Scenes with an object on the belt anywhere along it, for objects cut by the border.
    #[arg(long, default_value_t = 200)]
    pub border_scenes: usize,
    /// Seed of the scenes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Labels closer than this to the image border are cut by it: not measured (px).
const BORDER_PX: f64 = 1.0;
/// A detection matches a label from this IoU on.
const MATCH_IOU: f64 = 0.3;

/// Runs the measurement and prints the fitted tables.
pub fn run(args: &SimFitBoxesArgs) -> Result<()> {
    if args.scenes == 0 || args.scenes > 100_000 {
        bail!("--scenes {} is not allowed: give 1 to 100000", args.scenes);
    }
    if args.border_scenes > 100_000 {
        bail!(
            "--border-scenes {} is not allowed: give 0 to 100000",
            args.border_scenes
        );
    }
    let config = load_config(args.config.as_deref())?;
    let mut detector = detect::from_config(&config.detector)?;
    let models = config
        .cameras
        .iter()
        .map(CameraModel::from_config)
        .collect::<Result<Vec<_>, _>>()?;
    let mut renderers: Vec<SimRenderer> = models.iter().map(SimRenderer::new).collect();
    let mut errors: [Vec<f64>; 3] = Default::default();
    let mut labels = [0usize; 3];
    let mut misses = [0usize; 3];
    for k in 0..args.scenes {
        let scene_seed = args.seed.wrapping_mul(1_000_003).wrapping_add(k as u64);
        let world = random_world(scene_seed);
        let options = RenderOptions {
            noise_std: config.capture.sim_noise as f32,
            seed: scene_seed,
        };
        for (r, m) in renderers.iter_mut().zip(&models) {
            let (img, labs) = render_labelled(r, &world, k as u64, &options);
            let dets = detector.detect(&img)?;
            let (w, h) = (
                f64::from(m.intrinsics.width),
                f64::from(m.intrinsics.height),
            );
            for l in labs.iter().filter(|l| !l.ignore) {
                let b = l.bbox;
                if cut_sides(&b, w, h) != [false; 4] {
                    continue;
                }
                let c = l.class.index();
                labels[c] += 1;
                match matching(&dets, l) {
                    Some(d) => errors[c].extend([
                        b.xmin - d.xmin,
                        b.ymin - d.ymin,
                        d.xmax - b.xmax,
                        d.ymax - b.ymax,
                    ]),
                    None => misses[c] += 1,
                }
            }
        }
        if (k + 1) % 20 == 0 {
            eprintln!("{}/{} scenes", k + 1, args.scenes);
        }
    }
    println!(
        "# Fitted by `graspd sim-fit-boxes --scenes {} --seed {}` (detector backend {:?}).",
        args.scenes, args.seed, config.detector.backend
    );
    for class in ObjectClass::ALL {
        let c = class.index();
        let Some(m) = fit_box_errors(&errors[c]) else {
            println!("# {}: no matched detections", class.name());
            continue;
        };
        let max = errors[c].iter().fold(0.0f64, |a, e| a.max(e.abs()));
        println!(
            "# {}: {} labels, {} missed ({:.1} %); edge error RMS {:.2} px, p99 {:.2} px, max {:.1} px",
            class.name(),
            labels[c],
            misses[c],
            100.0 * misses[c] as f64 / labels[c].max(1) as f64,
            m.measured_rms_px,
            m.measured_p99_px,
            max
        );
        println!("[world.perception.box_error.{}]", class.name());
        println!("bias_px = {:.3}", m.bias_px);
        println!("core_px = {:.3}", m.core_px);
        println!("tail_probability = {:.4}", m.tail_probability);
        println!("tail_excess_px = {:.3}", m.tail_excess_px);
        println!("measured_rms_px = {:.3}", m.measured_rms_px);
        println!("measured_p99_px = {:.3}", m.measured_p99_px);
        println!("measured_edges = {}", m.measured_edges);
    }
    if args.border_scenes > 0 {
        measure_border(
            args,
            &mut *detector,
            &models,
            &mut renderers,
            config.capture.sim_noise,
        )?;
    }
    Ok(())
}

/// Which sides of the image (left, top, right, bottom) the label box `b` touches.
fn cut_sides(b: &BoundingBox, w: f64, h: f64) -> [bool; 4] {
    [
        b.xmin < BORDER_PX,
        b.ymin < BORDER_PX,
        b.xmax > w - BORDER_PX,
        b.ymax > h - BORDER_PX,
    ]
}

/// One object of a random class and size standing on the belt anywhere along its length.
fn belt_world(seed: u64) -> World {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut w = World::default();
    let Some(belt) = w.belt.as_ref() else {
        return w;
    };
    let class = ObjectClass::ALL[rng.random_range(0..3)];
    let scale = rng.random_range(0.9..1.1);
    let s = class.typical_size();
    let size = [s[0] * scale, s[1] * scale, s[2] * scale];
    let along = rng.random_range(-0.5..0.5) * belt.length;
    let across = rng.random_range(-0.3..0.3) * belt.width;
    let (c, sn) = (belt.yaw.cos(), belt.yaw.sin());
    let x = belt.centre[0] + along * c - across * sn;
    let y = belt.centre[1] + along * sn + across * c;
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-3.1..3.1));
    let object = SimObject {
        class,
        position: [x, y, belt.centre[2] + size[2] / 2.0],
        orientation: [q.i, q.j, q.k, q.w],
        size,
        colour: class.typical_colour(),
    };
    w.objects.push(object);
    w
}

/// The border part of the measurement (see the module doc).
fn measure_border(
    args: &SimFitBoxesArgs,
    detector: &mut dyn detect::Detector,
    models: &[CameraModel],
    renderers: &mut [SimRenderer],
    sim_noise: f64,
) -> Result<()> {
    let mut samples: Vec<(f64, bool)> = Vec::new();
    let mut cut_edge_px: Vec<f64> = Vec::new();
    let mut points = Vec::new();
    for k in 0..args.border_scenes {
        let scene_seed = args.seed.wrapping_mul(2_000_003).wrapping_add(k as u64);
        let world = belt_world(scene_seed);
        let options = RenderOptions {
            noise_std: sim_noise as f32,
            seed: scene_seed,
        };
        let Some(object) = world.objects.first() else {
            continue;
        };
        graspd::object::surface_points(
            object.class,
            &Vector3::from(object.position),
            &unit_quaternion_xyzw(object.orientation),
            object.size,
            &mut points,
        );
        for (r, m) in renderers.iter_mut().zip(models) {
            let (img, labs) = render_labelled(r, &world, k as u64, &options);
            let Some(label) = labs.first() else {
                continue;
            };
            let (w, h) = (
                f64::from(m.intrinsics.width),
                f64::from(m.intrinsics.height),
            );
            let sides = cut_sides(&label.bbox, w, h);
            if sides == [false; 4] {
                continue;
            }
            let inside = fraction_in_image(m, &points);
            let dets = detector.detect(&img)?;
            let found = matching(&dets, label);
            samples.push((inside, found.is_some()));
            if let Some(d) = found {
                let gaps = [d.xmin, d.ymin, w - d.xmax, h - d.ymax];
                cut_edge_px.extend(sides.iter().zip(gaps).filter(|(s, _)| **s).map(|(_, g)| g));
            }
        }
        if (k + 1) % 50 == 0 {
            eprintln!("{}/{} border scenes", k + 1, args.border_scenes);
        }
    }
    let detected = samples.iter().filter(|(_, d)| *d).count();
    println!(
        "# Cut by the image border (`--border-scenes {}`): {} labels, {} detected ({:.1} %).",
        args.border_scenes,
        samples.len(),
        detected,
        100.0 * detected as f64 / samples.len().max(1) as f64
    );
    for lo in [0.0, 0.25, 0.5, 0.75] {
        let bin: Vec<_> = samples
            .iter()
            .filter(|(f, _)| *f >= lo && (*f < lo + 0.25 || lo == 0.75))
            .collect();
        let hit = bin.iter().filter(|(_, d)| *d).count();
        println!(
            "#   outline inside the image {:.2}-{:.2}: {hit} of {} detected",
            lo,
            lo + 0.25,
            bin.len()
        );
    }
    cut_edge_px.sort_by(f64::total_cmp);
    if let (Some(max), false) = (cut_edge_px.last(), cut_edge_px.is_empty()) {
        let q = |p: f64| quantile(&cut_edge_px, p);
        println!(
            "# detected boxes' cut edges from the border ({} edges): p50 {:.2} px, p90 {:.2} px, p99 {:.2} px, max {:.2} px",
            cut_edge_px.len(),
            q(0.5),
            q(0.9),
            q(0.99),
            max
        );
        let within = |px: f64| {
            100.0 * cut_edge_px.iter().filter(|g| **g <= px).count() as f64
                / cut_edge_px.len() as f64
        };
        println!(
            "#   within 1 px of the border: {:.1} %, 2 px: {:.1} %, 4 px: {:.1} %, 8 px: {:.1} %",
            within(1.0),
            within(2.0),
            within(4.0),
            within(8.0)
        );
    }
    match fit_border_visibility(&samples) {
        Some(t) => println!("border_min_visible = {t:.3}"),
        None => println!("# no object was cut by the border"),
    }
    Ok(())
}

/// The detection of the label's class that overlaps it most (IoU ≥ [`MATCH_IOU`]).
fn matching(dets: &[Detection], label: &Label) -> Option<BoundingBox> {
    dets.iter()
        .filter(|d| d.class == label.class.name())
        .map(|d| (d.bbox, d.bbox.iou(&label.bbox)))
        .filter(|(_, iou)| *iou >= MATCH_IOU)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(b, _)| b)
}
