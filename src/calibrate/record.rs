//! Recording a calibration data set shot by shot (`graspd calibrate record`): one camera
//! image per request and, for eye-to-hand calibration, the joint angles the robot
//! reported when that image was taken, in the layout `graspd calibrate intrinsics` and
//! `graspd calibrate extrinsics` read (`DIR/pose_NNN.png`, `DIR/POSES.csv` of
//! [`super::poses_file`]).
//!
//! - **Fresh frames.** A shot requested at host time `t_r` (`CLOCK_MONOTONIC`) takes the
//!   first frame with capture time `t_f ≥ t_r`; older frames (a V4L2 driver's queue holds
//!   several) are discarded. Cameras whose stamps are not on `CLOCK_MONOTONIC` (the sim and
//!   folder replays) are stamped at grab time, as the pipeline's capture stage does.
//! - **Joint angles at the capture time.** The control loop's published joint angles are
//!   sampled at host times `h_k` into a [`JointHistory`] (by [`SampledArm`], which runs the
//!   teach-mode loop's compliant arm, `crate::motion::teach::CompliantArm`); the angles at `t_f` are the linear
//!   interpolation between the samples around it,
//!   `q(t_f) = q_k + (t_f − h_k) / (h_{k+1} − h_k) · (q_{k+1} − q_k)` for `h_k ≤ t_f ≤ h_{k+1}`.
//!   A sample read at `h_k` is the loop's newest state, at most one loop period (1 ms) plus
//!   the sampling period old.
//! - **Nothing is lost.** Each image is written to a temporary file, synced and renamed, and
//!   only then is its row appended to `POSES.csv` (flushed and synced): after every shot the
//!   folder is a valid data set, whatever happens later.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::control::{ControlLoop, LoopEnd, LoopMode, LoopStats, RestReason};
use crate::model::{JointVector, PandaModel};
use crate::motion::teach::{CompliantArm, TeachError, TeachSetup};
use crate::robot::RobotDriver;
use crate::vision::capture::{Camera, CameraError, RETRY_PAUSE};
use crate::vision::frame::{ImageFrame, monotonic_now};
use crate::vision::image_io::{ImageError, write_image};

use super::poses_file::{PosesFileError, PosesWriter};

/// The poses file of a recording, inside its folder.
pub const POSES_FILE: &str = "POSES.csv";

/// Why a shot could not be recorded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The camera failed or vanished.
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// The camera delivered only frames older than the request.
    #[error(
        "camera `{camera}`: no frame newer than the request within {timeout_s} s \
         ({discarded} older frames discarded); check that the camera streams and that its \
         time stamps are on CLOCK_MONOTONIC"
    )]
    NoFreshFrame {
        /// Camera name.
        camera: String,
        /// How long it waited (s).
        timeout_s: f64,
        /// Frames discarded as older than the request.
        discarded: u64,
    },
    /// The output folder cannot be used.
    #[error("{}: {why}", dir.display())]
    Folder {
        /// The folder.
        dir: PathBuf,
        /// What is wrong and what to do.
        why: String,
    },
    /// The image could not be written.
    #[error(transparent)]
    Image(#[from] ImageError),
    /// A file could not be written, synced or renamed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The poses file could not be written.
    #[error(transparent)]
    Poses(#[from] PosesFileError),
    /// The compliant arm could not be started or stopped.
    #[error(transparent)]
    Arm(#[from] TeachError),
    /// The control loop left compliant mode: it brought the arm to rest after a fault.
    #[error("the control loop brought the arm to rest: {why}")]
    ArmAtRest {
        /// The fault (driver error, safety rule, loop ended).
        why: String,
    },
    /// A thread of the recording could not start or panicked.
    #[error("{0}")]
    Thread(String),
    /// No joint angles are known for the frame's capture time.
    #[error("no joint angles for the frame of camera `{camera}` at t = {time_s:.4} s: {why}")]
    NoJointAngles {
        /// Camera name.
        camera: String,
        /// The frame's capture time (s, `CLOCK_MONOTONIC`).
        time_s: f64,
        /// Why.
        why: String,
    },
}

/// What one line typed on stdin asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ShotCommand {
    /// An empty line (Enter): take a shot.
    Capture,
    /// `q` (or `quit`): finish.
    Quit,
    /// Anything else (the text, trimmed).
    Unknown(String),
}

/// Reads one stdin line (surrounding blanks ignored).
pub fn parse_shot_command(line: &str) -> ShotCommand {
    match line.trim() {
        "" => ShotCommand::Capture,
        "q" | "Q" | "quit" => ShotCommand::Quit,
        other => ShotCommand::Unknown(other.to_string()),
    }
}

/// Why [`JointHistory::at`] has no answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointLookup {
    /// No sample yet.
    Empty,
    /// The time lies before the oldest sample kept (its time).
    TooOld(Duration),
    /// The time lies after the newest sample (its time): wait for the next one.
    NotYet(Duration),
}

