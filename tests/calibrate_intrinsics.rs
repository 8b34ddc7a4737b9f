//! `graspd calibrate render-intrinsics` then `graspd calibrate intrinsics`, as a user runs
//! them: rendered checkerboards of a camera with known intrinsics, calibrated back.
//!
//! Tolerances: fx, fy, cx, cy within 0.5 % of the truth (issue #7). Distortion: the
//! coefficients trade off against each other (k1, k2, k3 are strongly correlated), so the
//! test compares what they do: the distortion displacement fields `δ(n) = distort(n) − n`
//! of the estimate and of the truth, at the same rays, scaled by the focal lengths, may
//! differ by at most 0.3 px at every point of a 16-px grid that lies within 20 px of a
//! board corner seen in some view — a few times the corner detector's measured error
//! (mean ≈ 0.05 px) and below what a box-centre measurement would notice. Outside the
//! area the boards covered (the extreme image corners) the lens is extrapolated, and the
//! difference there is only printed (it reaches ~1 px with k3 free; see the README).

mod cli_support;

use cli_support::{SIM, graspd, path_arg};

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use graspd::calibrate::zhang::{Intrinsics, distortion_field_difference_px, image_grid};
use graspd::config::Config;
use graspd::vision::config::{CameraConfig, validate_camera};
use nalgebra::Vector2;
use serde::Deserialize;

/// A config whose `top` camera has strong barrel distortion and other intrinsics.
fn strong_config(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(SIM).expect("sim config");
    let old = "fx = 493.96\nfy = 493.96\ncx = 320.0\ncy = 240.0\n\
               distortion = [0.05, -0.1, 0.0005, -0.0003, 0.0]\n";
    assert!(text.contains(old), "config/sim.toml's top camera changed");
    let text = text.replacen(
        old,
        "fx = 521.4\nfy = 518.2\ncx = 327.6\ncy = 233.9\n\
         distortion = [-0.3, 0.12, 0.0012, -0.0009, -0.02]\n",
        1,
    );
    let path = dir.join("strong.toml");
    std::fs::write(&path, text).expect("write config");
    path
}

struct RenderedSet {
    _dir: tempfile::TempDir,
    images: PathBuf,
    config: PathBuf,
}

/// Renders `views` views of camera `top` of `config` (or of the strong-distortion config).
fn render(strong: bool, views: usize, seed: u64) -> RenderedSet {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = if strong {
        strong_config(dir.path())
    } else {
        PathBuf::from(SIM)
    };
    let images = dir.path().join("images");
    let (ok, out, err) = graspd(&[
        "calibrate",
        "render-intrinsics",
        "--config",
        path_arg(&config),
        "--camera",
        "top",
        "--views",
        &views.to_string(),
        "--seed",
        &seed.to_string(),
        "--out",
        path_arg(&images),
    ]);
    assert!(ok, "render-intrinsics failed: {err}");
    assert!(out.contains("\"views\""), "{out}");
    RenderedSet {
        _dir: dir,
        images,
        config,
    }
}

/// The sim top camera's set, shared by the tests that only read it.
fn sim_set() -> &'static RenderedSet {
    static SET: OnceLock<RenderedSet> = OnceLock::new();
    SET.get_or_init(|| render(false, 16, 11))
}

/// Every board corner of every view (exact projections from `truth.json`).
fn seen_corners(images: &Path) -> Vec<Vector2<f64>> {
    let text = std::fs::read_to_string(images.join("truth.json")).expect("truth.json");
    let truth: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let views = truth["views"].as_array().expect("views");
    views
        .iter()
        .flat_map(|v| v["corners"].as_array().expect("corners").clone())
        .map(|c| {
            let xy = |k: usize| c[k].as_f64().expect("number");
            Vector2::new(xy(0), xy(1))
        })
        .collect()
}

#[derive(Deserialize)]
struct Fragment {
    cameras: Vec<CameraConfig>,
}

