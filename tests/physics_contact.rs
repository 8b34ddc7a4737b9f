//! The contact physics of the simulated grasp (issue 12 point 1), scene by scene:
//! the hand holds what its fingers can hold and nothing else, a held object does not slip,
//! the belt carries by friction, a hand pushed into the table is a collision, and the held
//! object's weight reaches the arm as an external joint torque.

use graspd::model::{Frame, JointVector, PandaModel};
use graspd::object::ObjectClass;
use graspd::robot::ExternalTorque;
use graspd::sim::physics::{
    BeltBody, ContactWorld, FingerCommand, GraspCheck, HandPhysics, HandWrench, ObjectBody,
    SceneSpec,
};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

const G: f64 = 9.81;

fn hand(max_opening_m: f64) -> HandPhysics {
    HandPhysics {
        max_opening_m,
        grip_force_n: 70.0,
        closing_speed_mps: 0.1,
        opening_speed_mps: 0.1,
    }
}

fn object(class: ObjectClass, size: [f64; 3], mass: f64, at: Vector3<f64>) -> ObjectBody {
    ObjectBody {
        class,
        size,
        mass,
        friction: 0.6,
        rolling_friction: 0.001,
        wall: 0.004,
        position: at,
        orientation: UnitQuaternion::identity(),
        velocity: Vector3::zeros(),
    }
}

fn scene(object: ObjectBody, hand: HandPhysics, belt: Option<BeltBody>) -> SceneSpec {
    SceneSpec {
        table_height: 0.0,
        table_centre: [0.6, 0.3],
        table_size: [1.0, 1.6],
        belt,
        hand,
        object,
    }
}

/// TCP pointing down (z = −z of the base), closing axis along base y.
fn down(at: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(at),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    )
}

fn run(
    w: &mut ContactWorld,
    steps: usize,
    tcp: impl Fn(usize) -> Isometry3<f64>,
    cmd: Option<FingerCommand>,
) {
    for i in 0..steps {
        w.step(&tcp(i), cmd, [0.0, 0.0]).expect("step");
    }
}

/// Closes on the object from above at `at`, then lifts it 10 cm in 1 s; the contacts'
/// judgement of the grasp once the fingers have stopped, and the object's pose then.
fn grasp_and_lift(w: &mut ContactWorld, at: Vector3<f64>) -> (GraspCheck, Isometry3<f64>) {
    run(w, 300, |_| down(at), None);
    run(w, 1200, |_| down(at), Some(FingerCommand::Close));
    let check = (w.grasp(), w.object_pose());
    run(
        w,
        1000,
        |i| down(at + Vector3::new(0.0, 0.0, 0.1 * i as f64 / 1000.0)),
        Some(FingerCommand::Close),
    );
    check
}

#[test]
fn a_75_mm_orange_is_held_by_the_80_mm_hand_and_not_by_a_50_mm_one() {
    let at = Vector3::new(0.6, 0.2, 0.0375);
    let orange = object(ObjectClass::Orange, [0.075; 3], 0.175, at);
    for (opening, expect_held) in [(0.08, true), (0.05, false)] {
        let spec = scene(orange.clone(), hand(opening), None);
        let start = down(at + Vector3::new(0.0, 0.0, 0.12));
        let mut w = ContactWorld::new(&spec, &start).expect("scene");
        // Settle, then descend toward the orange's centre until a finger touches it (the
        // compliant arm would stop there; this hand follows its target rigidly), close,
        // lift.
        run(&mut w, 300, |_| start, None);
        let mut z = 0.12;
        while z > 0.0 {
            let c = w
                .step(&down(at + Vector3::new(0.0, 0.0, z)), None, [0.0, 0.0])
                .expect("step");
            if c.left_on_object || c.right_on_object {
                break;
            }
            z -= 0.00012;
        }
        let grasp = at + Vector3::new(0.0, 0.0, z.max(0.0));
        let (check, _) = grasp_and_lift(&mut w, grasp);
        // The 50 mm hand's pads press on the orange's top: they touch it, but not with
        // their inner faces, and they stop far short of its width.
        assert_eq!(check.grasped(), expect_held, "opening {opening}: {check:?}");
        if !expect_held {
            assert!(!(check.left_grip && check.right_grip), "{check:?}");
            assert!(check.opening < check.width.0, "{check:?}");
        }
        let lifted = w.object_pose().translation.vector.z - at.z;
        if expect_held {
            assert!(
                z <= 0.0,
                "the open 80 mm hand reached the centre without touching"
            );
        }
        let c = *w.contacts();
        if expect_held {
            assert!(
                lifted > 0.09,
                "opening {opening}: the orange rose {lifted} m"
            );
            assert!(c.left_on_object && c.right_on_object);
            assert!((w.opening() - 0.075).abs() < 0.003, "{}", w.opening());
        } else {
            assert!(
                lifted < 0.01,
                "opening {opening}: the orange rose {lifted} m"
            );
            assert!(!(c.left_on_object && c.right_on_object));
        }
    }
}

