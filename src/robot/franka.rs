//! The real robot: [`FrankaDriver`] implements [`RobotDriver`] over the Franka Control
//! Interface through `franka-rs` 0.4.0 (library `franka`, a pure-Rust libfranka port).
//!
//! # Contract
//! Torque control at 1 kHz paced by the robot: [`RobotDriver::read_state`] blocks until the
//! robot's next state packet, [`RobotDriver::send_torque`] queues `τ_c` (Nm, gravity excluded:
//! the robot adds `G(q)` itself, paper A eq. 14). Before the command goes out it passes
//! libfranka's client-side stages (see [`FrankaConfig`]): the first-order low-pass
//! `τ_k = a·τ_c + (1 − a)·τ_d,k−1`, `a = 2π f_c Δt / (2π f_c Δt + 1)`, and the rate limit
//! `|τ_k − τ_d,k−1| ≤ 1000 Nm/s · 1 ms`, both against the robot's last received torque
//! `tau_J_d` — exactly what libfranka's callback `ControlLoop` applies.
//!
//! # Why `RobotImpl` and not `ActiveTorqueControl`
//! franka-rs offers `Robot::start_torque_control`, whose handle has `read_once`/`write_once`.
//! That handle borrows the `Robot` and holds a `MutexGuard`, so it is `!Send` and cannot live
//! in a driver that is built on the main thread and moved into the control thread. The
//! crate's public `robot::robot_impl::RobotImpl` (the port of `franka::Robot::Impl`, `Send +
//! Sync`) has the same primitives: `start_motion`, `update_motion` (send one command, then
//! receive the next state), `throw_on_motion_error` and `cancel_motion`. This driver keeps
//! the command that `send_torque` produced and sends it at the start of the next
//! `read_state` via `update_motion` — microseconds later, before blocking for the next
//! packet, so the robot sees one command per state exactly as with `write_once`.
//!
//! The motion (`Move` with the external controller) starts on the first `send_torque`, i.e.
//! on the control thread's first tick; until then `read_state` only reads (that is all
//! `graspd run --dry-run` does). Dropping the driver with a motion running sends `StopMove`,
//! like libfranka's `ActiveControl` destructor.
//!
//! # Errors
//! A reflex (the robot's `ReflexAborted` reply) becomes [`DriverError::Reflex`] with the
//! robot's names of the reflex (`joint_velocity_violation`, …); other aborts become
//! [`DriverError::MotionAborted`], socket failures [`DriverError::ConnectionLost`]. After the
//! first error the driver sends nothing more and returns that error from every call, so the
//! control loop ends with [`crate::control::LoopEnd::DriverFailed`] while the robot holds
//! itself. Connection and version errors at connect ([`FrankaConnectError`]) say which robot
//! system needs which client: FCI v5 = Franka Emika Robot (Panda) on the 4.x system image
//! (libfranka 0.9.2), FCI v10 = Franka Research 3 (libfranka 0.21.2).
//!
//! # Recovery
//! [`RobotDriver::recover`] (on a person's request, `graspd ctl recover`, while the loop
//! waits in [`crate::control::LoopMode::Faulted`]) runs the robot's `automaticErrorRecovery`
//! and then reads states until one carries no error (at most 100 ms of them: the newest
//! state queued when the robot answers may predate the recovery); only then is the driver
//! idle again and the next `send_torque` starts a new motion. A refusal (user stop
//! pressed, manual recovery needed in Desk, errors still set) is
//! [`DriverError::FaultPersists`].
//!
//! # Lost commands
//! Every state carries `control_command_success_rate`, the share of the last 100 commands
//! the robot received; while a motion runs the driver reports it to the loop
//! ([`RobotDriver::command_success_rate`]), which warns and stops on
//! `control.safety.{warn,min}_command_success_rate`.

use std::time::Duration;

use franka::robot::robot_impl::{DEFAULT_DEVIATION, RobotImpl};
use franka::wire::f64s_to_wire;
use franka::wire::robot::{
    ControllerCommand, Deviation, MotionGeneratorCommand, MoveControllerMode,
    MoveMotionGeneratorMode,
};
use franka::{FciVersion, FrankaError, MoveStatus, RealtimeConfig, VersionPolicy};

use super::driver::{DriverError, Pacing, RobotDriver, RobotState};
use super::franka_config::{
    CollisionThresholds, FciVersionChoice, FrankaConfig, FrankaRealtime, RobotUse,
};
use super::model_check::{
    CORIOLIS_TEST_DQ, ModelDisagreement, ModelSnapshot, ModelTolerances, compare,
};
use crate::model::{Frame, Jacobian, JointVector, MassMatrix, PandaModel};

