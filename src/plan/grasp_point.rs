//! Where the TCP goes to grasp an object: an offset from the tracked centre of the
//! object's bounding box, from the planner's model of the object (its nominal size).
//!
//! - Orange, bottle: the centre (the fingers close across it; both fit the 80 mm stroke).
//! - Bowl: a 150 mm bowl does not fit between the Franka Hand's fingers, so the hand takes
//!   it by the wall at the rim: the TCP goes `r_rim − t/2` from the centre along the
//!   fingers' closing axis (the TCP's y, made horizontal), to the side nearer the robot's
//!   base, and [`RIM_GRIP_DEPTH_M`] below the rim's top, so one finger is inside the bowl,
//!   one outside, and the pads squeeze the wall.

use nalgebra::{UnitQuaternion, Vector3};

use crate::object::ObjectClass;

/// The planner's model of the bowl's wall thickness (m).
pub const BOWL_WALL_M: f64 = 0.004;
/// How far below the rim's top the pad centres grip the wall (m): the 17 mm pads then
/// cover the top ~18 mm of the wall.
pub const RIM_GRIP_DEPTH_M: f64 = 0.010;

/// The grasp orientation for a hand at orientation `hand`: turned about its approach axis
/// (TCP z) so that the fingers close horizontally, the smallest such turn. A side grasp of
/// the standing bottle needs it: with the closing axis vertical the pads land on the
/// bottle's side instead of around it, and the Franka Hand's housing, 200 mm long along
/// that axis, reaches down to the table from the bottle's mid-height. A top approach
/// (approach vertical) already closes horizontally and is returned unchanged.
pub fn grasp_orientation(hand: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let approach = hand * Vector3::z();
    let closing = hand * Vector3::y();
    let Some(horizontal) = Vector3::z().cross(&approach).try_normalize(1e-3) else {
        return *hand;
    };
    // The horizontal closing direction nearer the current one.
    let target = if horizontal.dot(&closing) >= 0.0 {
        horizontal
    } else {
        -horizontal
    };
    let angle = closing
        .cross(&target)
        .dot(&approach)
        .atan2(closing.dot(&target));
    UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(approach), angle) * hand
}

/// The TCP's grasp position minus the object's tracked centre, for a hand with
/// orientation `hand` grasping an object of `class` centred at `centre` (base frame).
pub fn grasp_offset(
    class: ObjectClass,
    hand: &UnitQuaternion<f64>,
    centre: &Vector3<f64>,
) -> Vector3<f64> {
    if class != ObjectClass::Bowl {
        return Vector3::zeros();
    }
    let size = class.typical_size();
    let closing = hand * Vector3::y();
    let horizontal = Vector3::new(closing.x, closing.y, 0.0);
    let Some(axis) = horizontal.try_normalize(1e-6) else {
        return Vector3::zeros();
    };
    // Toward the base: the side whose rim point is closer to the base's z axis.
    let toward_base = if axis.dot(&Vector3::new(centre.x, centre.y, 0.0)) > 0.0 {
        -axis
    } else {
        axis
    };
    let radial = size[0] / 2.0 - BOWL_WALL_M / 2.0;
    toward_base * radial + Vector3::new(0.0, 0.0, size[2] / 2.0 - RIM_GRIP_DEPTH_M)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_side_grasp_turns_the_fingers_to_close_horizontally() {
        // Approach along +y, closing axis vertical (the bottle's pick demo's end).
        let q = UnitQuaternion::from_basis_unchecked(&[Vector3::x(), -Vector3::z(), Vector3::y()]);
        let g = grasp_orientation(&q);
        assert!(((g * Vector3::z()) - Vector3::y()).norm() < 1e-9);
        assert!((g * Vector3::y()).z.abs() < 1e-9, "{}", g * Vector3::y());
        // A top approach is left as it is.
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.3);
        assert!(grasp_orientation(&down).angle_to(&down) < 1e-12);
    }

    #[test]
    fn the_bowl_is_taken_by_the_rim_nearer_the_base_and_the_others_at_their_centre() {
        // TCP down, closing axis along base x.
        let q = UnitQuaternion::from_euler_angles(
            std::f64::consts::PI,
            0.0,
            -std::f64::consts::FRAC_PI_2,
        );
        assert!(((q * Vector3::y()).x.abs() - 1.0).abs() < 1e-9);
        let centre = Vector3::new(0.45, 0.2, 0.0925);
        let o = grasp_offset(ObjectClass::Bowl, &q, &centre);
        assert!((o.x + (0.075 - 0.002)).abs() < 1e-9, "{o}");
        assert!(
            o.y.abs() < 1e-9 && (o.z - (0.0325 - 0.010)).abs() < 1e-9,
            "{o}"
        );
        assert_eq!(
            grasp_offset(ObjectClass::Orange, &q, &centre),
            Vector3::zeros()
        );
        assert_eq!(
            grasp_offset(ObjectClass::Bottle, &q, &centre),
            Vector3::zeros()
        );
    }
}