#[test]
fn a_held_bottle_barely_slips_and_its_weight_reaches_the_arm() {
    // Standing, grasped from the side at mid-height (paper A): TCP z along +y of the base,
    // the fingers closing along x.
    let at = Vector3::new(0.6, 0.2, 0.1);
    let bottle = object(ObjectClass::Bottle, [0.065, 0.065, 0.2], 0.52, at);
    let basis = Matrix3::from_columns(&[Vector3::z(), Vector3::x(), Vector3::y()]);
    let side_rotation =
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(basis));
    let side = |p: Vector3<f64>| Isometry3::from_parts(Translation3::from(p), side_rotation);
    let tcp_z = side(at).rotation * Vector3::z();
    assert!((tcp_z - Vector3::y()).norm() < 1e-9, "{tcp_z}");
    let spec = scene(bottle, hand(0.08), None);
    let mut w = ContactWorld::new(&spec, &side(at)).expect("scene");
    run(&mut w, 300, |_| side(at), None);
    run(&mut w, 1200, |_| side(at), Some(FingerCommand::Close));
    run(
        &mut w,
        1000,
        |i| side(at + Vector3::new(0.0, 0.0, 0.1 * i as f64 / 1000.0)),
        Some(FingerCommand::Close),
    );
    let tcp = side(at + Vector3::new(0.0, 0.0, 0.1));
    let held = |w: &ContactWorld| tcp.inverse() * w.object_pose().translation.vector;
    run(&mut w, 200, |_| tcp, Some(FingerCommand::Close));
    let before = held(&w);
    run(&mut w, 2000, |_| tcp, Some(FingerCommand::Close));
    let slip = (held(&w) - before).norm();
    assert!(slip < 0.001, "the bottle slipped {slip} m in 2 s");
    assert!(w.object_pose().translation.vector.z > at.z + 0.095);

    // At rest, the world pushes the hand down with the bottle's weight.
    let c = *w.contacts();
    assert!(
        (c.force.z + 0.52 * G).abs() < 0.05 * 0.52 * G,
        "force on the hand {:?}",
        c.force
    );
    assert!(c.force.xy().norm() < 0.5, "{:?}", c.force);

    // …and the arm feels it: τ_ext = Jᵀ w equals the torque of that weight at the TCP.
    let wrench = HandWrench::new();
    wrench.set(&c.force, &c.moment);
    let model = PandaModel::embedded().expect("model");
    let q = JointVector::from([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]);
    let mut source = wrench.torque_source();
    let tau = source.torque(0.0, &q, &JointVector::zeros(), &model);
    let j = model.jacobian(&q, Frame::Tcp);
    let weight_only = j.fixed_rows::<3>(0).transpose() * Vector3::new(0.0, 0.0, -0.52 * G);
    assert!(tau.norm() > 1.0, "{tau}");
    assert!(
        (tau - weight_only).norm() < 0.1 * weight_only.norm() + 0.05,
        "{tau} vs {weight_only}"
    );
}

