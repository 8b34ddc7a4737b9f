//! One capture thread per camera: grab → stamp → drop-oldest queue to inference.
//!
//! A camera error is counted and reported (the first, then at most once a second with a
//! count), and the thread tries again after a short pause; [`crate::vision::capture::Reconnecting`]
//! adds the back-off for cameras that can be re-opened. A camera that delivers nothing for
//! `pipeline.camera_timeout_s` is reported stopped by the inference thread, which watches
//! every camera's last frame time; the next frame reports it resumed.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use super::channel::DropOldestSender;
use super::status::{EventKind, Shared, Throttle};
use crate::control::clock;
use crate::vision::capture::{Camera, CameraError, RETRY_PAUSE};
use crate::vision::frame::{ImageFrame, monotonic_now};

/// A camera and how the capture thread drives it.
pub struct CameraSource {
    /// The camera.
    pub camera: Box<dyn Camera>,
    /// Frame rate to pace grabs at (for sources that do not block until a frame is
    /// exposed, like a folder replay); `None` = the camera paces itself.
    pub pace_fps: Option<f64>,
    /// Stamp frames with the host clock at grab time (for sources whose stamps are not on
    /// `CLOCK_MONOTONIC`, like a folder replay).
    pub restamp: bool,
}

/// The body of camera `index`'s capture thread; returns when `stop` is set or the
/// inference thread is gone.
pub fn run_capture(
    index: usize,
    mut source: CameraSource,
    frames: DropOldestSender<ImageFrame>,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
) {
    let counters = &shared.cameras[index];
    let name = source.camera.name().to_string();
    let mut throttle = Throttle::new(1.0);
    let pace_ns = source
        .pace_fps
        .filter(|f| f.is_finite() && *f > 0.0)
        .map(|f| (1e9 / f) as u64);
    let mut next_ns = clock::now_ns();
    let mut ended = false;
    while !stop.load(Ordering::Relaxed) {
        if let Some(period) = pace_ns {
            let now = clock::now_ns();
            if next_ns + period < now {
                next_ns = now;
            }
            clock::sleep_until_ns(next_ns, 0);
            next_ns += period;
        }
        match source.camera.grab() {
            Ok(mut frame) => {
                if source.restamp {
                    frame.capture_time = monotonic_now();
                }
                counters.frames.fetch_add(1, Ordering::Relaxed);
                counters
                    .last_frame_ns
                    .store(clock::now_ns(), Ordering::Relaxed);
                throttle.reset();
                ended = false;
                if counters.stopped.swap(false, Ordering::Relaxed) {
                    shared.event(
                        "capture",
                        EventKind::CameraResumed,
                        format!("camera `{name}` delivers frames again"),
                    );
                }
                let sent = frames.send(frame);
                counters
                    .queue_drops
                    .store(frames.dropped(), Ordering::Relaxed);
                if sent.is_err() {
                    break;
                }
            }
            Err(e) => {
                counters.errors.fetch_add(1, Ordering::Relaxed);
                let end = matches!(e, CameraError::EndOfStream { .. });
                if end && !ended {
                    shared.event("capture", EventKind::CameraError, e.to_string());
                } else if !end && let Some(n) = throttle.allow(clock::now_ns() as f64 * 1e-9) {
                    let more = if n > 0 {
                        format!(" ({n} more errors since the last report)")
                    } else {
                        String::new()
                    };
                    shared.event("capture", EventKind::CameraError, format!("{e}{more}"));
                }
                ended = end;
                std::thread::sleep(if end {
                    Duration::from_millis(100)
                } else {
                    RETRY_PAUSE
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::channel::drop_oldest;

    struct Flaky {
        k: u64,
    }

    impl Camera for Flaky {
        fn name(&self) -> &str {
            "flaky"
        }
        fn grab(&mut self) -> Result<ImageFrame, CameraError> {
            self.k += 1;
            std::thread::sleep(Duration::from_millis(2));
            if self.k.is_multiple_of(2) {
                Err(CameraError::Disconnected {
                    camera: "flaky".into(),
                    device: "test".into(),
                    why: "every second grab fails".into(),
                })
            } else {
                Ok(ImageFrame::new_rgb8("flaky", 2, 2))
            }
        }
    }

    #[test]
    fn counts_frames_and_errors_and_restamps() {
        let shared = Arc::new(Shared::new(&["flaky".into()], 0));
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = drop_oldest(64);
        let source = CameraSource {
            camera: Box::new(Flaky { k: 0 }),
            pace_fps: None,
            restamp: true,
        };
        let (s, st) = (Arc::clone(&shared), Arc::clone(&stop));
        let handle = std::thread::spawn(move || run_capture(0, source, tx, s, st));
        // Until five frames and five errors are counted (a loaded machine may take long;
        // the deadline only ends a broken run).
        let deadline = std::time::Instant::now() + Duration::from_secs(60);
        while std::time::Instant::now() < deadline {
            let snap = shared.snapshot();
            let c = &snap.cameras[0];
            if c.frames >= 5 && c.errors >= 5 {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        stop.store(true, Ordering::Relaxed);
        handle.join().expect("capture thread");
        let snap = shared.snapshot();
        let c = &snap.cameras[0];
        assert!(c.frames >= 5 && c.errors >= 5, "{c:?}");
        assert!(snap.has_event(EventKind::CameraError, "every second grab fails"));
        let frame = rx.try_recv().expect("connected").expect("a frame");
        assert!(
            frame.capture_time > Duration::ZERO,
            "restamped on the host clock"
        );
    }
}
