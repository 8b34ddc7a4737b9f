//! `[robot.franka]`: how the Franka driver ([`crate::robot::franka`], feature `hardware`)
//! reaches the robot and which of franka-rs's client-side options it uses.
//!
//! The struct exists in every build so that a config file parses the same with or without
//! the `hardware` feature; only the driver itself is feature-gated.
//!
//! The client-side torque stages mirror libfranka's `ControlLoop` (paper A §3.4 sends the
//! impedance torque `τ_c` through them):
//! 1. first-order low-pass `τ_k = a·τ_c + (1 − a)·τ_d,k−1` with `a = 2π·f_c·Δt / (2π·f_c·Δt + 1)`,
//!    `Δt` = 1 ms, `f_c` = [`FrankaConfig::lowpass_cutoff_hz`] (off at ≥ 1000 Hz);
//! 2. rate limit `|τ_k − τ_d,k−1| ≤ τ̇_max·Δt` with `τ̇_max` = 1000 Nm/s
//!    ([`FrankaConfig::limit_rate`]),
//!
//! both against the last torque the robot reports to have received (`tau_J_d`).

use serde::{Deserialize, Serialize};

use crate::problem::ConfigProblem;

/// Which FCI protocol version to speak.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FciVersionChoice {
    /// Try v10 (Franka Research 3) first, fall back to v5 (Panda) when the robot says 5.
    #[default]
    Auto,
    /// Franka Emika Robot / Panda, system image 4.x (the libfranka 0.9.2 protocol).
    V5,
    /// Franka Research 3 (the libfranka 0.21.2 protocol).
    V10,
}

/// What to do when the host is not real-time capable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FrankaRealtime {
    /// Refuse to connect unless the kernel is PREEMPT_RT (`/sys/kernel/realtime` = 1),
    /// like libfranka's `RealtimeConfig::kEnforce`. The control thread's priority is set
    /// by `[control.realtime]`, not here.
    #[default]
    Enforce,
    /// Connect on any kernel (testing against a fake robot; never for real motion).
    Ignore,
}

/// One mode's collision thresholds for the robot's own collision reflex
/// (`Robot::setCollisionBehavior`), the same values for the acceleration and the
/// constant-velocity phase. The robot compares its estimate of the external joint torques
/// and of the external wrench at the end effector with them: between lower and upper a
/// contact is only reported in the robot state (`joint_contact`, `cartesian_contact`);
/// above upper the robot stops itself with a reflex (`joint_collision`,
/// `cartesian_collision`). A section that is written must give all four arrays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionThresholds {
    /// Contact-reporting joint torque thresholds (Nm), joints 1–7.
    pub lower_torque_nm: [f64; 7],
    /// Reflex joint torque thresholds (Nm), joints 1–7.
    pub upper_torque_nm: [f64; 7],
    /// Contact-reporting Cartesian force/torque thresholds (N, N, N, Nm, Nm, Nm).
    pub lower_force: [f64; 6],
    /// Reflex Cartesian force/torque thresholds (N, N, N, Nm, Nm, Nm).
    pub upper_force: [f64; 6],
}

impl CollisionThresholds {
    /// `[robot.franka.collision.task]` default, for autonomous motion (`graspd run`).
    /// Lower: 10 Nm / 10 N, the constant-velocity values of libfranka's
    /// `setDefaultBehavior` (examples/examples_common.cpp, which sets lower = upper =
    /// 20 Nm / 20 N while accelerating and 10 while at constant velocity). Upper: the
    /// per-joint 20, 20, 18, 18, 16, 14, 12 Nm and 20, 20, 20 N / 25, 25, 25 Nm of
    /// libfranka's examples/communication_test.cpp (also franka_ros' franka_control_node
    /// default), which that test runs under torque control with zero torque commanded.
    pub fn task_default() -> Self {
        CollisionThresholds {
            lower_torque_nm: [10.0; 7],
            upper_torque_nm: [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0],
            lower_force: [10.0; 6],
            upper_force: [20.0, 20.0, 20.0, 25.0, 25.0, 25.0],
        }
    }

    /// `[robot.franka.collision.teach]` and `[robot.franka.collision.calibrate_record]`
    /// default, for a person guiding the compliant arm by hand (`graspd teach`,
    /// `graspd calibrate record --with-joints`): pushing the arm is the point, so the reflex
    /// is raised to the 100 Nm / 100 N of libfranka's cartesian_impedance_control and
    /// force_control examples (set "so that pushing the arm around does not trip a
    /// reflex"); contacts are still reported from 20 Nm / 20 N, `setDefaultBehavior`'s
    /// acceleration-phase value. The user stop must be at hand.
    pub fn hand_guiding_default() -> Self {
        CollisionThresholds {
            lower_torque_nm: [20.0; 7],
            upper_torque_nm: [100.0; 7],
            lower_force: [20.0; 6],
            upper_force: [100.0; 6],
        }
    }
}

/// What the robot is connected for: each use sets its own collision thresholds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotUse {
    /// Autonomous motion: `graspd run` (and its `--dry-run`).
    Task,
    /// Kinesthetic teaching, a person guides the arm: `graspd teach`.
    Teach,
    /// Hand-guided calibration poses: `graspd calibrate record --with-joints`.
    CalibrateRecord,
}

impl RobotUse {
    /// The config key of this use's section under `[robot.franka.collision]`.
    pub fn key(self) -> &'static str {
        match self {
            RobotUse::Task => "task",
            RobotUse::Teach => "teach",
            RobotUse::CalibrateRecord => "calibrate_record",
        }
    }
}

