//! A person's requests to the running pipeline (`graspd ctl`, through
//! [`crate::service::control_socket`]): pause, resume, recover from a fault, live settings.
//!
//! Requests go to the planner thread over a channel (it owns the loop's command handoff;
//! nothing here touches the 1 kHz thread, which gets settings and recovery requests
//! inside its command messages). Each request is answered on its own reply channel.
//!
//! - **pause**: the task planner is stepped until its current step (a motion segment,
//!   a grasp, a release) ends, then no more: the loop holds the arm at the last target.
//!   Without a task running it pauses at once.
//! - **resume**: the planner is stepped again. While a fault is outstanding it is refused
//!   (recover first).
//! - **recover**: forwards a recovery request to the loop and answers once the loop has
//!   answered it (granted only when the cause is gone, see
//!   `crate::control::rt_loop::recovery`); on success the planner is stepped again.
//! - **settings**: sends new [`LoopSettings`] with the next command message.
//!
//! **Task clock.** While the planner is not stepped (paused, or after a fault) its clock
//! stands still: the time it sees is robot time minus the total time it was held
//! ([`OperatorState::shift_s`]), object tracks are shifted the same way and streamed
//! trajectory points shifted back to robot time. A resumed motion therefore continues
//! from where it stopped instead of jumping to where it would be by now.

use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TryRecvError};

use super::status::{EventKind, Shared};
use crate::control::{ControlCommand, LoopLink, LoopSettings, LoopStats};
use crate::plan::task::{PlannerAction, TaskStatus};

/// What a person asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OperatorCommand {
    /// Hold after the current motion segment.
    Pause,
    /// Step the task again.
    Resume,
    /// Leave the rest state of a fault (when its cause is gone).
    Recover,
    /// New live settings for the loop.
    Settings(LoopSettings),
}

/// The answer: `Ok(what was done)` or `Err(why not)`.
pub type OperatorReply = Result<String, String>;

/// One request and where to answer it.
#[derive(Debug)]
pub struct OperatorRequest {
    /// The request.
    pub command: OperatorCommand,
    /// Where the answer goes.
    pub reply: Sender<OperatorReply>,
}

/// The requesting end (cloneable; used by the control socket's threads).
#[derive(Debug, Clone)]
pub struct Operator {
    tx: Sender<OperatorRequest>,
}

/// A connected pair: the requesting end and the planner thread's receiving end.
pub fn operator_channel() -> (Operator, Receiver<OperatorRequest>) {
    let (tx, rx) = crossbeam_channel::bounded(16);
    (Operator { tx }, rx)
}

/// How long the planner thread waits for the loop to answer a recovery request.
pub const RECOVER_TIMEOUT_S: f64 = 15.0;

impl Operator {
    /// Sends `command` and waits up to `timeout` for the answer.
    pub fn request(&self, command: OperatorCommand, timeout: Duration) -> OperatorReply {
        let (tx, rx) = crossbeam_channel::bounded(1);
        self.tx
            .send_timeout(OperatorRequest { command, reply: tx }, timeout)
            .map_err(|_| "the planner thread is not taking requests".to_string())?;
        rx.recv_timeout(timeout).map_err(|_| {
            format!(
                "no answer from the planner thread within {:.0} s",
                timeout.as_secs_f64()
            )
        })?
    }
}

/// Where pausing stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pause {
    Running,
    /// Pause once the current step ends.
    Pending,
    Paused,
}

/// A recovery request waiting for the loop's answer.
#[derive(Debug)]
struct PendingRecovery {
    attempts: u64,
    fault: String,
    reply: Sender<OperatorReply>,
    deadline_s: f64,
}

/// The planner thread's side (see the module doc).
#[derive(Debug)]
pub struct OperatorState {
    requests: Option<Receiver<OperatorRequest>>,
    pause: Pause,
    held_since: Option<f64>,
    shift_s: f64,
    recovery: Option<PendingRecovery>,
}

impl OperatorState {
    /// Takes requests from `requests` (`None`: no operator, e.g. in tests).
    pub fn new(requests: Option<Receiver<OperatorRequest>>) -> Self {
        OperatorState {
            requests,
            pause: Pause::Running,
            held_since: None,
            shift_s: 0.0,
            recovery: None,
        }
    }

    /// Total time (s) the task clock stood still.
    pub fn shift_s(&self) -> f64 {
        self.shift_s
    }

    /// Whether a person paused the task.
    pub fn is_paused(&self) -> bool {
        self.pause == Pause::Paused
    }

    /// Answers the requests that arrived and a recovery the loop has answered. `faulted`
    /// is the planner's "stopped by a loop fault" flag: cleared after a recovery.
    pub fn poll(
        &mut self,
        link: &mut LoopLink,
        stats: &LoopStats,
        status: &TaskStatus,
        faulted: &mut bool,
        shared: &Shared,
        host_s: f64,
    ) {
        self.answer_recovery(stats, faulted, shared, host_s);
        loop {
            let request = match self.requests.as_ref().map(Receiver::try_recv) {
                Some(Ok(r)) => r,
                Some(Err(TryRecvError::Empty)) | None => break,
                Some(Err(TryRecvError::Disconnected)) => {
                    self.requests = None;
                    break;
                }
            };
            let answer = self.handle(request.command, link, stats, status, *faulted, shared);
            match answer {
                Some(a) => {
                    let _ = request.reply.send(a);
                }
                None => {
                    self.recovery = Some(PendingRecovery {
                        attempts: stats.recover_attempts + 1,
                        fault: super::planner::fault_reason(stats)
                            .unwrap_or_else(|| "the fault".into()),
                        reply: request.reply,
                        deadline_s: host_s + RECOVER_TIMEOUT_S,
                    });
                    link.request_recovery();
                }
            }
        }
        self.publish(shared);
    }