/// Earth's gravity in the base frame (m/s²) for the robot-side model evaluation.
const GRAVITY_EARTH: [f64; 3] = [0.0, 0.0, -9.81];

/// Why connecting to the robot failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FrankaConnectError {
    /// No FCI server answered.
    #[error(
        "cannot reach the robot at {address}: {message}; check the Ethernet cable to the \
         control box, the host's static IP in the robot's subnet, that the robot is unlocked \
         and FCI is activated in Desk, and robot.franka.address"
    )]
    Unreachable {
        /// The address tried.
        address: String,
        /// What the network layer said.
        message: String,
    },
    /// The robot speaks another FCI version than this client.
    #[error(
        "the robot at {address} speaks FCI version {server_version}, this client asked for \
         version {library_version}: {advice}"
    )]
    IncompatibleVersion {
        /// The address tried.
        address: String,
        /// The robot's FCI version.
        server_version: u16,
        /// The version this client announced.
        library_version: u16,
        /// Which robot system that version is and what to do.
        advice: &'static str,
    },
    /// `robot.franka.realtime = "enforce"` on a kernel without PREEMPT_RT.
    #[error(
        "this kernel is not real-time (/sys/kernel/realtime is not 1); boot the PREEMPT_RT \
         kernel (docs/lab-setup.md) or, for tests without motion only, set \
         robot.franka.realtime = \"ignore\""
    )]
    NoRealtimeKernel,
    /// The robot answered but refused a set-up step.
    #[error("the robot at {address} refused {what}: {message}")]
    Refused {
        /// The address.
        address: String,
        /// Which step (`collision thresholds`, `the first state`, `its model`).
        what: &'static str,
        /// What it said.
        message: String,
    },
}

/// Which robot system an FCI server version belongs to, and what to do about it.
pub fn version_advice(server_version: u16) -> &'static str {
    match server_version {
        5 => {
            "FCI version 5 is a Franka Emika Robot (Panda/FER) on a 4.x system image, the \
             protocol of libfranka 0.9.2; set robot.franka.version = \"v5\" or \"auto\""
        }
        10 => {
            "FCI version 10 is a Franka Research 3 on the system image libfranka 0.21.2 \
             speaks; set robot.franka.version = \"v10\" or \"auto\""
        }
        6..=9 => {
            "FCI versions 6 to 9 are Franka Research 3 system images older than the one this \
             client speaks (v10); update the robot's system image in Desk, or use the \
             libfranka release that matches it"
        }
        0..=4 => {
            "FCI versions below 5 are Panda system images older than 4.2; update the Panda's \
             system image to 4.2.x (FCI v5)"
        }
        _ => {
            "this FCI version is newer than this client (v5 Panda, v10 FR3); use a franka-rs \
             release that speaks it"
        }
    }
}

fn connect_error(address: &str, e: FrankaError) -> FrankaConnectError {
    match e {
        FrankaError::IncompatibleVersion {
            server_version,
            library_version,
        } => FrankaConnectError::IncompatibleVersion {
            address: address.to_string(),
            server_version,
            library_version,
            advice: version_advice(server_version),
        },
        FrankaError::Realtime(_) => FrankaConnectError::NoRealtimeKernel,
        FrankaError::Network(message) | FrankaError::Protocol(message) => {
            FrankaConnectError::Unreachable {
                address: address.to_string(),
                message,
            }
        }
        other => FrankaConnectError::Refused {
            address: address.to_string(),
            what: "the connection",
            message: other.to_string(),
        },
    }
}

/// Maps franka-rs's errors during a motion to the project's driver errors.
pub fn driver_error(e: FrankaError) -> DriverError {
    match e {
        FrankaError::Control(ex) => {
            if ex.move_status == Some(MoveStatus::ReflexAborted) {
                let names = ex.last_motion_errors.names();
                DriverError::Reflex {
                    reflex: if names.is_empty() {
                        "reflex_aborted".to_string()
                    } else {
                        names.join(",")
                    },
                }
            } else {
                DriverError::MotionAborted { reason: ex.message }
            }
        }
        FrankaError::Network(m) => DriverError::ConnectionLost(m),
        FrankaError::Protocol(m) => DriverError::Protocol(m),
        e @ FrankaError::IncompatibleVersion { .. } => DriverError::Protocol(e.to_string()),
        FrankaError::InvalidArgument(_) => DriverError::CommandRejected("non-finite torque"),
        other => DriverError::MotionAborted {
            reason: other.to_string(),
        },
    }
}

