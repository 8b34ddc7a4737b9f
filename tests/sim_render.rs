//! `graspd sim --fidelity render`: the batch trials' boxes come from rendering both
//! cameras (with the arm and hand in the picture) and running the configured detector.
//!
//! The trials need the ONNX Runtime library (`pip install onnxruntime==1.31.1`, or
//! ORT_DYLIB_PATH); without it those tests print why they are skipped. The renderer's
//! pixel tests need nothing.

mod cli_support;

use std::process::Command;

use graspd::config::Config;
use graspd::estimate::FilterKind;
use graspd::experiment::trial::{Fidelity, Recording, Scenario, TrialSpec, run_trial_recorded};
use graspd::model::{JointVector, PandaModel};
use graspd::object::ObjectClass;
use graspd::sim::occlusion::panda_render_parts;
use graspd::sim::render::{RenderOptions, SimRenderer, boxes_from_ids};
use graspd::sim::world::{PartShape, RobotPart, SimObject, World};
use graspd::vision::detect::yolo::runtime::{self, RuntimeError};
use graspd::vision::{CameraModel, ImageFrame};

fn graspd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_graspd"))
}

/// False (and a printed reason) when ONNX Runtime is not installed; a library that is
/// found but unusable fails the trial itself.
fn runtime_available() -> bool {
    let found = runtime::environment(None);
    if let Err(e @ RuntimeError::NotFound { .. }) = &found {
        eprintln!("SKIPPED: {e}");
        return false;
    }
    true
}

fn cameras() -> Vec<CameraModel> {
    Config::embedded_sim()
        .expect("config")
        .cameras
        .iter()
        .map(|c| CameraModel::from_config(c).expect("camera"))
        .collect()
}

/// Renders `world` through `camera` without noise: the image and its object-id image.
fn render(camera: &CameraModel, world: &World) -> (ImageFrame, Vec<u8>) {
    let mut r = SimRenderer::new(camera);
    let mut image = ImageFrame::new_rgb8(&camera.name, 1, 1);
    let mut ids = Vec::new();
    let options = RenderOptions {
        noise_std: 0.0,
        seed: 1,
    };
    r.render(world, 0, &options, &mut image, Some(&mut ids));
    (image, ids)
}

fn object_pixels(ids: &[u8]) -> usize {
    ids.iter().filter(|&&i| i == 1).count()
}

fn orange_world() -> World {
    let mut w = World {
        belt: None,
        ..World::default()
    };
    w.objects
        .push(SimObject::standing(ObjectClass::Orange, 0.64, 0.375, 0.0));
    w
}

fn capsule(a: [f64; 3], b: [f64; 3], radius: f64) -> RobotPart {
    RobotPart {
        shape: PartShape::Capsule { a, b, radius },
        colour: [0.82, 0.82, 0.80],
    }
}

#[test]
fn an_arm_link_in_front_of_the_object_hides_it_one_behind_does_not() {
    let top = &cameras()[0];
    let bare = orange_world();
    let (_, ids) = render(top, &bare);
    let seen = object_pixels(&ids);
    assert!(seen > 500, "the orange alone: {seen} px");

    // A link 20 cm above the orange, across it: between the top camera and the orange.
    let mut covered = bare.clone();
    covered
        .robot
        .push(capsule([0.58, 0.375, 0.25], [0.70, 0.375, 0.25], 0.03));
    let (image, ids) = render(top, &covered);
    let left = object_pixels(&ids);
    assert!(left < seen / 2, "{left} of {seen} object pixels left");
    // What covers the orange's centre is the grey-white link, not orange.
    let uv = top
        .project(&nalgebra::Vector3::new(0.64, 0.375, 0.04))
        .expect("in view");
    let [r, g, b] = image.rgb(uv.x as u32, uv.y as u32).expect("inside");
    assert!(
        r.abs_diff(g) < 12 && g.abs_diff(b) < 12 && r > 120,
        "{r} {g} {b}"
    );

    // A box (the hand's housing) above it hides it too.
    let mut boxed = bare.clone();
    boxed.robot.push(RobotPart {
        shape: PartShape::Cuboid {
            centre: [0.64, 0.375, 0.2],
            orientation: [0.0, 0.0, 0.0, 1.0],
            half: [0.05, 0.05, 0.02],
        },
        colour: [0.82, 0.82, 0.80],
    });
    let (_, ids) = render(top, &boxed);
    assert!(object_pixels(&ids) < seen / 10, "{}", object_pixels(&ids));

    // A thin link on the table passing under the orange: the orange stays whole (depth
    // test), the link shows beside it.
    let mut under = bare.clone();
    under
        .robot
        .push(capsule([0.50, 0.375, 0.01], [0.78, 0.375, 0.01], 0.01));
    let (image, ids) = render(top, &under);
    let (plain, _) = render(top, &bare);
    assert_eq!(object_pixels(&ids), seen);
    assert_ne!(image.data, plain.data);
}

