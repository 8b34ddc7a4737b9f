//! The simulated hand behind the [`Gripper`] trait: it takes `open()`/`close()` and
//! reports the state its world measured.
//!
//! In the batch trials and the sim world the contact physics (`crate::sim::physics`)
//! moves the fingers: it reads [`SimGripper::motion`], and writes back the opening, whether
//! the fingers still move and whether they hold something ([`SimGripper::set_measured`],
//! [`SimGripper::finish_motion`]). Where no physics runs (the empty sim world of `graspd
//! run`), [`SimGripper::advance`] moves the fingers in the configured time and they close
//! on air.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::config::GripperConfig;
use super::driver::{Gripper, GripperError, GripperState};
use crate::problem::ConfigProblem;

/// `[gripper.sim]`: the simulated Franka Hand's mechanics (its timing is
/// `gripper.closing_time_s` / `gripper.opening_time_s`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimGripperConfig {
    /// Largest opening between the finger pads (m). Franka Hand: 80 mm stroke (Franka
    /// Emika, Panda datasheet: "stroke 80 mm, 40 mm per finger").
    pub max_opening_m: f64,
    /// Squeeze force of the closed fingers (N). Franka Hand: 70 N continuous (Panda
    /// datasheet: "grasping force 70 N continuous, 140 N max").
    pub grip_force_n: f64,
}

impl Default for SimGripperConfig {
    fn default() -> Self {
        SimGripperConfig {
            max_opening_m: 0.08,
            grip_force_n: 70.0,
        }
    }
}

impl SimGripperConfig {
    /// Checks the values: `(key, message)` of the first bad one.
    pub fn check(&self) -> Result<(), ConfigProblem> {
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if !ok(self.max_opening_m, 0.005, 0.3) {
            return Err(ConfigProblem::new(
                "gripper.sim.max_opening_m",
                format!("is {}; allowed 0.005 to 0.3 m", self.max_opening_m),
            ));
        }
        if !ok(self.grip_force_n, 1.0, 500.0) {
            return Err(ConfigProblem::new(
                "gripper.sim.grip_force_n",
                format!("is {}; allowed 1 to 500 N", self.grip_force_n),
            ));
        }
        Ok(())
    }
}

/// Which way the fingers are told to move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Opening fully.
    Opening,
    /// Closing (on the object, or fully).
    Closing,
}

/// The simulated hand behind the [`Gripper`] trait.
#[derive(Debug, Clone)]
pub struct SimGripper {
    config: SimGripperConfig,
    closing_time_s: f64,
    opening_time_s: f64,
    opening: f64,
    motion: Option<Motion>,
    holding: bool,
    just_closed: bool,
}

impl SimGripper {
    /// An open hand with the `[gripper]` section's timing and mechanics.
    pub fn new(gripper: &GripperConfig) -> Self {
        SimGripper {
            config: gripper.sim.clone(),
            closing_time_s: gripper.closing_time_s,
            opening_time_s: gripper.opening_time_s,
            opening: 1.0,
            motion: None,
            holding: false,
            just_closed: false,
        }
    }

    /// Advances the fingers by `dt` seconds where no physics runs: they move in the
    /// configured time and report not holding. Returns true on the step they finish
    /// closing.
    pub fn advance(&mut self, dt: f64) -> bool {
        self.just_closed = false;
        match self.motion {
            Some(Motion::Closing) => {
                let rate = if self.closing_time_s > 0.0 {
                    dt / self.closing_time_s
                } else {
                    1.0
                };
                self.opening = (self.opening - rate).max(0.0);
                if self.opening <= 0.0 {
                    self.motion = None;
                    self.just_closed = true;
                }
            }
            Some(Motion::Opening) => {
                let rate = if self.opening_time_s > 0.0 {
                    dt / self.opening_time_s
                } else {
                    1.0
                };
                self.opening = (self.opening + rate).min(1.0);
                if self.opening >= 1.0 {
                    self.motion = None;
                }
            }
            None => {}
        }
        self.just_closed
    }

    /// Current opening (0 closed … 1 open).
    pub fn state_opening(&self) -> f64 {
        self.opening
    }

    /// The world's capture decision.
    pub fn set_holding(&mut self, holding: bool) {
        self.holding = holding;
    }

    /// The commanded motion, until the world reports it finished.
    pub fn motion(&self) -> Option<Motion> {
        self.motion
    }

    /// The state the physics measured: opening (0 closed … 1 open), still moving, holding.
    pub fn set_measured(&mut self, opening: f64, holding: bool) {
        self.opening = opening.clamp(0.0, 1.0);
        self.holding = holding;
    }

    /// The physics found the commanded motion over (the fingers stopped).
    pub fn finish_motion(&mut self) {
        self.motion = None;
    }

    /// The configuration.
    pub fn config(&self) -> &SimGripperConfig {
        &self.config
    }

    /// Opening rate while closing (m/s of opening): the full stroke in `closing_time_s`.
    pub fn closing_speed_mps(&self) -> f64 {
        self.config.max_opening_m / self.closing_time_s.max(1e-3)
    }

    /// Opening rate while opening (m/s): the full stroke in `opening_time_s`.
    pub fn opening_speed_mps(&self) -> f64 {
        self.config.max_opening_m / self.opening_time_s.max(1e-3)
    }
}

impl Gripper for SimGripper {
    fn name(&self) -> &str {
        "sim"
    }
    fn open(&mut self) -> Result<(), GripperError> {
        self.motion = Some(Motion::Opening);
        self.holding = false;
        Ok(())
    }
    fn close(&mut self) -> Result<(), GripperError> {
        if self.opening > 0.0 && !self.holding {
            self.motion = Some(Motion::Closing);
        }
        Ok(())
    }
    fn state(&mut self) -> Result<GripperState, GripperError> {
        Ok(GripperState {
            opening: self.opening,
            moving: self.motion.is_some(),
            holding: self.holding,
        })
    }
    fn closing_time(&self) -> Duration {
        Duration::from_secs_f64(self.closing_time_s)
    }
    fn opening_time(&self) -> Duration {
        Duration::from_secs_f64(self.opening_time_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closing_takes_the_configured_time() {
        let config = GripperConfig {
            closing_time_s: 0.5,
            ..GripperConfig::default()
        };
        let mut g = SimGripper::new(&config);
        g.close().expect("close");
        let mut t: f64 = 0.0;
        while !g.advance(0.001) {
            t += 0.001;
            assert!(t < 1.0);
        }
        assert!((t - 0.499).abs() < 0.002, "{t}");
        let s = g.state().expect("state");
        assert_eq!(s.opening, 0.0);
        assert!(!s.moving);
    }

    #[test]
    fn bad_config_is_named() {
        let c = SimGripperConfig {
            max_opening_m: -1.0,
            ..SimGripperConfig::default()
        };
        assert_eq!(c.check().unwrap_err().key, "gripper.sim.max_opening_m");
        let c = SimGripperConfig {
            grip_force_n: f64::NAN,
            ..SimGripperConfig::default()
        };
        assert_eq!(c.check().unwrap_err().key, "gripper.sim.grip_force_n");
    }
}
