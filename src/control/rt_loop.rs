//! The 1 kHz control loop.
//!
//! Every tick: read the robot state → check it ([`check_state`]) → take the newest
//! planner command from the wait-free handoff → evaluate the model terms → impedance
//! law (or the rest controller) → torque stages ([`CommandFilter`]) → send.
//! Nothing in a tick allocates, locks, logs or does I/O (proved by
//! `tests/control_loop_no_alloc.rs` with a counting allocator); statistics go out
//! through a second handoff and are logged by another thread.
//!
//! Pacing: with [`Pacing::Host`] the thread sleeps to absolute 1 ms deadlines
//! ([`clock::sleep_until_ns`]); with [`Pacing::Robot`] `read_state` blocks for the
//! robot's packet; with [`Pacing::Virtual`] ticks run back to back (batch
//! simulation). A tick whose command is out later than `miss_threshold_us` after its
//! deadline is a missed deadline; ticks skipped while late count as missed too.
//! With [`Pacing::Host`] (the sim in real time, whose physics advances one period per
//! tick) a run of `max_consecutive_misses` is a host stall: the simulated arm paused with
//! the loop and no command was lost, so by default (`control.safety.sim_missed_deadlines
//! = "report"`) it is counted in [`LoopStats::host_stalls`] and the loop goes on.
//! After `max_consecutive_misses` misses in a row (with a real robot, or `"rest"`), any
//! safety violation, any driver
//! error, a stop request or a `Rest` command, the loop switches to the
//! [`RestController`]: it brakes the arm to rest and holds it there. After a fault
//! it stays there until a recovery request finds the cause gone ([`recovery`]: the
//! arm at rest, the state inside the limits, deadlines met, and — after the driver gave
//! up — the robot's own error recovery); after a commanded rest, a new `Track` command
//! resumes. Live settings (gains, thresholds) and recovery requests travel with every
//! command message ([`CommandMessage`]).

use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::{UnitQuaternion, Vector3, Vector6};

use super::clock;
use super::config::ControlConfig;
use super::config::SimMissPolicy;
use super::handoff::{HandoffReader, HandoffWriter, handoff};
use super::impedance::{CartesianTarget, ImpedanceController};
use super::rest::RestController;
use super::safety::{CommandFilter, SafetyViolation, Workspace, check_state, check_target};
use super::settings::LoopSettings;
use super::stats::{LatencyHistogram, LoopMode, LoopStats, RestReason};
use crate::model::{Frame, JointLimits, JointVector, ModelTerms, PandaModel};
use crate::robot::RobotConfig;
use crate::robot::{DriverError, Pacing, RobotDriver, RobotState};

const PERIOD_NS: u64 = 1_000_000;
/// Ticks between refreshes of the latency percentiles in the published stats.
const SUMMARY_EVERY: u64 = 100;
/// Consecutive driver errors (1 ms each) after which the loop gives up.
const MAX_DRIVER_ERRORS: u32 = 100;
/// Ticks the arm must be held still after a stop request before the loop ends.
const HOLD_BEFORE_EXIT: u64 = 100;
/// Ticks of braking after a stop request before the loop ends anyway.
const REST_TIMEOUT_TICKS: u64 = 10_000;

/// What the planner side asks of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControlCommand {
    /// Keep the current target (at start: the pose the arm is in).
    Hold,
    /// Go to this Cartesian set-point (through the target filter).
    Track(CartesianTarget),
    /// Follow a streamed smooth trajectory: this point and its twist (see [`TrajectoryPoint`]).
    Follow(TrajectoryPoint),
    /// Bring the arm to rest and hold it (joint space).
    Rest,
}

/// One point of a smooth trajectory streamed by the planner, valid at robot time
/// `time_s`. Between points the loop extrapolates with the twist for at most
/// [`FOLLOW_HORIZON_S`]; a stream that stops leaves the target there (never further).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    /// Pose (and optional gains) at `time_s`.
    pub target: CartesianTarget,
    /// Linear velocity (m/s, base frame).
    pub linear_velocity: Vector3<f64>,
    /// Angular velocity (rad/s, base frame).
    pub angular_velocity: Vector3<f64>,
    /// Linear acceleration (m/s², base frame); zero = no inertial feed-forward.
    pub linear_acceleration: Vector3<f64>,
    /// Angular acceleration (rad/s², base frame).
    pub angular_acceleration: Vector3<f64>,
    /// Robot time (s, the `time` of [`RobotState`]) the point is for.
    pub time_s: f64,
}

