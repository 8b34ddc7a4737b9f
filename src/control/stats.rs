//! Loop statistics: a latency histogram kept inside the loop (allocated once,
//! `hdrhistogram` records without allocating) and the fixed-size summary the loop
//! publishes through a handoff for logging outside it.

use hdrhistogram::Histogram;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::impedance::{CartesianTarget, ImpedanceGains};
use super::safety::{SafetyCounters, SafetyViolation};

/// Percentiles of a latency distribution (µs).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LatencySummary {
    /// Samples recorded.
    pub count: u64,
    /// Median (µs).
    pub p50_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// 99.9th percentile (µs).
    pub p999_us: f64,
    /// Maximum (µs).
    pub max_us: f64,
}

/// Latency histogram in nanoseconds, 1 ns to 10 s, 3 significant digits.
pub struct LatencyHistogram {
    histogram: Option<Histogram<u64>>,
}

impl LatencyHistogram {
    /// Allocates the buckets (outside the loop).
    pub fn new() -> Self {
        LatencyHistogram {
            histogram: Histogram::new_with_bounds(1, 10_000_000_000, 3).ok(),
        }
    }

    /// Records one latency (ns), saturating at the upper bound. Never allocates.
    pub fn record(&mut self, ns: u64) {
        if let Some(h) = self.histogram.as_mut() {
            h.saturating_record(ns.max(1));
        }
    }

    /// Percentiles so far.
    pub fn summary(&self) -> LatencySummary {
        match &self.histogram {
            Some(h) if !h.is_empty() => LatencySummary {
                count: h.len(),
                p50_us: h.value_at_quantile(0.5) as f64 / 1e3,
                p99_us: h.value_at_quantile(0.99) as f64 / 1e3,
                p999_us: h.value_at_quantile(0.999) as f64 / 1e3,
                max_us: h.max() as f64 / 1e3,
            },
            _ => LatencySummary::default(),
        }
    }
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

/// What the loop is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LoopMode {
    /// Not started yet.
    #[default]
    Starting,
    /// Following Cartesian targets with the impedance law.
    Tracking,
    /// Braking the arm to rest after a fault or a stop request.
    Resting,
    /// Holding the arm still where it came to rest.
    Holding,
    /// Not commanding: the robot's motion ended on a driver fault (the robot holds itself);
    /// the loop waits for a recovery request (`graspd ctl recover`) or a stop.
    Faulted,
    /// The loop has ended.
    Stopped,
}

/// Why the loop left [`LoopMode::Tracking`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RestReason {
    /// A safety rule was violated.
    Safety(SafetyViolation),
    /// The driver returned an error (its kind).
    Driver(&'static str),
    /// A stop was requested (SIGTERM, end of a scenario).
    StopRequested,
    /// The planner asked for rest.
    Commanded,
}

