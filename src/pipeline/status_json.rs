//! The state `graspd ctl status` returns: one JSON object built from a
//! [`PipelineSnapshot`] (field names are part of the control socket's contract).
//!
//! ```text
//! loop      mode, ticks, deadline misses, latency and compute percentiles (µs) against the
//!           compute budget, driver errors, lost-command rate, live gains in use
//! tcp       position (m) and orientation (x, y, z, w) of the controlled frame, base frame
//! joints    q (rad), dq (rad/s)
//! gripper   opening (0 closed … 1 open), moving, holding — null before the first report
//! task      status (waiting/running/done/aborted), step, paused, pause_pending, fault
//! objects   the tracker's filter, the classes tracked, the target handed to the planner
//! last_stop the reason of the last fault stop, its exit code, whether it is outstanding,
//!           recoveries, and why the last recovery was refused
//! ```

use serde_json::{Value, json};

use super::planner::fault_reason;
use super::status::PipelineSnapshot;
use crate::control::stats::LatencySummary;
use crate::object::ObjectClass;
use crate::plan::task::TaskStatus;
use crate::service::exit_code;

fn percentiles(l: &LatencySummary) -> Value {
    json!({"p50": l.p50_us, "p99": l.p99_us, "p999": l.p999_us, "max": l.max_us})
}

/// The `status` object of a snapshot.
pub fn status_json(s: &PipelineSnapshot) -> Value {
    let l = &s.loop_stats;
    let g = &l.gains;
    let (task, step) = match &s.planner.status {
        TaskStatus::Waiting => ("waiting", None),
        TaskStatus::Running(step) => ("running", Some(step.to_string())),
        TaskStatus::Done => ("done", None),
        TaskStatus::Aborted(why) => ("aborted", Some(why.clone())),
    };
    let objects = match &s.tracker {
        Some(t) => json!({
            "filter": t.filter,
            "tracked": ObjectClass::ALL.iter().filter(|c| t.tracked[c.index()]).map(|c| c.name()).collect::<Vec<_>>(),
            "target": t.target.map(|o| json!({
                "class": o.class.name(),
                "position": [o.position.x, o.position.y, o.position.z],
                "velocity": [o.velocity.x, o.velocity.y, o.velocity.z],
                "age_s": (s.time_s - o.t).max(0.0),
            })),
            "accepted": t.accepted,
            "rejected": t.rejected,
        }),
        None => Value::Null,
    };
    let outstanding = fault_reason(l);
    json!({
        "loop": {
            "mode": format!("{:?}", l.mode),
            "ticks": l.ticks,
            "deadline_misses": l.deadline_misses,
            "max_consecutive_misses": l.max_consecutive_misses,
            "latency_us": percentiles(&l.latency),
            "compute_us": percentiles(&l.compute),
            "compute_budget_us": l.compute_budget_us,
            "compute_over_budget": l.compute_over_budget,
            "driver_errors": l.driver_errors,
            "command_success_rate": l.command_success_rate,
            "command_success_min": l.command_success_min,
            "gains": {
                "translational_stiffness": g.translational_stiffness,
                "rotational_stiffness": g.rotational_stiffness,
                "translational_damping": g.translational_damping,
                "rotational_damping": g.rotational_damping,
                "nullspace_stiffness": g.nullspace_stiffness,
            },
        },
        "tcp": {
            "position": l.position,
            "orientation": l.orientation,
            "position_error_m": l.position_error_m,
        },
        "joints": {"q": l.q, "dq": l.dq, "tau": l.tau},
        "gripper": s.planner.gripper.map(|h| json!({
            "opening": h.opening, "moving": h.moving, "holding": h.holding,
        })),
        "task": {
            "status": task,
            "step": step,
            "paused": s.planner.operator_paused,
            "pause_pending": s.planner.pause_pending,
            "fault": s.planner.paused,
            "planner_steps": s.planner_steps,
        },
        "objects": objects,
        "last_stop": {
            "reason": l.last_fault.map(|r| format!("{r:?}")),
            "outstanding": outstanding,
            "exit_code": exit_code::for_rest_reason(l.rest_reason),
            "recover_attempts": l.recover_attempts,
            "recoveries": l.recoveries,
            "recover_refused": l.recover_refused,
        },
    })
}