#[test]
fn the_belt_carries_an_object_at_belt_speed() {
    let belt = BeltBody {
        x: 0.45,
        height: 0.06,
        start_y: -0.12,
        length: 1.2,
        width: 0.3,
    };
    let at = Vector3::new(0.45, 0.0, 0.06 + 0.0325);
    let mut bowl = object(ObjectClass::Bowl, [0.15, 0.15, 0.065], 0.15, at);
    bowl.velocity = Vector3::new(0.0, 0.10, 0.0);
    let spec = scene(bowl, hand(0.08), Some(belt));
    let far = down(Vector3::new(0.3, -0.3, 0.5));
    let mut w = ContactWorld::new(&spec, &far).expect("scene");
    for _ in 0..500 {
        w.step(&far, None, [0.0, 0.10]).expect("step");
    }
    let y0 = w.object_pose().translation.vector.y;
    for _ in 0..2000 {
        w.step(&far, None, [0.0, 0.10]).expect("step");
    }
    let speed = (w.object_pose().translation.vector.y - y0) / 2.0;
    assert!((speed - 0.10).abs() < 0.002, "bowl at {speed} m/s");
    assert!(w.contacts().object_on_environment);
    // Stop the belt: friction stops the bowl.
    for _ in 0..500 {
        w.step(&far, None, [0.0, 0.0]).expect("step");
    }
    assert!(
        w.object_velocity().0.norm() < 0.005,
        "{:?}",
        w.object_velocity()
    );
}

#[test]
fn a_hand_pushed_into_the_table_collides_and_is_pushed_back() {
    let orange = object(
        ObjectClass::Orange,
        [0.075; 3],
        0.175,
        Vector3::new(0.9, 0.8, 0.0375),
    );
    let spec = scene(orange, hand(0.08), None);
    let start = down(Vector3::new(0.5, 0.0, 0.05));
    let mut w = ContactWorld::new(&spec, &start).expect("scene");
    let mut first = None;
    for i in 0..1000 {
        // Down at 5 cm/s from 5 cm above the table: the fingertips (8.5 mm below the TCP)
        // reach the table after ~0.83 s.
        let z = 0.05 - 0.05 * i as f64 / 1000.0;
        let c = w
            .step(&down(Vector3::new(0.5, 0.0, z)), None, [0.0, 0.0])
            .expect("step");
        if c.hand_on_environment && first.is_none() {
            first = Some((i, c.force.z));
        }
    }
    let (i, _) = first.expect("the hand never touched the table");
    assert!((800..=860).contains(&i), "contact at step {i}");
    assert!(w.contacts().hand_on_environment);
    assert!(w.contacts().force.z > 10.0, "{:?}", w.contacts().force);
}

#[test]
fn the_bowl_is_grasped_by_its_wall_at_the_rim_and_lifted() {
    // The bowl on the table; the hand down, closing along base y, its TCP over the wall
    // (r_rim − t/2 from the axis) and 10 mm below the rim's top (plan::grasp_point).
    let size = [0.15, 0.15, 0.065];
    let centre = Vector3::new(0.6, 0.2, 0.0325);
    let bowl = object(ObjectClass::Bowl, size, 0.15, centre);
    let spec = scene(bowl, hand(0.08), None);
    for (offset_y, expect) in [(0.0, true), (0.02, true), (-0.025, true), (-0.05, false)] {
        // Grasp point on the −y side of the bowl, shifted by `offset_y` (estimate error):
        // the open pads straddle the wall within about ±3 cm; 5 cm outward they close
        // outside the bowl.
        let at = centre + Vector3::new(0.0, -(0.075 - 0.002) + offset_y, 0.0325 - 0.010);
        let start = down(at + Vector3::new(0.0, 0.0, 0.1));
        let mut w = ContactWorld::new(&spec, &start).expect("scene");
        run(&mut w, 200, |_| start, None);
        run(
            &mut w,
            800,
            |i| down(at + Vector3::new(0.0, 0.0, 0.1 * (1.0 - i as f64 / 800.0))),
            None,
        );
        let (check, closed) = grasp_and_lift(&mut w, at);
        assert_eq!(check.grasped(), expect, "offset {offset_y}: {check:?}");
        // The wall's point between the pads at the grasp rises with the hand (held by
        // one side, the bowl may turn about it: that is not a slip).
        let grip = closed.inverse_transform_point(&at.into());
        let lifted = (w.object_pose() * grip).z - at.z;
        let tilt = (w.object_pose().rotation * Vector3::z())
            .z
            .acos()
            .to_degrees();
        if expect {
            assert!(
                lifted > 0.09,
                "offset {offset_y}: the grip rose {lifted} m (tilt {tilt:.1}°)"
            );
        } else {
            assert!(lifted < 0.01, "offset {offset_y}: the bowl rose {lifted} m");
        }
    }
}

