//! The robot driver trait.
//!
//! It mirrors libfranka's torque-control contract: every 1 ms the controller
//! reads the robot state (q, q̇, measured joint torques, monotonic time) and
//! sends one joint torque command `τ_c`. The robot adds its own gravity
//! compensation, so the arm obeys `M(q) q̈ + C(q,q̇) q̇ = τ_c + τ_ext − τ_friction`
//! (paper A eq. 14 with `G(q)` cancelled by the robot).
//!
//! Drivers are `Send` (they are moved into the control thread) but are used by
//! one thread only. Neither method may allocate, lock or log on the real-time path.

use std::time::Duration;

use crate::model::JointVector;

/// One sample of the robot's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    /// Joint positions (rad).
    pub q: JointVector,
    /// Joint velocities (rad/s).
    pub dq: JointVector,
    /// Measured link-side joint torques (Nm), gravity included, like libfranka's `tau_J`.
    pub tau_measured: JointVector,
    /// Monotonic time of the sample since the driver started.
    pub time: Duration,
}

impl RobotState {
    /// True when every number in the state is finite.
    pub fn is_finite(&self) -> bool {
        self.q
            .iter()
            .chain(self.dq.iter())
            .chain(self.tau_measured.iter())
            .all(|v| v.is_finite())
    }
}

/// Who paces the 1 kHz loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// `read_state` blocks until the robot's next packet (the real Panda).
    Robot,
    /// The control thread sleeps to absolute 1 ms deadlines (a simulation in real time).
    Host,
    /// No waiting at all; time advances one period per command (batch simulation).
    Virtual,
}

/// What can go wrong talking to a robot. Reflexes carry the robot's own name for them.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum DriverError {
    /// The connection to the robot failed or dropped.
    #[error(
        "robot connection lost: {0}; check the network cable and that FCI is enabled, then restart"
    )]
    ConnectionLost(String),
    /// The robot stopped itself (a reflex) and says why, e.g. `joint_velocity_violation`.
    #[error(
        "robot reflex `{reflex}`: the robot stopped itself; clear it in Desk after checking the cause"
    )]
    Reflex {
        /// The robot's name of the reflex.
        reflex: String,
    },
    /// The robot sent a state with non-finite values.
    #[error("robot sent a non-finite state value in {field}")]
    NonFiniteState {
        /// Which field (`q`, `dq`, `tau_measured`).
        field: &'static str,
    },
    /// The command was refused by the driver (not finite, wrong mode …).
    #[error("driver refused the command: {0}")]
    CommandRejected(&'static str),
    /// The robot ended the motion for a reason other than a reflex (user stop, emergency
    /// stop, a rejected command, preemption …); the robot's own words are kept.
    #[error("robot aborted the motion: {reason}; check the user stop and Desk, then restart")]
    MotionAborted {
        /// What the robot (or its client library) said.
        reason: String,
    },
    /// The robot sent something the client could not decode.
    #[error("robot protocol error: {0}; check that robot.franka.version matches the robot")]
    Protocol(String),
    /// [`RobotDriver::recover`] was refused: the cause of the fault is still there.
    #[error("recovery refused, the fault persists: {reason}")]
    FaultPersists {
        /// What the robot (or the driver) said.
        reason: String,
    },
    /// An error injected by a test wrapper.
    #[error("injected driver fault at tick {tick}")]
    Injected {
        /// The tick it was injected at.
        tick: u64,
    },
}

/// The control period (s): the Panda takes one torque command every 1 ms (FCI's 1 kHz);
/// the control loop, its safety layer, the simulated arm and the simulator's physics all
/// step with it.
pub const PERIOD_S: f64 = 0.001;

/// A robot that takes joint torque commands at 1 kHz.
pub trait RobotDriver: Send {
    /// Human-readable name for logs (`sim`, `franka 172.16.0.2`).
    fn name(&self) -> &str;
    /// Who paces the loop with this driver.
    fn pacing(&self) -> Pacing;
    /// Reads the current state. Blocks until the next packet when `pacing()` is [`Pacing::Robot`].
    fn read_state(&mut self) -> Result<RobotState, DriverError>;
    /// Sends one torque command (Nm, gravity excluded: the robot adds it).
    fn send_torque(&mut self, tau: &JointVector) -> Result<(), DriverError>;
    /// Clears a fault of the robot after the driver failed (libfranka's
    /// `automaticErrorRecovery` on the real robot), so that the next `send_torque` starts
    /// a new motion. Blocking: never called inside a tick, only by the control thread
    /// while the loop is not running. `Err` while the cause persists (the robot refuses,
    /// or the fault is still there). The default is for drivers whose errors are all
    /// transient (nothing is latched, so nothing needs clearing).
    fn recover(&mut self) -> Result<(), DriverError> {
        Ok(())
    }
    /// The share of the last 100 commands the robot received, in `[0, 1]` (the Franka
    /// robot state's `control_command_success_rate`); `None` when the robot does not report
    /// it (the simulation loses no command). Read once a tick: must not allocate or block.
    fn command_success_rate(&self) -> Option<f64> {
        None
    }
}

impl<D: RobotDriver + ?Sized> RobotDriver for Box<D> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn pacing(&self) -> Pacing {
        (**self).pacing()
    }
    fn read_state(&mut self) -> Result<RobotState, DriverError> {
        (**self).read_state()
    }
    fn send_torque(&mut self, tau: &JointVector) -> Result<(), DriverError> {
        (**self).send_torque(tau)
    }
    fn recover(&mut self) -> Result<(), DriverError> {
        (**self).recover()
    }
    fn command_success_rate(&self) -> Option<f64> {
        (**self).command_success_rate()
    }
}
