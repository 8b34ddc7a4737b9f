//! Fault injection around any [`RobotDriver`], for tests of the loop's reactions:
//! errors at chosen ticks and stalls (late packets) that make the loop miss deadlines.

use std::time::Duration;

use super::driver::{DriverError, Pacing, RobotDriver, RobotState};
use crate::model::JointVector;

/// What to inject.
#[derive(Debug, Clone, Default)]
pub struct FaultPlan {
    /// `read_state` fails at these ticks (counted in `read_state` calls from 0).
    pub error_at_ticks: Vec<u64>,
    /// `read_state` sleeps this long at ticks in `[stall_from, stall_until)`.
    pub stall: Option<(u64, u64, Duration)>,
    /// `read_state` returns NaN in q at these ticks.
    pub nan_at_ticks: Vec<u64>,
}

/// A driver that injects the faults of a [`FaultPlan`] into an inner driver.
pub struct FaultInjector<D> {
    inner: D,
    plan: FaultPlan,
    tick: u64,
}

impl<D: RobotDriver> FaultInjector<D> {
    /// Wraps `inner`.
    pub fn new(inner: D, plan: FaultPlan) -> Self {
        FaultInjector {
            inner,
            plan,
            tick: 0,
        }
    }
    /// The wrapped driver.
    pub fn inner(&self) -> &D {
        &self.inner
    }
}

impl<D: RobotDriver> RobotDriver for FaultInjector<D> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn pacing(&self) -> Pacing {
        self.inner.pacing()
    }
    fn read_state(&mut self) -> Result<RobotState, DriverError> {
        let tick = self.tick;
        self.tick += 1;
        if let Some((from, until, pause)) = self.plan.stall
            && (from..until).contains(&tick)
        {
            std::thread::sleep(pause);
        }
        if self.plan.error_at_ticks.contains(&tick) {
            return Err(DriverError::Injected { tick });
        }
        let mut state = self.inner.read_state()?;
        if self.plan.nan_at_ticks.contains(&tick) {
            state.q[3] = f64::NAN;
        }
        Ok(state)
    }
    fn send_torque(&mut self, tau: &JointVector) -> Result<(), DriverError> {
        self.inner.send_torque(tau)
    }
    fn recover(&mut self) -> Result<(), DriverError> {
        self.inner.recover()
    }
    fn command_success_rate(&self) -> Option<f64> {
        self.inner.command_success_rate()
    }
}