/// The summary the loop publishes (fixed size, `Copy`: publishing never allocates).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoopStats {
    /// Ticks run.
    pub ticks: u64,
    /// Robot time of the last state (s).
    pub time_s: f64,
    /// Host time (`CLOCK_MONOTONIC`, s) at which that state was read: with `time_s` it
    /// maps host instants (camera capture times) to robot time exactly, also after a host
    /// stall in which the sim robot's clock stood still. 0 before the first read.
    pub host_time_s: f64,
    /// Deadlines missed in total.
    pub deadline_misses: u64,
    /// Longest run of consecutive misses.
    pub max_consecutive_misses: u32,
    /// Runs of `control.safety.max_consecutive_misses` misses that were reported as host
    /// stalls instead of bringing the arm to rest (sim robot in real time, policy `report`).
    pub host_stalls: u64,
    /// Driver errors seen.
    pub driver_errors: u64,
    /// Wake-up-to-command latency relative to the deadline (host pacing) or compute time.
    pub latency: LatencySummary,
    /// Compute time of a tick (read state → command sent).
    pub compute: LatencySummary,
    /// Current mode.
    pub mode: LoopMode,
    /// Why the loop went to rest, if it did.
    pub rest_reason: Option<RestReason>,
    /// Torque-stage counters.
    pub safety: SafetyCounters,
    /// Controlled frame position (m).
    pub position: [f64; 3],
    /// Controlled frame orientation (x, y, z, w).
    pub orientation: [f64; 4],
    /// The set-point last commanded (m, base frame; the impedance law's smoothing moves
    /// toward it): the "desired" pose of recordings.
    pub target_position: [f64; 3],
    /// Its orientation (x, y, z, w).
    pub target_orientation: [f64; 4],
    /// Distance of the frame from the commanded target (m).
    pub position_error_m: f64,
    /// Angle between the frame and the commanded orientation (rad).
    pub orientation_error_rad: f64,
    /// Joint positions (rad).
    pub q: [f64; 7],
    /// Joint velocities (rad/s).
    pub dq: [f64; 7],
    /// Last torque command (Nm).
    pub tau: [f64; 7],
    /// Sequence number of the last command taken from the planner.
    pub command_seq: u64,
    /// Followed trajectory points too far from the controlled target to take directly
    /// (approached through the target filter instead).
    pub follow_filtered: u64,
    /// Pose samples the tap channel had no room for.
    pub pose_samples_dropped: u64,
    /// The impedance gains in use this tick (ramping toward the configured ones).
    pub gains: ImpedanceGains,
    /// The reason of the last fault stop (kept after a recovery; `rest_reason` is cleared).
    pub last_fault: Option<RestReason>,
    /// Recovery requests the loop has answered (`graspd ctl recover`).
    pub recover_attempts: u64,
    /// Successful recoveries.
    pub recoveries: u64,
    /// Why the last recovery request was refused (`None` after a success).
    pub recover_refused: Option<&'static str>,
    /// The robot's `control_command_success_rate` (share of the last 100 commands it
    /// received), when the driver reports one.
    pub command_success_rate: Option<f64>,
    /// Lowest command success rate seen while commanding.
    pub command_success_min: Option<f64>,
    /// Ticks on which that rate was below `control.safety.warn_command_success_rate`.
    pub command_success_low_ticks: u64,
    /// Ticks whose compute time exceeded `control.realtime.compute_budget_us`.
    pub compute_over_budget: u64,
    /// `control.realtime.compute_budget_us`.
    pub compute_budget_us: u32,
}

/// The unit quaternion of an `[x, y, z, w]` array, the order the loop publishes
/// orientations in (nalgebra's constructor takes `w` first; this is the one place that
/// knows the order). Normalizes, so a slightly drifted sample stays a rotation.
pub fn unit_quaternion_xyzw(o: [f64; 4]) -> UnitQuaternion<f64> {
    let [x, y, z, w] = o;
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

impl LoopStats {
    /// Pose of the controlled frame as last published: position (m) and orientation.
    pub fn pose(&self) -> (Vector3<f64>, UnitQuaternion<f64>) {
        (
            Vector3::from(self.position),
            unit_quaternion_xyzw(self.orientation),
        )
    }

    /// The same pose as an isometry (base frame → controlled frame).
    pub fn isometry(&self) -> Isometry3<f64> {
        let (p, o) = self.pose();
        Isometry3::from_parts(Translation3::from(p), o)
    }

    /// A target at the published pose: holds the arm where it is, with `gains`
    /// (`None` = the configured ones).
    pub fn target_here(&self, gains: Option<ImpedanceGains>) -> CartesianTarget {
        let (position, orientation) = self.pose();
        CartesianTarget {
            position,
            orientation,
            gains,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn published_orientation_is_read_in_xyzw_order() {
        // 90° about z: (x, y, z, w) = (0, 0, sin 45°, cos 45°).
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let stats = LoopStats {
            position: [0.1, 0.2, 0.3],
            orientation: [0.0, 0.0, h, h],
            ..LoopStats::default()
        };
        let (p, o) = stats.pose();
        assert_eq!(p, Vector3::new(0.1, 0.2, 0.3));
        let x_axis = o * Vector3::x();
        assert!((x_axis - Vector3::y()).norm() < 1e-12, "{x_axis}");
        let iso = stats.isometry();
        assert!(
            (iso * nalgebra::Point3::origin() - nalgebra::Point3::new(0.1, 0.2, 0.3)).norm()
                < 1e-12
        );
        let t = stats.target_here(None);
        assert_eq!((t.position, t.orientation, t.gains), (p, o, None));
    }
}
