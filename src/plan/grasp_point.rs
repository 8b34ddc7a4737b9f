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

/// The top grasp's orientation for a hand at orientation `hand` (approach pointing down):
/// turned about the vertical so that the fingers close along `closing` (a horizontal
/// direction in the base frame, either sense: the smaller turn), e.g. the direction the
/// cameras localize best (`[tasks] top_closing_axis`). A hand not approaching from above
/// (approach more than 45° from straight down) or a `closing` with no horizontal length
/// is returned unchanged.
pub fn top_grasp_orientation(
    hand: &UnitQuaternion<f64>,
    closing: &Vector3<f64>,
) -> UnitQuaternion<f64> {
    let approach = hand * Vector3::z();
    if approach.z > -std::f64::consts::FRAC_1_SQRT_2 {
        return *hand;
    }
    let Some(target) = Vector3::new(closing.x, closing.y, 0.0).try_normalize(1e-6) else {
        return *hand;
    };
    let now = hand * Vector3::y();
    let now = Vector3::new(now.x, now.y, 0.0);
    // The turn about the vertical from the closing axis now to ±target, within ±90°.
    let mut angle = now.y.atan2(now.x);
    angle = target.y.atan2(target.x) - angle;
    let half = std::f64::consts::FRAC_PI_2;
    while angle > half {
        angle -= std::f64::consts::PI;
    }
    while angle < -half {
        angle += std::f64::consts::PI;
    }
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle) * hand
}

/// How much farther (m) along the closing axis than the hand was pushed the object's
/// centre lies when a finger rests on its top: the finger pressing on the orange's
/// shoulder pushes the compliant hand outward and rolls the orange with it (both 9–12 mm),
/// until the orange's centre is 3.3–3.8 mm beyond the TCP (`graspd sim --scenario static
/// --objects orange --trials 60 --seed 1 --trace DIR`, trials 16 and 27); a pad corner
/// resting on a 75 mm sphere 7 mm above its centre is 2.9 mm off (geometry).
pub const RECENTRE_BEYOND_M: f64 = 0.003;

/// True when a hand sent to `target` stopped at `arm` more than `blocked_m` short of it
/// along its approach direction `approach` (something under the fingers).
pub fn blocked(
    target: &Vector3<f64>,
    arm: &Vector3<f64>,
    approach: &Vector3<f64>,
    blocked_m: f64,
) -> bool {
    approach
        .try_normalize(1e-9)
        .is_some_and(|a| (target - arm).dot(&a) > blocked_m)
}

