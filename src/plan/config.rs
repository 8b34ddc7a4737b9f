//! `[tasks]`: the pick-and-place plans (paper A §4.2, paper B §5.8; SPEC §5, §7).

use std::path::PathBuf;

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::segment::Segment;
use crate::problem::ConfigProblem;

/// Per object class: which demonstrations turn the hand (difference-based DMPs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectTaskConfig {
    /// Demo that turns the hand to the pick-up orientation; absent = the shipped one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pick_demo: Option<PathBuf>,
    /// Demo that turns the hand to the place orientation; absent = the shipped one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub place_demo: Option<PathBuf>,
}

/// Most re-grasps `[tasks] regrasp_tries` allows (each costs ~1.3 s of a plan).
pub const MAX_REGRASP_TRIES: u32 = 5;

/// `[tasks]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TasksConfig {
    /// Peak Cartesian speed of point-to-point segments (m/s).
    pub segment_speed: f64,
    /// Peak angular speed of segments (rad/s).
    pub segment_angular_speed: f64,
    /// Shortest segment (s).
    pub min_segment_s: f64,
    /// Pause after each step (s).
    pub settle_s: f64,
    /// The longest the task plans wait for the hand to finish closing or opening (s);
    /// a hand still moving then is stuck (the Franka Hand travels its 80 mm stroke in
    /// 0.8 s at 50 mm/s per finger, datasheet) and the plan aborts and retreats instead of
    /// waiting for ever.
    pub hand_timeout_s: f64,
    /// Height above the object the top approach hovers at before descending (m).
    pub hover_m: f64,
    /// Peak speed of the top grasp's descent from the hover point to the grasp point
    /// (m/s). A finger that meets the orange's top at the segment speed knocked the
    /// wrist past the joint-velocity guard (joint 7 at 2.49 rad/s against 2.35; 3 of 200
    /// static oranges, `graspd sim --scenario static --objects orange --trials 200`).
    pub descent_speed: f64,
    /// Distance before the object the side approach stops at before moving in (m).
    pub side_standoff_m: f64,
    /// The horizontal direction `[x, y]` (base frame, either sense) the fingers of a top
    /// grasp close along. Default base x: the only direction both cameras see across
    /// (the top camera looks down, the side camera along −y; y is the side camera's
    /// depth and z the top camera's), so the one the estimate errs least in — measured
    /// RMS 2.7 mm in x against 3.7 mm in y, static oranges
    /// (`graspd sim --scenario static --objects orange --trials 60 --seed 1 --trace DIR`).
    pub top_closing_axis: [f64; 2],
    /// The hand is blocked when, at the end of the move in, it stopped this far (m)
    /// short of the grasp point along its approach: a finger rests on the object's top
    /// (the orange off the fingers' centre by more than their clearance). It then backs
    /// out and comes in again re-centred, up to `regrasp_tries` times (`plan::grasp_point::
    /// recentred`). A hand that reached the grasp point is within 1 mm of it; one resting
    /// on an orange stops 12–20 mm short (`--trace` of the static orange runs).
    pub blocked_m: f64,
    /// How often a blocked hand backs out and comes in again before it closes anyway.
    pub regrasp_tries: u32,
    /// Lift after grasping (m).
    pub lift_m: f64,
    /// Setting an object down off the belt (the conveyor plan's `lower to place`), the last
    /// this many metres above the place location are lowered at most at `touchdown_speed`, so the object meets the table at that speed
    /// rather than the segment's; 0 lowers the whole way at `touchdown_speed`.
    pub touchdown_m: f64,
    /// Peak speed of that last part (m/s).
    pub touchdown_speed: f64,
    /// The release starts once the measured TCP is this far above the lowering's set-point
    /// (m): the table holds the object up. Above the sag of a held object under its weight.
    pub touchdown_contact_m: f64,
    /// The angle (degrees) a bowl taken by its rim hangs tilted in the hand, its far side
    /// down: the vertical pads squeeze the slanted wall flat, so the lifted bowl turns by
    /// the wall's slant. The conveyor plan turns the hand back by it after the lift
    /// (`plan::grasp_point::levelling_orientation`), so the bowl is carried and set down
    /// level; 0 = not turned. The planner's bowl model: rim 150 mm, foot 90 mm across,
    /// 65 mm high, slant atan(30 / 65) = 24.8°; the traces agree (`graspd sim --scenario
    /// conveyor --speeds 0.02 --trials 60 --seed 1 --trace DIR`: the held bowl's centre
    /// 5.2 cm from the TCP horizontally and 4.5–5.1 cm below it, against 7.3 and 2.25 cm
    /// level).
    pub rim_grasp_tilt_deg: f64,
    /// Duration of the final descent onto a moving object (s).
    pub descend_s: f64,
    /// The shortest descent onto a moving object (s): when no meeting at `descend_s` and
    /// `approach_speed` lies in reach (a fast belt), the conveyor plan tries quicker gaits
    /// in even steps down to this descent and up to `approach_speed_max`
    /// (`plan::conveyor::Gait`); equal to `descend_s` = never quicker.
    pub descend_min_s: f64,
    /// Detections the estimate must have before a plan starts.
    pub min_detections: u32,
    /// The conveyor approach starts only once the track's constant-velocity motion explains
    /// its own estimates of this last stretch of time (s), each within
    /// `confirm_tolerance_m` in the belt plane; a young track, or one being pushed by a
    /// disturbance, waits. When waiting longer would lose the meeting point (out of reach),
    /// the approach starts on the agreement of two estimates alone.
    pub confirm_window_s: f64,
    /// The horizontal distance (m) within which the track's constant-velocity motion must
    /// explain its estimates over `confirm_window_s`.
    pub confirm_tolerance_m: f64,
    /// An estimate older than this is stale (s): nothing moves towards it.
    pub stale_s: f64,
    /// Where the arm waits for objects on the belt (TCP position, m); the start
    /// orientation is kept.
    pub conveyor_wait: [f64; 3],
    /// Peak speed of the approach to a moving object (m/s).
    pub approach_speed: f64,
    /// Peak speed of the quickest approach (m/s), for objects too fast for
    /// `approach_speed` (see `descend_min_s`); equal to `approach_speed` = never quicker.
    pub approach_speed_max: f64,
    /// The horizontal direction `[x, y]` (base frame, either sense) the fingers close along
    /// in the conveyor plan: on the way to the waiting pose the hand turns about the
    /// vertical to it (`plan::grasp_point::top_grasp_orientation`); `[0, 0]` (the default)
    /// keeps the start orientation (the shipped start pose closes along base y, along the
    /// belt). Across the belt (`[1, 0]`) was measured worse: `graspd sim --scenario conveyor
    /// --speeds 0.02,0.10 --trials 60 --seed 1`: at 10 cm/s every trial ended in a safety
    /// stop while carrying, and at 2 cm/s 5 of the first 35 failed (the closing fingers
    /// dragged the bowl across the belt, or the carry stopped), against none.
    pub conveyor_closing_axis: [f64; 2],
    /// The belt's direction of travel `[x, y]` (base frame, either sense): objects ride
    /// the belt, so a velocity across it is a passing push (or a young track's error), not
    /// a motion that lasts. The conveyor plan's prediction over seconds keeps the velocity
    /// along the belt and lets the one across it die out over `cross_belt_s`; `[0, 0]`:
    /// no belt direction known, the whole velocity is extrapolated. Default base y, the
    /// shipped belt's.
    pub belt_direction: [f64; 2],
    /// The time (s) over which a velocity across the belt dies out in the conveyor plan's
    /// prediction: the object moves on across it by at most `v⊥ · cross_belt_s`.
    pub cross_belt_s: f64,
    /// Meeting points must lie in this box (m, base frame): lower corner.
    pub reach_min: [f64; 3],
    /// Upper corner.
    pub reach_max: [f64; 3],
    /// The orange (paper A: from the top).
    pub orange: ObjectTaskConfig,
    /// The bottle (paper A: from the side).
    pub bottle: ObjectTaskConfig,
}