/// Sends one use's collision thresholds (libfranka's `setCollisionBehavior`, the same
/// values for the acceleration and the constant-velocity phase, as its four-array
/// overload does). Called at every connect: the robot keeps the last client's thresholds
/// otherwise.
pub fn set_collision_behavior(
    robot: &RobotImpl,
    c: &CollisionThresholds,
) -> Result<(), FrankaError> {
    robot.set_collision_behavior(
        &c.lower_torque_nm,
        &c.upper_torque_nm,
        &c.lower_torque_nm,
        &c.upper_torque_nm,
        &c.lower_force,
        &c.upper_force,
        &c.lower_force,
        &c.upper_force,
    )
}

/// Where the driver is in the motion's life.
#[derive(Debug)]
enum Phase {
    /// Connected, only reading; no motion started.
    Idle,
    /// A torque-control motion runs under this `Move` command id.
    Active { motion_id: u32 },
    /// The motion ended with this error; nothing is sent any more.
    Failed(DriverError),
}

/// The Franka robot as a [`RobotDriver`].
pub struct FrankaDriver {
    robot: RobotImpl,
    name: String,
    version: FciVersion,
    phase: Phase,
    limit_rate: bool,
    cutoff_hz: f64,
    /// Torque the robot last reports to have received (`tau_J_d`, Nm).
    last_tau_d: [f64; 7],
    /// Robot time (ms) of the first state; `RobotState::time` counts from it.
    first_time_ms: Option<u64>,
    /// The command `send_torque` produced, sent at the next `read_state`.
    pending: Option<ControllerCommand>,
    /// `control_command_success_rate` of the last state.
    success_rate: f64,
    disagreements: Vec<ModelDisagreement>,
}

impl std::fmt::Debug for FrankaDriver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrankaDriver")
            .field("name", &self.name)
            .field("phase", &self.phase)
            .finish_non_exhaustive()
    }
}

impl FrankaDriver {
    /// [`FrankaDriver::connect_for`] autonomous motion ([`RobotUse::Task`]) at the default
    /// controlled frame ([`Frame::Tcp`]).
    pub fn connect(cfg: &FrankaConfig, model: &PandaModel) -> Result<Self, FrankaConnectError> {
        Self::connect_for(cfg, model, Frame::Tcp, RobotUse::Task)
    }

    /// Connects (negotiating the FCI version), sets the collision thresholds of
    /// `robot_use` ([`set_collision_behavior`]), reads the first state and — with
    /// `model_check` — compares the robot's model with `model` at the current `q` for the
    /// controlled `frame` (`robot.frame`), warning (tracing) about every term over its
    /// tolerance. Moves nothing.
    pub fn connect_for(
        cfg: &FrankaConfig,
        model: &PandaModel,
        frame: Frame,
        robot_use: RobotUse,
    ) -> Result<Self, FrankaConnectError> {
        if cfg.realtime == FrankaRealtime::Enforce && !franka::realtime::has_realtime_kernel() {
            return Err(FrankaConnectError::NoRealtimeKernel);
        }
        let policy = match cfg.version {
            FciVersionChoice::Auto => VersionPolicy::Auto,
            FciVersionChoice::V5 => VersionPolicy::Exact(FciVersion::V5),
            FciVersionChoice::V10 => VersionPolicy::Exact(FciVersion::V10),
        };
        // The control thread's scheduling is set by [control.realtime]; franka-rs would
        // raise the *calling* (main) thread, so its own real-time handling stays off and the
        // kernel check is done above instead. Log size 0: no per-tick logging.
        let robot = RobotImpl::new_with_policy(&cfg.address, RealtimeConfig::Ignore, 0, policy)
            .map_err(|e| connect_error(&cfg.address, e))?;
        let version = robot.version();
        set_collision_behavior(&robot, cfg.collision.for_use(robot_use)).map_err(|e| {
            FrankaConnectError::Refused {
                address: cfg.address.clone(),
                what: "the collision thresholds",
                message: e.to_string(),
            }
        })?;
        let vnum = match version {
            FciVersion::V5 => 5,
            FciVersion::V10 => 10,
        };
        let mut driver = FrankaDriver {
            robot,
            name: format!("franka {} (FCI v{vnum})", cfg.address),
            version,
            phase: Phase::Idle,
            limit_rate: cfg.limit_rate,
            cutoff_hz: cfg.lowpass_cutoff_hz,
            last_tau_d: [0.0; 7],
            first_time_ms: None,
            pending: None,
            success_rate: 0.0,
            disagreements: Vec::new(),
        };
        if cfg.model_check {
            let tol = ModelTolerances {
                mass: cfg.model_mass_tolerance,
                torque: cfg.model_torque_tolerance,
                jacobian: cfg.model_jacobian_tolerance,
            };
            driver.disagreements = driver.check_model(model, frame, &tol).map_err(|e| {
                FrankaConnectError::Refused {
                    address: cfg.address.clone(),
                    what: "its model",
                    message: e.to_string(),
                }
            })?;
            for d in &driver.disagreements {
                tracing::warn!(
                    term = d.term,
                    max_abs_diff = d.max_abs_diff,
                    row = d.row,
                    col = d.col,
                    tolerance = d.tolerance,
                    "the robot's model and ours disagree: {d}; check robot.urdf and the \
                     end-effector mass configured in Desk"
                );
            }
        }
        Ok(driver)
    }

