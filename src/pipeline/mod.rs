//! The daemon's process shape (SPEC §5, §7; issue 6 points 1, 6 and 7): one thread per
//! stage, bounded drop-oldest channels between the vision stages, wait-free handoffs to
//! the planner and the 1 kHz loop, and the fault handling around them.
//!
//! ```text
//!  capture[top]  ─┐  frames (drop-oldest)
//!  capture[side] ─┴────────────────────► inference ── detections (drop-oldest) ──► estimation
//!                                         detect + pair + localize                 tracker per class
//!                                                                                      │ ObjectTrack
//!                                                                                      ▼ (handoff)
//!  sim world ◄── loop stats ─────────────────────────────────────────────────────── planner ──► gripper
//!   (snapshots → sim cameras)                                                          │ ControlCommand
//!                                                                                      ▼ (handoff)
//!                                                                          control (1 kHz, SCHED_FIFO)
//! ```
//!
//! - [`config`]: `[threads]` (core and priority per stage) and `[pipeline]` (rates, queues,
//!   time limits); [`threads`]: starting a placed stage thread.
//! - [`channel`]: drop-oldest channels; [`clock`]: host ↔ robot clock mapping.
//! - [`capture`], [`inference`], [`estimation`], [`planner`]: the stage bodies;
//!   [`operator`]: a person's requests (pause, resume, recover, live settings) to the
//!   planner thread; [`status_json`]: the state `graspd ctl status` returns.
//! - The shared simulated world (snapshots for the sim cameras, the sim hand) is
//!   `crate::sim::world_thread`; the parts (cameras, detector, trackers, hand, world) are
//!   built from the configuration by `crate::assembly`.
//! - [`status`]: counters, events and the status line ([`status_words`]: the short one a
//!   person reads); [`outcomes`]: objects placed and faults, for the end-of-run summary;
//!   [`runner`]: [`Pipeline`], which
//!   starts and stops it all.

pub mod capture;
pub mod channel;
pub mod clock;
pub mod config;
pub mod estimation;
pub mod inference;
pub mod operator;
pub mod outcomes;
pub mod planner;
pub mod recorder;
pub mod runner;
pub mod status;
pub mod status_json;
pub mod status_words;
pub mod tap;
pub mod threads;

pub use config::{PipelineConfig, ThreadPlacement, ThreadsConfig};
pub use runner::{
    Pipeline, PipelineEnd, PipelineError, PipelineParts, PipelineSettings, SimWorldParts,
    VisionParts,
};
pub use status::{EventKind, PipelineEvent, PipelineSnapshot};
