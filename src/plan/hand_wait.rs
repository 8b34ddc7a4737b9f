//! The task plans' wait for the hand: a close or an open the hand has not finished within
//! `tasks.hand_timeout_s` (the Franka Hand travels its 80 mm stroke in 0.8 s) is a stuck
//! hand, and the plan aborts and retreats rather than wait for ever.

use crate::gripper::GripperState;
use crate::object::ObjectClass;

/// Why a plan gives up on a close that has not finished after `timeout_s`
/// (the batch trials count it as `missed_grasp`).
pub fn closing_stuck(class: ObjectClass, timeout_s: f64, hand: &GripperState) -> String {
    format!(
        "the hand did not finish closing on the {} within {timeout_s:.1} s \
         (tasks.hand_timeout_s; still moving at {:.0} % of its stroke)",
        class.name(),
        100.0 * hand.opening
    )
}

/// Why a plan gives up on an open that has not finished after `timeout_s`.
pub fn opening_stuck(timeout_s: f64, hand: &GripperState) -> String {
    format!(
        "the hand did not finish opening within {timeout_s:.1} s \
         (tasks.hand_timeout_s; at {:.0} % of its stroke{})",
        100.0 * hand.opening,
        if hand.moving { ", still moving" } else { "" }
    )
}