/// Joint angles sampled at increasing host times, the newest `capacity` kept.
#[derive(Debug, Clone)]
pub struct JointHistory {
    samples: VecDeque<(Duration, JointVector)>,
    capacity: usize,
}

impl JointHistory {
    /// An empty history keeping at most `capacity` (≥ 2) samples.
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(2);
        JointHistory {
            samples: VecDeque::with_capacity(capacity),
            capacity,
        }
    }

    /// Adds the angles `q` read at host time `t`; samples not later than the newest, or
    /// with a non-finite angle, are ignored.
    pub fn push(&mut self, t: Duration, q: JointVector) {
        if self.newest().is_some_and(|newest| t <= newest) || q.iter().any(|v| !v.is_finite()) {
            return;
        }
        if self.samples.len() == self.capacity {
            self.samples.pop_front();
        }
        self.samples.push_back((t, q));
    }

    /// Time of the newest sample.
    pub fn newest(&self) -> Option<Duration> {
        self.samples.back().map(|s| s.0)
    }

    /// The angles at time `t`, interpolated linearly between the samples around it.
    pub fn at(&self, t: Duration) -> Result<JointVector, JointLookup> {
        let (Some(&(t0, q0)), Some(&(tn, qn))) = (self.samples.front(), self.samples.back()) else {
            return Err(JointLookup::Empty);
        };
        if t < t0 {
            return Err(JointLookup::TooOld(t0));
        }
        if t > tn {
            return Err(JointLookup::NotYet(tn));
        }
        if t == tn {
            return Ok(qn);
        }
        if t == t0 {
            return Ok(q0);
        }
        // The first sample later than t; the one before it is not later than t.
        let after = self.samples.partition_point(|s| s.0 <= t);
        let (ta, qa) = self.samples[after - 1];
        let (tb, qb) = self.samples[after];
        let s = (t - ta).as_secs_f64() / (tb - ta).as_secs_f64();
        Ok(qa + (qb - qa) * s)
    }
}

/// Joint samples a [`SampledArm`] keeps (one per loop tick, 1 ms: the last ~10 s).
pub const HISTORY_SAMPLES: usize = 10_000;
/// Longest wait of [`SampledArm::joints_at`] for a joint sample newer than a frame.
pub const JOINT_WAIT: Duration = Duration::from_millis(500);

/// What the sampler thread shares: the joint history and the newest loop state.
struct ArmSamples {
    history: JointHistory,
    latest: LoopStats,
}

/// The compliant arm of a recording ([`CompliantArm`]), its published state sampled into
/// a [`JointHistory`] (host `CLOCK_MONOTONIC` times) every new loop tick by a thread of
/// its own, so the joint angles of any recent instant can be looked up.
pub struct SampledArm {
    samples: Arc<Mutex<ArmSamples>>,
    done: Arc<AtomicBool>,
    sampler: JoinHandle<Result<(LoopEnd, LoopStats), TeachError>>,
}

