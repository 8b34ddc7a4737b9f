//! Starting a pinned thread: [`spawn_placed`] names it, pins it to a core, optionally puts
//! it under `SCHED_FIFO` and locks memory, then runs its body with what was achieved.
//! Every stage thread of the daemon and the 1 kHz control thread start this way (the
//! pipeline's stages through `pipeline::threads::spawn_stage`, the control thread through
//! [`spawn_control`]). Done once before the body starts; the loop itself makes no such
//! syscalls.

use std::thread::JoinHandle;

use super::config::RealtimeConfig;

/// Name of the 1 kHz control thread.
pub const CONTROL_THREAD: &str = "graspd-control";

/// Where a thread runs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Placement {
    /// CPU core to pin to; absent = any core.
    pub core: Option<usize>,
    /// `SCHED_FIFO` priority (clamped to 1–99); absent = the normal scheduler.
    pub priority: Option<u8>,
    /// Lock the process's memory (`mlockall`).
    pub lock_memory: bool,
}

/// One part of a [`Placement`] that could not be applied.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PlacementProblem {
    /// The core exists but the thread could not be pinned to it.
    #[error("cannot pin to core {0}")]
    CannotPin(usize),
    /// No such core.
    #[error("core {0} does not exist")]
    NoSuchCore(usize),
    /// `SCHED_FIFO` was refused.
    #[error("SCHED_FIFO priority {priority} not permitted: {reason}")]
    Fifo {
        /// The priority asked for.
        priority: u8,
        /// The OS's answer.
        reason: String,
    },
    /// `mlockall` failed.
    #[error("mlockall failed: {0}")]
    MemoryLock(String),
}

/// What applying a [`Placement`] achieved.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Placed {
    /// Pinned to this core.
    pub pinned_core: Option<usize>,
    /// `SCHED_FIFO` at this priority.
    pub fifo_priority: Option<u8>,
    /// `mlockall` succeeded.
    pub memory_locked: bool,
    /// What could not be done, in the order core, priority, memory.
    pub problems: Vec<PlacementProblem>,
}

/// Applies `placement` to the calling thread.
pub fn place_current(placement: &Placement) -> Placed {
    let mut placed = Placed::default();
    if let Some(core) = placement.core {
        let ids = core_affinity::get_core_ids().unwrap_or_default();
        match ids.into_iter().find(|c| c.id == core) {
            Some(id) if core_affinity::set_for_current(id) => placed.pinned_core = Some(core),
            Some(_) => placed.problems.push(PlacementProblem::CannotPin(core)),
            None => placed.problems.push(PlacementProblem::NoSuchCore(core)),
        }
    }
    if let Some(priority) = placement.priority {
        let value = thread_priority::ThreadPriorityValue::try_from(priority.clamp(1, 99))
            .unwrap_or_default();
        match thread_priority::set_thread_priority_and_policy(
            thread_priority::thread_native_id(),
            thread_priority::ThreadPriority::Crossplatform(value),
            thread_priority::ThreadSchedulePolicy::Realtime(
                thread_priority::RealtimeThreadSchedulePolicy::Fifo,
            ),
        ) {
            Ok(()) => placed.fifo_priority = Some(priority),
            Err(e) => placed.problems.push(PlacementProblem::Fifo {
                priority,
                reason: format!("{e:?}"),
            }),
        }
    }
    if placement.lock_memory {
        // SAFETY: plain syscall with flag arguments.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            placed.memory_locked = true;
        } else {
            placed.problems.push(PlacementProblem::MemoryLock(
                std::io::Error::last_os_error().to_string(),
            ));
        }
    }
    placed
}

/// Spawns thread `name` (at most 15 characters are kept by Linux), applies `placement` to
/// it, then runs `body` with what the placement achieved. The one way graspd starts a
/// placed thread; what to do about a placement that failed is `body`'s choice.
pub fn spawn_placed<T, F>(
    name: &str,
    placement: Placement,
    body: F,
) -> std::io::Result<JoinHandle<T>>
where
    T: Send + 'static,
    F: FnOnce(Placed) -> T + Send + 'static,
{
    std::thread::Builder::new()
        .name(name.to_string())
        .spawn(move || body(place_current(&placement)))
}

