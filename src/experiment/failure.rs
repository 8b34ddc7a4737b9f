//! Why a batch trial failed: one named reason per failed trial, counted per row of
//! `graspd sim --json` (`"failures": {"<reason>": count}`) and printed as the table's most
//! frequent reason.
//!
//! The world (contact physics) reports what it saw by setting the reason itself
//! (`slipped`, `collision`, …: [`FailureReason`] is the one list, add a variant and its
//! name here); otherwise [`classify`] derives it, first match wins: a safety stop of the
//! loop; the planner's abort (the reason it gave, [`FailureReason::of_planner_abort`]); the
//! object ran off the belt; never grasped (the hand never closed on it within the trial's
//! time: `timeout`); grasped but released outside the place tolerance (`misplaced`).

use serde::Serialize;

/// Why a trial failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(into = "&'static str")]
#[non_exhaustive]
pub enum FailureReason {
    /// The hand closed without the object between its fingers.
    MissedGrasp,
    /// The object left the closed hand before the release.
    Slipped,
    /// The arm or the hand touched the table, the belt or the object where it must not.
    Collision,
    /// The planner found no time at which the arm can meet the moving object.
    NoMeetingPoint,
    /// The meeting point (or a static object) lies outside the reachable workspace.
    OutOfReach,
    /// The object's estimate grew older than `[tasks] stale_s` during the approach.
    StaleEstimate,
    /// The tracker lost the object during the descent.
    LostTrack,
    /// The track's speed or value was implausible (a young or disturbed track).
    ImplausibleTrack,
    /// A plan step could not be planned (a DMP or segment outside the safety box, …).
    PlanFailed,
    /// The loop's safety layer stopped the arm.
    SafetyStop,
    /// The object was released outside the place tolerance.
    Misplaced,
    /// The object ran off the end of the belt without being grasped.
    RanOffBelt,
    /// The trial's time ran out before the hand closed on the object.
    Timeout,
}

impl FailureReason {
    /// Every reason, in the order above.
    pub const ALL: [FailureReason; 13] = [
        FailureReason::MissedGrasp,
        FailureReason::Slipped,
        FailureReason::Collision,
        FailureReason::NoMeetingPoint,
        FailureReason::OutOfReach,
        FailureReason::StaleEstimate,
        FailureReason::LostTrack,
        FailureReason::ImplausibleTrack,
        FailureReason::PlanFailed,
        FailureReason::SafetyStop,
        FailureReason::Misplaced,
        FailureReason::RanOffBelt,
        FailureReason::Timeout,
    ];

    /// The name in JSON and tables.
    pub fn name(self) -> &'static str {
        match self {
            FailureReason::MissedGrasp => "missed_grasp",
            FailureReason::Slipped => "slipped",
            FailureReason::Collision => "collision",
            FailureReason::NoMeetingPoint => "no_meeting_point",
            FailureReason::OutOfReach => "out_of_reach",
            FailureReason::StaleEstimate => "stale_estimate",
            FailureReason::LostTrack => "lost_track",
            FailureReason::ImplausibleTrack => "implausible_track",
            FailureReason::PlanFailed => "plan_failed",
            FailureReason::SafetyStop => "safety_stop",
            FailureReason::Misplaced => "misplaced",
            FailureReason::RanOffBelt => "ran_off_belt",
            FailureReason::Timeout => "timeout",
        }
    }

    /// The reason behind a planner's abort message (`plan::conveyor`, `plan::pick_place`).
    pub fn of_planner_abort(why: &str) -> FailureReason {
        let has = |s: &str| why.contains(s);
        if has("closed without") || has("did not finish closing") {
            FailureReason::MissedGrasp
        } else if has("no meeting point") {
            FailureReason::NoMeetingPoint
        } else if has("outside the reachable workspace") {
            FailureReason::OutOfReach
        } else if has("went stale") {
            FailureReason::StaleEstimate
        } else if has("track was lost") {
            FailureReason::LostTrack
        } else if has("implausible") || has("not finite") {
            FailureReason::ImplausibleTrack
        } else if has("ran off the end of the belt") {
            FailureReason::RanOffBelt
        } else {
            FailureReason::PlanFailed
        }
    }
}

impl From<FailureReason> for &'static str {
    fn from(r: FailureReason) -> Self {
        r.name()
    }
}

impl std::fmt::Display for FailureReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a finished trial tells about its failure (see the module doc).
#[derive(Debug, Clone, Default)]
pub struct TrialFacts<'a> {
    /// A reason the world set (contact physics: slipped, collision, …).
    pub world: Option<FailureReason>,
    /// The loop's safety stop.
    pub safety_stop: Option<&'a str>,
    /// The planner's abort message.
    pub abort: Option<&'a str>,
    /// The object ran off the belt.
    pub fell_off: bool,
    /// The hand closed on the object.
    pub grasped: bool,
    /// Released within the place tolerance.
    pub placed: bool,
}