impl SampledArm {
    /// Builds the control loop on `driver` (it reads the first state; nothing moves), makes
    /// it compliant ([`CompliantArm::start`], until [`SampledArm::finish`]) and starts
    /// sampling it.
    pub fn start_compliant<D: RobotDriver + 'static>(
        setup: TeachSetup<'_>,
        model: PandaModel,
        driver: D,
    ) -> Result<Self, RecordError> {
        let (control, link) = ControlLoop::new(setup.control, setup.robot, model, driver)
            .map_err(TeachError::from)?;
        let stop = Arc::new(AtomicBool::new(false));
        Self::start(CompliantArm::start(setup, control, link, stop, None)?)
    }

    /// Starts sampling `arm` (which keeps running until [`SampledArm::finish`]).
    pub fn start(mut arm: CompliantArm) -> Result<Self, RecordError> {
        let first = arm.stats();
        let mut history = JointHistory::new(HISTORY_SAMPLES);
        history.push(monotonic_now(), JointVector::from(first.q));
        let samples = Arc::new(Mutex::new(ArmSamples {
            history,
            latest: first,
        }));
        let done = Arc::new(AtomicBool::new(false));
        let (shared, stop) = (Arc::clone(&samples), Arc::clone(&done));
        let sampler = std::thread::Builder::new()
            .name("graspd-joints".into())
            .spawn(move || {
                let mut last_tick = first.ticks;
                while !stop.load(Ordering::Relaxed) && !arm.is_finished() {
                    let stats = arm.stats();
                    if stats.ticks != last_tick {
                        last_tick = stats.ticks;
                        let now = monotonic_now();
                        let Ok(mut s) = shared.lock() else { break };
                        s.history.push(now, JointVector::from(stats.q));
                        s.latest = stats;
                    }
                    std::thread::sleep(Duration::from_micros(500));
                }
                arm.request_stop();
                arm.finish()
            })
            .map_err(|e| RecordError::Thread(format!("cannot start the joint sampler: {e}")))?;
        Ok(SampledArm {
            samples,
            done,
            sampler,
        })
    }

    fn lock(&self) -> Result<std::sync::MutexGuard<'_, ArmSamples>, RecordError> {
        self.samples
            .lock()
            .map_err(|_| RecordError::Thread("the joint sampler thread panicked".into()))
    }

    /// `Ok` while the arm is compliant; [`RecordError::ArmAtRest`] naming the fault once
    /// the loop has left compliant mode (driver error, safety rule) or ended.
    pub fn check(&self) -> Result<(), RecordError> {
        if self.sampler.is_finished() {
            return Err(RecordError::ArmAtRest {
                why: "the control loop ended".into(),
            });
        }
        let latest = self.lock()?.latest;
        if latest.mode == LoopMode::Tracking {
            return Ok(());
        }
        let why = match latest.rest_reason {
            Some(RestReason::Driver(kind)) => format!("robot driver error `{kind}`"),
            Some(RestReason::Safety(v)) => format!("safety layer: {v}"),
            Some(other) => format!("{other:?}"),
            None => format!("loop mode {:?}", latest.mode),
        };
        Err(RecordError::ArmAtRest { why })
    }

    /// The joint angles at host time `t` (a frame of `camera`), waiting up to
    /// [`JOINT_WAIT`] for the first sample after it.
    pub fn joints_at(&self, camera: &str, t: Duration) -> Result<JointVector, RecordError> {
        let deadline = Instant::now() + JOINT_WAIT;
        loop {
            let lookup = self.lock()?.history.at(t);
            let why = match lookup {
                Ok(q) => return Ok(q),
                Err(JointLookup::NotYet(_)) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(1));
                    continue;
                }
                Err(JointLookup::NotYet(newest)) => format!(
                    "the newest joint sample is from t = {:.4} s; the control loop publishes \
                     no new state",
                    newest.as_secs_f64()
                ),
                Err(JointLookup::TooOld(oldest)) => format!(
                    "the oldest joint sample kept is from t = {:.4} s; the frame is too old",
                    oldest.as_secs_f64()
                ),
                Err(JointLookup::Empty) => "no joint sample yet".into(),
            };
            return Err(RecordError::NoJointAngles {
                camera: camera.to_string(),
                time_s: t.as_secs_f64(),
                why,
            });
        }
    }

    /// Brings the arm to rest, holds it, ends the loop and returns why it ended and its
    /// last statistics.
    pub fn finish(self) -> Result<(LoopEnd, LoopStats), RecordError> {
        self.done.store(true, Ordering::Relaxed);
        let result = self
            .sampler
            .join()
            .map_err(|_| RecordError::Thread("the joint sampler thread panicked".into()))?;
        Ok(result?)
    }
}

/// The first frame of `camera` captured at or after `requested` (host `CLOCK_MONOTONIC`);
/// with `restamp` every frame is stamped at grab time instead of by the camera. A camera
/// that is reconnecting is retried until `timeout`; any other camera error is returned
/// at once.
pub fn fresh_frame(
    camera: &mut dyn Camera,
    requested: Duration,
    restamp: bool,
    timeout: Duration,
) -> Result<ImageFrame, RecordError> {
    let deadline = Instant::now() + timeout;
    let mut discarded = 0u64;
    loop {
        match camera.grab() {
            Ok(mut frame) => {
                if restamp {
                    frame.capture_time = monotonic_now();
                }
                if frame.capture_time >= requested {
                    return Ok(frame);
                }
                discarded += 1;
            }
            Err(e @ (CameraError::Disconnected { .. } | CameraError::Reconnecting { .. })) => {
                if Instant::now() >= deadline {
                    return Err(e.into());
                }
                std::thread::sleep(RETRY_PAUSE);
                // The next grab reports the camera's own error once the time is up.
                continue;
            }
            Err(e) => return Err(e.into()),
        }
        if Instant::now() >= deadline {
            return Err(RecordError::NoFreshFrame {
                camera: camera.name().to_string(),
                timeout_s: timeout.as_secs_f64(),
                discarded,
            });
        }
    }
}