#[test]
fn coasting_a_resting_object_matches_stepping_it() {
    // The bowl riding the belt and the orange resting on the table, the hand far away:
    // `coast` (no integration) and `step` agree on where the object is after 1 s.
    let belt = BeltBody {
        x: 0.45,
        height: 0.06,
        start_y: -0.12,
        length: 1.2,
        width: 0.3,
    };
    let mut bowl = object(
        ObjectClass::Bowl,
        [0.15, 0.15, 0.065],
        0.15,
        Vector3::new(0.45, 0.0, 0.06 + 0.0325 + 0.001),
    );
    bowl.velocity = Vector3::new(0.0, 0.10, 0.0);
    let orange = object(
        ObjectClass::Orange,
        [0.075; 3],
        0.175,
        Vector3::new(0.6, 0.2, 0.0375 + 0.001),
    );
    for (spec, belt_v) in [
        (scene(bowl, hand(0.08), Some(belt)), [0.0, 0.10]),
        (scene(orange, hand(0.08), None), [0.0, 0.0]),
    ] {
        let far = |i: usize| down(Vector3::new(0.3, -0.3 + 0.0001 * i as f64, 0.5));
        let mut stepped = ContactWorld::new(&spec, &far(0)).expect("scene");
        let mut coasted = ContactWorld::new(&spec, &far(0)).expect("scene");
        for i in 0..300 {
            stepped.step(&far(i), None, belt_v).expect("step");
            coasted.step(&far(i), None, belt_v).expect("step");
        }
        for i in 300..1300 {
            stepped.step(&far(i), None, belt_v).expect("step");
            coasted.coast(&far(i), belt_v).expect("coast");
        }
        let a = stepped.object_pose().translation.vector;
        let b = coasted.object_pose().translation.vector;
        assert!((a - b).norm() < 0.001, "stepped {a}, coasted {b}");
        // Stepping resumes from the coasted state without a jolt.
        for i in 1300..1400 {
            coasted.step(&far(i), None, belt_v).expect("step");
        }
        let v = coasted.object_velocity().0 - Vector3::new(belt_v[0], belt_v[1], 0.0);
        assert!(
            v.norm() < 0.005,
            "after coasting: {v} relative to the support"
        );
    }
}

#[test]
fn the_hand_boxes_are_the_geometry_that_touches_the_table() {
    // `scene::hand_boxes` (the coasting rule's hand) must be the hand MuJoCo collides:
    // for several orientations, the TCP placed so that the boxes' lowest point is 2 mm
    // above the table top touches nothing, 2 mm below it touches the table.
    use graspd::sim::physics::scene::hand_boxes;
    let orange = object(
        ObjectClass::Orange,
        [0.075; 3],
        0.175,
        Vector3::new(0.9, 0.6, 0.0375 + 0.001),
    );
    let spec = scene(orange, hand(0.08), None);
    let orientations = [
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0), // pointing down
        UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0), // closing axis vertical
        UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0), // approach horizontal
        UnitQuaternion::from_euler_angles(2.6, 0.4, 0.7),                         // tilted
    ];
    for q in orientations {
        let mut w = ContactWorld::new(
            &spec,
            &Isometry3::from_parts(Translation3::new(0.3, -0.3, 0.5), q),
        )
        .expect("scene");
        // Lowest point of the boxes relative to the TCP, at the opening the hand starts at.
        let at_origin = Isometry3::from_parts(Translation3::identity(), q);
        let lowest = hand_boxes(w.opening())
            .iter()
            .map(|b| b.lowest_z(&at_origin))
            .fold(f64::INFINITY, f64::min);
        for (gap, touches) in [(0.002, false), (-0.002, true)] {
            let tcp = Isometry3::from_parts(Translation3::new(0.3, -0.3, gap - lowest), q);
            w.teleport_hand(&tcp).expect("teleport");
            let mut touched = false;
            for _ in 0..50 {
                touched |= w
                    .step(&tcp, None, [0.0, 0.0])
                    .expect("step")
                    .hand_on_environment;
            }
            assert_eq!(
                touched, touches,
                "orientation {q:?}, gap {gap} m, lowest {lowest} m"
            );
        }
    }
}
