//! Validation of a parsed configuration: finite, positive, inside the Panda's limits.

use super::Config;
use crate::bounds::Bounds;
use crate::model::{JointLimits, PANDA_TORQUE_RATE_LIMIT};
use crate::problem::ConfigProblem;

fn problem(key: &str, message: String) -> Result<(), ConfigProblem> {
    Err(ConfigProblem::new(key, message))
}

fn positive(key: &str, v: f64) -> Result<(), ConfigProblem> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        problem(key, format!("is {v}; must be a finite number > 0"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), ConfigProblem> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        problem(key, format!("is {v}; must be a finite number >= 0"))
    }
}

fn in_range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigProblem> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        problem(key, format!("is {v}; allowed: {lo} to {hi}"))
    }
}

fn bounded(key: &str, v: f64, bounds: &Bounds) -> Result<(), ConfigProblem> {
    match bounds.config_message(v) {
        Some(message) => problem(key, message),
        None => Ok(()),
    }
}

/// Checks every value; returns the first problem.
pub(super) fn validate(c: &Config) -> Result<(), ConfigProblem> {
    let limits = JointLimits::panda();
    validate_home(&c.robot.home_q, &limits)?;
    validate_impedance(&c.control.impedance)?;
    validate_safety(&c.control.safety, &limits)?;
    validate_realtime(&c.control.realtime)?;
    validate_sim(&c.sim)?;
    bounded(
        "service.stats_interval_s",
        c.service.stats_interval_s,
        &crate::config::ServiceConfig::STATS_INTERVAL_S,
    )?;

    c.teach.check()?;
    c.motion.check()?;
    crate::vision::config::validate(&c.cameras, &c.capture, &c.localization, &c.detector)?;
    c.world.check()?;
    c.tasks.check()?;
    validate_franka(&c.robot.franka)?;
    validate_gripper(&c.gripper)?;
    c.tracking.validate()?;
    crate::pipeline::config::validate_threads(&c.threads)
        .and_then(|()| crate::pipeline::config::validate_pipeline(&c.pipeline))?;
    Ok(())
}

/// `robot.home_q`: inside the Panda's joint limits.
fn validate_home(home_q: &[f64; 7], limits: &JointLimits) -> Result<(), ConfigProblem> {
    for (i, &q) in home_q.iter().enumerate() {
        in_range(
            &format!("robot.home_q[{i}]"),
            q,
            limits.q_min[i],
            limits.q_max[i],
        )?;
    }
    Ok(())
}

/// `[control.impedance]`: gains in the ranges of the Panda's Cartesian impedance.
fn validate_impedance(imp: &crate::control::ImpedanceConfig) -> Result<(), ConfigProblem> {
    positive(
        "control.impedance.translational_stiffness",
        imp.translational_stiffness,
    )?;
    in_range(
        "control.impedance.translational_stiffness",
        imp.translational_stiffness,
        0.0,
        3000.0,
    )?;
    positive(
        "control.impedance.rotational_stiffness",
        imp.rotational_stiffness,
    )?;
    in_range(
        "control.impedance.rotational_stiffness",
        imp.rotational_stiffness,
        0.0,
        300.0,
    )?;
    positive(
        "control.impedance.translational_damping",
        imp.translational_damping,
    )?;
    in_range(
        "control.impedance.translational_damping",
        imp.translational_damping,
        0.0,
        200.0,
    )?;
    positive(
        "control.impedance.rotational_damping",
        imp.rotational_damping,
    )?;
    in_range(
        "control.impedance.rotational_damping",
        imp.rotational_damping,
        0.0,
        60.0,
    )?;
    non_negative(
        "control.impedance.nullspace_stiffness",
        imp.nullspace_stiffness,
    )?;
    in_range(
        "control.impedance.nullspace_stiffness",
        imp.nullspace_stiffness,
        0.0,
        100.0,
    )?;
    if !(imp.target_smoothing > 0.0 && imp.target_smoothing <= 1.0) {
        problem(
            "control.impedance.target_smoothing",
            format!(
                "is {}; must be in (0, 1] (fraction per 1 ms tick)",
                imp.target_smoothing
            ),
        )?;
    }
    Ok(())
}

