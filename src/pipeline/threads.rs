//! Starting a named stage thread with its `[threads]` placement (core pinning and an
//! optional `SCHED_FIFO` priority), applied once by the thread itself before its body runs.
//!
//! A placement that cannot be applied (no such core, no permission for `SCHED_FIFO`) is
//! logged as a warning and the stage runs unplaced: only the control thread may refuse to
//! start (`control.realtime.require_realtime`).

use std::thread::JoinHandle;

use super::config::ThreadPlacement;

/// Applies `placement` to the calling thread; returns what could not be done.
pub fn place_current_thread(placement: &ThreadPlacement) -> Vec<String> {
    let mut warnings = Vec::new();
    if let Some(core) = placement.core {
        let ids = core_affinity::get_core_ids().unwrap_or_default();
        match ids.into_iter().find(|c| c.id == core) {
            Some(id) if core_affinity::set_for_current(id) => {}
            Some(_) => warnings.push(format!("cannot pin to core {core}")),
            None => warnings.push(format!("core {core} does not exist")),
        }
    }
    if let Some(priority) = placement.priority {
        let value = thread_priority::ThreadPriorityValue::try_from(priority.clamp(1, 99))
            .unwrap_or_default();
        if let Err(e) = thread_priority::set_thread_priority_and_policy(
            thread_priority::thread_native_id(),
            thread_priority::ThreadPriority::Crossplatform(value),
            thread_priority::ThreadSchedulePolicy::Realtime(
                thread_priority::RealtimeThreadSchedulePolicy::Fifo,
            ),
        ) {
            warnings.push(format!(
                "SCHED_FIFO priority {priority} not permitted: {e:?}"
            ));
        }
    }
    warnings
}

/// Spawns thread `name` (at most 15 characters are kept by Linux), places it, runs `body`.
pub fn spawn_stage<T, F>(
    name: &str,
    placement: ThreadPlacement,
    body: F,
) -> std::io::Result<JoinHandle<T>>
where
    T: Send + 'static,
    F: FnOnce() -> T + Send + 'static,
{
    let label = name.to_string();
    std::thread::Builder::new()
        .name(name.to_string())
        .spawn(move || {
            for w in place_current_thread(&placement) {
                tracing::warn!(
                    thread = %label,
                    "{w}; the stage runs without this placement (see [threads])"
                );
            }
            body()
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_impossible_placement_warns_and_still_runs() {
        let placement = ThreadPlacement {
            core: Some(4095),
            priority: None,
        };
        let handle = spawn_stage("test-stage", placement, move || {
            (
                std::thread::current().name().map(str::to_string),
                place_current_thread(&placement),
            )
        })
        .expect("spawn");
        let (name, warnings) = handle.join().expect("join");
        assert_eq!(name.as_deref(), Some("test-stage"));
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].contains("4095"));
    }

    #[test]
    fn an_empty_placement_does_nothing() {
        assert!(place_current_thread(&ThreadPlacement::default()).is_empty());
    }
}
