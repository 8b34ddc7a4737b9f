//! Streaming a precomputed Cartesian trajectory to the 1 kHz loop.
//!
//! The planner samples the trajectory at the robot's time and sends
//! [`TrajectoryPoint`]s (pose + twist) through the loop's wait-free handoff; the loop
//! extrapolates between points with the twist, so the planner need not run at 1 kHz.
//! The twist is the central difference over ±1 ms of the trajectory:
//! `v = (p(t+h) − p(t−h)) / 2h`, `ω = log(Q(t+h) Q(t−h)⁻¹) / 2h`, and the
//! accelerations are the central differences of those over ±`h` again.

use nalgebra::Vector3;

use crate::control::{CartesianTarget, ImpedanceGains, TrajectoryPoint};
use crate::motion::rollout::CartesianTrajectory;

/// Finite-difference step (s).
const H: f64 = 0.001;

/// The point of `trajectory` at its own time `t` (s since its start), stamped with the
/// robot time `robot_time_s` it is for.
pub fn trajectory_point(
    trajectory: &CartesianTrajectory,
    t: f64,
    robot_time_s: f64,
    gains: Option<ImpedanceGains>,
) -> TrajectoryPoint {
    let (p, q) = trajectory.sample(t);
    let (linear_velocity, angular_velocity) = twist_at(trajectory, t);
    let (v0, w0) = twist_at(trajectory, t - H);
    let (v1, w1) = twist_at(trajectory, t + H);
    let end = trajectory.duration();
    let span = (t + H).min(end) - (t - H).max(0.0);
    let (linear_acceleration, angular_acceleration) = if span > 0.0 {
        ((v1 - v0) / span, (w1 - w0) / span)
    } else {
        (Vector3::zeros(), Vector3::zeros())
    };
    TrajectoryPoint {
        target: CartesianTarget {
            position: p,
            orientation: q,
            gains,
        },
        linear_velocity,
        angular_velocity,
        linear_acceleration,
        angular_acceleration,
        time_s: robot_time_s,
    }
}

/// Central-difference twist at `t` (one-sided at the ends, zero outside the trajectory).
fn twist_at(trajectory: &CartesianTrajectory, t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let end = trajectory.duration();
    let (t0, t1) = ((t - H).max(0.0), (t + H).min(end));
    if t1 > t0 {
        let (p0, q0) = trajectory.sample(t0);
        let (p1, q1) = trajectory.sample(t1);
        let dq = q1 * q0.inverse();
        ((p1 - p0) / (t1 - t0), dq.scaled_axis() / (t1 - t0))
    } else {
        (Vector3::zeros(), Vector3::zeros())
    }
}