/// `[control.safety]`: limits within the Panda's, a workspace box, the rest controller.
fn validate_safety(
    s: &crate::control::SafetyConfig,
    limits: &JointLimits,
) -> Result<(), ConfigProblem> {
    for (i, &t) in s.torque_limits.iter().enumerate() {
        let key = format!("control.safety.torque_limits[{i}]");
        positive(&key, t)?;
        if t > limits.tau_max[i] {
            problem(
                &key,
                format!(
                    "is {t} Nm; the Panda allows at most {} Nm on joint {}",
                    limits.tau_max[i],
                    i + 1
                ),
            )?;
        }
    }
    positive("control.safety.torque_rate_limit", s.torque_rate_limit)?;
    if s.torque_rate_limit > PANDA_TORQUE_RATE_LIMIT {
        problem(
            "control.safety.torque_rate_limit",
            format!(
                "is {} Nm/s; the Panda allows at most {PANDA_TORQUE_RATE_LIMIT} Nm/s",
                s.torque_rate_limit
            ),
        )?;
    }
    in_range(
        "control.safety.joint_limit_margin",
        s.joint_limit_margin,
        0.0,
        0.3,
    )?;
    if !(s.velocity_limit_fraction > 0.0 && s.velocity_limit_fraction <= 1.0) {
        problem(
            "control.safety.velocity_limit_fraction",
            format!("is {}; must be in (0, 1]", s.velocity_limit_fraction),
        )?;
    }
    for i in 0..3 {
        let (lo, hi) = (s.workspace_min[i], s.workspace_max[i]);
        in_range(&format!("control.safety.workspace_min[{i}]"), lo, -1.0, 1.5)?;
        in_range(&format!("control.safety.workspace_max[{i}]"), hi, -1.0, 1.5)?;
        if lo >= hi {
            problem(
                &format!("control.safety.workspace_max[{i}]"),
                format!("is {hi}; must be greater than workspace_min[{i}] = {lo}"),
            )?;
        }
    }
    if s.max_consecutive_misses == 0 {
        problem(
            "control.safety.max_consecutive_misses",
            "is 0; must be at least 1".into(),
        )?;
    }
    in_range(
        "control.safety.min_command_success_rate",
        s.min_command_success_rate,
        0.0,
        1.0,
    )?;
    in_range(
        "control.safety.warn_command_success_rate",
        s.warn_command_success_rate,
        s.min_command_success_rate,
        1.0,
    )?;
    positive("control.safety.rest_damping", s.rest_damping)?;
    in_range("control.safety.rest_damping", s.rest_damping, 0.0, 100.0)?;
    non_negative("control.safety.rest_stiffness", s.rest_stiffness)?;
    in_range(
        "control.safety.rest_stiffness",
        s.rest_stiffness,
        0.0,
        500.0,
    )?;
    Ok(())
}

/// `[control.realtime]`: priority, spin, miss threshold and compute budget.
fn validate_realtime(rt: &crate::control::RealtimeConfig) -> Result<(), ConfigProblem> {
    if !(1..=99).contains(&rt.priority) {
        problem(
            "control.realtime.priority",
            format!("is {}; SCHED_FIFO priorities are 1 to 99", rt.priority),
        )?;
    }
    if rt.spin_us > 900 {
        problem(
            "control.realtime.spin_us",
            format!("is {}; allowed 0 to 900 µs of a 1000 µs period", rt.spin_us),
        )?;
    }
    if !(100..=100_000).contains(&rt.miss_threshold_us) {
        problem(
            "control.realtime.miss_threshold_us",
            format!("is {}; allowed 100 to 100000 µs", rt.miss_threshold_us),
        )?;
    }
    if !(1..=1000).contains(&rt.compute_budget_us) {
        problem(
            "control.realtime.compute_budget_us",
            format!("is {}; allowed 1 to 1000 µs", rt.compute_budget_us),
        )?;
    }
    Ok(())
}

/// `[sim]`: friction, noise and the scripted faults.
fn validate_sim(sim: &crate::robot::SimConfig) -> Result<(), ConfigProblem> {
    for (i, &f) in sim.viscous_friction.iter().enumerate() {
        non_negative(&format!("sim.viscous_friction[{i}]"), f)?;
    }
    in_range("sim.joint_noise_std", sim.joint_noise_std, 0.0, 0.01)?;
    in_range("sim.torque_noise_std", sim.torque_noise_std, 0.0, 5.0)?;
    let faults = &sim.faults;
    if let Some(t) = faults.driver_fault_at_s {
        non_negative("sim.faults.driver_fault_at_s", t)?;
    }
    non_negative(
        "sim.faults.driver_fault_persists_s",
        faults.driver_fault_persists_s,
    )?;
    if let Some(t) = faults.non_finite_state_at_s {
        non_negative("sim.faults.non_finite_state_at_s", t)?;
    }
    Ok(())
}

