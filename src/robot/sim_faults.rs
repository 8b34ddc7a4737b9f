//! Scripted faults of the simulated robot, from the `[sim.faults]` config section, so
//! that `graspd run` on the sim can show (and its tests can check) what the daemon does
//! after a robot fault: the exit status, the held arm, `graspd ctl recover`.
//!
//! - `driver_fault_at_s`: at this robot time the simulated robot latches a fault the way
//!   the Panda latches a reflex: every `read_state` and `send_torque` fails with
//!   [`DriverError::Injected`] (the loop gives up after 100 ms, like with a real robot
//!   whose motion was aborted) until [`RobotDriver::recover`] succeeds. The arm's physics
//!   advances only with the loop's ticks, so while nothing is sent it stands still (the
//!   real robot holds itself in its reflex state).
//! - `driver_fault_persists_s`: recovery is refused for this long (host time) after the
//!   fault, like `automaticErrorRecovery` refusing while the user stop is pressed.
//! - `non_finite_state_at_s`: one state at this robot time reads NaN in joint 4 (a
//!   corrupted measurement: the safety layer's non-finite check stops the arm).

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::driver::{DriverError, Pacing, RobotDriver, RobotState};
use crate::model::JointVector;

/// `[sim.faults]`: scripted faults of the simulated robot (all off by default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SimFaultsConfig {
    /// Robot time (s) at which the simulated robot latches a driver fault.
    pub driver_fault_at_s: Option<f64>,
    /// How long (s, host time) after the fault a recovery is refused.
    pub driver_fault_persists_s: f64,
    /// Robot time (s) of one state with a NaN joint position.
    pub non_finite_state_at_s: Option<f64>,
}

impl SimFaultsConfig {
    /// Whether any fault is scripted.
    pub fn any(&self) -> bool {
        self.driver_fault_at_s.is_some() || self.non_finite_state_at_s.is_some()
    }
}

/// Where the scripted driver fault is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Latch {
    /// Not yet fired.
    Armed,
    /// Fired at this host time; every call fails until recovered.
    Latched(Instant),
    /// Fired and recovered (it fires once).
    Cleared,
}

/// A driver that adds the faults of a [`SimFaultsConfig`] to an inner driver.
pub struct ScriptedFaults<D> {
    inner: D,
    plan: SimFaultsConfig,
    latch: Latch,
    nan_done: bool,
    tick: u64,
}

impl<D: RobotDriver> ScriptedFaults<D> {
    /// Wraps `inner`.
    pub fn new(inner: D, plan: SimFaultsConfig) -> Self {
        ScriptedFaults {
            inner,
            plan,
            latch: Latch::Armed,
            nan_done: false,
            tick: 0,
        }
    }

    fn latched_error(&self) -> Option<DriverError> {
        match self.latch {
            Latch::Latched(_) => Some(DriverError::Injected { tick: self.tick }),
            Latch::Armed | Latch::Cleared => None,
        }
    }
}

impl<D: RobotDriver> RobotDriver for ScriptedFaults<D> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn pacing(&self) -> Pacing {
        self.inner.pacing()
    }
    fn read_state(&mut self) -> Result<RobotState, DriverError> {
        self.tick += 1;
        if let Some(e) = self.latched_error() {
            return Err(e);
        }
        let mut state = self.inner.read_state()?;
        let t = state.time.as_secs_f64();
        if self.latch == Latch::Armed && self.plan.driver_fault_at_s.is_some_and(|at| t >= at) {
            self.latch = Latch::Latched(Instant::now());
            return Err(DriverError::Injected { tick: self.tick });
        }
        if !self.nan_done && self.plan.non_finite_state_at_s.is_some_and(|at| t >= at) {
            self.nan_done = true;
            state.q[3] = f64::NAN;
        }
        Ok(state)
    }
    fn send_torque(&mut self, tau: &JointVector) -> Result<(), DriverError> {
        if let Some(e) = self.latched_error() {
            return Err(e);
        }
        self.inner.send_torque(tau)
    }
    fn recover(&mut self) -> Result<(), DriverError> {
        if let Latch::Latched(at) = self.latch {
            let persists = self.plan.driver_fault_persists_s;
            let left = persists - at.elapsed().as_secs_f64();
            if left > 0.0 {
                return Err(DriverError::FaultPersists {
                    reason: format!(
                        "the simulated fault persists for {left:.1} s more \
                         (sim.faults.driver_fault_persists_s = {persists})"
                    ),
                });
            }
            self.latch = Latch::Cleared;
        }
        self.inner.recover()
    }
    fn command_success_rate(&self) -> Option<f64> {
        self.inner.command_success_rate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{PANDA_READY_Q, PandaModel};
    use crate::robot::{SimRobot, SimRobotOptions};

    fn sim() -> SimRobot {
        let model = PandaModel::embedded().expect("model");
        let mut o = SimRobotOptions::from_config(
            &crate::robot::SimConfig::default(),
            JointVector::from(PANDA_READY_Q),
        );
        o.pacing = Pacing::Virtual;
        SimRobot::new(model, o)
    }

    fn tick(d: &mut impl RobotDriver) -> Result<RobotState, DriverError> {
        let s = d.read_state()?;
        d.send_torque(&JointVector::zeros())?;
        Ok(s)
    }

    #[test]
    fn a_latched_fault_fails_every_call_until_recovered() {
        let plan = SimFaultsConfig {
            driver_fault_at_s: Some(0.01),
            driver_fault_persists_s: 0.0,
            non_finite_state_at_s: None,
        };
        let mut d = ScriptedFaults::new(sim(), plan);
        for _ in 0..10 {
            tick(&mut d).expect("before the fault");
        }
        assert!(matches!(tick(&mut d), Err(DriverError::Injected { .. })));
        for _ in 0..50 {
            assert!(d.read_state().is_err());
            assert!(d.send_torque(&JointVector::zeros()).is_err());
        }
        d.recover().expect("nothing persists");
        let s = tick(&mut d).expect("after recovery");
        // The sim's clock stood still while the fault was latched.
        assert!((s.time.as_secs_f64() - 0.01).abs() < 1e-9, "{:?}", s.time);
        for _ in 0..100 {
            tick(&mut d).expect("it fires once");
        }
    }

    #[test]
    fn recovery_is_refused_while_the_fault_persists() {
        let plan = SimFaultsConfig {
            driver_fault_at_s: Some(0.0),
            driver_fault_persists_s: 0.2,
            non_finite_state_at_s: None,
        };
        let mut d = ScriptedFaults::new(sim(), plan);
        assert!(tick(&mut d).is_err());
        let e = d.recover().expect_err("persists");
        assert!(matches!(e, DriverError::FaultPersists { .. }), "{e:?}");
        assert!(d.read_state().is_err(), "still latched after a refusal");
        std::thread::sleep(std::time::Duration::from_millis(250));
        d.recover().expect("the cause is gone");
        tick(&mut d).expect("runs again");
    }

    #[test]
    fn one_state_reads_nan() {
        let plan = SimFaultsConfig {
            non_finite_state_at_s: Some(0.005),
            ..SimFaultsConfig::default()
        };
        let mut d = ScriptedFaults::new(sim(), plan);
        let nan: Vec<bool> = (0..20)
            .map(|_| tick(&mut d).expect("no driver error").q[3].is_nan())
            .collect();
        assert_eq!(nan.iter().filter(|n| **n).count(), 1, "{nan:?}");
        assert!(nan[5]);
    }
}
