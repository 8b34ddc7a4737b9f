//! The periodic status line of `graspd run` in plain words (issue 14 point 4): what the
//! arm does, where the TCP is, the hand, the task, the object, and the loop's health in
//! one short line. Faults and pauses come first and say what to do; colour (ANSI) only
//! when the caller writes to a terminal. The full counters stay in
//! [`PipelineSnapshot::status_line`], printed once at the end of a run.

use super::planner::fault_reason;
use super::status::PipelineSnapshot;
use crate::control::LoopMode;
use crate::plan::task::TaskStatus;

const RED: &str = "\u{1b}[31m";
const YELLOW: &str = "\u{1b}[33m";
const GREEN: &str = "\u{1b}[32m";
const RESET: &str = "\u{1b}[0m";

fn paint(text: &str, colour: &str, on: bool) -> String {
    if on {
        format!("{colour}{text}{RESET}")
    } else {
        text.to_string()
    }
}

impl PipelineSnapshot {
    /// The short status line; `colour` adds ANSI colours (only for a terminal).
    pub fn status_words(&self, previous: Option<&PipelineSnapshot>, colour: bool) -> String {
        let s = &self.loop_stats;
        let mut parts: Vec<String> = Vec::new();
        let arm = match (fault_reason(s), s.mode) {
            (Some(why), LoopMode::Faulted) => paint(
                &format!(
                    "ROBOT FAULT, the robot holds the arm: {why} — check, then `graspd ctl recover`"
                ),
                RED,
                colour,
            ),
            (Some(why), _) => paint(
                &format!("ARM HELD after a fault: {why} — check, then `graspd ctl recover`"),
                RED,
                colour,
            ),
            (None, _) if self.planner.operator_paused => {
                paint("paused (`graspd ctl resume`)", YELLOW, colour)
            }
            (None, LoopMode::Tracking) if self.planner.pause_pending => {
                paint("pausing after this step", YELLOW, colour)
            }
            (None, LoopMode::Tracking) => paint("arm moving under control", GREEN, colour),
            (None, LoopMode::Resting) => "arm coming to rest".into(),
            (None, LoopMode::Holding) => "arm held at rest".into(),
            (None, LoopMode::Starting) => "starting".into(),
            (None, LoopMode::Stopped | LoopMode::Faulted) => "loop stopped".into(),
        };
        parts.push(arm);
        let p = s.position;
        parts.push(format!("TCP at ({:.3}, {:.3}, {:.3}) m", p[0], p[1], p[2]));
        parts.push(match &self.planner.gripper {
            None => "hand: no report yet".into(),
            Some(h) if h.holding => "hand closed on an object".into(),
            Some(h) if h.moving => format!("hand moving, {:.0} % open", h.opening * 100.0),
            Some(h) if h.opening >= 0.99 => "hand open".into(),
            Some(h) if h.opening <= 0.01 => "hand closed, empty".into(),
            Some(h) => format!("hand {:.0} % open", h.opening * 100.0),
        });
        parts.push(match &self.planner.status {
            TaskStatus::Waiting => "waiting for an object".into(),
            TaskStatus::Running(step) => format!("task step {step}"),
            TaskStatus::Done => "task done".into(),
            TaskStatus::Aborted(why) => format!("task aborted: {why}"),
        });
        match self.tracker.and_then(|t| t.target) {
            Some(t) if self.planner.object_stale => parts.push(paint(
                &format!("{} estimate stale", t.class.name()),
                YELLOW,
                colour,
            )),
            Some(t) => parts.push(format!(
                "{} seen at ({:.2}, {:.2}, {:.2}) m",
                t.class.name(),
                t.position.x,
                t.position.y,
                t.position.z
            )),
            None => parts.push("no object seen".into()),
        }
        let new_misses = previous.map_or(s.deadline_misses, |p| {
            s.deadline_misses
                .saturating_sub(p.loop_stats.deadline_misses)
        });
        let mut health = format!(
            "loop: {new_misses} missed deadline{}, compute p99 {:.0} of {} µs",
            if new_misses == 1 { "" } else { "s" },
            s.compute.p99_us,
            s.compute_budget_us
        );
        if let Some(rate) = s.command_success_rate {
            health.push_str(&format!(", robot got {:.0} % of commands", rate * 100.0));
        }
        parts.push(health);
        let span = previous.map_or(0.0, |p| self.time_s - p.time_s);
        let cameras: Vec<String> = self
            .cameras
            .iter()
            .enumerate()
            .map(|(k, c)| {
                if c.stopped {
                    return paint(&format!("camera {} STOPPED", c.name), RED, colour);
                }
                match previous.and_then(|p| p.cameras.get(k)) {
                    Some(b) if span > 0.0 => format!(
                        "{} {:.0} fps",
                        c.name,
                        c.frames.saturating_sub(b.frames) as f64 / span
                    ),
                    _ => format!("{} {} frames", c.name, c.frames),
                }
            })
            .collect();
        if !cameras.is_empty() {
            parts.push(format!("cameras {}", cameras.join(", ")));
        }
        parts.join(" | ")
    }
}

#[cfg(test)]
mod tests {
    use crate::control::RestReason;
    use crate::gripper::GripperState;
    use crate::pipeline::status::Shared;
    use crate::plan::task::TaskStatus;

    #[test]
    fn says_what_the_arm_and_hand_do_in_words() {
        let shared = Shared::new(&["top".into(), "side".into()], 0);
        shared.update_planner(|p| {
            p.status = TaskStatus::Running("3a approach");
            p.gripper = Some(GripperState {
                opening: 1.0,
                moving: false,
                holding: false,
            });
        });
        let mut stats = shared.loop_stats();
        stats.mode = crate::control::LoopMode::Tracking;
        stats.position = [0.5, 0.1, 0.3];
        stats.compute_budget_us = 300;
        shared.set_loop_stats(stats);
        let line = shared.snapshot().status_words(None, false);
        assert!(line.starts_with("arm moving under control | TCP at (0.500, 0.100, 0.300) m | hand open | task step 3a approach"), "{line}");
        assert!(line.contains("of 300 µs"), "{line}");
        assert!(!line.contains('\u{1b}'), "no colour off a terminal: {line}");
        assert!(line.len() < 250, "{} characters: {line}", line.len());

        stats.rest_reason = Some(RestReason::Driver("reflex"));
        stats.mode = crate::control::LoopMode::Holding;
        shared.set_loop_stats(stats);
        let line = shared.snapshot().status_words(None, true);
        assert!(
            line.starts_with("\u{1b}[31mARM HELD after a fault: driver error `reflex`"),
            "{line}"
        );
        assert!(line.contains("graspd ctl recover"), "{line}");
    }
}
