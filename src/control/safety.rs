//! The safety layer: small stages every command passes before the driver,
//! each a pure function or a tiny state machine with its own test.
//!
//! Order, per tick (libfranka's "filter → limit → send" idea):
//! 1. [`check_state`]: the measured state is finite, every joint is at least
//!    `margin` from its position limit and below `fraction · q̇_max` (else a
//!    [`SafetyViolation`]: the loop brings the arm to rest).
//! 2. [`check_target`]: a new Cartesian target is finite and inside the
//!    workspace box (else it is rejected, counted, and the last valid target kept).
//! 3. [`CommandFilter::filter`] on the torque:
//!    non-finite torque → the command ramps towards zero (safe stop);
//!    `τ_i ← clamp(τ_i, −τ_max,i, τ_max,i)`;
//!    `τ_i ← clamp(τ_i, τ_prev,i − Δ, τ_prev,i + Δ)` with `Δ = rate · 1 ms`
//!    (1000 Nm/s → 1 Nm per tick).
//!
//! Because the previous command is itself within `±τ_max`, the rate stage never
//! leaves the torque box: every command that leaves [`CommandFilter::filter`] is
//! finite, within the torque limits and within the rate limit of the previous one
//! (property-tested in `tests/safety_properties.rs`).

use nalgebra::Vector3;

use super::config::SafetyConfig;
use crate::model::{JointLimits, JointVector};
use crate::robot::{PERIOD_S, RobotState};

/// A violation of a safety rule, with the joint (0-based) or axis and the amounts.
/// `Copy` and allocation-free so the 1 kHz loop can create and publish it.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SafetyViolation {
    /// A state, target or torque value is NaN or infinite.
    #[error("non-finite {what} at index {index}")]
    NonFinite {
        /// `q`, `dq`, `torque`, `target` …
        what: &'static str,
        /// Joint or component index.
        index: usize,
    },
    /// A joint is closer than the margin to its position limit.
    #[error("joint {} at {position:.4} rad is within {margin} rad of its limit {limit:.4} rad", joint + 1)]
    JointLimit {
        /// Joint (0-based).
        joint: usize,
        /// Measured position (rad).
        position: f64,
        /// The limit it approaches (rad).
        limit: f64,
        /// Configured margin (rad).
        margin: f64,
    },
    /// A joint moves faster than allowed.
    #[error("joint {} velocity {velocity:.3} rad/s exceeds {limit:.3} rad/s", joint + 1)]
    JointVelocity {
        /// Joint (0-based).
        joint: usize,
        /// Measured velocity (rad/s).
        velocity: f64,
        /// Allowed magnitude (rad/s).
        limit: f64,
    },
    /// A target lies outside the workspace box.
    #[error("target {axis_name} = {value:.3} m is outside the workspace [{min:.3}, {max:.3}] m", axis_name = ["x", "y", "z"][*axis])]
    TargetOutsideWorkspace {
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// Target coordinate (m).
        value: f64,
        /// Box lower bound (m).
        min: f64,
        /// Box upper bound (m).
        max: f64,
    },
    /// Too many consecutive missed deadlines.
    #[error("{consecutive} consecutive missed 1 ms deadlines")]
    DeadlineMisses {
        /// How many in a row.
        consecutive: u32,
    },
    /// The robot received too few of the last 100 commands (lost packets).
    #[error(
        "the robot received only {:.0} % of the last 100 commands (minimum {:.0} %)",
        rate * 100.0,
        min * 100.0
    )]
    CommandsLost {
        /// Its `control_command_success_rate`.
        rate: f64,
        /// `control.safety.min_command_success_rate`.
        min: f64,
    },
}

/// Checks the measured state: finite, away from position limits, below velocity limits.
pub fn check_state(
    state: &RobotState,
    limits: &JointLimits,
    margin: f64,
    velocity_fraction: f64,
) -> Result<(), SafetyViolation> {
    for i in 0..7 {
        if !state.q[i].is_finite() {
            return Err(SafetyViolation::NonFinite {
                what: "q",
                index: i,
            });
        }
        if !state.dq[i].is_finite() {
            return Err(SafetyViolation::NonFinite {
                what: "dq",
                index: i,
            });
        }
    }
    for i in 0..7 {
        let q = state.q[i];
        if q < limits.q_min[i] + margin {
            return Err(SafetyViolation::JointLimit {
                joint: i,
                position: q,
                limit: limits.q_min[i],
                margin,
            });
        }
        if q > limits.q_max[i] - margin {
            return Err(SafetyViolation::JointLimit {
                joint: i,
                position: q,
                limit: limits.q_max[i],
                margin,
            });
        }
        let v_max = limits.qd_max[i] * velocity_fraction;
        if state.dq[i].abs() > v_max {
            return Err(SafetyViolation::JointVelocity {
                joint: i,
                velocity: state.dq[i],
                limit: v_max,
            });
        }
    }
    Ok(())
}

