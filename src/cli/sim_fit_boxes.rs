//! `graspd sim-fit-boxes [--config FILE] [--scenes N] [--border-scenes N]
//! [--occlusion-scenes N] [--seed S]`:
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
//! `border_min_visible` ([`fit_visibility_threshold`]) and how far the detected boxes' cut edges
//! lie from the border (what `[localization] border_margin_px` must cover to refuse them).
//!
//! Objects the arm or hand hides: for `--occlusion-scenes` scenes with one object of a random
//! class on the belt near the arm's waiting point and the arm (link capsules, hand boxes, as
//! `--fidelity render` draws it) posed by inverse kinematics with the TCP over or beside the
//! object, each camera view with the whole object inside the image gives a sample: the
//! fraction of its outline points the camera model sees past the arm's capsules
//! ([`graspd::sim::camera_model::visible_points`], the model's rule), the same past the
//! rendered parts, the fraction of its pixels left visible, and whether the detector's
//! best box of its class matches it (IoU ≥ 0.3 with the visible or the whole silhouette's
//! box). Prints detection against each fraction, the fitted `occlusion_min_visible`
//! ([`fit_occlusion_visibility`] on the model's fraction; also per class) and how the
//! detected boxes of partly hidden objects overlap the model's truncated box, the whole
//! object's box and the box of its visible pixels.

use std::path::PathBuf;

use anyhow::{Result, bail};
use std::ops::Range;