/// `[robot.franka.collision]`: the thresholds set at every connect, one set per use. They
/// are always sent (the robot otherwise keeps whatever the last client set); a section
/// left out takes its documented default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollisionBehavior {
    /// `graspd run`.
    pub task: CollisionThresholds,
    /// `graspd teach`.
    pub teach: CollisionThresholds,
    /// `graspd calibrate record --with-joints`.
    pub calibrate_record: CollisionThresholds,
}

impl Default for CollisionBehavior {
    fn default() -> Self {
        CollisionBehavior {
            task: CollisionThresholds::task_default(),
            teach: CollisionThresholds::hand_guiding_default(),
            calibrate_record: CollisionThresholds::hand_guiding_default(),
        }
    }
}

/// Largest joint torque threshold accepted (Nm): the highest value libfranka's examples set.
const MAX_TORQUE_THRESHOLD_NM: f64 = 100.0;
/// Largest Cartesian force/torque threshold accepted (N or Nm).
const MAX_FORCE_THRESHOLD: f64 = 200.0;
/// Smallest threshold accepted: below it the sensor noise alone trips the reflex.
const MIN_THRESHOLD: f64 = 0.1;

fn check_band(
    key: &str,
    lower_name: &str,
    upper_name: &str,
    lower: &[f64],
    upper: &[f64],
    max: f64,
) -> Result<(), ConfigProblem> {
    for (i, (&lo, &hi)) in lower.iter().zip(upper).enumerate() {
        for (name, v) in [(lower_name, lo), (upper_name, hi)] {
            if !(v.is_finite() && (MIN_THRESHOLD..=max).contains(&v)) {
                return Err(ConfigProblem::new(
                    format!("{key}.{name}[{i}]"),
                    format!("is {v}; allowed: {MIN_THRESHOLD} to {max}"),
                ));
            }
        }
        if lo >= hi {
            return Err(ConfigProblem::new(
                format!("{key}.{upper_name}[{i}]"),
                format!(
                    "is {hi}; must be above {lower_name}[{i}] = {lo}: between the two the robot \
                     only reports a contact, above {upper_name} it stops with a reflex"
                ),
            ));
        }
    }
    Ok(())
}

impl CollisionThresholds {
    /// Every value in range and lower < upper element by element; `key` is the section's
    /// key (`robot.franka.collision.task`).
    pub fn check(&self, key: &str) -> Result<(), ConfigProblem> {
        check_band(
            key,
            "lower_torque_nm",
            "upper_torque_nm",
            &self.lower_torque_nm,
            &self.upper_torque_nm,
            MAX_TORQUE_THRESHOLD_NM,
        )?;
        check_band(
            key,
            "lower_force",
            "upper_force",
            &self.lower_force,
            &self.upper_force,
            MAX_FORCE_THRESHOLD,
        )
    }
}

impl CollisionBehavior {
    /// The thresholds of one use.
    pub fn for_use(&self, robot_use: RobotUse) -> &CollisionThresholds {
        match robot_use {
            RobotUse::Task => &self.task,
            RobotUse::Teach => &self.teach,
            RobotUse::CalibrateRecord => &self.calibrate_record,
        }
    }

    /// [`CollisionThresholds::check`] for every use.
    pub fn check(&self) -> Result<(), ConfigProblem> {
        for u in [RobotUse::Task, RobotUse::Teach, RobotUse::CalibrateRecord] {
            self.for_use(u)
                .check(&format!("robot.franka.collision.{}", u.key()))?;
        }
        Ok(())
    }
}

/// `[robot.franka]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrankaConfig {
    /// IP address or host name of the robot's control box (FCI port 1337), optionally
    /// `host:port`.
    pub address: String,
    /// `auto`, `v5` (Panda) or `v10` (FR3).
    pub version: FciVersionChoice,
    /// `enforce` (refuse without a PREEMPT_RT kernel) or `ignore`.
    pub realtime: FrankaRealtime,
    /// Limit the torque rate against the robot's `tau_J_d` (libfranka's `limit_rate`).
    pub limit_rate: bool,
    /// Cut-off of libfranka's first-order torque low-pass (Hz); 1000 or more disables it.
    pub lowpass_cutoff_hz: f64,
    /// Collision thresholds set at connect, per use.
    pub collision: CollisionBehavior,
    /// Compare the robot's model with ours at start-up and warn on disagreement
    /// ([`super::model_check`]).
    pub model_check: bool,
    /// Largest tolerated difference of a mass-matrix entry (kg·m²).
    pub model_mass_tolerance: f64,
    /// Largest tolerated difference of a gravity or Coriolis torque (Nm).
    pub model_torque_tolerance: f64,
    /// Largest tolerated difference of an entry of the controlled frame's Jacobian (m/rad or
    /// rad/rad) and of the flange → TCP transform against Desk's `F_T_EE` (m, unitless).
    pub model_jacobian_tolerance: f64,
}

impl Default for FrankaConfig {
    fn default() -> Self {
        FrankaConfig {
            // Franka's documented default for the FCI network port of the control box.
            address: "172.16.0.2".into(),
            version: FciVersionChoice::Auto,
            realtime: FrankaRealtime::Enforce,
            limit_rate: true,
            // libfranka's kDefaultCutoffFrequency.
            lowpass_cutoff_hz: 100.0,
            collision: CollisionBehavior::default(),
            model_check: true,
            model_mass_tolerance: 0.05,
            model_torque_tolerance: 0.5,
            model_jacobian_tolerance: 0.005,
        }
    }
}