/// Calibrates `set`, checks the result against the config's camera, returns the summary.
fn calibrate_and_check(set: &RenderedSet, label: &str) -> serde_json::Value {
    let out_dir = tempfile::tempdir().expect("tempdir");
    let fragment = out_dir.path().join("top.toml");
    let (ok, out, err) = graspd(&[
        "calibrate",
        "intrinsics",
        "--camera",
        "top",
        "--images",
        path_arg(&set.images),
        "--config",
        path_arg(&set.config),
        "--out",
        path_arg(&fragment),
    ]);
    assert!(ok, "{label}: calibrate intrinsics failed: {err}");
    let summary: serde_json::Value = serde_json::from_str(out.trim()).expect("JSON summary");
    let truth = Config::load(&set.config)
        .expect("config")
        .cameras
        .into_iter()
        .find(|c| c.name == "top")
        .expect("top camera");

    let f = |k: &str| {
        summary[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{label}: no {k} in {out}"))
    };
    for (k, want) in [
        ("fx", truth.fx),
        ("fy", truth.fy),
        ("cx", truth.cx),
        ("cy", truth.cy),
    ] {
        let rel = (f(k) - want).abs() / want;
        eprintln!(
            "{label}: {k} {:.3} (truth {want}, {:.4} %)",
            f(k),
            rel * 100.0
        );
        assert!(rel < 0.005, "{label}: {k} = {} vs truth {want}", f(k));
    }
    assert_eq!(summary["camera"], "top");
    assert_eq!(summary["views_used"].as_u64(), Some(16), "{out}");
    let rms = f("rms_px");
    assert!(rms > 0.0 && rms < 0.3, "{label}: rms {rms} px");

    // The written fragment is a valid [[cameras]] entry with the config's pose.
    let text = std::fs::read_to_string(&fragment).expect("fragment written");
    assert!(text.contains("RMS reprojection error"), "{text}");
    let parsed: Fragment = toml::from_str(&text).expect("fragment parses as [[cameras]]");
    assert_eq!(parsed.cameras.len(), 1);
    let cam = &parsed.cameras[0];
    assert_eq!(validate_camera(0, cam), Ok(()));
    assert_eq!(
        (cam.name.as_str(), cam.width, cam.height),
        ("top", 640, 480)
    );
    assert_eq!(cam.position, truth.position);
    assert_eq!(cam.orientation, truth.orientation);
    assert_eq!(cam.fx, f("fx"));

    let intr = Intrinsics::from_config;
    let seen = seen_corners(&set.images);
    let grid = image_grid(640, 480, 16.0, 0.0);
    let covered: Vec<_> = grid
        .iter()
        .copied()
        .filter(|g| seen.iter().any(|c| (c - g).norm() < 20.0))
        .collect();
    assert!(
        covered.len() > grid.len() / 2,
        "{label}: views cover too little"
    );
    let field = |pixels: &[Vector2<f64>]| {
        distortion_field_difference_px(&intr(cam), &intr(&truth), pixels)
            .expect("both lenses invertible over the image")
    };
    let (whole, field) = (field(&grid), field(&covered));
    eprintln!(
        "{label}: rms {rms:.4} px, distortion {:?} (truth {:?}), field difference {field:.4} px \
         where seen ({} of {} grid points), {whole:.4} px over the whole image",
        cam.distortion,
        truth.distortion,
        covered.len(),
        grid.len()
    );
    assert!(
        field < 0.3,
        "{label}: distortion fields differ by {field} px"
    );
    summary
}

#[test]
fn recovers_the_sim_top_camera() {
    calibrate_and_check(sim_set(), "sim top");
}

#[test]
fn recovers_a_strongly_distorted_camera() {
    calibrate_and_check(&render(true, 16, 12), "strong distortion");
}

#[test]
fn skips_corrupt_and_boardless_images_and_says_so() {
    let set = sim_set();
    let dir = tempfile::tempdir().expect("tempdir");
    for e in std::fs::read_dir(&set.images).expect("images") {
        let p = e.expect("entry").path();
        if let Some(name) = p.file_name() {
            std::fs::copy(&p, dir.path().join(name)).expect("copy");
        }
    }
    std::fs::write(
        dir.path().join("broken.png"),
        b"\x89PNG\r\n\x1a\nnot really",
    )
    .expect("write");
    let gray = vec![120u8; 640 * 480 * 3];
    graspd::vision::image_io::write_image(&dir.path().join("wall.png"), 640, 480, &gray)
        .expect("write");
    let (ok, out, err) = graspd(&[
        "calibrate",
        "intrinsics",
        "--camera",
        "top",
        "--images",
        path_arg(dir.path()),
        "--config",
        SIM,
    ]);
    assert!(ok, "{err}");
    assert!(err.contains("skip broken.png"), "{err}");
    assert!(
        err.contains("skip wall.png") && err.contains("no checkerboard found"),
        "{err}"
    );
    let summary: serde_json::Value = serde_json::from_str(out.trim()).expect("JSON");
    assert_eq!(summary["views_used"].as_u64(), Some(16));
    assert_eq!(summary["images"].as_u64(), Some(18));
    assert_eq!(summary["skipped"].as_array().map(Vec::len), Some(2));
    // Without --out the fragment goes to stderr.
    assert!(err.contains("[[cameras]]"), "{err}");
}

#[test]
fn refuses_bad_input_with_named_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).expect("mkdir");
    let (ok, _, err) = graspd(&[
        "calibrate",
        "intrinsics",
        "--camera",
        "top",
        "--images",
        path_arg(&empty),
    ]);
    assert!(!ok);
    assert!(
        err.contains("no .png or .ppm images") && err.contains("empty"),
        "{err}"
    );

    // Images without a board: each is reported, then too few views.
    let walls = dir.path().join("walls");
    std::fs::create_dir(&walls).expect("mkdir");
    for k in 0..6u8 {
        let px: Vec<u8> = (0..320 * 240 * 3)
            .map(|i| (i as u8).wrapping_mul(k + 1) / 8 + 100)
            .collect();
        graspd::vision::image_io::write_image(&walls.join(format!("w{k}.png")), 320, 240, &px)
            .expect("write");
    }
    let (ok, _, err) = graspd(&[
        "calibrate",
        "intrinsics",
        "--camera",
        "top",
        "--images",
        path_arg(&walls),
    ]);
    assert!(!ok);
    assert!(
        err.contains("skip w0.png") && err.contains("skip w5.png"),
        "{err}"
    );
    assert!(
        err.contains("0 usable views of 6 images") && err.contains("at least 5"),
        "{err}"
    );

    // A corrupt PNG alone.
    let broken = dir.path().join("broken");
    std::fs::create_dir(&broken).expect("mkdir");
    std::fs::write(broken.join("a.png"), b"\x89PNG\r\n\x1a\ngarbage").expect("write");
    let (ok, _, err) = graspd(&[
        "calibrate",
        "intrinsics",
        "--camera",
        "top",
        "--images",
        path_arg(&broken),
    ]);
    assert!(!ok);
    assert!(
        err.contains("a.png") && err.contains("not a readable PNG"),
        "{err}"
    );

    // Unknown camera, in both subcommands.
    let (ok, _, err) = graspd(&[
        "calibrate",
        "intrinsics",
        "--camera",
        "front",
        "--images",
        path_arg(&walls),
        "--config",
        SIM,
    ]);
    assert!(!ok);
    assert!(
        err.contains("camera `front` is not in") && err.contains("top, side"),
        "{err}"
    );
    let (ok, _, err) = graspd(&[
        "calibrate",
        "render-intrinsics",
        "--config",
        SIM,
        "--camera",
        "front",
        "--views",
        "2",
        "--out",
        path_arg(&dir.path().join("r")),
    ]);
    assert!(!ok);
    assert!(err.contains("camera `front` is not in"), "{err}");

    // A bad board flag.
    let (ok, _, err) = graspd(&[
        "calibrate",
        "intrinsics",
        "--camera",
        "top",
        "--images",
        path_arg(&walls),
        "--board",
        "7x7",
    ]);
    assert!(!ok);
    assert!(err.contains("square board"), "{err}");

    // Images of another size than the configured camera.
    let (ok, _, err) = graspd(&[
        "calibrate",
        "intrinsics",
        "--camera",
        "top",
        "--images",
        path_arg(&walls),
        "--config",
        SIM,
    ]);
    assert!(!ok);
    assert!(err.contains("320x240") && err.contains("640x480"), "{err}");
}