/// Axis-aligned box the target must stay in (base frame, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    /// Lower corner.
    pub min: Vector3<f64>,
    /// Upper corner.
    pub max: Vector3<f64>,
}

impl Workspace {
    /// The box of `[control.safety]`.
    pub fn from_config(c: &SafetyConfig) -> Self {
        Workspace {
            min: Vector3::from(c.workspace_min),
            max: Vector3::from(c.workspace_max),
        }
    }
}

/// Checks a target position: finite and inside the workspace box.
pub fn check_target(position: &Vector3<f64>, workspace: &Workspace) -> Result<(), SafetyViolation> {
    for axis in 0..3 {
        let v = position[axis];
        if !v.is_finite() {
            return Err(SafetyViolation::NonFinite {
                what: "target",
                index: axis,
            });
        }
        if v < workspace.min[axis] || v > workspace.max[axis] {
            return Err(SafetyViolation::TargetOutsideWorkspace {
                axis,
                value: v,
                min: workspace.min[axis],
                max: workspace.max[axis],
            });
        }
    }
    Ok(())
}

/// Counters of what the torque stages changed, per joint.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SafetyCounters {
    /// Ticks the torque of each joint was clamped to its limit.
    pub torque_clamps: [u64; 7],
    /// Largest amount (Nm) each joint's torque exceeded its limit by.
    pub max_torque_excess: [f64; 7],
    /// Ticks the torque rate of each joint was limited.
    pub rate_limited: [u64; 7],
    /// Ticks with a non-finite desired torque.
    pub non_finite_torques: u64,
    /// Targets rejected (outside the workspace or non-finite).
    pub rejected_targets: u64,
}

/// Clamps each joint torque to `±limit`; counts what it changed.
pub fn clamp_torque(tau: &mut JointVector, limits: &JointVector, counters: &mut SafetyCounters) {
    for i in 0..7 {
        let excess = tau[i].abs() - limits[i];
        if excess > 0.0 {
            tau[i] = tau[i].clamp(-limits[i], limits[i]);
            counters.torque_clamps[i] += 1;
            counters.max_torque_excess[i] = counters.max_torque_excess[i].max(excess);
        }
    }
}

/// Limits each joint's change from `previous` to `±max_delta`; counts what it changed.
pub fn limit_rate(
    tau: &mut JointVector,
    previous: &JointVector,
    max_delta: f64,
    counters: &mut SafetyCounters,
) {
    for i in 0..7 {
        let lo = previous[i] - max_delta;
        let hi = previous[i] + max_delta;
        if tau[i] < lo || tau[i] > hi {
            tau[i] = tau[i].clamp(lo, hi);
            counters.rate_limited[i] += 1;
        }
    }
}

/// The torque stages, with the previous command they rate-limit against.
#[derive(Debug, Clone)]
pub struct CommandFilter {
    limits: JointVector,
    max_delta: f64,
    previous: JointVector,
    counters: SafetyCounters,
}

impl CommandFilter {
    /// Torque limits and rate from `[control.safety]`; the previous command starts at zero
    /// (the robot starts from rest).
    pub fn new(c: &SafetyConfig) -> Self {
        CommandFilter {
            limits: JointVector::from(c.torque_limits),
            max_delta: c.torque_rate_limit * PERIOD_S,
            previous: JointVector::zeros(),
            counters: SafetyCounters::default(),
        }
    }

    /// Filters one desired torque into the command to send. A non-finite desired torque
    /// is replaced by zero (then rate-limited: the command ramps down) and reported.
    pub fn filter(&mut self, desired: &JointVector) -> (JointVector, Option<SafetyViolation>) {
        let mut violation = None;
        let mut tau = *desired;
        if let Some(index) = tau.iter().position(|v| !v.is_finite()) {
            self.counters.non_finite_torques += 1;
            violation = Some(SafetyViolation::NonFinite {
                what: "torque",
                index,
            });
            tau = JointVector::zeros();
        }
        clamp_torque(&mut tau, &self.limits, &mut self.counters);
        limit_rate(&mut tau, &self.previous, self.max_delta, &mut self.counters);
        self.previous = tau;
        (tau, violation)
    }