/// Longest extrapolation of a streamed trajectory point (s).
pub const FOLLOW_HORIZON_S: f64 = 0.05;

/// A command with its sequence number; the loop acts on each new number once. Every
/// message also carries the live settings and the count of recovery requests, so neither
/// is lost when a newer command replaces a message the loop has not read yet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandMessage {
    /// Increases with every new command.
    pub seq: u64,
    /// The command.
    pub command: ControlCommand,
    /// The loop's live settings ([`LoopSettings`]).
    pub settings: LoopSettings,
    /// Increases with every settings change; the loop applies each revision once.
    pub settings_rev: u64,
    /// Recovery requests made so far; the loop answers each new one once
    /// ([`LoopStats::recover_attempts`]).
    pub recover_requests: u64,
}

/// The planner's ends of the loop's handoffs.
pub struct LoopLink {
    /// Commands to the loop.
    pub commands: HandoffWriter<CommandMessage>,
    /// Statistics and state from the loop.
    pub stats: HandoffReader<LoopStats>,
    last: CommandMessage,
}

impl LoopLink {
    /// Sends a command (wait-free).
    pub fn send(&mut self, command: ControlCommand) {
        self.last.seq += 1;
        self.last.command = command;
        self.commands.write(self.last);
    }
    /// Changes the live settings (wait-free); the last command is re-sent under its own
    /// sequence number, so the loop does not act on it twice.
    pub fn set_settings(&mut self, settings: LoopSettings) {
        self.last.settings = settings;
        self.last.settings_rev += 1;
        self.commands.write(self.last);
    }
    /// The live settings last sent.
    pub fn settings(&self) -> LoopSettings {
        self.last.settings
    }
    /// Asks the loop to leave the rest state of a fault (wait-free); its answer is
    /// [`LoopStats::recover_attempts`] reaching the returned count.
    pub fn request_recovery(&mut self) -> u64 {
        self.last.recover_requests += 1;
        self.commands.write(self.last);
        self.last.recover_requests
    }
    /// The newest statistics.
    pub fn stats(&mut self) -> LoopStats {
        *self.stats.read()
    }
}

/// Why [`ControlLoop::run`] returned.
#[derive(Debug, Clone, PartialEq)]
pub enum LoopEnd {
    /// The requested number of ticks ran.
    TickLimit,
    /// A stop was requested and the arm is held at rest.
    StoppedAtRest,
    /// A stop was requested but the arm did not come to rest in time.
    RestTimeout,
    /// The driver kept failing; the robot stops itself when commands stop.
    DriverFailed(DriverError),
}

/// Errors creating the loop.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoopError {
    /// The first state could not be read.
    #[error("cannot read the robot's first state: {0}")]
    Driver(#[from] DriverError),
    /// The robot starts in an unsafe state.
    #[error(
        "robot starts in an unsafe state: {0}; move it away by hand (guiding mode) and restart"
    )]
    UnsafeStart(SafetyViolation),
}

/// The control loop over a driver `D`.
pub struct ControlLoop<D: RobotDriver> {
    driver: D,
    model: PandaModel,
    frame: Frame,
    limits: JointLimits,
    margin: f64,
    velocity_fraction: f64,
    max_misses: u32,
    /// A run of `max_misses` is a host stall to report, not a fault (sim, host pacing).
    misses_are_host_stalls: bool,
    miss_threshold_ns: u64,
    spin_ns: u64,
    workspace: Workspace,
    impedance: ImpedanceController,
    rest: RestController,
    filter: CommandFilter,
    commands: HandoffReader<CommandMessage>,
    stats_out: HandoffWriter<LoopStats>,
    latency: LatencyHistogram,
    compute: LatencyHistogram,
    stats: LoopStats,
    consecutive_misses: u32,
    consecutive_driver_errors: u32,
    last_state: RobotState,
    last_terms: Option<ModelTerms>,
    stop_ticks: u64,
    pose_tap: Option<crossbeam_channel::Sender<PoseSample>>,
    follow: Option<TrajectoryPoint>,
    /// Revision of the live settings applied last.
    settings_rev: u64,
    /// Recovery requests answered so far.
    recover_requests: u64,
    /// Whether the last state passed [`check_state`].
    state_ok: bool,
    min_success_rate: f64,
    warn_success_rate: f64,
    compute_budget_ns: u64,
    /// Ticks since the last `run` started (the success-rate watch waits 100 of them: the
    /// rate covers the last 100 commands of a motion).
    run_ticks: u64,
}

