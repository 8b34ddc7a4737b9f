//! The 1 kHz Cartesian impedance loop and what surrounds it.
//!
//! - [`impedance`]: the control law of paper A eq. 15 with a null-space posture term.
//! - [`safety`]: the small stages every command passes (state guard, workspace,
//!   torque clamp, rate limit).
//! - [`rest`]: bringing the arm to rest and holding it (the safe state).
//! - [`config`]: the `[control]` section (gains, limits, real-time settings).
//! - [`settings`]: the gains and thresholds `graspd ctl set` changes while the loop runs.
//! - [`rt_loop`]: the loop thread's body; [`handoff`] the wait-free slots to and from it;
//!   [`stats`] its latency histogram and published summary; [`clock`] absolute-deadline
//!   sleeping; [`realtime`] pinning, SCHED_FIFO and memory locking.

pub mod clock;
pub mod config;
pub mod handoff;
pub mod impedance;
pub mod realtime;
pub mod rest;
pub mod rt_loop;
pub mod safety;
pub mod settings;
pub mod stats;

pub use config::{ControlConfig, ImpedanceConfig, RealtimeConfig, SafetyConfig};
pub use impedance::{CartesianTarget, ImpedanceController, ImpedanceGains};
pub use rt_loop::{
    ControlCommand, ControlLoop, LoopEnd, LoopError, LoopLink, PoseSample, TrajectoryPoint,
};
pub use settings::LoopSettings;
pub use stats::{LoopMode, LoopStats, RestReason};