impl Default for TasksConfig {
    fn default() -> Self {
        TasksConfig {
            segment_speed: 0.35,
            segment_angular_speed: 1.2,
            min_segment_s: 0.5,
            settle_s: 0.15,
            hand_timeout_s: 3.0,
            hover_m: 0.10,
            descent_speed: 0.1,
            side_standoff_m: 0.12,
            top_closing_axis: [1.0, 0.0],
            blocked_m: 0.005,
            regrasp_tries: 2,
            lift_m: 0.15,
            // A bowl hanging tilted from its rim meets the table up to 3 cm before the
            // planned place height (measured: `graspd sim --scenario conveyor`, the
            // object's height at first contact during `lower to place`).
            touchdown_m: 0.04,
            // Measured, `graspd sim --scenario conveyor --speeds 0.06 --trials 40 --seed 1`
            // (README "Safety stops"): the full-speed lowering (≈0.3 m/s at contact) had 9
            // wrist stops in `lower to place`; 0.05 and 0.10 m/s had none but pressed the
            // tilted bowl slowly instead of knocking it flat (25 and 15 `misplaced`);
            // 0.15 m/s: no stop, no `misplaced`.
            touchdown_speed: 0.15,
            // 5 mm ≈ 2.6 N at the default 525 N/m; a held bowl sags ~3 mm below the
            // set-point under its weight (measured in the same runs), the other way.
            // Without this early end, 6 `misplaced` in the same 40 trials.
            touchdown_contact_m: 0.005,
            rim_grasp_tilt_deg: 25.0,
            descend_s: 1.1,
            // With approach_speed_max 0.8, measured `graspd sim --scenario conveyor
            // --speeds 0.20 --filters pf --trials 100 --seed 1` (0.5 / 1.1 alone: 4 %):
            // 0.6 s 100 %, 0.7 s 100 %; with 1.0 m/s, 0.6 s 100 %, 0.8 s 99 % (a joint 4
            // velocity stop).
            descend_min_s: 0.6,
            min_detections: 8,
            // Measured, `graspd sim --scenario conveyor --speeds 0.10,0.14 --filters pf
            // --trials 60 --seed 1`: 0.5 s 93.3 / 85.0 %, 1.0 s 98.3 / 86.7 % (a push
            // passes before the plan; a fast object still goes on agreement, see
            // `plan::conveyor::MIN_URGENT_AGE_S`).
            confirm_window_s: 1.0,
            confirm_tolerance_m: 0.004,
            stale_s: 0.4,
            conveyor_wait: [0.45, 0.05, 0.30],
            approach_speed: 0.5,
            approach_speed_max: 0.8,
            conveyor_closing_axis: [0.0, 0.0],
            belt_direction: [0.0, 1.0],
            cross_belt_s: 0.3,
            reach_min: [0.25, -0.5, 0.0],
            reach_max: [0.75, 0.55, 0.7],
            orange: ObjectTaskConfig::default(),
            bottle: ObjectTaskConfig::default(),
        }
    }
}