/// One sample of the controlled frame's pose, sent every tick to an optional
/// [`ControlLoop::set_pose_tap`] channel (teach mode records demonstrations from it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    /// Robot time (s).
    pub time_s: f64,
    /// Position (m, base frame).
    pub position: [f64; 3],
    /// Orientation (x, y, z, w).
    pub orientation: [f64; 4],
}

impl<D: RobotDriver> ControlLoop<D> {
    /// Builds the loop: reads the first state, checks it, puts the target at the current
    /// pose (no motion at start). Allocates everything the loop needs.
    /// `control` is the `[control]` section; `robot` gives the controlled frame and the
    /// null-space posture (`robot.frame`, `robot.home_q`).
    pub fn new(
        control: &ControlConfig,
        robot: &RobotConfig,
        model: PandaModel,
        mut driver: D,
    ) -> Result<(Self, LoopLink), LoopError> {
        let s = &control.safety;
        let state = driver.read_state()?;
        let limits = *model.limits();
        check_state(
            &state,
            &limits,
            s.joint_limit_margin,
            s.velocity_limit_fraction,
        )
        .map_err(LoopError::UnsafeStart)?;
        let frame = robot.frame;
        let pose = model.pose(&state.q, frame);
        let impedance = ImpedanceController::new(
            &control.impedance,
            JointVector::from(robot.home_q),
            pose.translation.vector,
            pose.rotation,
        );
        let settings = LoopSettings::from_config(control);
        let initial = CommandMessage {
            seq: 0,
            command: ControlCommand::Hold,
            settings,
            settings_rev: 0,
            recover_requests: 0,
        };
        let (cmd_w, cmd_r) = handoff(initial);
        let (stats_w, stats_r) = handoff(LoopStats::default());
        let rt = &control.realtime;
        let misses_are_host_stalls =
            driver.pacing() == Pacing::Host && s.sim_missed_deadlines == SimMissPolicy::Report;
        let this = ControlLoop {
            driver,
            model,
            frame,
            limits,
            margin: s.joint_limit_margin,
            velocity_fraction: s.velocity_limit_fraction,
            max_misses: s.max_consecutive_misses,
            misses_are_host_stalls,
            miss_threshold_ns: u64::from(rt.miss_threshold_us) * 1000,
            spin_ns: u64::from(rt.spin_us) * 1000,
            workspace: Workspace::from_config(s),
            impedance,
            rest: RestController::new(s.rest_damping, s.rest_stiffness),
            filter: CommandFilter::new(s),
            commands: cmd_r,
            stats_out: stats_w,
            latency: LatencyHistogram::new(),
            compute: LatencyHistogram::new(),
            stats: LoopStats {
                mode: LoopMode::Tracking,
                gains: settings.gains,
                compute_budget_us: rt.compute_budget_us,
                ..LoopStats::default()
            },
            consecutive_misses: 0,
            consecutive_driver_errors: 0,
            last_state: state,
            last_terms: None,
            stop_ticks: 0,
            pose_tap: None,
            follow: None,
            settings_rev: 0,
            recover_requests: 0,
            state_ok: true,
            min_success_rate: s.min_command_success_rate,
            warn_success_rate: s.warn_command_success_rate,
            compute_budget_ns: u64::from(rt.compute_budget_us) * 1000,
            run_ticks: 0,
        };
        Ok((
            this,
            LoopLink {
                commands: cmd_w,
                stats: stats_r,
                last: initial,
            },
        ))
    }

    /// The driver (for inspection after a run).
    pub fn driver(&self) -> &D {
        &self.driver
    }

    /// The newest statistics (also published through the link).
    pub fn stats(&self) -> &LoopStats {
        &self.stats
    }

    fn enter_rest(&mut self, reason: RestReason) {
        if matches!(reason, RestReason::Safety(_) | RestReason::Driver(_)) {
            self.stats.last_fault = Some(reason);
        }
        if matches!(self.stats.mode, LoopMode::Tracking) {
            self.rest.reset();
            self.stats.mode = LoopMode::Resting;
            self.stats.rest_reason = Some(reason);
        } else if self.stats.rest_reason.is_none()
            || matches!(self.stats.rest_reason, Some(RestReason::Commanded))
        {
            // A fault while resting on command turns the rest into a fault rest.
            if !matches!(reason, RestReason::Commanded) {
                self.stats.rest_reason = Some(reason);
            }
        }
    }

