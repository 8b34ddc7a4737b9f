//! The camera trait, its errors, and a reconnecting wrapper.
//!
//! A [`Camera`] hands out [`ImageFrame`]s stamped with their capture time. Backends:
//! [`crate::sim::render::SimCamera`] (the renderer), [`FilesCamera`] (a folder of
//! PNG/PPM images replayed in name order), `crate::vision::v4l2::V4l2Camera` (feature
//! `hardware`). [`Reconnecting`] wraps any backend that can be re-opened: when the camera
//! fails mid-stream it counts a dropped frame, reports a named error, and re-opens with
//! exponential back-off (`b_k = min(b_0·2^k, b_max)`). A bad frame
//! ([`CameraError::is_frame_error`]: corrupt, wrong size) is counted as dropped but keeps
//! the camera open.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::frame::{ImageFrame, PixelFormat};
use super::image_io::{self, ImageError};

/// Why a camera gave no frame.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    /// The device or folder does not exist (or vanished).
    #[error("camera `{camera}`: {device} is not there ({why}); check the cable / path")]
    NotFound {
        /// Camera name.
        camera: String,
        /// Device or folder.
        device: String,
        /// What the OS said.
        why: String,
    },
    /// The stream broke; the frame is dropped.
    #[error("camera `{camera}`: stream from {device} broke: {why}")]
    Disconnected {
        /// Camera name.
        camera: String,
        /// Device or folder.
        device: String,
        /// What happened.
        why: String,
    },
    /// Waiting before the next reconnection attempt.
    #[error("camera `{camera}`: disconnected, next reconnection attempt in {retry_in:?}")]
    Reconnecting {
        /// Camera name.
        camera: String,
        /// Time until the next attempt.
        retry_in: Duration,
    },
    /// A replay reached its last image.
    #[error("camera `{camera}`: end of the recording")]
    EndOfStream {
        /// Camera name.
        camera: String,
    },
    /// A frame could not be decoded.
    #[error("camera `{camera}`: {source}")]
    Image {
        /// Camera name.
        camera: String,
        /// The image error.
        #[source]
        source: ImageError,
    },
    /// A frame has another size than configured.
    #[error(
        "camera `{camera}`: frame {file} is {got_w}×{got_h}, the config says {want_w}×{want_h}"
    )]
    WrongSize {
        /// Camera name.
        camera: String,
        /// Source of the frame.
        file: String,
        /// Its width.
        got_w: u32,
        /// Its height.
        got_h: u32,
        /// Configured width.
        want_w: u32,
        /// Configured height.
        want_h: u32,
    },
    /// The path exists but is no V4L2 video capture device.
    #[error("camera `{camera}`: {device} is not a V4L2 video capture device: {why}")]
    NotACaptureDevice {
        /// Camera name.
        camera: String,
        /// Device path.
        device: String,
        /// What it is instead, and what to check.
        why: String,
    },
    /// The device cannot be set up as configured (permission, busy, format, a required
    /// control).
    #[error("camera `{camera}`: cannot set up {device}: {why}")]
    Setup {
        /// Camera name.
        camera: String,
        /// Device path.
        device: String,
        /// What failed and what to do.
        why: String,
    },
    /// One frame could not be decoded (corrupt or truncated); it is dropped, the stream
    /// goes on.
    #[error("camera `{camera}`: dropped a frame from {device}: {why}")]
    Decode {
        /// Camera name.
        camera: String,
        /// Device path.
        device: String,
        /// What was wrong with the frame.
        why: String,
    },
}

impl CameraError {
    /// Whether only this frame is lost and the camera stays usable (a bad frame), as
    /// opposed to the camera itself failing.
    pub fn is_frame_error(&self) -> bool {
        matches!(
            self,
            CameraError::Decode { .. } | CameraError::Image { .. } | CameraError::WrongSize { .. }
        )
    }
}

/// Pause after a failed grab before the next attempt (the capture stage's threads and
/// `graspd calibrate record` both wait this long).
pub const RETRY_PAUSE: Duration = Duration::from_millis(20);

/// A source of frames.
pub trait Camera: Send {
    /// The camera's configured name.
    fn name(&self) -> &str;
    /// The next frame.
    fn grab(&mut self) -> Result<ImageFrame, CameraError>;
}

