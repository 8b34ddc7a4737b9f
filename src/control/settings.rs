//! The loop's settings that may change while it runs (`graspd ctl set`): the impedance
//! gains and the safety thresholds it checks every tick.
//!
//! They travel with every command through the loop's wait-free command handoff
//! ([`super::rt_loop::CommandMessage`]) and carry a revision number, so a change is never
//! lost behind a newer command and is applied once. New gains are not switched in: the
//! impedance controller ramps its gains toward them with its target filter
//! (`control.impedance.target_smoothing`, ≈ 200 ms), so the torque never jumps.
//! Values are validated by the configuration's own rules before they get here
//! (`Config::with_live_value`).

use super::config::ControlConfig;
use super::impedance::ImpedanceGains;

/// The live-settable values of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopSettings {
    /// `[control.impedance]` gains.
    pub gains: ImpedanceGains,
    /// `control.safety.joint_limit_margin` (rad).
    pub joint_limit_margin: f64,
    /// `control.safety.velocity_limit_fraction`.
    pub velocity_limit_fraction: f64,
    /// `control.safety.max_consecutive_misses`.
    pub max_consecutive_misses: u32,
    /// `control.safety.warn_command_success_rate`: below it the status warns.
    pub warn_command_success_rate: f64,
    /// `control.safety.min_command_success_rate`: below it the loop stops the arm.
    pub min_command_success_rate: f64,
}

impl LoopSettings {
    /// The settings of a `[control]` section.
    pub fn from_config(c: &ControlConfig) -> Self {
        let s = &c.safety;
        LoopSettings {
            gains: ImpedanceGains::from_config(&c.impedance),
            joint_limit_margin: s.joint_limit_margin,
            velocity_limit_fraction: s.velocity_limit_fraction,
            max_consecutive_misses: s.max_consecutive_misses,
            warn_command_success_rate: s.warn_command_success_rate,
            min_command_success_rate: s.min_command_success_rate,
        }
    }
}