    fn take_command(&mut self, state: &RobotState) {
        if !self.commands.has_update() {
            return;
        }
        let msg = *self.commands.read();
        self.apply_settings(&msg);
        if msg.recover_requests != self.recover_requests {
            self.recover_requests = msg.recover_requests;
            self.recover_in_tick(state);
        }
        if msg.seq == self.stats.command_seq {
            return;
        }
        self.stats.command_seq = msg.seq;
        match msg.command {
            ControlCommand::Hold => {}
            ControlCommand::Rest => self.enter_rest(RestReason::Commanded),
            ControlCommand::Track(target) => {
                if self.accept_target(&target, state) {
                    self.follow = None;
                    self.impedance.set_target(&target);
                }
            }
            ControlCommand::Follow(point) => {
                let twist_finite = point
                    .linear_velocity
                    .iter()
                    .chain(point.angular_velocity.iter())
                    .chain(point.linear_acceleration.iter())
                    .chain(point.angular_acceleration.iter())
                    .all(|v| v.is_finite());
                if twist_finite
                    && point.time_s.is_finite()
                    && self.accept_target(&point.target, state)
                {
                    self.follow = Some(point);
                }
            }
        }
    }

    /// Checks a new target (finite, inside the workspace; rejected ones are counted and
    /// the last valid target kept) and resumes tracking after a commanded rest.
    fn accept_target(&mut self, target: &CartesianTarget, state: &RobotState) -> bool {
        if !target.is_finite() || check_target(&target.position, &self.workspace).is_err() {
            self.filter.count_rejected_target();
            return false;
        }
        let resumable = matches!(self.stats.rest_reason, Some(RestReason::Commanded));
        if matches!(self.stats.mode, LoopMode::Resting | LoopMode::Holding) && resumable {
            let pose = self.model.pose(&state.q, self.frame);
            self.impedance
                .reset_target(pose.translation.vector, pose.rotation);
            self.stats.mode = LoopMode::Tracking;
            self.stats.rest_reason = None;
        }
        true
    }