/// The output folder of a recording: `pose_NNN.png` per shot and, for shots with joint
/// angles, their rows in `POSES.csv` (created with the first row).
#[derive(Debug)]
pub struct RecordingFolder {
    dir: PathBuf,
    shots: usize,
    poses: Option<PosesWriter>,
}

impl RecordingFolder {
    /// Creates `dir` (and its parents) if needed; refuses a folder that already holds a
    /// recording (`POSES.csv` or `pose_*.png`), which would be mixed with the new one.
    pub fn create(dir: &Path) -> Result<Self, RecordError> {
        let folder_error = |why: String| RecordError::Folder {
            dir: dir.to_path_buf(),
            why,
        };
        std::fs::create_dir_all(dir)
            .map_err(|e| folder_error(format!("cannot create the folder: {e}")))?;
        let entries = std::fs::read_dir(dir)
            .map_err(|e| folder_error(format!("cannot list the folder: {e}")))?;
        for entry in entries {
            let name = entry
                .map_err(|e| folder_error(format!("cannot list the folder: {e}")))?
                .file_name();
            let name = name.to_string_lossy();
            if name == POSES_FILE || (name.starts_with("pose_") && name.ends_with(".png")) {
                return Err(folder_error(format!(
                    "already holds a recording ({name}); give a new --out folder or move \
                     the old recording away"
                )));
            }
        }
        Ok(RecordingFolder {
            dir: dir.to_path_buf(),
            shots: 0,
            poses: None,
        })
    }

    /// The file name the next shot gets (`pose_000.png`, `pose_001.png`, …).
    pub fn next_image_name(&self) -> String {
        format!("pose_{:03}.png", self.shots)
    }