/// A camera that can be (re-)opened, for [`Reconnecting`].
pub trait OpenCamera: Send {
    /// The opened camera.
    type Camera: Camera;
    /// The camera's name.
    fn name(&self) -> &str;
    /// Opens (or re-opens) it.
    fn open(&mut self) -> Result<Self::Camera, CameraError>;
}

/// Counters of a [`Reconnecting`] camera.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CaptureStats {
    /// Frames delivered.
    pub frames: u64,
    /// Frames lost to a failing camera.
    pub dropped: u64,
    /// Successful re-openings after a failure.
    pub reconnects: u64,
}

/// Re-opens a failing camera with exponential back-off.
pub struct Reconnecting<O: OpenCamera> {
    opener: O,
    camera: Option<O::Camera>,
    initial_backoff: Duration,
    max_backoff: Duration,
    backoff: Duration,
    next_attempt: Option<Instant>,
    ever_opened: bool,
    stats: CaptureStats,
}

impl<O: OpenCamera> Reconnecting<O> {
    /// Wraps `opener`; back-off starts at `initial` and doubles up to `max`.
    pub fn new(opener: O, initial: Duration, max: Duration) -> Self {
        Reconnecting {
            opener,
            camera: None,
            initial_backoff: initial,
            max_backoff: max.max(initial),
            backoff: initial,
            next_attempt: None,
            ever_opened: false,
            stats: CaptureStats::default(),
        }
    }

    /// Wraps `opener` and opens the camera now, so a camera that is not there at start is
    /// an error for the caller rather than a retry loop (later failures re-open with
    /// back-off as for [`Reconnecting::new`]).
    pub fn open_now(opener: O, initial: Duration, max: Duration) -> Result<Self, CameraError> {
        let mut wrapper = Reconnecting::new(opener, initial, max);
        wrapper.camera = Some(wrapper.opener.open()?);
        wrapper.ever_opened = true;
        Ok(wrapper)
    }

    /// Frames delivered, dropped, reconnections.
    pub fn stats(&self) -> CaptureStats {
        self.stats
    }

    /// Whether a camera is open now.
    pub fn is_connected(&self) -> bool {
        self.camera.is_some()
    }
}

impl<O: OpenCamera> Camera for Reconnecting<O> {
    fn name(&self) -> &str {
        self.opener.name()
    }

    fn grab(&mut self) -> Result<ImageFrame, CameraError> {
        if self.camera.is_none() {
            let now = Instant::now();
            if let Some(t) = self.next_attempt
                && now < t
            {
                return Err(CameraError::Reconnecting {
                    camera: self.opener.name().to_string(),
                    retry_in: t - now,
                });
            }
            match self.opener.open() {
                Ok(c) => {
                    if self.ever_opened {
                        self.stats.reconnects += 1;
                    }
                    self.ever_opened = true;
                    self.camera = Some(c);
                    self.backoff = self.initial_backoff;
                    self.next_attempt = None;
                }
                Err(e) => {
                    self.next_attempt = Some(now + self.backoff);
                    self.backoff = (self.backoff * 2).min(self.max_backoff);
                    return Err(e);
                }
            }
        }
        let Some(camera) = self.camera.as_mut() else {
            return Err(CameraError::Reconnecting {
                camera: self.opener.name().to_string(),
                retry_in: self.backoff,
            });
        };
        match camera.grab() {
            Ok(f) => {
                self.stats.frames += 1;
                Ok(f)
            }
            Err(e @ CameraError::EndOfStream { .. }) => Err(e),
            Err(e) if e.is_frame_error() => {
                self.stats.dropped += 1;
                Err(e)
            }
            Err(e) => {
                self.stats.dropped += 1;
                self.camera = None;
                self.next_attempt = Some(Instant::now() + self.backoff);
                self.backoff = (self.backoff * 2).min(self.max_backoff);
                Err(e)
            }
        }
    }
}

/// Replays a folder of `.png` / `.ppm` images in name order.
#[derive(Debug, Clone)]
pub struct FilesCamera {
    name: String,
    folder: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
    sequence: u64,
    period: Duration,
    looping: bool,
    expect_size: Option<(u32, u32)>,
}

/// The image files of a folder, sorted by name.
pub fn list_images(folder: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(folder)?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| e.eq_ignore_ascii_case("png") || e.eq_ignore_ascii_case("ppm"))
        })
        .collect();
    files.sort();
    Ok(files)
}

