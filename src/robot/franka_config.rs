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

/// `[robot.franka.collision]`: the robot's own collision reflex thresholds
/// (`Robot::setCollisionBehavior`), the same values for the acceleration and the
/// constant-velocity phase. Between lower and upper a contact is only reported;
/// above upper the robot stops itself with a reflex.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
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

impl Default for CollisionThresholds {
    fn default() -> Self {
        // The values of libfranka's examples (`setDefaultBehavior`).
        CollisionThresholds {
            lower_torque_nm: [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0],
            upper_torque_nm: [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0],
            lower_force: [20.0, 20.0, 20.0, 25.0, 25.0, 25.0],
            upper_force: [20.0, 20.0, 20.0, 25.0, 25.0, 25.0],
        }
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
    /// Collision thresholds set at connect; absent = keep what the robot has.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collision: Option<CollisionThresholds>,
    /// Compare the robot's model with ours at start-up and warn on disagreement.
    pub model_check: bool,
    /// Largest tolerated difference of a mass-matrix entry (kg·m²).
    pub model_mass_tolerance: f64,
    /// Largest tolerated difference of a gravity or Coriolis torque (Nm).
    pub model_torque_tolerance: f64,
    /// Largest tolerated difference of a flange Jacobian entry (m/rad or rad/rad).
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
            collision: None,
            model_check: true,
            model_mass_tolerance: 0.05,
            model_torque_tolerance: 0.5,
            model_jacobian_tolerance: 0.005,
        }
    }
}