    /// Rate-limits from zero again: after the robot's motion ended (a fault) and a new one
    /// starts, the robot's last commanded torque is zero.
    pub fn restart_from_zero(&mut self) {
        self.previous = JointVector::zeros();
    }

    /// The last command that left the filter.
    pub fn previous(&self) -> &JointVector {
        &self.previous
    }

    /// Counts a rejected target.
    pub fn count_rejected_target(&mut self) {
        self.counters.rejected_targets += 1;
    }

    /// What the stages changed so far.
    pub fn counters(&self) -> &SafetyCounters {
        &self.counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn state(q: [f64; 7], dq: [f64; 7]) -> RobotState {
        RobotState {
            q: JointVector::from(q),
            dq: JointVector::from(dq),
            tau_measured: JointVector::zeros(),
            time: Duration::ZERO,
        }
    }

    const READY: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

    #[test]
    fn state_checks_name_the_joint() {
        let l = JointLimits::panda();
        assert_eq!(check_state(&state(READY, [0.0; 7]), &l, 0.03, 0.9), Ok(()));
        let mut q = READY;
        q[3] = -0.08; // joint 4 upper limit −0.0698
        assert!(matches!(
            check_state(&state(q, [0.0; 7]), &l, 0.03, 0.9),
            Err(SafetyViolation::JointLimit { joint: 3, .. })
        ));
        let mut dq = [0.0; 7];
        dq[5] = -2.5; // 0.9 · 2.61 = 2.349
        assert!(matches!(
            check_state(&state(READY, dq), &l, 0.03, 0.9),
            Err(SafetyViolation::JointVelocity { joint: 5, .. })
        ));
        let mut q = READY;
        q[6] = f64::NAN;
        assert_eq!(
            check_state(&state(q, [0.0; 7]), &l, 0.03, 0.9),
            Err(SafetyViolation::NonFinite {
                what: "q",
                index: 6
            })
        );
    }

    #[test]
    fn targets_outside_the_box_are_named() {
        let w = Workspace::from_config(&SafetyConfig::default());
        assert_eq!(check_target(&Vector3::new(0.5, 0.0, 0.4), &w), Ok(()));
        let e = check_target(&Vector3::new(0.5, 0.0, -0.1), &w).unwrap_err();
        assert!(matches!(
            e,
            SafetyViolation::TargetOutsideWorkspace { axis: 2, .. }
        ));
        assert!(e.to_string().contains("target z = -0.100 m"), "{e}");
    }

    /// Table test of the rate limiter (as libfranka tests its limiter).
    #[test]
    fn rate_limit_table() {
        let cases: [(f64, f64, f64); 5] = [
            // (previous, desired, expected) with Δ = 1 Nm
            (0.0, 0.5, 0.5),
            (0.0, 5.0, 1.0),
            (0.0, -5.0, -1.0),
            (10.0, 8.0, 9.0),
            (-3.0, -3.2, -3.2),
        ];
        for (prev, desired, expected) in cases {
            let mut tau = JointVector::from_element(desired);
            let mut c = SafetyCounters::default();
            limit_rate(&mut tau, &JointVector::from_element(prev), 1.0, &mut c);
            assert!(
                (tau[0] - expected).abs() < 1e-12,
                "{prev} → {desired}: {}",
                tau[0]
            );
            assert_eq!(c.rate_limited[0], u64::from((desired - prev).abs() > 1.0));
        }
    }

    #[test]
    fn filter_clamps_records_excess_and_ramps() {
        let mut f = CommandFilter::new(&SafetyConfig::default());
        let desired = JointVector::from([100.0, 0.0, 0.0, 0.0, -20.0, 0.0, 0.0]);
        let mut last = JointVector::zeros();
        for _ in 0..200 {
            let (tau, v) = f.filter(&desired);
            assert!(v.is_none());
            assert!((tau - last).amax() <= 1.0 + 1e-12);
            last = tau;
        }
        assert_eq!(last[0], 87.0);
        assert_eq!(last[4], -12.0);
        assert!((f.counters().max_torque_excess[0] - 13.0).abs() < 1e-12);
        let (tau, v) = f.filter(&JointVector::from_element(f64::NAN));
        assert!(matches!(
            v,
            Some(SafetyViolation::NonFinite {
                what: "torque",
                index: 0
            })
        ));
        assert_eq!(tau[0], 86.0, "ramps towards zero by 1 Nm");
    }
}
