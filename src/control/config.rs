//! The `[control]` section: the impedance gains of paper A §3.4 (eq. 15), the safety
//! limits every command passes, and the loop thread's real-time settings. Defaults are
//! the papers' values and the Panda's datasheet limits.

use serde::{Deserialize, Serialize};

/// `[control]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Impedance law gains.
    pub impedance: ImpedanceConfig,
    /// Limits applied to every command.
    pub safety: SafetyConfig,
    /// Thread placement and scheduling of the loop.
    pub realtime: RealtimeConfig,
}

/// `[control.impedance]`: paper A eq. 15 with a null-space posture term.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImpedanceConfig {
    /// Kt, translational stiffness (N/m). Paper A: 525.
    pub translational_stiffness: f64,
    /// Kr, rotational stiffness (Nm/rad). Paper A: 52.5.
    pub rotational_stiffness: f64,
    /// Bt, translational damping (Ns/m). Paper A: 35.
    pub translational_damping: f64,
    /// Br, rotational damping (Nms/rad). Paper A: 11.
    pub rotational_damping: f64,
    /// Null-space posture stiffness (Nm/rad); damping is 2·√k.
    pub nullspace_stiffness: f64,
    /// Fraction of the way the internal target and gains move towards the commanded
    /// ones each tick (first-order filter, 0 < a ≤ 1). franka_ros uses 0.005.
    pub target_smoothing: f64,
}

impl Default for ImpedanceConfig {
    fn default() -> Self {
        ImpedanceConfig {
            translational_stiffness: 525.0,
            rotational_stiffness: 52.5,
            translational_damping: 35.0,
            rotational_damping: 11.0,
            nullspace_stiffness: 10.0,
            target_smoothing: 0.005,
        }
    }
}

/// `[control.safety]`: the layers every command passes before the driver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Joint torque limits (Nm); at most the Panda's 87/87/87/87/12/12/12.
    pub torque_limits: [f64; 7],
    /// Torque rate limit (Nm/s); at most the Panda's 1000.
    pub torque_rate_limit: f64,
    /// Distance from a joint limit (rad) at which the guard stops the arm.
    pub joint_limit_margin: f64,
    /// Fraction of the Panda's joint velocity limits at which the guard stops the arm.
    pub velocity_limit_fraction: f64,
    /// Lower corner of the box the target must stay in (m, base frame).
    pub workspace_min: [f64; 3],
    /// Upper corner of that box (m, base frame).
    pub workspace_max: [f64; 3],
    /// Consecutive missed deadlines after which the loop brings the arm to rest. The
    /// default, 20, is what the Panda itself tolerates: the Franka Control Interface stops
    /// the robot with the reflex `communication_constraints_violation` when it has not
    /// received a command for 20 consecutive 1 ms cycles (Franka Robotics, FCI
    /// documentation, "Troubleshooting: Motion stopped due to discontinuities or
    /// communication_constraints_violation"; restated in Polymetis' troubleshooting guide).
    pub max_consecutive_misses: u32,
    /// What a run of `max_consecutive_misses` does when the robot is simulated in real time
    /// (`robot.backend = "sim"`): its physics advances one period per tick, so a late tick
    /// only pauses the simulated arm with the host (a host stall, no lost command).
    /// `report` (default) counts and logs the stall and keeps going; `rest` treats it like
    /// the real robot's missed deadlines and brings the arm to rest.
    pub sim_missed_deadlines: SimMissPolicy,
    /// Joint damping (Nms/rad) of the controller that brings the arm to rest.
    pub rest_damping: f64,
    /// Joint stiffness (Nm/rad) holding the rest posture once still.
    pub rest_stiffness: f64,
    /// The status warns while the robot's `control_command_success_rate` (share of the last
    /// 100 commands it received) is below this: 0.95 = 5 of 100 commands lost.
    pub warn_command_success_rate: f64,
    /// The loop brings the arm to rest when that rate falls below this: 0.8 = 20 of the
    /// last 100 commands lost, the count at which the Panda itself stops when they are
    /// consecutive (`communication_constraints_violation`), so our stop comes first.
    pub min_command_success_rate: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            torque_limits: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
            torque_rate_limit: 1000.0,
            joint_limit_margin: 0.03,
            velocity_limit_fraction: 0.9,
            workspace_min: [-0.2, -0.8, 0.0],
            workspace_max: [0.9, 0.8, 1.0],
            max_consecutive_misses: 20,
            sim_missed_deadlines: SimMissPolicy::Report,
            rest_damping: 10.0,
            rest_stiffness: 40.0,
            warn_command_success_rate: 0.95,
            min_command_success_rate: 0.8,
        }
    }
}

/// `control.safety.sim_missed_deadlines`: how the loop treats a run of missed deadlines
/// with a robot whose clock advances only with the loop's ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SimMissPolicy {
    /// Count the host stall (`LoopStats::host_stalls`), log it, keep going.
    #[default]
    Report,
    /// Bring the arm to rest, as with the real robot.
    Rest,
}

/// `[control.realtime]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// CPU core the loop thread is pinned to; absent = not pinned.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub core: Option<usize>,
    /// SCHED_FIFO priority (1–99).
    pub priority: u8,
    /// Refuse to start when real-time scheduling or memory locking is not permitted.
    pub require_realtime: bool,
    /// Lock the process's memory (mlockall) before the loop starts.
    pub lock_memory: bool,
    /// Spin this long (µs) before each deadline instead of sleeping (better wake-up latency).
    pub spin_us: u32,
    /// A tick whose work ends later than this after its deadline (µs) counts as missed.
    pub miss_threshold_us: u32,
    /// Compute budget of one tick (µs, read state → command out) reported against: with
    /// the real robot the network round trip and the robot's own cycle share the 1 ms, so
    /// Franka's limit leaves about 300 µs for the controller (issue 18).
    pub compute_budget_us: u32,
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        RealtimeConfig {
            core: None,
            priority: 80,
            require_realtime: false,
            lock_memory: true,
            spin_us: 200,
            miss_threshold_us: 1000,
            compute_budget_us: 300,
        }
    }
}
