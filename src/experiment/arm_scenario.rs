//! Arm-only scenarios on the simulated robot: `hold` (keep the start pose) and
//! `step` (at t = 0.5 s the target jumps 10 cm along +x and 30° about the base z
//! axis). They measure what the impedance loop does: tracking error, settling time
//! (last time the error was above 1 mm or 0.01 rad, after the step) and loop statistics.
//!
//! With a virtual clock the loop is stepped tick by tick in this thread, so a run is
//! deterministic for a seed; with real-time pacing the loop runs on its own
//! (real-time) thread and this thread samples its published statistics.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use crate::assembly::{SimArm, sim_robot};
use crate::config::{Config, SimPacing};
use crate::control::realtime::{RealtimeError, spawn_control_thread};
use crate::control::stats::unit_quaternion_xyzw;
use crate::control::{CartesianTarget, ControlCommand, ControlLoop, LoopError, LoopStats};
use crate::model::{JointVector, PandaModel};
use crate::robot::Pacing;

/// Settling tolerance on position (m).
pub const SETTLE_POSITION_M: f64 = 0.001;
/// Settling tolerance on orientation (rad).
pub const SETTLE_ORIENTATION_RAD: f64 = 0.01;
/// Time of the step (s).
pub const STEP_AT_S: f64 = 0.5;

/// Which arm-only scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ArmScenario {
    /// Hold the start pose.
    Hold,
    /// Step the target 10 cm and 30°.
    Step,
}

/// What a scenario measured.
#[derive(Debug, Clone, Serialize)]
pub struct ArmScenarioReport {
    /// The scenario.
    pub scenario: ArmScenario,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Position error at the end (m).
    pub final_position_error_m: f64,
    /// Orientation error at the end (rad).
    pub final_orientation_error_rad: f64,
    /// Largest position error after the step (or over the run, for hold) (m).
    pub max_position_error_m: f64,
    /// Time from the step until the error stayed inside 1 mm / 0.01 rad (s); `None` if never.
    pub settling_time_s: Option<f64>,
    /// Ticks run.
    pub ticks: u64,
    /// Missed deadlines.
    pub deadline_misses: u64,
    /// Loop latency p50 / p99 / max (µs).
    pub latency_us: [f64; 3],
    /// Compute time per tick p50 / p99 / max (µs).
    pub compute_us: [f64; 3],
    /// Torque clamp events, all joints.
    pub torque_clamps: u64,
    /// Rate-limit events, all joints.
    pub rate_limited: u64,
    /// Loop mode at the end (`Tracking` unless something went wrong).
    pub final_mode: String,
    /// Why the loop rested, if it did.
    pub rest_reason: Option<String>,
}

/// Errors running a scenario.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The loop could not start.
    #[error(transparent)]
    Loop(#[from] LoopError),
    /// Real-time was required and is not available.
    #[error(transparent)]
    Realtime(#[from] RealtimeError),
    /// The loop thread could not be started or crashed.
    #[error("control thread failed: {0}")]
    Thread(String),
}

struct Trace {
    after_step: bool,
    last_unsettled: Option<f64>,
    max_error: f64,
}

impl Trace {
    fn sample(&mut self, t: f64, s: &LoopStats, scenario: ArmScenario) {
        let measuring = scenario == ArmScenario::Hold || t >= STEP_AT_S;
        if !measuring {
            return;
        }
        self.after_step = true;
        self.max_error = self.max_error.max(s.position_error_m);
        if s.position_error_m > SETTLE_POSITION_M
            || s.orientation_error_rad > SETTLE_ORIENTATION_RAD
        {
            self.last_unsettled = Some(t);
        }
    }
}

fn step_target(start: &nalgebra::Isometry3<f64>) -> CartesianTarget {
    CartesianTarget {
        position: start.translation.vector + Vector3::new(0.10, 0.0, 0.0),
        orientation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians())
            * start.rotation,
        gains: None,
    }
}