    /// Applies the followed trajectory point, extrapolated to the state's time.
    fn apply_follow(&mut self, state: &RobotState) {
        let Some(point) = self.follow else { return };
        let age = state.time.as_secs_f64() - point.time_s;
        let dt = age.clamp(0.0, FOLLOW_HORIZON_S);
        let mut target = point.target;
        target.position += point.linear_velocity * dt;
        target.orientation =
            UnitQuaternion::from_scaled_axis(point.angular_velocity * dt) * target.orientation;
        let (twist, acceleration) = if age > FOLLOW_HORIZON_S {
            (Vector6::zeros(), Vector6::zeros()) // the stream stopped: stand at the last extrapolated point
        } else {
            let (v, w) = (point.linear_velocity, point.angular_velocity);
            let (a, al) = (point.linear_acceleration, point.angular_acceleration);
            // The feed-forward needs q̈ that gives ẍ_d: J q̈ = ẍ_d − J̇ q̇. J̇ q̇ by a directional
            // finite difference of the Jacobian along q̇: (J(q + h q̇) − J(q)) q̇ / h.
            let h = 1e-4;
            let j0 = self.model.jacobian(&state.q, self.frame);
            let j1 = self.model.jacobian(&(state.q + state.dq * h), self.frame);
            let jdot_qd = (j1 - j0) * state.dq / h;
            let desired = Vector6::new(a.x, a.y, a.z, al.x, al.y, al.z) - jdot_qd;
            (Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z), desired)
        };
        if check_target(&target.position, &self.workspace).is_ok() {
            if !self.impedance.follow(&target, &twist, &acceleration) {
                self.stats.follow_filtered += 1;
            }
        } else {
            self.follow = None;
            self.filter.count_rejected_target();
        }
    }

    /// One tick's work after the state was read (or failed to be read).
    fn tick(&mut self, read: Result<RobotState, DriverError>, stop: bool) {
        let state = match read {
            Ok(s) => {
                self.consecutive_driver_errors = 0;
                Some(s)
            }
            Err(e) => {
                self.stats.driver_errors += 1;
                self.consecutive_driver_errors += 1;
                self.enter_rest(RestReason::Driver(e.kind()));
                None
            }
        };
        let state = state.and_then(|s| {
            match check_state(&s, &self.limits, self.margin, self.velocity_fraction) {
                Ok(()) => {
                    self.state_ok = true;
                    Some(s)
                }
                Err(v) => {
                    self.state_ok = false;
                    self.enter_rest(RestReason::Safety(v));
                    // A non-finite state cannot be controlled from; a limit violation still can (rest).
                    if matches!(v, SafetyViolation::NonFinite { .. }) {
                        None
                    } else {
                        Some(s)
                    }
                }
            }
        });
        if stop {
            self.enter_rest(RestReason::StopRequested);
        }
        self.watch_command_success();
        let desired = match state {
            Some(s) => {
                self.take_command(&s);
                let terms = self.model.terms(&s.q, &s.dq, self.frame);
                if self.stats.mode == LoopMode::Tracking {
                    self.apply_follow(&s);
                }
                let tau = match self.stats.mode {
                    LoopMode::Tracking => self.impedance.step(&s.q, &s.dq, &terms),
                    _ => {
                        let inertia = terms.mass.diagonal();
                        let t = self.rest.step(&s.q, &s.dq, &terms.coriolis, &inertia);
                        if self.rest.is_holding() {
                            self.stats.mode = LoopMode::Holding;
                        }
                        t
                    }
                };
                self.last_state = s;
                self.last_terms = Some(terms);
                tau
            }
            // No usable state: let the command ramp to zero (the robot still compensates gravity).
            None => JointVector::zeros(),
        };
        let (tau, violation) = self.filter.filter(&desired);
        if let Some(v) = violation {
            self.enter_rest(RestReason::Safety(v));
        }
        if let Err(e) = self.driver.send_torque(&tau) {
            self.stats.driver_errors += 1;
            self.enter_rest(RestReason::Driver(e.kind()));
        }
        self.record_state(&tau);
    }

    fn record_state(&mut self, tau: &JointVector) {
        let s = &self.last_state;
        self.stats.ticks += 1;
        self.stats.time_s = s.time.as_secs_f64();
        self.stats.q = s.q.into();
        self.stats.dq = s.dq.into();
        self.stats.tau = (*tau).into();
        self.stats.safety = *self.filter.counters();
        self.stats.gains = *self.impedance.current_gains();
        if let Some(terms) = &self.last_terms {
            let p = terms.pose.translation.vector;
            let o = terms.pose.rotation;
            self.stats.position = p.into();
            self.stats.orientation = [o.i, o.j, o.k, o.w];
            let target = self.impedance.commanded();
            let t = &target.orientation;
            self.stats.target_position = target.position.into();
            self.stats.target_orientation = [t.i, t.j, t.k, t.w];
            self.stats.position_error_m = (p - target.position).norm();
            self.stats.orientation_error_rad = angle_between(&o, &target.orientation);
        }
    }

    fn count_timing(&mut self, lateness_ns: u64, compute_ns: u64, skipped: u64) {
        self.latency.record(lateness_ns);
        self.compute.record(compute_ns);
        if compute_ns > self.compute_budget_ns {
            self.stats.compute_over_budget += 1;
        }
        if lateness_ns > self.miss_threshold_ns || skipped > 0 {
            let misses = skipped.max(1);
            self.stats.deadline_misses += misses;
            let before = self.consecutive_misses;
            self.consecutive_misses = self.consecutive_misses.saturating_add(misses as u32);
            self.stats.max_consecutive_misses = self
                .stats
                .max_consecutive_misses
                .max(self.consecutive_misses);
            if self.misses_are_host_stalls {
                if before < self.max_misses && self.consecutive_misses >= self.max_misses {
                    self.stats.host_stalls += 1;
                }
            } else if self.consecutive_misses >= self.max_misses {
                self.enter_rest(RestReason::Safety(SafetyViolation::DeadlineMisses {
                    consecutive: self.consecutive_misses,
                }));
            }
        } else {
            self.consecutive_misses = 0;
        }
    }

    /// Sends the frame's pose every tick into `tap`. Use a *bounded* channel
    /// (`crossbeam_channel::bounded`): its buffer is allocated up front, so `try_send`
    /// never allocates or blocks; samples that do not fit are dropped and counted
    /// in [`LoopStats::pose_samples_dropped`].
    pub fn set_pose_tap(&mut self, tap: crossbeam_channel::Sender<PoseSample>) {
        self.pose_tap = Some(tap);
    }

    fn publish(&mut self) {
        if let Some(tap) = &self.pose_tap {
            let sample = PoseSample {
                time_s: self.stats.time_s,
                position: self.stats.position,
                orientation: self.stats.orientation,
            };
            if tap.try_send(sample).is_err() {
                self.stats.pose_samples_dropped += 1;
            }
        }
        if self.stats.ticks % SUMMARY_EVERY == 1 {
            self.stats.latency = self.latency.summary();
            self.stats.compute = self.compute.summary();
        }
        self.stats_out.write(self.stats);
    }

    /// Runs until `max_ticks` ticks ran, or after `stop` is set and the arm is held at
    /// rest, or the driver keeps failing. Allocation-free.
    pub fn run(&mut self, stop: &AtomicBool, max_ticks: Option<u64>) -> LoopEnd {
        let pacing = self.driver.pacing();
        let mut deadline = clock::now_ns() + PERIOD_NS;
        let mut previous_read = 0u64;
        let mut ticks = 0u64;
        self.run_ticks = 0;
        let end = loop {
            if max_ticks.is_some_and(|m| ticks >= m) {
                break LoopEnd::TickLimit;
            }
            if pacing == Pacing::Host {
                clock::sleep_until_ns(deadline, self.spin_ns);
            }
            let start = clock::now_ns();
            let read = self.driver.read_state();
            let after_read = clock::now_ns();
            let read_error = read.as_ref().err().cloned();
            let stopping = stop.load(Ordering::Relaxed);
            self.tick(read, stopping);
            self.stats.host_time_s = after_read as f64 * 1e-9;
            let done = clock::now_ns();
            let (lateness, skipped) = match pacing {
                Pacing::Host => {
                    let late = done.saturating_sub(deadline);
                    let skipped = late / PERIOD_NS;
                    deadline += PERIOD_NS * (skipped + 1);
                    (late, skipped)
                }
                Pacing::Robot => {
                    let gap = if previous_read == 0 {
                        PERIOD_NS
                    } else {
                        after_read - previous_read
                    };
                    previous_read = after_read;
                    (gap.saturating_sub(PERIOD_NS) + (done - after_read), 0)
                }
                // A virtual clock has no deadline to miss: only compute time is recorded.
                Pacing::Virtual => (0, 0),
            };
            self.count_timing(lateness, done - start, skipped);
            self.publish();
            ticks += 1;
            self.run_ticks += 1;
            if self.consecutive_driver_errors >= MAX_DRIVER_ERRORS {
                break LoopEnd::DriverFailed(
                    read_error.unwrap_or(DriverError::ConnectionLost(String::new())),
                );
            }
            if stopping {
                self.stop_ticks += 1;
                if self.stats.mode == LoopMode::Holding && self.stop_ticks >= HOLD_BEFORE_EXIT {
                    break LoopEnd::StoppedAtRest;
                }
                if self.stop_ticks >= REST_TIMEOUT_TICKS {
                    break LoopEnd::RestTimeout;
                }
            }
        };
        // The percentiles walk the whole histogram: a caller that runs the loop a tick
        // at a time (the batch trial) gets them from `publish` every SUMMARY_EVERY ticks.
        if !matches!(end, LoopEnd::TickLimit) || max_ticks.is_some_and(|m| m >= SUMMARY_EVERY) {
            self.stats.latency = self.latency.summary();
            self.stats.compute = self.compute.summary();
        }
        if !matches!(end, LoopEnd::TickLimit) {
            self.stats.mode = LoopMode::Stopped;
        }
        self.stats_out.write(self.stats);
        end
    }
}

mod recovery;

/// Angle (rad) of the rotation between two orientations, in [0, π].
fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let d = a.coords.dot(&b.coords).abs().min(1.0);
    2.0 * d.acos()
}

impl DriverError {
    /// A static name of the error kind (for the allocation-free loop statistics).
    pub fn kind(&self) -> &'static str {
        match self {
            DriverError::ConnectionLost(_) => "connection_lost",
            DriverError::Reflex { .. } => "reflex",
            DriverError::NonFiniteState { .. } => "non_finite_state",
            DriverError::CommandRejected(_) => "command_rejected",
            DriverError::MotionAborted { .. } => "motion_aborted",
            DriverError::Protocol(_) => "protocol",
            DriverError::FaultPersists { .. } => "fault_persists",
            DriverError::Injected { .. } => "injected",
        }
    }
}
