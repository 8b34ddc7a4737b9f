//! How `graspd run` ends: the exit status for the way the pipeline stopped
//! ([`graspd::service::exit_code`]), and the `service.on_fault = "exit"` policy.

use anyhow::Result;
use graspd::config::OnFault;
use graspd::control::{LoopEnd, LoopMode, LoopStats};
use graspd::pipeline::PipelineEnd;
use graspd::pipeline::planner::fault_reason;
use graspd::service::exit_code::{self, ExitWith};

/// The loop's statistics in words, for the end-of-run summary.
pub(super) fn loop_summary(s: &LoopStats) -> String {
    let share = if s.ticks > 0 {
        100.0 * s.deadline_misses as f64 / s.ticks as f64
    } else {
        0.0
    };
    let mut line = format!(
        "loop: {} ticks, {} missed deadlines ({share:.2} %, at most {} in a row), \
         latency p50/p99/max {:.0}/{:.0}/{:.0} µs, compute p50/p99/max {:.0}/{:.0}/{:.0} µs \
         against a {} µs budget ({} ticks over), {} driver errors",
        s.ticks,
        s.deadline_misses,
        s.max_consecutive_misses,
        s.latency.p50_us,
        s.latency.p99_us,
        s.latency.max_us,
        s.compute.p50_us,
        s.compute.p99_us,
        s.compute.max_us,
        s.compute_budget_us,
        s.compute_over_budget,
        s.driver_errors,
    );
    match s.command_success_min {
        Some(min) => line.push_str(&format!(
            ", robot received ≥ {:.0} % of commands ({} ticks below the warning level)",
            min * 100.0,
            s.command_success_low_ticks
        )),
        None => line.push_str(", lost commands not reported by this robot"),
    }
    if let Some(why) = s.last_fault {
        line.push_str(&format!(
            ", last fault {why:?}, {} recovered on request",
            s.recoveries
        ));
    }
    line
}

/// With `service.on_fault = "exit"`: the stop reason once the loop holds the arm at rest
/// after a fault (or gave up on the driver); `None` with `hold` or without a fault.
pub(super) fn exit_on_fault(policy: OnFault, s: &LoopStats) -> Option<String> {
    if policy != OnFault::Exit {
        return None;
    }
    let why = fault_reason(s)?;
    matches!(
        s.mode,
        LoopMode::Holding | LoopMode::Faulted | LoopMode::Stopped
    )
    .then(|| format!("{why} (service.on_fault = \"exit\")"))
}

/// The run's result: `Ok` (exit 0) for a requested stop with no fault outstanding, else
/// an [`ExitWith`] carrying the code of what happened.
pub(super) fn run_result(end: &PipelineEnd, failure: Option<String>) -> Result<()> {
    let s = &end.loop_stats;
    if !end.panicked.is_empty() {
        return Err(ExitWith::new(
            exit_code::STAGE_FAILED,
            format!("stage threads panicked: {}", end.panicked.join(", ")),
        )
        .into());
    }
    if let Some(stage) = failure {
        return Err(ExitWith::new(
            exit_code::STAGE_FAILED,
            format!("the {stage} thread ended unexpectedly (the arm was brought to rest)"),
        )
        .into());
    }
    match &end.loop_end {
        None => Err(ExitWith::new(exit_code::STAGE_FAILED, "the control thread panicked").into()),
        Some(LoopEnd::DriverFailed(e)) => Err(ExitWith::new(
            exit_code::DRIVER_ERROR,
            format!("the control loop gave up on the robot driver: {e}"),
        )
        .into()),
        Some(LoopEnd::RestTimeout) => Err(ExitWith::new(
            exit_code::SAFETY_STOP,
            "the arm did not come to rest within 10 s of the stop request",
        )
        .into()),
        Some(LoopEnd::StoppedAtRest | LoopEnd::TickLimit) => {
            let code = exit_code::for_rest_reason(s.rest_reason);
            if code == exit_code::REQUESTED_STOP {
                tracing::info!(reason = ?s.rest_reason, "arm at rest; exiting (exit status 0)");
                return Ok(());
            }
            let why = fault_reason(s).unwrap_or_else(|| format!("{:?}", s.rest_reason));
            Err(ExitWith::new(
                code,
                format!(
                    "stopped with a fault outstanding: {why}; the arm was brought to rest \
                     (exit status {code})"
                ),
            )
            .into())
        }
    }
}