/// Where a hand blocked at `arm` on its way to `target` comes in again: `target` moved
/// along the fingers' closing axis `closing` to where the object pushed the hand, and
/// [`RECENTRE_BEYOND_M`] farther the same way (where the object's centre is).
pub fn recentred(
    target: &Vector3<f64>,
    arm: &Vector3<f64>,
    closing: &Vector3<f64>,
) -> Vector3<f64> {
    let Some(c) = closing.try_normalize(1e-9) else {
        return *target;
    };
    let pushed = (arm - target).dot(&c);
    target + c * (pushed + RECENTRE_BEYOND_M.copysign(pushed))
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

/// The hand orientation that holds a bowl, taken by its rim with `hold` (the TCP's grasp
/// point minus the bowl's centre, from [`grasp_offset`]), level: `hand` turned by
/// `tilt_rad` about the horizontal axis through the TCP across the line from the grip to
/// the centre, lifting the bowl's far side.
///
/// The vertical pads squeeze the wall flat, so a lifted bowl turns in the hand until the
/// slanted wall stands vertical: it hangs with its far side down by the wall's slant
/// (`[tasks] rim_grasp_tilt_deg`) and, set down like that, it met the table with its far
/// edge first and often came to rest tilted (the `misplaced` trials). The wall stays flat
/// against the pads, so turning the hand back by the slant levels the bowl. Returns
/// `hand` unchanged for a hold without a horizontal part (not a rim grasp) or a zero tilt.
pub fn levelling_orientation(
    hand: &UnitQuaternion<f64>,
    hold: &Vector3<f64>,
    tilt_rad: f64,
) -> UnitQuaternion<f64> {
    // From the grip toward the centre, horizontal.
    let Some(towards_centre) = Vector3::new(-hold.x, -hold.y, 0.0).try_normalize(1e-6) else {
        return *hand;
    };
    // The bowl hangs turned by +tilt about z × u (its centre goes down); undo that.
    let axis = nalgebra::Unit::new_normalize(Vector3::z().cross(&towards_centre));
    UnitQuaternion::from_axis_angle(&axis, -tilt_rad) * hand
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
    fn a_top_grasp_turns_the_fingers_to_close_along_the_given_axis() {
        // The orange pick demo's end: TCP down, closing axis at −45° in the table plane.
        let demo: UnitQuaternion<f64> = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            0.0, 0.923_886, 0.382_667, 0.0,
        ));
        let closing = demo * Vector3::y();
        assert!((closing.x - closing.y.abs()).abs() < 1e-3, "{closing}");
        for axis in [Vector3::x(), -Vector3::x()] {
            let g = top_grasp_orientation(&demo, &axis);
            // Closing along ±x, still approaching straight down, turned by 45° only.
            assert!(
                ((g * Vector3::y()).x.abs() - 1.0).abs() < 1e-9,
                "{}",
                g * Vector3::y()
            );
            assert!(((g * Vector3::z()) + Vector3::z()).norm() < 1e-6);
            assert!((g.angle_to(&demo) - std::f64::consts::FRAC_PI_4).abs() < 1e-4);
        }
        // Along y: the nearer sense, again 45°.
        let g = top_grasp_orientation(&demo, &Vector3::y());
        assert!(((g * Vector3::y()).y.abs() - 1.0).abs() < 1e-9);
        assert!((g.angle_to(&demo) - std::f64::consts::FRAC_PI_4).abs() < 1e-4);
        // A side approach and a vertical axis are left as they are.
        let side =
            UnitQuaternion::from_basis_unchecked(&[Vector3::x(), -Vector3::z(), Vector3::y()]);
        assert_eq!(top_grasp_orientation(&side, &Vector3::x()), side);
        assert_eq!(top_grasp_orientation(&demo, &Vector3::z()), demo);
    }

    #[test]
    fn a_hand_resting_on_the_object_is_blocked_and_recentred_where_it_was_pushed() {
        let target = Vector3::new(0.6, 0.2, 0.0375);
        let down = -Vector3::z();
        // At the grasp point, or 1 mm above it: not blocked.
        assert!(!blocked(&target, &target, &down, 0.005));
        let near = target + Vector3::new(0.0, 0.0, 0.001);
        assert!(!blocked(&target, &near, &down, 0.005));
        // A finger on the orange's top: 16 mm short, pushed 12 mm along +x.
        let arm = target + Vector3::new(0.012, 0.001, 0.016);
        assert!(blocked(&target, &arm, &down, 0.005));
        // Past the target along the approach is not short of it.
        let below = target - Vector3::new(0.0, 0.0, 0.016);
        assert!(!blocked(&target, &below, &down, 0.005));
        // Re-centred along the closing axis only, beyond where the hand was pushed.
        let again = recentred(&target, &arm, &Vector3::x());
        assert!((again - (target + Vector3::new(0.015, 0.0, 0.0))).norm() < 1e-12);
        let arm = target + Vector3::new(-0.009, 0.0, 0.016);
        let again = recentred(&target, &arm, &-Vector3::x());
        assert!((again - (target + Vector3::new(-0.012, 0.0, 0.0))).norm() < 1e-12);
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

    #[test]
    fn a_bowl_hanging_tilted_from_its_rim_is_levelled_by_turning_the_hand_back() {
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let tilt = 25f64.to_radians();
        for centre_y in [0.2, -0.2] {
            let centre = Vector3::new(0.45, centre_y, 0.0925);
            let hold = grasp_offset(ObjectClass::Bowl, &down, &centre);
            assert!(
                hold.y.abs() > 0.07,
                "a rim grasp along the closing axis: {hold}"
            );
            // Hanging: the bowl turned by the slant about the horizontal axis across the
            // line grip → centre, its centre below the grip's level by more than the rim
            // depth (as the traces show: 4.5–5 cm instead of 2.25 cm).
            let u = Vector3::new(-hold.x, -hold.y, 0.0).normalize();
            let hang = UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(Vector3::z().cross(&u)),
                tilt,
            );
            let centre_from_grip = hang * -hold;
            assert!(centre_from_grip.z < -0.045, "{centre_from_grip}");
            // The bowl's pose relative to the hand stays; turn the hand and it is level.
            let in_hand = down.inverse() * hang;
            let level = levelling_orientation(&down, &hold, tilt);
            let bowl_up = (level * in_hand) * Vector3::z();
            assert!((bowl_up - Vector3::z()).norm() < 1e-9, "{bowl_up}");
            assert!((level.angle_to(&down) - tilt).abs() < 1e-9);
        }
        // No horizontal hold (the orange), or no tilt: unchanged.
        assert_eq!(levelling_orientation(&down, &Vector3::zeros(), tilt), down);
        let hold = Vector3::new(0.0, -0.073, 0.0225);
        assert!(levelling_orientation(&down, &hold, 0.0).angle_to(&down) < 1e-12);
    }
}