/// Runs `scenario` for `duration_s` simulated seconds on the sim robot of `config`.
pub fn run_arm_scenario(
    config: &Config,
    model: PandaModel,
    scenario: ArmScenario,
    duration_s: f64,
) -> Result<ArmScenarioReport, ScenarioError> {
    let home = JointVector::from(config.robot.home_q);
    let start_pose = model.pose(&home, config.robot.frame);
    let robot = sim_robot(config, &model, SimArm::default());
    let (mut control, mut link) = ControlLoop::new(&config.control, &config.robot, model, robot)?;
    let total_ticks = (duration_s * 1000.0).round() as u64;
    let step_tick = (STEP_AT_S * 1000.0) as u64;
    let mut trace = Trace {
        after_step: false,
        last_unsettled: None,
        max_error: 0.0,
    };
    let stop = AtomicBool::new(false);

    let stats = match config.sim.pacing {
        SimPacing::Virtual => {
            for tick in 0..total_ticks {
                if scenario == ArmScenario::Step && tick == step_tick {
                    link.send(ControlCommand::Track(step_target(&start_pose)));
                }
                control.run(&stop, Some(1));
                let s = *control.stats();
                trace.sample(s.time_s, &s, scenario);
            }
            *control.stats()
        }
        SimPacing::Realtime => {
            let stop = Arc::new(AtomicBool::new(false));
            let handle = spawn_control_thread(
                &config.control.realtime,
                control,
                Arc::clone(&stop),
                Some(total_ticks),
            )
            .map_err(|e| ScenarioError::Thread(e.to_string()))?;
            let mut sent = false;
            let mut last = LoopStats::default();
            while !handle.is_finished() {
                let s = link.stats();
                if scenario == ArmScenario::Step && !sent && s.time_s >= STEP_AT_S {
                    link.send(ControlCommand::Track(step_target(&start_pose)));
                    sent = true;
                }
                if s.ticks != last.ticks {
                    trace.sample(s.time_s, &s, scenario);
                    last = s;
                }
                std::thread::sleep(Duration::from_micros(500));
            }
            handle
                .join()
                .map_err(|_| ScenarioError::Thread("control thread panicked".into()))??;
            stop.store(true, Ordering::Relaxed);
            link.stats()
        }
    };

    let settling_time_s = if !trace.after_step {
        None
    } else {
        let start = if scenario == ArmScenario::Hold {
            0.0
        } else {
            STEP_AT_S
        };
        match trace.last_unsettled {
            None => Some(0.0),
            Some(t) if t + 0.0015 < stats.time_s => Some(t - start + 0.001),
            Some(_) => None,
        }
    };
    Ok(ArmScenarioReport {
        scenario,
        duration_s: stats.time_s,
        final_position_error_m: stats.position_error_m,
        final_orientation_error_rad: stats.orientation_error_rad,
        max_position_error_m: trace.max_error,
        settling_time_s,
        ticks: stats.ticks,
        deadline_misses: stats.deadline_misses,
        latency_us: [
            stats.latency.p50_us,
            stats.latency.p99_us,
            stats.latency.max_us,
        ],
        compute_us: [
            stats.compute.p50_us,
            stats.compute.p99_us,
            stats.compute.max_us,
        ],
        torque_clamps: stats.safety.torque_clamps.iter().sum(),
        rate_limited: stats.safety.rate_limited.iter().sum(),
        final_mode: format!("{:?}", stats.mode),
        rest_reason: stats.rest_reason.map(|r| format!("{r:?}")),
    })
}

/// What following a DMP rollout measured.
#[derive(Debug, Clone, Serialize)]
pub struct FollowReport {
    /// Samples of the rollout followed.
    pub samples: usize,
    /// Rollout duration (s).
    pub duration_s: f64,
    /// RMS distance between the TCP and the rollout at the same time (m).
    pub rms_tracking_error_m: f64,
    /// Largest such distance (m).
    pub max_tracking_error_m: f64,
    /// Largest angle between the TCP's and the rollout's orientation (rad).
    pub max_orientation_error_rad: f64,
    /// Distance to the rollout's goal [`SETTLE_AFTER_S`] after its end (m).
    pub final_goal_error_m: f64,
    /// Angle to the goal orientation then (rad).
    pub final_goal_error_rad: f64,
    /// Loop mode at the end.
    pub final_mode: String,
    /// Why the loop rested, if it did.
    pub rest_reason: Option<String>,
}