    /// Shots saved so far.
    pub fn shots(&self) -> usize {
        self.shots
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `POSES.csv` in the folder.
    pub fn poses_path(&self) -> PathBuf {
        self.dir.join(POSES_FILE)
    }

    /// Writes `frame` as the next image and, with `q`, appends its row to `POSES.csv`;
    /// returns the image's file name. The image is on disk (synced) before its row is.
    pub fn save(
        &mut self,
        frame: &ImageFrame,
        q: Option<&JointVector>,
    ) -> Result<String, RecordError> {
        let name = self.next_image_name();
        let path = self.dir.join(&name);
        let partial = self.dir.join(format!(".{name}.partial.png"));
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| RecordError::Io { path, source }
        };
        let written = write_image(&partial, frame.width, frame.height, &frame.data)
            .map_err(RecordError::from)
            .and_then(|()| {
                std::fs::File::open(&partial)
                    .and_then(|f| f.sync_all())
                    .map_err(io(&partial))
            })
            .and_then(|()| std::fs::rename(&partial, &path).map_err(io(&path)));
        if let Err(e) = written {
            // Best effort: the partial file is not part of the recording either way.
            let _ = std::fs::remove_file(&partial);
            return Err(e);
        }
        if let Some(q) = q {
            let writer = match &mut self.poses {
                Some(w) => w,
                None => self.poses.insert(PosesWriter::create(&self.poses_path())?),
            };
            writer.append(&name, q)?;
        }
        self.shots += 1;
        Ok(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::poses_file::read_poses;
    use crate::model::JointLimits;
    use crate::vision::image_io::read_image;

    fn q(v: f64) -> JointVector {
        JointVector::from([v, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7])
    }

    #[test]
    fn lines_are_read_as_commands() {
        assert_eq!(parse_shot_command(""), ShotCommand::Capture);
        assert_eq!(parse_shot_command("  \r"), ShotCommand::Capture);
        assert_eq!(parse_shot_command("q"), ShotCommand::Quit);
        assert_eq!(parse_shot_command(" quit "), ShotCommand::Quit);
        assert_eq!(
            parse_shot_command("x"),
            ShotCommand::Unknown("x".to_string())
        );
    }

    #[test]
    fn history_interpolates_between_the_samples_around_a_time() {
        let ms = Duration::from_millis;
        let mut h = JointHistory::new(3);
        assert_eq!(h.at(ms(5)), Err(JointLookup::Empty));
        h.push(ms(10), q(0.0));
        h.push(ms(20), q(1.0));
        h.push(ms(20), q(9.0)); // not later: ignored
        h.push(ms(25), q(f64::NAN)); // not finite: ignored
        h.push(ms(30), q(3.0));
        let at = |t| h.at(ms(t)).expect("inside")[0];
        assert_eq!(at(10), 0.0);
        assert!((at(15) - 0.5).abs() < 1e-12);
        assert_eq!(at(20), 1.0);
        assert!((at(26) - 2.2).abs() < 1e-12);
        assert_eq!(at(30), 3.0);
        assert_eq!(h.at(ms(31)), Err(JointLookup::NotYet(ms(30))));
        // Full: the oldest sample goes.
        h.push(ms(40), q(4.0));
        assert_eq!(h.at(ms(15)), Err(JointLookup::TooOld(ms(20))));
        assert_eq!(h.newest(), Some(ms(40)));
    }

    /// A camera stamping frame `k` at `k` ms, failing as told.
    struct Scripted {
        next: u64,
        fail: Option<fn() -> CameraError>,
    }

    impl Camera for Scripted {
        fn name(&self) -> &str {
            "scripted"
        }
        fn grab(&mut self) -> Result<ImageFrame, CameraError> {
            if let Some(e) = self.fail {
                return Err(e());
            }
            let mut f = ImageFrame::new_rgb8("scripted", 2, 2);
            f.sequence = self.next;
            f.capture_time = Duration::from_millis(self.next);
            self.next += 1;
            Ok(f)
        }
    }

    #[test]
    fn frames_older_than_the_request_are_discarded() {
        let mut cam = Scripted {
            next: 0,
            fail: None,
        };
        let f = fresh_frame(
            &mut cam,
            Duration::from_millis(5),
            false,
            Duration::from_secs(1),
        )
        .expect("frame");
        assert_eq!(f.sequence, 5);
        // Restamped at grab time: the first frame after the request is fresh.
        let requested = monotonic_now();
        let f = fresh_frame(&mut cam, requested, true, Duration::from_secs(1)).expect("frame");
        assert_eq!(f.sequence, 6);
        assert!(f.capture_time >= requested);
        // Stamps that never reach the request time: a named error, not a hang.
        let e = fresh_frame(
            &mut cam,
            Duration::from_secs(3600),
            false,
            Duration::from_millis(20),
        )
        .unwrap_err();
        assert!(matches!(e, RecordError::NoFreshFrame { .. }), "{e}");
        assert!(e.to_string().contains("`scripted`"), "{e}");
    }

    #[test]
    fn a_vanished_camera_is_an_error_naming_it() {
        let mut cam = Scripted {
            next: 0,
            fail: Some(|| CameraError::NotFound {
                camera: "scripted".into(),
                device: "/dev/video9".into(),
                why: "No such device".into(),
            }),
        };
        let e = fresh_frame(&mut cam, Duration::ZERO, true, Duration::from_secs(5)).unwrap_err();
        assert!(e.to_string().contains("/dev/video9"), "{e}");
        cam.fail = Some(|| CameraError::Reconnecting {
            camera: "scripted".into(),
            retry_in: Duration::from_millis(1),
        });
        let e = fresh_frame(&mut cam, Duration::ZERO, true, Duration::from_millis(50)).unwrap_err();
        assert!(
            matches!(e, RecordError::Camera(CameraError::Reconnecting { .. })),
            "{e}"
        );
    }

    #[test]
    fn the_folder_holds_a_valid_data_set_after_every_shot() {
        let dir = tempfile::tempdir().expect("tmp");
        let out = dir.path().join("shots");
        let mut folder = RecordingFolder::create(&out).expect("folder");
        let mut frame = ImageFrame::new_rgb8("top", 4, 3);
        frame.data[5] = 200;
        assert_eq!(
            folder.save(&frame, Some(&q(0.1))).expect("1"),
            "pose_000.png"
        );
        assert_eq!(
            folder.save(&frame, Some(&q(0.2))).expect("2"),
            "pose_001.png"
        );
        assert_eq!(folder.shots(), 2);
        let back = read_image(&out.join("pose_001.png")).expect("png");
        assert_eq!(
            (back.width, back.height, back.data),
            (4, 3, frame.data.clone())
        );
        let rows = read_poses(&folder.poses_path(), &JointLimits::panda()).expect("valid");
        assert_eq!(rows.len(), 2);
        assert_eq!(
            (rows[1].image.as_str(), rows[1].q),
            ("pose_001.png", q(0.2))
        );
        let names: Vec<String> = std::fs::read_dir(&out)
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 3, "no partial files left: {names:?}");
        // The folder now holds a recording: a second one is refused.
        let e = RecordingFolder::create(&out).unwrap_err();
        assert!(e.to_string().contains("already holds a recording"), "{e}");
        // Images without joint angles leave no POSES.csv.
        let plain = dir.path().join("plain");
        let mut folder = RecordingFolder::create(&plain).expect("folder");
        folder.save(&frame, None).expect("image");
        assert!(!folder.poses_path().exists());
    }
}
