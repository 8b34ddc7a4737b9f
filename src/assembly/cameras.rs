//! Building the configured cameras: one [`Camera`] per `[[cameras]]` entry from the
//! `[capture]` backend, so the daemon's wiring does not know which backend it has.
//! V4L2 cameras ([`crate::vision::v4l2::open_v4l2_cameras`]) are opened at once: a device that is
//! not there is an error here, not a retry loop. [`camera_sources`] gives the daemon's
//! capture threads theirs (the sim cameras render the world thread's snapshots);
//! [`open_cameras`] and [`open_named_camera`] open them for the tools (the calibration
//! tools use one camera at a time).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::config::Config;
use crate::control::clock;
use crate::pipeline::capture::CameraSource;
use crate::pipeline::runner::PipelineError;
use crate::sim::render::{RenderOptions, SimCamera};
use crate::sim::world::World;
use crate::sim::world_thread::{SnapshotCamera, WorldView};
use crate::vision::camera::CameraModel;
use crate::vision::capture::{Camera, CameraError, FilesOpener, Reconnecting};
use crate::vision::config::{CameraConfig, CaptureBackend, CaptureConfig};

/// Delay between building the sim cameras and their first common frame deadline.
const CAMERA_START_DELAY_NS: u64 = 200_000_000;

/// The daemon's cameras for `capture.backend` (the sim ones render `view`).
pub fn camera_sources(
    config: &Config,
    view: &WorldView,
) -> Result<Vec<CameraSource>, PipelineError> {
    match config.capture.backend {
        CaptureBackend::Sim => sim_cameras(config, view),
        CaptureBackend::Files => Ok(file_cameras(config)),
        CaptureBackend::V4l2 => v4l2_cameras(config),
    }
}

/// Sim cameras rendering `view`, frames exposed together from a common epoch.
pub fn sim_cameras(config: &Config, view: &WorldView) -> Result<Vec<CameraSource>, PipelineError> {
    let epoch = clock::now_ns() + CAMERA_START_DELAY_NS;
    config
        .cameras
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let model = CameraModel::from_config(c).map_err(crate::vision::LocalizeError::from)?;
            let options = RenderOptions {
                noise_std: config.capture.sim_noise as f32,
                seed: config.sim.seed.wrapping_add(i as u64),
            };
            Ok(CameraSource {
                camera: Box::new(SnapshotCamera::new(
                    &model,
                    view.clone(),
                    config.capture.fps,
                    options,
                    epoch,
                )),
                pace_fps: None,
                restamp: false,
            })
        })
        .collect()
}

/// Folder replays (`capture.backend = "files"`), re-opened with back-off when they fail.
pub fn file_cameras(config: &Config) -> Vec<CameraSource> {
    let max_backoff = config.capture.max_backoff();
    config
        .cameras
        .iter()
        .zip(&config.capture.folders)
        .map(|(c, folder)| {
            let opener = FilesOpener {
                name: c.name.clone(),
                folder: folder.clone(),
                fps: config.capture.fps,
                looping: config.capture.loop_files,
                expect_size: Some((c.width, c.height)),
            };
            CameraSource {
                camera: Box::new(Reconnecting::new(
                    opener,
                    Duration::from_millis(50),
                    max_backoff,
                )),
                pace_fps: Some(config.capture.fps),
                restamp: true,
            }
        })
        .collect()
}

/// V4L2 webcams (`capture.backend = "v4l2"`, feature `hardware`), opened now: a device
/// that is not there fails the start. They block until the driver hands out a frame and
/// stamp it with the driver's `CLOCK_MONOTONIC` time, so no pacing and no re-stamping.
pub fn v4l2_cameras(config: &Config) -> Result<Vec<CameraSource>, PipelineError> {
    let cameras = crate::vision::v4l2::open_v4l2_cameras(&config.cameras, &config.capture)?;
    Ok(cameras
        .into_iter()
        .map(|camera| CameraSource {
            camera,
            pace_fps: None,
            restamp: false,
        })
        .collect())
}

/// Opens every configured camera. `world` is what the sim backend renders; `seed` seeds
/// its noise (camera `i` gets `seed + i`).
pub fn open_cameras(
    cameras: &[CameraConfig],
    capture: &CaptureConfig,
    world: Arc<Mutex<World>>,
    seed: u64,
) -> Result<Vec<Box<dyn Camera>>, CameraError> {
    let mut out: Vec<Box<dyn Camera>> = Vec::with_capacity(cameras.len());
    for (i, c) in cameras.iter().enumerate() {
        match capture.backend {
            CaptureBackend::Sim => {
                let model = CameraModel::from_config(c).map_err(|e| CameraError::NotFound {
                    camera: c.name.clone(),
                    device: "sim".into(),
                    why: e.to_string(),
                })?;
                out.push(Box::new(SimCamera::new(
                    &model,
                    world.clone(),
                    capture.fps,
                    RenderOptions {
                        noise_std: capture.sim_noise as f32,
                        seed: seed.wrapping_add(i as u64),
                    },
                )));
            }
            CaptureBackend::Files => {
                let folder = capture
                    .folders
                    .get(i)
                    .ok_or_else(|| CameraError::NotFound {
                        camera: c.name.clone(),
                        device: format!("capture.folders[{i}]"),
                        why: "no folder configured for this camera".into(),
                    })?;
                let max = capture.max_backoff();
                out.push(Box::new(Reconnecting::new(
                    FilesOpener {
                        name: c.name.clone(),
                        folder: folder.clone(),
                        fps: capture.fps,
                        looping: capture.loop_files,
                        expect_size: Some((c.width, c.height)),
                    },
                    Duration::from_millis(50).min(max),
                    max,
                )));
            }
            CaptureBackend::V4l2 => {
                return crate::vision::v4l2::open_v4l2_cameras(cameras, capture);
            }
        }
    }
    Ok(out)
}