impl TasksConfig {
    /// A minimum-jerk segment from `from` to `to` (position, orientation) at peak speed
    /// `speed` (m/s), with `segment_angular_speed` and `min_segment_s`.
    pub fn segment(
        &self,
        from: (Vector3<f64>, UnitQuaternion<f64>),
        to: (Vector3<f64>, UnitQuaternion<f64>),
        speed: f64,
    ) -> Segment {
        Segment::new(
            from.0,
            from.1,
            to.0,
            to.1,
            speed,
            self.segment_angular_speed,
            self.min_segment_s,
        )
    }

    /// Checks the values: `(key, message)` of the first bad one.
    pub fn check(&self) -> Result<(), ConfigProblem> {
        for (k, v, lo, hi) in [
            ("tasks.segment_speed", self.segment_speed, 0.01, 1.5),
            (
                "tasks.segment_angular_speed",
                self.segment_angular_speed,
                0.05,
                3.0,
            ),
            ("tasks.min_segment_s", self.min_segment_s, 0.05, 10.0),
            ("tasks.settle_s", self.settle_s, 0.0, 5.0),
            ("tasks.hand_timeout_s", self.hand_timeout_s, 0.5, 60.0),
            ("tasks.hover_m", self.hover_m, 0.0, 0.5),
            ("tasks.descent_speed", self.descent_speed, 0.01, 1.5),
            ("tasks.side_standoff_m", self.side_standoff_m, 0.0, 0.5),
            ("tasks.blocked_m", self.blocked_m, 0.001, 0.05),
            ("tasks.lift_m", self.lift_m, 0.0, 0.5),
            ("tasks.touchdown_m", self.touchdown_m, 0.0, 0.2),
            ("tasks.touchdown_speed", self.touchdown_speed, 0.005, 1.5),
            (
                "tasks.touchdown_contact_m",
                self.touchdown_contact_m,
                0.001,
                0.05,
            ),
            (
                "tasks.rim_grasp_tilt_deg",
                self.rim_grasp_tilt_deg,
                0.0,
                60.0,
            ),
            ("tasks.descend_s", self.descend_s, 0.1, 5.0),
            ("tasks.stale_s", self.stale_s, 0.05, 10.0),
            ("tasks.confirm_window_s", self.confirm_window_s, 0.0, 2.0),
            (
                "tasks.confirm_tolerance_m",
                self.confirm_tolerance_m,
                0.0005,
                0.1,
            ),
            ("tasks.approach_speed", self.approach_speed, 0.01, 1.5),
            (
                "tasks.approach_speed_max",
                self.approach_speed_max,
                0.01,
                1.5,
            ),
            ("tasks.descend_min_s", self.descend_min_s, 0.1, 5.0),
            ("tasks.cross_belt_s", self.cross_belt_s, 0.0, 10.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(ConfigProblem::new(
                    k.to_string(),
                    format!("is {v}; allowed {lo} to {hi}"),
                ));
            }
        }
        if self.approach_speed_max < self.approach_speed {
            return Err(ConfigProblem::new(
                "tasks.approach_speed_max",
                format!(
                    "is {}; must be at least tasks.approach_speed = {}",
                    self.approach_speed_max, self.approach_speed
                ),
            ));
        }
        if self.descend_min_s > self.descend_s {
            return Err(ConfigProblem::new(
                "tasks.descend_min_s",
                format!(
                    "is {}; must be at most tasks.descend_s = {}",
                    self.descend_min_s, self.descend_s
                ),
            ));
        }
        if self.regrasp_tries > MAX_REGRASP_TRIES {
            return Err(ConfigProblem::new(
                "tasks.regrasp_tries",
                format!(
                    "is {}; allowed 0 to {MAX_REGRASP_TRIES}",
                    self.regrasp_tries
                ),
            ));
        }
        let [ax, ay] = self.top_closing_axis;
        if !(ax.is_finite() && ay.is_finite() && ax.hypot(ay) >= 1e-3) {
            return Err(ConfigProblem::new(
                "tasks.top_closing_axis",
                format!("is [{ax}, {ay}]; must be a finite horizontal direction, not [0, 0]"),
            ));
        }
        let [cx, cy] = self.conveyor_closing_axis;
        if !(cx.is_finite() && cy.is_finite()) {
            return Err(ConfigProblem::new(
                "tasks.conveyor_closing_axis",
                format!("is [{cx}, {cy}]; must be a finite horizontal direction, or [0, 0]"),
            ));
        }
        let [bx, by] = self.belt_direction;
        if !(bx.is_finite() && by.is_finite()) {
            return Err(ConfigProblem::new(
                "tasks.belt_direction",
                format!("is [{bx}, {by}]; must be a finite horizontal direction, or [0, 0]"),
            ));
        }
        for i in 0..3 {
            if !self.conveyor_wait[i].is_finite() {
                return Err(ConfigProblem::new(
                    format!("tasks.conveyor_wait[{i}]"),
                    "must be a finite number (m)",
                ));
            }
            let (lo, hi) = (self.reach_min[i], self.reach_max[i]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(ConfigProblem::new(
                    format!("tasks.reach_max[{i}]"),
                    format!("must be finite and above reach_min[{i}] = {lo}"),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grasp_keys_are_checked() {
        assert!(TasksConfig::default().check().is_ok());
        let keep = TasksConfig {
            conveyor_closing_axis: [0.0, 0.0],
            ..TasksConfig::default()
        };
        assert!(keep.check().is_ok(), "[0, 0] keeps the start orientation");
        for (bad, key) in [
            (
                TasksConfig {
                    top_closing_axis: [0.0, 0.0],
                    ..TasksConfig::default()
                },
                "tasks.top_closing_axis",
            ),
            (
                TasksConfig {
                    top_closing_axis: [f64::NAN, 1.0],
                    ..TasksConfig::default()
                },
                "tasks.top_closing_axis",
            ),
            (
                TasksConfig {
                    conveyor_closing_axis: [f64::INFINITY, 0.0],
                    ..TasksConfig::default()
                },
                "tasks.conveyor_closing_axis",
            ),
            (
                TasksConfig {
                    belt_direction: [f64::NAN, 1.0],
                    ..TasksConfig::default()
                },
                "tasks.belt_direction",
            ),
            (
                TasksConfig {
                    cross_belt_s: -0.1,
                    ..TasksConfig::default()
                },
                "tasks.cross_belt_s",
            ),
            (
                TasksConfig {
                    rim_grasp_tilt_deg: 90.0,
                    ..TasksConfig::default()
                },
                "tasks.rim_grasp_tilt_deg",
            ),
            (
                TasksConfig {
                    approach_speed_max: 0.4,
                    ..TasksConfig::default()
                },
                "tasks.approach_speed_max",
            ),
            (
                TasksConfig {
                    descend_min_s: 1.2,
                    ..TasksConfig::default()
                },
                "tasks.descend_min_s",
            ),
            (
                TasksConfig {
                    blocked_m: 0.0,
                    ..TasksConfig::default()
                },
                "tasks.blocked_m",
            ),
            (
                TasksConfig {
                    regrasp_tries: MAX_REGRASP_TRIES + 1,
                    ..TasksConfig::default()
                },
                "tasks.regrasp_tries",
            ),
        ] {
            let e = bad.check().expect_err(key);
            assert_eq!(e.key, key);
        }
    }
}
