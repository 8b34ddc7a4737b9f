//! Leaving the rest state of a fault, on request only (`graspd ctl recover`), and the
//! loop's live settings and lost-command watch.
//!
//! **In a tick** (the loop still runs: a safety stop, deadline misses, a transient
//! driver error): a request is granted when the cause is gone — the rest controller
//! holds the arm still ([`LoopMode::Holding`]), the newest state passes the safety
//! check, the last tick met its deadline, and the robot's command success rate is not
//! below its minimum. Then the target is put where the arm is (no jump) and the loop
//! tracks again. Otherwise the request is refused with the reason
//! ([`LoopStats::recover_refused`]) and the arm stays held.
//!
//! **After the driver gave up** ([`LoopEnd::DriverFailed`]: the robot's motion ended, e.g.
//! a reflex): [`ControlLoop::run_supervised`] does not end the thread; it publishes
//! [`LoopMode::Faulted`] and waits, outside any tick, for a recovery request. Then it calls
//! the driver's [`RobotDriver::recover`] (libfranka's `automaticErrorRecovery`), reads a
//! state, checks it and starts the loop again holding the arm where it is. A refusal
//! (the robot says the fault persists, or the state still violates a limit) keeps it
//! waiting.
//!
//! **Lost commands.** With a driver that reports the robot's
//! `control_command_success_rate` (the share of its last 100 commands the robot
//! received), a rate below `control.safety.warn_command_success_rate` is counted
//! ([`LoopStats::command_success_low_ticks`], shown in the status line) and one below
//! `control.safety.min_command_success_rate` brings the arm to rest
//! ([`SafetyViolation::CommandsLost`]). The first 100 ticks of each motion are not
//! judged: the rate covers the last 100 commands.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use super::{CommandMessage, ControlLoop, LoopEnd};
use crate::control::safety::{SafetyViolation, check_state};
use crate::control::stats::{LoopMode, RestReason};
use crate::robot::{RobotDriver, RobotState};

/// Ticks of a motion before its command success rate is judged.
const SUCCESS_RATE_WARMUP_TICKS: u64 = 100;
/// How often the faulted loop looks for a recovery request.
const FAULTED_POLL: Duration = Duration::from_millis(5);

/// Whether the loop rests because of a fault.
fn is_fault(reason: Option<RestReason>) -> bool {
    matches!(reason, Some(RestReason::Safety(_) | RestReason::Driver(_)))
}

impl<D: RobotDriver> ControlLoop<D> {
    /// Applies a new revision of the live settings (allocation-free).
    pub(super) fn apply_settings(&mut self, msg: &CommandMessage) {
        if msg.settings_rev == self.settings_rev {
            return;
        }
        self.settings_rev = msg.settings_rev;
        let s = &msg.settings;
        self.impedance.set_configured_gains(&s.gains);
        self.margin = s.joint_limit_margin;
        self.velocity_fraction = s.velocity_limit_fraction;
        self.max_misses = s.max_consecutive_misses.max(1);
        self.warn_success_rate = s.warn_command_success_rate;
        self.min_success_rate = s.min_command_success_rate;
    }

    /// Answers a recovery request inside a tick (see the module doc).
    pub(super) fn recover_in_tick(&mut self, state: &RobotState) {
        self.stats.recover_attempts += 1;
        let refusal = if !is_fault(self.stats.rest_reason) {
            Some("there is no fault to recover from")
        } else if self.stats.mode != LoopMode::Holding {
            Some("the arm is not at rest yet")
        } else if !self.state_ok {
            Some("the robot state still violates a safety limit")
        } else if self.consecutive_misses > 0 {
            Some("the loop is still missing its deadlines")
        } else if self
            .stats
            .command_success_rate
            .is_some_and(|r| r < self.min_success_rate)
        {
            Some("the robot still loses commands")
        } else {
            None
        };
        match refusal {
            Some(why) => self.stats.recover_refused = Some(why),
            None => self.resume_holding_here(state),
        }
    }

    /// Tracks again with the target where the arm is: nothing jumps.
    fn resume_holding_here(&mut self, state: &RobotState) {
        let pose = self.model.pose(&state.q, self.frame);
        self.impedance
            .reset_target(pose.translation.vector, pose.rotation);
        self.rest.reset();
        self.follow = None;
        self.consecutive_misses = 0;
        self.consecutive_driver_errors = 0;
        self.stats.mode = LoopMode::Tracking;
        self.stats.rest_reason = None;
        self.stats.recover_refused = None;
        self.stats.recoveries += 1;
    }

    /// The lost-command watch of one tick (see the module doc).
    pub(super) fn watch_command_success(&mut self) {
        let rate = self.driver.command_success_rate();
        self.stats.command_success_rate = rate;
        let Some(rate) = rate else { return };
        if self.run_ticks < SUCCESS_RATE_WARMUP_TICKS || self.stats.mode != LoopMode::Tracking {
            return;
        }
        self.stats.command_success_min = Some(
            self.stats
                .command_success_min
                .map_or(rate, |m: f64| m.min(rate)),
        );
        if rate < self.warn_success_rate {
            self.stats.command_success_low_ticks += 1;
        }
        if rate < self.min_success_rate {
            self.enter_rest(RestReason::Safety(SafetyViolation::CommandsLost {
                rate,
                min: self.min_success_rate,
            }));
        }
    }

    /// Like [`run`](Self::run) without a tick limit, but a driver that gives up does not
    /// end it: it waits for a recovery request (module doc) and runs again. Returns when
    /// `stop` is set (after bringing the arm to rest), or with the driver's failure when
    /// `stop` is set while it waits.
    pub fn run_supervised(&mut self, stop: &AtomicBool) -> LoopEnd {
        loop {
            let end = self.run(stop, None);
            let LoopEnd::DriverFailed(_) = &end else {
                return end;
            };
            if !self.wait_for_recovery(stop) {
                return end;
            }
        }
    }

    /// Waits (not real-time: the loop does not run) for a granted recovery; false when
    /// `stop` was set first.
    fn wait_for_recovery(&mut self, stop: &AtomicBool) -> bool {
        self.stats.mode = LoopMode::Faulted;
        self.stats_out.write(self.stats);
        while !stop.load(Ordering::Relaxed) {
            std::thread::sleep(FAULTED_POLL);
            if !self.commands.has_update() {
                continue;
            }
            let msg = *self.commands.read();
            self.apply_settings(&msg);
            // Commands sent while faulted are not acted on later.
            self.stats.command_seq = msg.seq;
            if msg.recover_requests != self.recover_requests {
                self.recover_requests = msg.recover_requests;
                self.stats.recover_attempts += 1;
                match self.recover_driver() {
                    Ok(state) => {
                        self.filter.restart_from_zero();
                        self.last_state = state;
                        self.resume_holding_here(&state);
                        self.stats_out.write(self.stats);
                        return true;
                    }
                    Err(why) => self.stats.recover_refused = Some(why),
                }
            }
            self.stats_out.write(self.stats);
        }
        false
    }

    /// The driver's error recovery, then one state that must pass the safety check.
    fn recover_driver(&mut self) -> Result<RobotState, &'static str> {
        // The driver logs its own refusal with the robot's words (not this thread's code).
        if self.driver.recover().is_err() {
            return Err("the robot refused the error recovery: the fault persists");
        }
        let state = self
            .driver
            .read_state()
            .map_err(|_| "the robot sends no state after the recovery")?;
        check_state(&state, &self.limits, self.margin, self.velocity_fraction)
            .map_err(|_| "the robot state still violates a safety limit")?;
        Ok(state)
    }
}
