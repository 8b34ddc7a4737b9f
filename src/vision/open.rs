//! Building the configured cameras: one [`Camera`] per `[[cameras]]` entry from the
//! `[capture]` backend, so the daemon's wiring does not know which backend it has.
//! V4L2 cameras ([`super::v4l2::open_v4l2_cameras`]) are opened at once: a device that is
//! not there is an error here, not a retry loop.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::camera::CameraModel;
use super::capture::{Camera, CameraError, FilesOpener, Reconnecting};
use super::config::{CameraConfig, CaptureBackend, CaptureConfig};
use super::sim::{RenderOptions, SimCamera, World};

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
                let max =
                    Duration::from_secs_f64(capture.reconnect_max_backoff_s.clamp(0.001, 3600.0));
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
            CaptureBackend::V4l2 => return super::v4l2::open_v4l2_cameras(cameras, capture),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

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
}