/// `[robot.franka]`: reachable address, filter and tolerances in sane ranges.
fn validate_franka(f: &crate::robot::FrankaConfig) -> Result<(), ConfigProblem> {
    if f.address.trim().is_empty() || f.address.chars().any(char::is_whitespace) {
        problem(
            "robot.franka.address",
            format!(
                "is {:?}; give the control box's IP address or host name, e.g. \"172.16.0.2\"",
                f.address
            ),
        )?;
    }
    in_range(
        "robot.franka.lowpass_cutoff_hz",
        f.lowpass_cutoff_hz,
        1.0,
        1000.0,
    )?;
    positive("robot.franka.model_mass_tolerance", f.model_mass_tolerance)?;
    positive(
        "robot.franka.model_torque_tolerance",
        f.model_torque_tolerance,
    )?;
    positive(
        "robot.franka.model_jacobian_tolerance",
        f.model_jacobian_tolerance,
    )?;
    f.collision.check()
}

/// `[gripper]`: times, Franka Hand limits, qb SoftHand serial settings.
fn validate_gripper(g: &crate::gripper::GripperConfig) -> Result<(), ConfigProblem> {
    g.sim.check()?;
    in_range("gripper.closing_time_s", g.closing_time_s, 0.01, 10.0)?;
    in_range("gripper.opening_time_s", g.opening_time_s, 0.01, 10.0)?;
    let h = &g.franka;
    if let Some(a) = &h.address
        && (a.trim().is_empty() || a.chars().any(char::is_whitespace))
    {
        problem(
            "gripper.franka.address",
            format!(
                "is {a:?}; give the robot's IP address, or remove the key to use robot.franka.address"
            ),
        )?;
    }
    in_range("gripper.franka.speed_mps", h.speed_mps, 0.001, 0.1)?;
    in_range("gripper.franka.force_n", h.force_n, 1.0, 70.0)?;
    in_range(
        "gripper.franka.epsilon_inner_m",
        h.epsilon_inner_m,
        0.0,
        0.08,
    )?;
    in_range(
        "gripper.franka.epsilon_outer_m",
        h.epsilon_outer_m,
        0.0,
        0.08,
    )?;
    if let Some(w) = h.grasp_width_m {
        in_range("gripper.franka.grasp_width_m", w, 0.0, 0.08)?;
        if w <= h.epsilon_inner_m {
            problem(
                "gripper.franka.grasp_width_m",
                format!(
                    "is {w} m; must be above epsilon_inner_m = {} m, or fully closed fingers \
                     (a grasp on nothing) would count as holding",
                    h.epsilon_inner_m
                ),
            )?;
        }
    }
    let q = &g.qb_softhand;
    if q.port.trim().is_empty() {
        problem(
            "gripper.qb_softhand.port",
            "is empty; give the serial device, e.g. \"/dev/ttyUSB0\"".into(),
        )?;
    }
    if !(9600..=4_000_000).contains(&q.baud_rate) {
        problem(
            "gripper.qb_softhand.baud_rate",
            format!(
                "is {}; qbrobotics' devices use 2000000 or 460800",
                q.baud_rate
            ),
        )?;
    }
    if q.device_id == 0 || q.device_id == 255 {
        problem(
            "gripper.qb_softhand.device_id",
            format!(
                "is {}; allowed 1 to 254 (0 is the broadcast id)",
                q.device_id
            ),
        )?;
    }
    if let Some(limit) = q.current_limit_ma
        && !(1..=3000).contains(&limit)
    {
        problem(
            "gripper.qb_softhand.current_limit_ma",
            format!("is {limit} mA; allowed 1 to 3000 mA (check the hand's datasheet)"),
        )?;
    }
    if q.open_position == q.close_position {
        problem(
            "gripper.qb_softhand.close_position",
            format!(
                "is {}, the same as open_position; the two must differ",
                q.close_position
            ),
        )?;
    }
    if !(1..=5000).contains(&q.reply_timeout_ms) {
        problem(
            "gripper.qb_softhand.reply_timeout_ms",
            format!("is {}; allowed 1 to 5000 ms", q.reply_timeout_ms),
        )?;
    }
    if q.holding_current_ma <= 0 {
        problem(
            "gripper.qb_softhand.holding_current_ma",
            format!("is {} mA; must be > 0", q.holding_current_ma),
        )?;
    }
    if q.moving_threshold < 0 {
        problem(
            "gripper.qb_softhand.moving_threshold",
            format!("is {}; must be >= 0 ticks", q.moving_threshold),
        )?;
    }
    Ok(())
}