#[test]
fn the_panda_and_its_hand_are_in_the_picture() {
    let model = PandaModel::embedded().expect("model");
    let config = Config::embedded_sim().expect("config");
    let q = JointVector::from(config.robot.home_q);
    let (mut capsules, mut parts) = (Vec::new(), Vec::new());
    panda_render_parts(&model, &q, 0.08, &mut capsules, &mut parts);
    let boxes = parts
        .iter()
        .filter(|p| matches!(p.shape, PartShape::Cuboid { .. }))
        .count();
    assert_eq!((parts.len() - boxes, boxes), (9, 5), "links and hand boxes");
    let bare = World {
        belt: None,
        ..World::default()
    };
    let mut with_arm = bare.clone();
    with_arm.robot = parts;
    let changed: usize = cameras()
        .iter()
        .map(|c| {
            let (a, _) = render(c, &bare);
            let (b, _) = render(c, &with_arm);
            a.data
                .chunks_exact(3)
                .zip(b.data.chunks_exact(3))
                .filter(|(x, y)| x != y)
                .count()
        })
        .sum();
    assert!(changed > 1000, "the arm at home changed {changed} px");
}

#[test]
fn boxes_of_what_the_arm_leaves_visible_shrink() {
    let top = &cameras()[0];
    let bare = orange_world();
    let (_, ids) = render(top, &bare);
    let (whole, _) = boxes_from_ids(&ids, top.intrinsics.width as usize, 1)[0].expect("seen");
    // A link over the orange's +x half.
    let mut w = bare.clone();
    w.robot
        .push(capsule([0.66, 0.30, 0.25], [0.66, 0.45, 0.25], 0.02));
    let (_, ids) = render(top, &w);
    let (cut, _) = boxes_from_ids(&ids, top.intrinsics.width as usize, 1)[0].expect("part seen");
    assert!(
        cut.width() * cut.height() < 0.9 * whole.width() * whole.height(),
        "{cut} vs {whole}"
    );
}

fn render_spec(seed: u64) -> TrialSpec {
    TrialSpec {
        scenario: Scenario::Static,
        class: ObjectClass::Orange,
        speed: 0.0,
        filter: FilterKind::Kf,
        seed,
        fidelity: Fidelity::Render,
    }
}

#[test]
fn render_trials_detect_localize_and_track_the_object() {
    if !runtime_available() {
        return;
    }
    let config = Config::embedded_sim().expect("config");
    let model = PandaModel::embedded().expect("model");
    let recording = Recording {
        profile: false,
        trace: true,
    };
    let results: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = [1u64, 2]
            .into_iter()
            .map(|seed| {
                let (config, model) = (&config, &model);
                s.spawn(move || {
                    run_trial_recorded(config, model, &render_spec(seed), recording, false)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("trial thread").expect("trial"))
            .collect()
    });
    for (seed, r) in [1, 2].into_iter().zip(&results) {
        assert!(r.perception.frames > 10, "seed {seed}: {:?}", r.perception);
        assert_eq!(r.perception.detector_errors, 0, "seed {seed}");
        let seeing = r.trace.iter().filter(|row| row.cameras_seeing > 0).count();
        assert!(seeing > 10, "seed {seed}: {seeing} frames with a box");
        // The detector's boxes reached the tracker: while both cameras see the object
        // standing on the table, the estimate is within a few cm of the truth.
        let mut errors: Vec<f64> = r
            .trace
            .iter()
            .filter(|row| row.cameras_seeing == 2 && row.finger_width > 0.079)
            .filter_map(|row| {
                let e = row.estimate?;
                let d: f64 = (0..3).map(|k| (e[k] - row.object[k]).powi(2)).sum();
                Some(d.sqrt())
            })
            .collect();
        assert!(errors.len() > 5, "seed {seed}: {} estimates", errors.len());
        errors.sort_by(f64::total_cmp);
        let median = errors[errors.len() / 2];
        assert!(
            median < 0.03,
            "seed {seed}: median estimate error {median} m"
        );
    }
}

#[test]
fn fidelity_is_a_contract_in_json_and_refused_when_unknown() {
    let (ok, stdout, stderr) = cli_support::graspd(&[
        "sim",
        "--scenario",
        "static",
        "--objects",
        "orange",
        "--trials",
        "1",
        "--fidelity",
        "model",
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("json");
    assert_eq!(v["results"][0]["fidelity"], "model", "{v}");

    let out = graspd()
        .args(["sim", "--scenario", "static", "--fidelity", "photo"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2), "usage error");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--fidelity") && err.contains("photo") && err.contains("model, render"),
        "{err}"
    );
}

#[test]
fn a_missing_detector_model_stops_render_trials_with_the_file_and_the_fix() {
    let dir = tempfile::tempdir().expect("tmp");
    let text = std::fs::read_to_string(cli_support::SIM).expect("config");
    let old = "model = \"models/sim_detector.onnx\"";
    assert!(
        text.contains(old),
        "config/sim.toml's detector model changed"
    );
    let path = dir.path().join("sim.toml");
    std::fs::write(
        &path,
        text.replace(old, "model = \"/nonexistent/detector.onnx\""),
    )
    .expect("write");
    let out = graspd()
        .args(["sim", "--scenario", "static", "--trials", "1"])
        .args(["--fidelity", "render", "--config"])
        .arg(&path)
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/nonexistent/detector.onnx") && err.contains("models/sim_detector.onnx"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.stdout.is_empty(), "no results without the detector");
}