    /// The negotiated FCI version.
    pub fn fci_version(&self) -> FciVersion {
        self.version
    }

    /// The terms of the start-up model comparison that were over tolerance.
    pub fn model_disagreements(&self) -> &[ModelDisagreement] {
        &self.disagreements
    }

    /// Reads one state and compares Franka's model (with the load and `F_T_EE` the robot
    /// reports from Desk) with ours at its `q`: Coriolis at [`CORIOLIS_TEST_DQ`] (zero at
    /// rest in both, see [`super::model_check`]), the Jacobian of the controlled `frame`
    /// against Franka's end-effector Jacobian (flange against flange when the flange is
    /// controlled), and our flange → `frame` transform against `F_T_EE`.
    fn check_model(
        &mut self,
        ours: &PandaModel,
        frame: Frame,
        tol: &ModelTolerances,
    ) -> Result<Vec<ModelDisagreement>, FrankaError> {
        let s = self.robot.read_once()?;
        let theirs_model = match self.version {
            FciVersion::V5 => franka::Model::native_fer(),
            FciVersion::V10 => franka::Model::from_urdf(self.robot.robot_model_urdf())?,
        };
        let mass = theirs_model.mass_q(&s.q, &s.I_total, s.m_total, &s.F_x_Ctotal);
        let coriolis = theirs_model.coriolis_q(
            &s.q,
            &CORIOLIS_TEST_DQ,
            &s.I_total,
            s.m_total,
            &s.F_x_Ctotal,
            &GRAVITY_EARTH,
        );
        let gravity = theirs_model.gravity_q(&s.q, s.m_total, &s.F_x_Ctotal, &GRAVITY_EARTH);
        let their_frame = match frame {
            Frame::Flange => franka::Frame::Flange,
            Frame::Hand | Frame::Tcp => franka::Frame::EndEffector,
        };
        let jacobian = theirs_model.zero_jacobian_q(their_frame, &s.q, &s.F_T_EE, &s.EE_T_K);
        let robot = ModelSnapshot {
            mass: MassMatrix::from_column_slice(&mass),
            coriolis: JointVector::from(coriolis),
            gravity: JointVector::from(gravity),
            jacobian: Jacobian::from_column_slice(&jacobian),
            end_effector: (frame != Frame::Flange)
                .then(|| nalgebra::Matrix4::from_column_slice(&s.F_T_EE)),
        };
        let q = JointVector::from(s.q);
        let dq = JointVector::from(CORIOLIS_TEST_DQ);
        Ok(compare(
            &ModelSnapshot::of(ours, &q, &dq, frame),
            &robot,
            tol,
        ))
    }

    fn convert(&mut self, s: &franka::RobotState) -> RobotState {
        self.last_tau_d = s.tau_J_d;
        self.success_rate = s.control_command_success_rate;
        let now = s.time.as_millis();
        let first = *self.first_time_ms.get_or_insert(now);
        RobotState {
            q: JointVector::from(s.q),
            dq: JointVector::from(s.dq),
            tau_measured: JointVector::from(s.tau_J),
            time: Duration::from_millis(now.saturating_sub(first)),
        }
    }

    fn fail(&mut self, e: FrankaError) -> DriverError {
        let err = driver_error(e);
        self.phase = Phase::Failed(err.clone());
        self.pending = None;
        err
    }

