//! Starting a named stage thread with its `[threads]` placement (core pinning and an
//! optional `SCHED_FIFO` priority), applied once by the thread itself before its body runs,
//! through the crate's one way to start a placed thread,
//! [`crate::control::realtime::spawn_placed`].
//!
//! A placement that cannot be applied (no such core, no permission for `SCHED_FIFO`) is
//! logged as a warning and the stage runs unplaced: only the control thread may refuse to
//! start (`control.realtime.require_realtime`).

use std::thread::JoinHandle;

use super::config::ThreadPlacement;
use crate::control::realtime::{Placement, place_current, spawn_placed};

/// A stage's `[threads]` placement (stages never lock memory).
fn placement_of(placement: &ThreadPlacement) -> Placement {
    Placement {
        core: placement.core,
        priority: placement.priority,
        lock_memory: false,
    }
}

/// Applies `placement` to the calling thread; returns what could not be done.
pub fn place_current_thread(placement: &ThreadPlacement) -> Vec<String> {
    place_current(&placement_of(placement))
        .problems
        .iter()
        .map(ToString::to_string)
        .collect()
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
    spawn_placed(name, placement_of(&placement), move |placed| {
        for w in &placed.problems {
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