    /// The answer to one request; `None` for a recovery, answered once the loop did.
    fn handle(
        &mut self,
        command: OperatorCommand,
        link: &mut LoopLink,
        stats: &LoopStats,
        status: &TaskStatus,
        faulted: bool,
        shared: &Shared,
    ) -> Option<OperatorReply> {
        let fault = super::planner::fault_reason(stats);
        Some(match command {
            OperatorCommand::Pause => {
                if self.pause == Pause::Running {
                    self.pause = if matches!(status, TaskStatus::Running(_)) {
                        Pause::Pending
                    } else {
                        Pause::Paused
                    };
                }
                let what = match (self.pause, status) {
                    (Pause::Pending, TaskStatus::Running(step)) => {
                        format!("pausing when step `{step}` ends; the arm then holds")
                    }
                    _ => "paused; the arm holds".to_string(),
                };
                shared.event("operator", EventKind::Operator, format!("pause: {what}"));
                Ok(what)
            }
            OperatorCommand::Resume => {
                if faulted || fault.is_some() {
                    Err(format!(
                        "a fault is outstanding ({}); `graspd ctl recover` first",
                        fault.unwrap_or_else(|| "the loop rested".into())
                    ))
                } else {
                    self.pause = Pause::Running;
                    shared.event("operator", EventKind::Operator, "resume".into());
                    Ok("resumed".into())
                }
            }
            OperatorCommand::Recover => {
                if self.recovery.is_some() {
                    Err("a recovery is already in progress".into())
                } else if !faulted && fault.is_none() {
                    Err("there is no fault to recover from".into())
                } else {
                    return None;
                }
            }
            OperatorCommand::Settings(settings) => {
                link.set_settings(settings);
                shared.event(
                    "operator",
                    EventKind::Operator,
                    format!("live settings changed: {settings:?}"),
                );
                Ok("set; the loop ramps new gains in over its smoothing time".into())
            }
        })
    }

    fn answer_recovery(
        &mut self,
        stats: &LoopStats,
        faulted: &mut bool,
        shared: &Shared,
        host_s: f64,
    ) {
        let Some(pending) = &self.recovery else {
            return;
        };
        let answer = if stats.recover_attempts >= pending.attempts {
            match stats.recover_refused {
                Some(why) => Err(format!("recovery refused: {why}")),
                None => {
                    *faulted = false;
                    shared.update_planner(|p| p.paused = None);
                    let what = format!("recovered from {}; the task goes on", pending.fault);
                    shared.event("operator", EventKind::Recovered, what.clone());
                    Ok(what)
                }
            }
        } else if host_s > pending.deadline_s {
            Err(format!(
                "no answer from the control loop within {RECOVER_TIMEOUT_S:.0} s"
            ))
        } else {
            return;
        };
        if let Err(why) = &answer {
            shared.event("operator", EventKind::Operator, format!("recover: {why}"));
        }
        if let Some(p) = self.recovery.take() {
            let _ = p.reply.send(answer);
        }
    }

    /// After a planner step: a pending pause takes effect when the step changed.
    pub fn after_step(&mut self, changed: bool, status: &TaskStatus, shared: &Shared) {
        if self.pause == Pause::Pending && (changed || !matches!(status, TaskStatus::Running(_))) {
            self.pause = Pause::Paused;
            shared.event(
                "operator",
                EventKind::Operator,
                "paused after the motion segment; the arm holds".into(),
            );
            self.publish(shared);
        }
    }

    /// Keeps the task clock still while the planner is not stepped (`held`).
    pub fn clock(&mut self, held: bool, host_s: f64) {
        match (held, self.held_since) {
            (true, None) => self.held_since = Some(host_s),
            (false, Some(since)) => {
                self.shift_s += host_s - since;
                self.held_since = None;
            }
            _ => {}
        }
    }

    fn publish(&self, shared: &Shared) {
        let (paused, pending) = (self.pause == Pause::Paused, self.pause == Pause::Pending);
        shared.update_planner(|p| {
            p.operator_paused = paused;
            p.pause_pending = pending;
        });
    }
}

/// A planner action in robot time: streamed points carry task time, `shift_s` ahead of
/// robot time (the time the planner was held, [`OperatorState::shift_s`]).
pub fn in_robot_time(action: &PlannerAction, shift_s: f64) -> PlannerAction {
    match *action {
        PlannerAction::Control(ControlCommand::Follow(mut p)) => {
            p.time_s += shift_s;
            PlannerAction::Control(ControlCommand::Follow(p))
        }
        other => other,
    }
}