/// What the control thread's real-time setup achieved.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealtimeReport {
    /// The placement's result (core, priority, memory lock, problems).
    pub placed: Placed,
    /// The problems in words naming the control thread's keys, for the log.
    pub warnings: Vec<String>,
}

/// Real-time scheduling was required but is not permitted.
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
#[error(
    "real-time scheduling required (control.realtime.require_realtime = true) but not available: {0}. \
     Run as the systemd service (LimitRTPRIO=99, LimitMEMLOCK=infinity), or as a user in a group with rtprio \
     and memlock limits in /etc/security/limits.d, or set require_realtime = false"
)]
pub struct RealtimeError(pub String);

/// The control thread's placement: `[control.realtime]` core, always `SCHED_FIFO`, memory
/// locked when asked.
fn control_placement(config: &RealtimeConfig) -> Placement {
    Placement {
        core: config.core,
        priority: Some(config.priority),
        lock_memory: config.lock_memory,
    }
}

/// The control thread's report of `placed`: problems become warnings naming the control
/// thread's keys, or an error when `require_realtime` is set.
fn realtime_report(
    config: &RealtimeConfig,
    placed: Placed,
) -> Result<RealtimeReport, RealtimeError> {
    let warnings: Vec<String> = placed
        .problems
        .iter()
        .map(|p| match p {
            PlacementProblem::CannotPin(core) => {
                format!("cannot pin the control thread to core {core}")
            }
            PlacementProblem::NoSuchCore(core) => {
                format!("core {core} does not exist (control.realtime.core)")
            }
            other => other.to_string(),
        })
        .collect();
    if config.require_realtime && !warnings.is_empty() {
        return Err(RealtimeError(warnings.join("; ")));
    }
    Ok(RealtimeReport { placed, warnings })
}

/// Spawns the control thread ([`CONTROL_THREAD`]), set up first with `config` (pinning,
/// `SCHED_FIFO`, memory lock), and runs `body` with the set-up's report, or why the set-up
/// was refused (`require_realtime`). Teach mode, the arm scenarios and the daemon's runner
/// start the loop this way.
pub fn spawn_control<T, F>(config: &RealtimeConfig, body: F) -> std::io::Result<JoinHandle<T>>
where
    T: Send + 'static,
    F: FnOnce(Result<RealtimeReport, RealtimeError>) -> T + Send + 'static,
{
    let config = config.clone();
    spawn_placed(CONTROL_THREAD, control_placement(&config), move |placed| {
        body(realtime_report(&config, placed))
    })
}

/// Runs `control` on the control thread (see [`spawn_control`]) for at most `max_ticks`
/// ticks (`None` = until `stop`). The thread's result is the loop's end, or why the set-up
/// was refused.
pub fn spawn_control_thread<D: crate::robot::RobotDriver + 'static>(
    config: &RealtimeConfig,
    mut control: crate::control::ControlLoop<D>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    max_ticks: Option<u64>,
) -> std::io::Result<std::thread::JoinHandle<Result<crate::control::LoopEnd, RealtimeError>>> {
    spawn_control(config, move |setup| {
        setup?;
        Ok(control.run(&stop, max_ticks))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_core_names_the_control_key_and_fails_only_when_required() {
        let mut config = RealtimeConfig {
            core: Some(4095),
            ..RealtimeConfig::default()
        };
        let placed = Placed {
            problems: vec![PlacementProblem::NoSuchCore(4095)],
            ..Placed::default()
        };
        let report = realtime_report(&config, placed.clone()).expect("not required");
        assert_eq!(
            report.warnings,
            ["core 4095 does not exist (control.realtime.core)"]
        );
        config.require_realtime = true;
        let err = realtime_report(&config, placed).expect_err("required");
        assert!(err.0.contains("control.realtime.core"), "{err}");
    }

    #[test]
    fn the_control_thread_is_named_and_reports_its_setup() {
        let config = RealtimeConfig {
            core: Some(4095),
            lock_memory: false,
            ..RealtimeConfig::default()
        };
        let handle = spawn_control(&config, |setup| {
            (std::thread::current().name().map(str::to_string), setup)
        })
        .expect("spawn");
        let (name, setup) = handle.join().expect("join");
        assert_eq!(name.as_deref(), Some(CONTROL_THREAD));
        let report = setup.expect("not required");
        assert_eq!(report.placed.pinned_core, None);
        assert!(report.warnings[0].contains("4095"), "{report:?}");
    }
}