/// Time the arm holds before the rollout starts (s).
pub const FOLLOW_START_S: f64 = 0.2;
/// Time the arm keeps tracking the final pose after the rollout ends (s).
pub const SETTLE_AFTER_S: f64 = 3.0;

/// Learns a DMP from `demo`, rolls it out in the difference mode (paper A eq. 24) from
/// the arm's start pose, and streams it to the loop on the virtual clock, measuring how
/// closely the impedance-controlled arm follows it.
pub fn run_follow_scenario(
    config: &Config,
    model: PandaModel,
    demo: &crate::motion::demo::Demonstration,
) -> Result<FollowReport, FollowError> {
    use crate::motion::{CartesianDmp, Goal, Pose, RolloutSpec};
    let home = JointVector::from(config.robot.home_q);
    let start = model.pose(&home, config.robot.frame);
    let dmp = CartesianDmp::learn(demo, &config.motion)
        .map_err(|e| FollowError::Motion(e.to_string()))?;
    let spec = RolloutSpec {
        start: Pose::new(start.translation.vector, start.rotation),
        goal: Goal::Difference,
        duration_s: None,
        dt_s: 0.001,
    };
    let trajectory = dmp
        .rollout(&spec)
        .map_err(|e| FollowError::Motion(e.to_string()))?;
    let s = &config.control.safety;
    if let Some((k, v)) = trajectory.first_outside(&s.workspace_min, &s.workspace_max) {
        return Err(FollowError::Motion(format!(
            "the rollout leaves the workspace box at sample {k} (coordinate {v:.3} m); \
             see control.safety.workspace_min/max"
        )));
    }
    let virtual_clock = SimArm {
        pacing: Some(Pacing::Virtual),
        seed: None,
    };
    let robot = sim_robot(config, &model, virtual_clock);
    let (mut control, mut link) = ControlLoop::new(&config.control, &config.robot, model, robot)?;
    let stop = AtomicBool::new(false);
    let duration = trajectory.duration();
    let total = ((FOLLOW_START_S + duration + SETTLE_AFTER_S) * 1000.0).round() as u64;
    let (mut sum_sq, mut n, mut max_e, mut max_r) = (0.0, 0usize, 0.0f64, 0.0f64);
    for _ in 0..total {
        let now = control.stats().time_s + 0.001 * f64::from(u8::from(control.stats().ticks > 0));
        let t = now - FOLLOW_START_S;
        if t >= 0.0 {
            link.send(ControlCommand::Follow(
                crate::plan::stream::trajectory_point(&trajectory, t, now, None),
            ));
        }
        control.run(&stop, Some(1));
        let st = control.stats();
        let t_state = st.time_s - FOLLOW_START_S;
        if (0.0..=duration).contains(&t_state) {
            let (p, q) = trajectory.sample(t_state);
            let e = (Vector3::from(st.position) - p).norm();
            let o = unit_quaternion_xyzw(st.orientation);
            sum_sq += e * e;
            n += 1;
            max_e = max_e.max(e);
            max_r = max_r.max(o.angle_to(&q));
        }
    }
    let st = *control.stats();
    let goal = trajectory.goal();
    let o = unit_quaternion_xyzw(st.orientation);
    Ok(FollowReport {
        samples: trajectory.len(),
        duration_s: duration,
        rms_tracking_error_m: if n > 0 {
            (sum_sq / n as f64).sqrt()
        } else {
            0.0
        },
        max_tracking_error_m: max_e,
        max_orientation_error_rad: max_r,
        final_goal_error_m: (Vector3::from(st.position) - goal.position).norm(),
        final_goal_error_rad: o.angle_to(&goal.orientation),
        final_mode: format!("{:?}", st.mode),
        rest_reason: st.rest_reason.map(|r| format!("{r:?}")),
    })
}

/// Errors of the follow scenario.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FollowError {
    /// The loop could not start.
    #[error(transparent)]
    Loop(#[from] LoopError),
    /// Learning or rolling out the DMP failed.
    #[error("{0}")]
    Motion(String),
}