use graspd::control::impedance::pose_error;
use graspd::model::{Frame, JointVector, PandaModel};
use graspd::object::ObjectClass;
use graspd::sim::camera_error::{
    fit_box_errors, fit_occlusion_visibility, fit_visibility_threshold, quantile,
};
use graspd::sim::camera_model::{fraction_in_image, visible_points};
use graspd::sim::occlusion::{Capsule, hidden_by_parts, panda_render_parts};
use graspd::sim::render::scene::{Label, random_world, render_labelled};
use graspd::sim::render::{RenderOptions, SimRenderer};
use graspd::sim::world::{SimObject, World};
use graspd::vision::detect::{self, Detection};
use graspd::vision::localize::shape::projected_box;
use graspd::vision::{BoundingBox, CameraModel};
use nalgebra::{Isometry3, Matrix6, UnitQuaternion, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use super::common::{load_config, load_model};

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
    /// Scenes with the hand over or beside an object on the belt near the arm, for objects
    /// the arm or hand partly hides (0: none).
    #[arg(long, default_value_t = 0)]
    pub occlusion_scenes: usize,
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
    if args.border_scenes > 100_000 || args.occlusion_scenes > 100_000 {
        bail!(
            "--border-scenes {} --occlusion-scenes {} is not allowed: give 0 to 100000",
            args.border_scenes,
            args.occlusion_scenes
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
    if args.occlusion_scenes > 0 {
        let robot = load_model(&config)?;
        let reach = OcclusionReach {
            home: JointVector::from(config.robot.home_q),
            max_opening: config.gripper.sim.max_opening_m,
        };
        measure_occlusion(
            args,
            &mut *detector,
            &models,
            &mut renderers,
            config.capture.sim_noise,
            &robot,
            &reach,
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

/// One object of a random class and size standing on the belt, `along` (fractions of the
/// belt's length from its centre, -0.5..0.5 the whole belt) along it.
fn belt_world(seed: u64, along: Range<f64>) -> World {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut w = World::default();
    let Some(belt) = w.belt.as_ref() else {
        return w;
    };
    let class = ObjectClass::ALL[rng.random_range(0..3)];
    let scale = rng.random_range(0.9..1.1);
    let s = class.typical_size();
    let size = [s[0] * scale, s[1] * scale, s[2] * scale];
    let along = rng.random_range(along) * belt.length;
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
        let world = belt_world(scene_seed, -0.5..0.5);
        let options = RenderOptions {
            noise_std: sim_noise as f32,
            seed: scene_seed,
        };
        let Some(object) = world.objects.first() else {
            continue;
        };
        object.surface_points(&mut points);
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
    match fit_visibility_threshold(&samples) {
        Some(t) => println!("border_min_visible = {t:.3}"),
        None => println!("# no object was cut by the border"),
    }
    Ok(())
}

/// Where the occlusion scenes put the object: along the belt, fractions of its length from
/// its centre (base y from about -0.19 m to 0.3 m: under and beside the arm's waiting
/// point at y = 0.05 m, where the conveyor plan meets the objects).
const OCCLUSION_ALONG: Range<f64> = -0.35..0.0;

/// The arm's start for the occlusion scenes' poses and the hand's largest opening.
struct OcclusionReach {
    home: JointVector,
    max_opening: f64,
}

/// Joint angles that put the TCP at `target` (damped least squares from `start`, within
/// the joint limits), or `None` when it does not converge.
fn reach(model: &PandaModel, start: &JointVector, target: &Isometry3<f64>) -> Option<JointVector> {
    let limits = model.limits();
    let mut q = *start;
    for _ in 0..300 {
        let pose = model.pose(&q, Frame::Tcp);
        let e = pose_error(
            &pose.translation.vector,
            &pose.rotation,
            &target.translation.vector,
            &target.rotation,
        );
        if e.fixed_rows::<3>(0).norm() < 1e-4 && e.fixed_rows::<3>(3).norm() < 1e-3 {
            return Some(q);
        }
        let j = model.jacobian(&q, Frame::Tcp);
        let damped = j * j.transpose() + Matrix6::identity() * 1e-4;
        let dq = -(j.transpose() * damped.try_inverse()? * e);
        q = (q + dq).zip_zip_map(&limits.q_min, &limits.q_max, |v, lo, hi| v.clamp(lo, hi));
    }
    None
}

/// An occlusion scene: one object on the belt near the arm and the arm's parts with the
/// TCP over or beside it (up to 3 cm past its outline, from 30 % of its height below its
/// top to 25 cm above, the start orientation turned by up to 0.3 rad about z, a random
/// opening), or `None` when the pose is out of reach.
fn occlusion_scene(
    seed: u64,
    robot: &PandaModel,
    reach_from: &OcclusionReach,
    capsules: &mut Vec<Capsule>,
) -> Option<World> {
    let mut world = belt_world(seed, OCCLUSION_ALONG);
    let object = world.objects.first()?.clone();
    let mut rng = SmallRng::seed_from_u64(seed ^ 0x0cc1_u64.wrapping_mul(0x9e37_79b9));
    let r = object.size[0] / 2.0 + 0.03;
    let h = object.size[2];
    let top = object.position[2] + h / 2.0;
    let target_p = Vector3::new(
        object.position[0] + rng.random_range(-r..r),
        object.position[1] + rng.random_range(-r..r),
        top + rng.random_range(-0.3 * h..0.25),
    );
    let home = robot.pose(&reach_from.home, Frame::Tcp);
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-0.3..0.3));
    let target = Isometry3::from_parts(target_p.into(), turn * home.rotation);
    let q = reach(robot, &reach_from.home, &target)?;
    let opening = rng.random_range(0.0..reach_from.max_opening);
    panda_render_parts(robot, &q, opening, capsules, &mut world.robot);
    Some(world)
}

/// One camera's view of an object the arm may hide: the fraction of its outline points
/// not hidden by the model's capsules and by the rendered parts, the fraction of its
/// pixels the arm leaves visible, whether the detector found it, and with a detection its
/// IoU with the model's truncated box and with the whole object's box.
struct OcclusionSample {
    class: ObjectClass,
    capsules: f64,
    parts: f64,
    pixels: f64,
    found: bool,
    iou_truncated: Option<f64>,
    iou_whole: Option<f64>,
    /// The detected box's IoU with the box of the object's visible pixels.
    iou_seen: Option<f64>,
    /// The model's truncated box's IoU with the box of the object's visible pixels.
    truncated_seen: Option<f64>,
}

/// One of the visible fractions of an [`OcclusionSample`].
type Fraction = fn(&OcclusionSample) -> f64;

/// The occlusion part of the measurement: samples of objects inside the image that the
/// arm or hand may hide; prints the detection rate against the visible fraction, the
/// fitted `occlusion_min_visible` and where the detected boxes lie.
fn measure_occlusion(
    args: &SimFitBoxesArgs,
    detector: &mut dyn detect::Detector,
    models: &[CameraModel],
    renderers: &mut [SimRenderer],
    sim_noise: f64,
    robot: &PandaModel,
    reach_from: &OcclusionReach,
) -> Result<()> {
    let mut samples: Vec<OcclusionSample> = Vec::new();
    let mut points = Vec::new();
    let mut visible = Vec::new();
    let mut capsules = Vec::new();
    let mut unreachable = 0usize;
    for k in 0..args.occlusion_scenes {
        let scene_seed = args.seed.wrapping_mul(3_000_017).wrapping_add(k as u64);
        let Some(world) = occlusion_scene(scene_seed, robot, reach_from, &mut capsules) else {
            unreachable += 1;
            continue;
        };
        let Some(object) = world.objects.first() else {
            continue;
        };
        let bare = World {
            robot: Vec::new(),
            ..world.clone()
        };
        let options = RenderOptions {
            noise_std: sim_noise as f32,
            seed: scene_seed,
        };
        object.surface_points(&mut points);
        for (r, m) in renderers.iter_mut().zip(models) {
            if fraction_in_image(m, &points) < 1.0 {
                continue;
            }
            let (_, whole) = render_labelled(r, &bare, k as u64, &options);
            let Some(whole) = whole.first().filter(|l| !l.ignore) else {
                continue;
            };
            let (img, labs) = render_labelled(r, &world, k as u64, &options);
            let seen = labs.first();
            let eye = m.to_base(&Vector3::zeros());
            let parts = points
                .iter()
                .filter(|p| !hidden_by_parts(&eye, p, &world.robot))
                .count() as f64
                / points.len().max(1) as f64;
            let by_capsules = visible_points(m, &points, &capsules, &mut visible);
            let dets = detector.detect(&img)?;
            let best = detect::best_per_class(&dets)[object.class.index()].map(|d| d.bbox);
            let found = best.filter(|b| {
                b.iou(&whole.bbox) >= MATCH_IOU || seen.is_some_and(|l| b.iou(&l.bbox) >= MATCH_IOU)
            });
            let truncated = projected_box(m, &visible);
            let seen_box = seen.map(|l| l.bbox);
            samples.push(OcclusionSample {
                class: object.class,
                capsules: by_capsules,
                parts,
                pixels: seen.map_or(0.0, |l| l.pixels as f64) / whole.pixels.max(1) as f64,
                found: found.is_some(),
                iou_truncated: found.zip(truncated).map(|(d, t)| d.iou(&t)),
                iou_whole: found.zip(projected_box(m, &points)).map(|(d, w)| d.iou(&w)),
                iou_seen: found.zip(seen_box).map(|(d, l)| d.iou(&l)),
                truncated_seen: truncated.zip(seen_box).map(|(t, l)| t.iou(&l)),
            });
        }
        if (k + 1) % 50 == 0 {
            eprintln!("{}/{} occlusion scenes", k + 1, args.occlusion_scenes);
        }
    }
    let hidden: Vec<&OcclusionSample> = samples.iter().filter(|s| s.capsules < 1.0).collect();
    let clear: Vec<&OcclusionSample> = samples.iter().filter(|s| s.capsules >= 1.0).collect();
    println!(
        "# Hidden by the arm or hand (`--occlusion-scenes {}`, {} poses out of reach): {} views \
         inside the image, {} with part of the outline behind a capsule ({} detected), {} clear \
         ({} detected).",
        args.occlusion_scenes,
        unreachable,
        samples.len(),
        hidden.len(),
        hidden.iter().filter(|s| s.found).count(),
        clear.len(),
        clear.iter().filter(|s| s.found).count(),
    );
    let fractions: [(&str, Fraction); 3] = [
        ("outline past the model's capsules", |s| s.capsules),
        ("outline past the rendered parts", |s| s.parts),
        ("pixels the arm leaves visible", |s| s.pixels),
    ];
    for (name, f) in fractions {
        let pairs: Vec<(f64, bool)> = samples
            .iter()
            .filter(|s| f(s) < 1.0)
            .map(|s| (f(s), s.found))
            .collect();
        let threshold = fit_visibility_threshold(&pairs);
        let wrong = threshold.map_or(0, |t| pairs.iter().filter(|(v, d)| (*v >= t) != *d).count());
        println!(
            "#   {name}: {} views below 1, threshold {} misclassifies {wrong}",
            pairs.len(),
            threshold.map_or("-".to_string(), |t| format!("{t:.3}")),
        );
        let bins = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9];
        let line: Vec<String> = bins
            .iter()
            .map(|&lo| {
                let bin: Vec<_> = pairs
                    .iter()
                    .filter(|(v, _)| *v >= lo && *v < lo + 0.1)
                    .collect();
                let hit = bin.iter().filter(|(_, d)| *d).count();
                format!("{lo:.1}: {hit}/{}", bin.len())
            })
            .collect();
        println!("#     detected by bin: {}", line.join(", "));
    }
    let ious = |f: fn(&OcclusionSample) -> Option<f64>| {
        let v: Vec<f64> = hidden.iter().filter_map(|s| f(s)).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    println!(
        "#   detected hidden objects' boxes: mean IoU {:.3} with the model's truncated box, \
         {:.3} with the whole object's, {:.3} with the visible pixels'; the model's truncated \
         box: {:.3} with the visible pixels'",
        ious(|s| s.iou_truncated),
        ious(|s| s.iou_whole),
        ious(|s| s.iou_seen),
        ious(|s| s.truncated_seen),
    );
    for class in ObjectClass::ALL {
        let pairs: Vec<(f64, bool)> = hidden
            .iter()
            .filter(|s| s.class == class)
            .map(|s| (s.capsules, s.found))
            .collect();
        println!(
            "#   {}: {} hidden views ({} detected), threshold {}",
            class.name(),
            pairs.len(),
            pairs.iter().filter(|(_, d)| *d).count(),
            fit_visibility_threshold(&pairs).map_or("-".to_string(), |t| format!("{t:.3}")),
        );
    }
    let pairs: Vec<(f64, bool)> = samples.iter().map(|s| (s.capsules, s.found)).collect();
    match fit_occlusion_visibility(&pairs) {
        Some(t) => println!("occlusion_min_visible = {t:.3}"),
        None => println!("# no object was hidden"),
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