    /// The motion generator mode a torque-only motion runs with: FCI v5 has no torque-only
    /// mode, so (like libfranka 0.9.2) it runs a zero joint-velocity generator alongside.
    fn torque_only_mode(&self) -> MoveMotionGeneratorMode {
        match self.version {
            FciVersion::V5 => MoveMotionGeneratorMode::JointVelocity,
            FciVersion::V10 => MoveMotionGeneratorMode::None,
        }
    }

    fn start_motion(&mut self) -> Result<u32, DriverError> {
        let (t, r, e) = DEFAULT_DEVIATION;
        let mode = self.torque_only_mode();
        match self.robot.start_motion(
            MoveControllerMode::ExternalController,
            mode,
            Deviation::new(t, r, e),
            Deviation::new(t, r, e),
        ) {
            Ok(id) => {
                self.phase = Phase::Active { motion_id: id };
                Ok(id)
            }
            Err(e) => Err(self.fail(e)),
        }
    }

    /// libfranka's torque stages: low-pass, then rate limit, against `tau_J_d`.
    fn shape(&self, tau: &JointVector) -> Result<[f64; 7], FrankaError> {
        let mut t: [f64; 7] = (*tau).into();
        if self.cutoff_hz < franka::MAX_CUTOFF_FREQUENCY {
            for (v, last) in t.iter_mut().zip(self.last_tau_d) {
                *v = franka::low_pass_filter(franka::DELTA_T, *v, last, self.cutoff_hz)?;
            }
        }
        if self.limit_rate {
            let mut max = match self.version {
                FciVersion::V5 => franka::rate_limiting::fer::MAX_TORQUE_RATE,
                FciVersion::V10 => franka::MAX_TORQUE_RATE,
            };
            if self.version == FciVersion::V10 {
                // The FR3 reports tau_J_d as f32: give up half an f32 ULP per cycle so the
                // robot's own rate check never sees more than 1000 Nm/s (as franka-rs does).
                for (m, last) in max.iter_mut().zip(self.last_tau_d) {
                    *m -= f64::from(f32::EPSILON) * last.abs() / 2.0 / franka::DELTA_T;
                }
            }
            t = franka::limit_rate_torques(&max, &t, &self.last_tau_d)?;
        }
        Ok(t)
    }
}

/// States read after a granted error recovery before the errors still set count as a
/// fault that persists: 100 states, 100 ms at the robot's 1 kHz.
const RECOVERY_STATES: u32 = 100;

impl RobotDriver for FrankaDriver {
    fn name(&self) -> &str {
        &self.name
    }

    fn pacing(&self) -> Pacing {
        Pacing::Robot
    }

    fn read_state(&mut self) -> Result<RobotState, DriverError> {
        let motion_id = match &self.phase {
            Phase::Failed(e) => return Err(e.clone()),
            Phase::Idle => None,
            Phase::Active { motion_id } => Some(*motion_id),
        };
        let result = match motion_id {
            None => self.robot.read_once(),
            Some(id) => {
                let pending = self.pending.take();
                let zero_motion = MotionGeneratorCommand::default();
                let sent = match (self.version, pending.as_ref()) {
                    (FciVersion::V5, Some(c)) => {
                        self.robot.update_motion(Some(&zero_motion), Some(c))
                    }
                    (FciVersion::V10, Some(c)) => self.robot.update_motion(None, Some(c)),
                    (_, None) => self.robot.update_motion(None, None),
                };
                sent.and_then(|s| self.robot.throw_on_motion_error(&s, id).map(|()| s))
            }
        };
        match result {
            Ok(s) => Ok(self.convert(&s)),
            Err(e) => Err(self.fail(e)),
        }
    }

    fn send_torque(&mut self, tau: &JointVector) -> Result<(), DriverError> {
        match &self.phase {
            Phase::Failed(e) => return Err(e.clone()),
            Phase::Idle => {
                self.start_motion()?;
            }
            Phase::Active { .. } => {}
        }
        if !tau.iter().all(|v| v.is_finite()) {
            return Err(DriverError::CommandRejected("non-finite torque"));
        }
        let shaped = self
            .shape(tau)
            .map_err(|_| DriverError::CommandRejected("torque filter got a non-finite value"))?;
        self.pending = Some(ControllerCommand {
            tau_J_d: f64s_to_wire(&shaped),
            torque_command_finished: 0,
        });
        Ok(())
    }