/// The failure of a trial, `None` when it succeeded.
pub fn classify(f: &TrialFacts<'_>) -> Option<FailureReason> {
    if let Some(w) = f.world {
        return Some(w);
    }
    if f.safety_stop.is_some() {
        return Some(FailureReason::SafetyStop);
    }
    if let Some(a) = f.abort {
        return Some(FailureReason::of_planner_abort(a));
    }
    if f.fell_off && !f.grasped {
        return Some(FailureReason::RanOffBelt);
    }
    if !f.grasped {
        return Some(FailureReason::Timeout);
    }
    if !f.placed {
        return Some(FailureReason::Misplaced);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::object::ObjectClass;
    use crate::plan::conveyor::occluded_track;
    use crate::plan::task::ObjectTrack;
    use nalgebra::Vector3;

    #[test]
    fn a_hand_stuck_closing_counts_as_a_missed_grasp() {
        assert_eq!(
            FailureReason::of_planner_abort(
                "the hand did not finish closing on the bottle within 3.0 s \
                 (tasks.hand_timeout_s; still moving at 82 % of its stroke)"
            ),
            FailureReason::MissedGrasp
        );
    }

    #[test]
    fn an_object_pushed_off_its_predicted_path_counts_as_a_lost_track() {
        let on_belt = |t: f64, dx: f64| ObjectTrack {
            class: ObjectClass::Bowl,
            t,
            position: Vector3::new(0.5 + dx, -0.25 + 0.06 * (t - 1.0), 0.05),
            velocity: Vector3::new(0.0, 0.06, 0.0),
            acceleration: Vector3::zeros(),
        };
        // Held at t = 1 s; one second later seen 0.2 m off the belt's line, inside the
        // planned occlusion (until 3 s).
        let lost = occluded_track(&on_belt(1.0, 0.0), Some(&on_belt(2.0, 0.2)), 2.1, 3.0, 0.4)
            .unwrap_err();
        assert_eq!(
            FailureReason::of_planner_abort(&lost),
            FailureReason::LostTrack
        );
    }

    #[test]
    fn names_are_distinct_snake_case() {
        let mut names: Vec<&str> = FailureReason::ALL.iter().map(|r| r.name()).collect();
        assert!(
            names
                .iter()
                .all(|n| n.chars().all(|c| c.is_ascii_lowercase() || c == '_'))
        );
        names.sort();
        names.dedup();
        assert_eq!(names.len(), FailureReason::ALL.len());
    }

    #[test]
    fn the_planners_abort_messages_map_to_their_reasons() {
        // The messages as plan::conveyor and plan::pick_place write them.
        for (why, reason) in [
            (
                "the hand closed without the bowl",
                FailureReason::MissedGrasp,
            ),
            (
                "no meeting point within 6 s: the object is faster than the arm",
                FailureReason::NoMeetingPoint,
            ),
            (
                "meeting point (0.1, 0.2, 0.3) m at t = 4 s is outside the reachable workspace",
                FailureReason::OutOfReach,
            ),
            (
                "the object's estimate went stale during the approach",
                FailureReason::StaleEstimate,
            ),
            (
                "the object's track was lost during the descent",
                FailureReason::LostTrack,
            ),
            (
                "the object's estimated speed 0.80 m/s is implausible for a belt",
                FailureReason::ImplausibleTrack,
            ),
            ("a DMP left the workspace", FailureReason::PlanFailed),
        ] {
            assert_eq!(FailureReason::of_planner_abort(why), reason, "{why}");
        }
    }

    #[test]
    fn classification_order() {
        let ok = TrialFacts {
            grasped: true,
            placed: true,
            ..Default::default()
        };
        assert_eq!(classify(&ok), None);
        let stop = TrialFacts {
            safety_stop: Some("Workspace"),
            abort: Some("the hand closed without the orange"),
            ..Default::default()
        };
        assert_eq!(classify(&stop), Some(FailureReason::SafetyStop));
        let world = TrialFacts {
            world: Some(FailureReason::Slipped),
            ..stop.clone()
        };
        assert_eq!(classify(&world), Some(FailureReason::Slipped));
        let misplaced = TrialFacts {
            grasped: true,
            ..Default::default()
        };
        assert_eq!(classify(&misplaced), Some(FailureReason::Misplaced));
        assert_eq!(
            classify(&TrialFacts::default()),
            Some(FailureReason::Timeout)
        );
        let off = TrialFacts {
            fell_off: true,
            ..Default::default()
        };
        assert_eq!(classify(&off), Some(FailureReason::RanOffBelt));
    }
}