impl FilesCamera {
    /// Opens `folder`; frames are stamped `sequence / fps`. With `expect_size`, frames of
    /// another size are refused.
    pub fn open(
        name: &str,
        folder: &Path,
        fps: f64,
        looping: bool,
        expect_size: Option<(u32, u32)>,
    ) -> Result<Self, CameraError> {
        let files = list_images(folder).map_err(|e| CameraError::NotFound {
            camera: name.to_string(),
            device: folder.display().to_string(),
            why: e.to_string(),
        })?;
        if files.is_empty() {
            return Err(CameraError::NotFound {
                camera: name.to_string(),
                device: folder.display().to_string(),
                why: "no .png or .ppm files in it".into(),
            });
        }
        let period = super::config::CaptureConfig::frame_period(fps);
        Ok(FilesCamera {
            name: name.to_string(),
            folder: folder.to_path_buf(),
            files,
            next: 0,
            sequence: 0,
            period,
            looping,
            expect_size,
        })
    }

    /// Number of images in the recording.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether the recording is empty (never true for an opened camera).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

impl Camera for FilesCamera {
    fn name(&self) -> &str {
        &self.name
    }

    fn grab(&mut self) -> Result<ImageFrame, CameraError> {
        if self.next >= self.files.len() {
            if !self.looping {
                return Err(CameraError::EndOfStream {
                    camera: self.name.clone(),
                });
            }
            self.next = 0;
        }
        let path = &self.files[self.next];
        let img = image_io::read_image(path).map_err(|e| match e {
            ImageError::Io { source, .. } => CameraError::Disconnected {
                camera: self.name.clone(),
                device: self.folder.display().to_string(),
                why: format!("{}: {source}", path.display()),
            },
            other => CameraError::Image {
                camera: self.name.clone(),
                source: other,
            },
        });
        self.next += 1;
        let img = img?;
        if let Some((w, h)) = self.expect_size
            && (img.width, img.height) != (w, h)
        {
            return Err(CameraError::WrongSize {
                camera: self.name.clone(),
                file: path.display().to_string(),
                got_w: img.width,
                got_h: img.height,
                want_w: w,
                want_h: h,
            });
        }
        let frame = ImageFrame {
            camera: self.name.clone(),
            sequence: self.sequence,
            capture_time: self.period * u32::try_from(self.sequence).unwrap_or(u32::MAX),
            width: img.width,
            height: img.height,
            format: PixelFormat::Rgb8,
            data: img.data,
        };
        self.sequence += 1;
        Ok(frame)
    }
}

/// Opens a [`FilesCamera`] again and again (for [`Reconnecting`]).
#[derive(Debug, Clone)]
pub struct FilesOpener {
    /// Camera name.
    pub name: String,
    /// The folder.
    pub folder: PathBuf,
    /// Frame rate for the time stamps.
    pub fps: f64,
    /// Loop at the end.
    pub looping: bool,
    /// Expected frame size.
    pub expect_size: Option<(u32, u32)>,
}

impl OpenCamera for FilesOpener {
    type Camera = FilesCamera;

    fn name(&self) -> &str {
        &self.name
    }