/// Opens only the configured camera named `name`, with the `[capture]` entries at its
/// index (`capture.folders[i]`, `capture.devices[i]`, `[[capture.v4l2]]` entry `i`), so
/// the other cameras need not be there.
pub fn open_named_camera(
    cameras: &[CameraConfig],
    capture: &CaptureConfig,
    name: &str,
    world: Arc<Mutex<World>>,
    seed: u64,
) -> Result<Box<dyn Camera>, CameraError> {
    let Some(i) = cameras.iter().position(|c| c.name == name) else {
        let names: Vec<&str> = cameras.iter().map(|c| c.name.as_str()).collect();
        return Err(CameraError::NotFound {
            camera: name.to_string(),
            device: "[[cameras]]".into(),
            why: format!(
                "no [[cameras]] entry has this name; the configured cameras are: {}",
                if names.is_empty() {
                    "(none)".to_string()
                } else {
                    names.join(", ")
                }
            ),
        });
    };
    let missing = |device: String, why: &str| CameraError::NotFound {
        camera: name.to_string(),
        device,
        why: why.to_string(),
    };
    let mut one = capture.clone();
    match capture.backend {
        CaptureBackend::Sim => {}
        CaptureBackend::Files => {
            let folder = capture.folders.get(i).ok_or_else(|| {
                missing(
                    format!("capture.folders[{i}]"),
                    "no folder configured for this camera",
                )
            })?;
            one.folders = vec![folder.clone()];
        }
        CaptureBackend::V4l2 => {
            let entry = capture.v4l2_camera(i).ok_or_else(|| {
                missing(
                    format!("capture.v4l2[{i}]"),
                    "no [[capture.v4l2]] entry (or capture.devices path) for this camera; \
                     add one per [[cameras]] entry",
                )
            })?;
            one.v4l2 = vec![entry];
            one.devices = Vec::new();
        }
    }
    let camera = std::slice::from_ref(&cameras[i]);
    open_cameras(camera, &one, world, seed.wrapping_add(i as u64))?
        .pop()
        .ok_or_else(|| missing("[capture]".into(), "the backend opened no camera"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sim_config_opens_two_sim_cameras_that_deliver_frames() {
        let config = Config::embedded_sim().expect("sim");
        let world = Arc::new(Mutex::new(World::demo()));
        let mut cams = open_cameras(&config.cameras, &config.capture, world, 1).expect("open");
        assert_eq!(cams.len(), 2);
        let f = cams[1].grab().expect("frame");
        assert_eq!((f.camera.as_str(), f.width, f.height), ("side", 640, 480));
    }

    #[test]
    fn files_and_v4l2_backends_name_the_camera_when_they_cannot_start() {
        let config = Config::embedded_sim().expect("sim");
        let world = Arc::new(Mutex::new(World::demo()));
        let v4l2 = CaptureConfig {
            backend: CaptureBackend::V4l2,
            ..CaptureConfig::default()
        };
        let e = open_cameras(&config.cameras, &v4l2, world.clone(), 1)
            .err()
            .expect("refused");
        assert!(e.to_string().contains("top"), "{e}");
        let files = CaptureConfig {
            backend: CaptureBackend::Files,
            folders: vec!["/nonexistent/top".into(), "/nonexistent/side".into()],
            ..CaptureConfig::default()
        };
        // Opening is lazy: the first grab reports the missing folder by name.
        let mut cams = open_cameras(&config.cameras, &files, world, 1).expect("wrappers");
        let e = cams[0].grab().expect_err("no frame");
        assert!(matches!(e, CameraError::NotFound { .. }), "{e}");
        assert!(e.to_string().contains("/nonexistent/top"), "{e}");
    }

    #[test]
    fn a_named_camera_opens_alone_with_the_entries_at_its_index() {
        let config = Config::embedded_sim().expect("sim");
        let world = Arc::new(Mutex::new(World::demo()));
        let mut side =
            open_named_camera(&config.cameras, &config.capture, "side", world.clone(), 1)
                .expect("side");
        assert_eq!(side.name(), "side");
        assert_eq!(side.grab().expect("frame").camera, "side");
        let e = open_named_camera(&config.cameras, &config.capture, "front", world.clone(), 1)
            .err()
            .expect("unknown");
        assert!(e.to_string().contains("top, side"), "{e}");
        // Files: camera 1 reads capture.folders[1]; without it the error names the key.
        let files = CaptureConfig {
            backend: CaptureBackend::Files,
            folders: vec!["/nonexistent/top".into(), "/nonexistent/side".into()],
            ..CaptureConfig::default()
        };
        let mut side =
            open_named_camera(&config.cameras, &files, "side", world.clone(), 1).expect("lazy");
        let e = side.grab().expect_err("no frame");
        assert!(e.to_string().contains("/nonexistent/side"), "{e}");
        let one_folder = CaptureConfig {
            folders: vec!["/nonexistent/top".into()],
            ..files
        };
        let e = open_named_camera(&config.cameras, &one_folder, "side", world, 1)
            .err()
            .expect("no folder");
        assert!(e.to_string().contains("capture.folders[1]"), "{e}");
    }
}