    fn recover(&mut self) -> Result<(), DriverError> {
        // Logged here, by the driver, so that the control loop's code never logs: the
        // loop keeps only the static refusal (`LoopStats::recover_refused`).
        self.recover_latched().inspect_err(|e| {
            tracing::warn!("the robot refused the error recovery: {e}");
        })
    }

    fn command_success_rate(&self) -> Option<f64> {
        matches!(self.phase, Phase::Active { .. }).then_some(self.success_rate)
    }
}

impl FrankaDriver {
    /// libfranka's `automaticErrorRecovery`, then fresh states until the errors clear.
    fn recover_latched(&mut self) -> Result<(), DriverError> {
        if !matches!(self.phase, Phase::Failed(_)) {
            return Ok(()); // nothing latched
        }
        let persists = |e: FrankaError| DriverError::FaultPersists {
            reason: e.to_string(),
        };
        self.robot.automatic_error_recovery().map_err(persists)?;
        // The newest state queued when the robot answers may still predate the recovery:
        // read fresh ones (each `read_once` waits for a newer message) until one is clear.
        let mut state = self.robot.read_once().map_err(persists)?;
        for _ in 1..RECOVERY_STATES {
            if !state.current_errors.any() {
                break;
            }
            state = self.robot.read_once().map_err(persists)?;
        }
        if state.current_errors.any() {
            return Err(DriverError::FaultPersists {
                reason: format!(
                    "the robot still reports {}",
                    state.current_errors.names().join(", ")
                ),
            });
        }
        self.convert(&state);
        self.phase = Phase::Idle;
        self.pending = None;
        Ok(())
    }
}

impl Drop for FrankaDriver {
    fn drop(&mut self) {
        if let Phase::Active { motion_id } = self.phase {
            // libfranka's ActiveControl destructor: an unfinished motion is cancelled.
            if let Err(e) = self.robot.cancel_motion(motion_id) {
                tracing::warn!("stopping the robot's motion on shutdown failed: {e}");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use franka::{ControlException, Errors};

    #[test]
    fn reflexes_keep_the_robots_names() {
        let mut errors = Errors::default();
        errors.0[Errors::index_of("joint_velocity_violation").expect("known name")] = true;
        let ex = ControlException {
            message: "libfranka: Move command aborted: motion aborted by reflex!".into(),
            move_status: Some(MoveStatus::ReflexAborted),
            last_motion_errors: errors,
            log: Vec::new(),
        };
        assert_eq!(
            driver_error(FrankaError::Control(ex)),
            DriverError::Reflex {
                reflex: "joint_velocity_violation".into()
            }
        );
    }

    #[test]
    fn other_aborts_and_network_errors_are_typed() {
        let ex = ControlException {
            message: "libfranka: Move command aborted: User Stop pressed!".into(),
            move_status: Some(MoveStatus::EmergencyAborted),
            last_motion_errors: Errors::default(),
            log: Vec::new(),
        };
        assert!(matches!(
            driver_error(FrankaError::Control(ex)),
            DriverError::MotionAborted { reason } if reason.contains("User Stop")
        ));
        assert!(matches!(
            driver_error(FrankaError::Network("libfranka: UDP receive: Timeout".into())),
            DriverError::ConnectionLost(m) if m.contains("Timeout")
        ));
    }

    #[test]
    fn version_errors_name_the_robot_system() {
        let e = connect_error(
            "10.0.0.2",
            FrankaError::IncompatibleVersion {
                server_version: 5,
                library_version: 10,
            },
        );
        let text = e.to_string();
        assert!(text.contains("version 5"), "{text}");
        assert!(text.contains("Panda"), "{text}");
        assert!(text.contains("0.9.2"), "{text}");
        assert!(version_advice(10).contains("Franka Research 3"));
        assert!(version_advice(7).contains("update"));
    }

    #[test]
    fn a_closed_port_is_unreachable_with_advice() {
        // Bind then drop a listener: the port is free and nothing answers on it.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("a free port");
        let cfg = FrankaConfig {
            address: format!("127.0.0.1:{port}"),
            realtime: FrankaRealtime::Ignore,
            ..FrankaConfig::default()
        };
        let model = PandaModel::embedded().expect("embedded model");
        let e = FrankaDriver::connect(&cfg, &model).expect_err("nothing listens there");
        assert!(
            matches!(&e, FrankaConnectError::Unreachable { address, .. } if address == &cfg.address),
            "{e:?}"
        );
        assert!(e.to_string().contains("FCI is activated in Desk"));
    }
}