    fn open(&mut self) -> Result<FilesCamera, CameraError> {
        FilesCamera::open(
            &self.name,
            &self.folder,
            self.fps,
            self.looping,
            self.expect_size,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_frames(dir: &Path, n: usize) {
        for i in 0..n {
            let rgb = vec![i as u8; 4 * 2 * 3];
            image_io::write_image(&dir.join(format!("f{i:03}.ppm")), 4, 2, &rgb).expect("write");
        }
    }

    #[test]
    fn replays_in_order_with_time_stamps() {
        let dir = tempfile::tempdir().expect("tempdir");
        write_frames(dir.path(), 3);
        let mut c = FilesCamera::open("top", dir.path(), 10.0, false, Some((4, 2))).expect("open");
        for i in 0..3u64 {
            let f = c.grab().expect("frame");
            assert_eq!(f.sequence, i);
            assert_eq!(f.data[0], i as u8);
            assert_eq!(f.capture_time, Duration::from_millis(100 * i));
            assert_eq!(f.camera, "top");
        }
        assert!(matches!(c.grab(), Err(CameraError::EndOfStream { .. })));
    }

    #[test]
    fn wrong_size_and_corrupt_frames_are_named() {
        let dir = tempfile::tempdir().expect("tempdir");
        write_frames(dir.path(), 1);
        std::fs::write(dir.path().join("f001.png"), b"\x89PNG garbage").expect("write");
        let mut c =
            FilesCamera::open("top", dir.path(), 10.0, false, Some((640, 480))).expect("open");
        let e = c.grab().unwrap_err();
        assert!(matches!(e, CameraError::WrongSize { got_w: 4, .. }), "{e}");
        let e = c.grab().unwrap_err();
        assert!(matches!(e, CameraError::Image { .. }), "{e}");
        assert!(e.to_string().contains("f001.png"), "{e}");
    }

    #[test]
    fn a_missing_folder_is_not_found() {
        let e = FilesCamera::open("side", Path::new("/nonexistent/graspd"), 30.0, false, None)
            .unwrap_err();
        assert!(matches!(e, CameraError::NotFound { .. }));
        assert!(e.to_string().contains("side"));
    }

    #[test]
    fn a_bad_frame_is_dropped_without_reopening_the_camera() {
        let dir = tempfile::tempdir().expect("tempdir");
        write_frames(dir.path(), 3);
        std::fs::write(dir.path().join("f001.ppm"), b"P6 garbage").expect("write");
        let opener = FilesOpener {
            name: "top".into(),
            folder: dir.path().to_path_buf(),
            fps: 30.0,
            looping: false,
            expect_size: Some((4, 2)),
        };
        let mut cam =
            Reconnecting::open_now(opener, Duration::from_millis(1), Duration::from_millis(4))
                .expect("opens at once");
        assert!(cam.is_connected());
        assert_eq!(cam.grab().expect("f000").data[0], 0);
        let e = cam.grab().expect_err("corrupt f001");
        assert!(e.is_frame_error(), "{e}");
        assert!(cam.is_connected());
        // The replay goes on with the next image instead of starting over.
        assert_eq!(cam.grab().expect("f002").data[0], 2);
        assert_eq!(cam.stats().dropped, 1);
        assert_eq!(cam.stats().reconnects, 0);
        let missing = FilesOpener {
            name: "side".into(),
            folder: "/nonexistent/graspd".into(),
            fps: 30.0,
            looping: false,
            expect_size: None,
        };
        let e = Reconnecting::open_now(missing, Duration::from_millis(1), Duration::from_millis(4))
            .err()
            .expect("not there");
        assert!(matches!(e, CameraError::NotFound { .. }), "{e}");
    }

    #[test]
    fn a_camera_vanishing_mid_stream_drops_frames_and_reconnects() {
        let dir = tempfile::tempdir().expect("tempdir");
        let folder = dir.path().join("cam");
        std::fs::create_dir(&folder).expect("mkdir");
        write_frames(&folder, 4);
        let opener = FilesOpener {
            name: "top".into(),
            folder: folder.clone(),
            fps: 30.0,
            looping: true,
            expect_size: None,
        };
        let mut cam = Reconnecting::new(opener, Duration::from_millis(1), Duration::from_millis(4));
        cam.grab().expect("first frame");
        // The device vanishes.
        std::fs::remove_dir_all(&folder).expect("remove");
        let e = cam.grab().unwrap_err();
        assert!(matches!(e, CameraError::Disconnected { .. }), "{e}");
        assert_eq!(cam.stats().dropped, 1);
        assert!(!cam.is_connected());
        // While it is gone: back-off or not-found, never a panic, never a frame.
        for _ in 0..5 {
            std::thread::sleep(Duration::from_millis(5));
            let e = cam.grab().unwrap_err();
            assert!(
                matches!(
                    e,
                    CameraError::NotFound { .. } | CameraError::Reconnecting { .. }
                ),
                "{e}"
            );
        }
        // It comes back.
        std::fs::create_dir(&folder).expect("mkdir");
        write_frames(&folder, 2);
        let mut got = None;
        for _ in 0..20 {
            std::thread::sleep(Duration::from_millis(5));
            if let Ok(f) = cam.grab() {
                got = Some(f);
                break;
            }
        }
        assert!(got.is_some(), "no frame after the camera came back");
        assert_eq!(cam.stats().reconnects, 1);
        assert_eq!(cam.stats().frames, 2);
    }
}
