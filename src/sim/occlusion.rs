//! The arm and the hand between a camera and the object.
//!
//! The Panda is approximated by the capsules of its self-collision model in Franka's
//! `franka_description` (franka_ros, `robots/common/franka_arm.xacro` and
//! `franka_hand.xacro`, `collision_capsule` with `safety_distance` 0): per link a segment
//! (centre `c`, axis, cylinder length `l`, in the link's frame) and a radius `r`:
//!
//! | frame | centre (m) | axis | r (m) | l (m) |
//! |---|---|---|---|---|
//! | link0 | (−0.075, 0, 0.06) | x | 0.06 | 0.03 |
//! | link1 | (0, 0, −0.1915) | z | 0.06 | 0.283 |
//! | link2 | (0, 0, 0) | z | 0.06 | 0.12 |
//! | link3 | (0, 0, −0.145) | z | 0.06 | 0.15 |
//! | link4 | (0, 0, 0) | z | 0.06 | 0.12 |
//! | link5 | (0, 0, −0.26) | z | 0.06 | 0.10 |
//! | link5 | (0, 0.08, −0.13) | z | 0.025 | 0.14 |
//! | link6 | (0, 0, −0.03) | z | 0.05 | 0.08 |
//! | link7 | (0, 0, 0.01) | z | 0.04 | 0.14 |
//! | hand | (0, 0, 0.04) | y | 0.04 | 0.10 |
//! | hand | (0, 0, 0.10) | y | 0.02 | 0.10 |
//!
//! (link7's small flange knob and the finger boxes are left out; the second hand capsule
//! spans the fingers' stroke.) A point of the object is hidden from a camera when the
//! segment from the camera's centre to the point passes within `r` of a capsule's segment
//! (closest points of two segments, Ericson, *Real-Time Collision Detection* §5.1.9).

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use crate::model::{Frame, JointVector, PandaModel};
use crate::sim::world::{PartShape, RobotPart};

/// A capsule in the base frame: the segment `a`–`b` swept by a sphere of `radius`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// One end of the axis (m).
    pub a: Vector3<f64>,
    /// The other end (m).
    pub b: Vector3<f64>,
    /// Radius (m).
    pub radius: f64,
}

/// Which frame a capsule of the table belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum On {
    Link(usize),
    Hand,
}

/// `(frame, centre, axis index 0/1/2 = x/y/z, radius, length)` from `franka_description`.
const PANDA_CAPSULES: [(On, [f64; 3], usize, f64, f64); 11] = [
    (On::Link(0), [-0.075, 0.0, 0.06], 0, 0.06, 0.03),
    (On::Link(1), [0.0, 0.0, -0.1915], 2, 0.06, 0.283),
    (On::Link(2), [0.0, 0.0, 0.0], 2, 0.06, 0.12),
    (On::Link(3), [0.0, 0.0, -0.145], 2, 0.06, 0.15),
    (On::Link(4), [0.0, 0.0, 0.0], 2, 0.06, 0.12),
    (On::Link(5), [0.0, 0.0, -0.26], 2, 0.06, 0.10),
    (On::Link(5), [0.0, 0.08, -0.13], 2, 0.025, 0.14),
    (On::Link(6), [0.0, 0.0, -0.03], 2, 0.05, 0.08),
    (On::Link(7), [0.0, 0.0, 0.01], 2, 0.04, 0.14),
    (On::Hand, [0.0, 0.0, 0.04], 1, 0.04, 0.10),
    (On::Hand, [0.0, 0.0, 0.10], 1, 0.02, 0.10),
];

/// The last this many of [`panda_capsules`]' capsules are the hand's (the renderer draws
/// the hand as [`crate::sim::physics::scene::hand_boxes`] instead).
pub const HAND_CAPSULES: usize = 2;

/// Colour of the Panda's white link and hand covers (linear RGB; an eyeballed match to
/// product photos: the renderer's look, not a realism parameter of the trials).
const PANDA_WHITE: [f32; 3] = [0.82, 0.82, 0.80];
/// Colour of the fingers (dark grey, as on the Franka Hand).
const FINGER_GREY: [f32; 3] = [0.18, 0.18, 0.19];

/// What the renderer draws of the robot at joint angles `q` with the fingers `opening`
/// (m) apart, into `out` (cleared first): the links' capsules (as [`panda_capsules`]) and
/// the hand's boxes (the contact physics' hand, at the TCP).
pub fn panda_render_parts(
    model: &PandaModel,
    q: &JointVector,
    opening: f64,
    capsules: &mut Vec<Capsule>,
    out: &mut Vec<RobotPart>,
) {
    out.clear();
    panda_capsules(model, q, capsules);
    let links = capsules.len().saturating_sub(HAND_CAPSULES);
    out.extend(capsules[..links].iter().map(|c| RobotPart {
        shape: PartShape::Capsule {
            a: c.a.into(),
            b: c.b.into(),
            radius: c.radius,
        },
        colour: PANDA_WHITE,
    }));
    let tcp = model.pose(q, Frame::Tcp);
    let r = tcp.rotation;
    let orientation = [r.i, r.j, r.k, r.w];
    for (k, b) in crate::sim::physics::scene::hand_boxes(opening)
        .into_iter()
        .enumerate()
    {
        out.push(RobotPart {
            shape: PartShape::Cuboid {
                centre: tcp.transform_point(&Point3::from(b.centre)).coords.into(),
                orientation,
                half: b.half.into(),
            },
            colour: if k == 0 { PANDA_WHITE } else { FINGER_GREY },
        });
    }
}

/// The arm's and hand's capsules at joint angles `q`, into `out` (cleared first).
pub fn panda_capsules(model: &PandaModel, q: &JointVector, out: &mut Vec<Capsule>) {
    out.clear();
    let links = model.link_poses(q);
    let hand = model.pose(q, Frame::Hand);
    for (on, centre, axis, radius, length) in PANDA_CAPSULES {
        let frame: &Isometry3<f64> = match on {
            On::Link(i) => &links[i],
            On::Hand => &hand,
        };
        let mut half = Vector3::zeros();
        half[axis] = length / 2.0;
        let c = Vector3::from(centre);
        out.push(Capsule {
            a: frame.transform_point(&Point3::from(c - half)).coords,
            b: frame.transform_point(&Point3::from(c + half)).coords,
            radius,
        });
    }
}

/// Squared distance between the segments `p1`–`q1` and `p2`–`q2`.
pub fn segment_distance_squared(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> f64 {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let eps = 1e-12;
    let (s, t) = if a <= eps && e <= eps {
        (0.0, 0.0)
    } else if a <= eps {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= eps {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > eps {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    (p1 + d1 * s - (p2 + d2 * t)).norm_squared()
}

/// True when a capsule lies across the line of sight from `eye` to `point`.
pub fn hidden(eye: &Vector3<f64>, point: &Vector3<f64>, capsules: &[Capsule]) -> bool {
    capsules
        .iter()
        .any(|c| segment_distance_squared(eye, point, &c.a, &c.b) < c.radius * c.radius)
}

/// True when the segment from `eye` to `point` passes through the box of half-extents
/// `half` centred at `centre` and rotated box → base by `orientation` (slab test).
fn segment_hits_box(
    eye: &Vector3<f64>,
    point: &Vector3<f64>,
    centre: &Vector3<f64>,
    orientation: &UnitQuaternion<f64>,
    half: &Vector3<f64>,
) -> bool {
    let inv = orientation.inverse();
    let o = inv * (eye - centre);
    let d = inv * (point - eye);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for k in 0..3 {
        if d[k].abs() < 1e-15 {
            if o[k].abs() > half[k] {
                return false;
            }
            continue;
        }
        let a = (-half[k] - o[k]) / d[k];
        let b = (half[k] - o[k]) / d[k];
        lo = lo.max(a.min(b));
        hi = hi.min(a.max(b));
        if lo > hi {
            return false;
        }
    }
    true
}

/// True when one of the parts the renderer draws of the robot (link capsules, hand boxes)
/// lies across the line of sight from `eye` to `point`.
pub fn hidden_by_parts(eye: &Vector3<f64>, point: &Vector3<f64>, parts: &[RobotPart]) -> bool {
    parts.iter().any(|p| match p.shape {
        PartShape::Capsule { a, b, radius } => {
            segment_distance_squared(eye, point, &Vector3::from(a), &Vector3::from(b))
                < radius * radius
        }
        PartShape::Cuboid {
            centre,
            orientation,
            half,
        } => segment_hits_box(
            eye,
            point,
            &Vector3::from(centre),
            &crate::control::stats::unit_quaternion_xyzw(orientation),
            &Vector3::from(half),
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_distances_on_known_cases() {
        let v = |x, y, z| Vector3::new(x, y, z);
        // Crossing segments 1 apart in z.
        let d = segment_distance_squared(
            &v(-1.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
            &v(0.0, -1.0, 1.0),
            &v(0.0, 1.0, 1.0),
        );
        assert!((d - 1.0).abs() < 1e-12);
        // Parallel, offset by 0.5, overlapping.
        let d = segment_distance_squared(
            &v(0.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
            &v(0.5, 0.5, 0.0),
            &v(2.0, 0.5, 0.0),
        );
        assert!((d - 0.25).abs() < 1e-12);
        // End to end.
        let d = segment_distance_squared(
            &v(0.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
            &v(2.0, 0.0, 0.0),
            &v(3.0, 0.0, 0.0),
        );
        assert!((d - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_hand_above_an_object_hides_it_from_the_top_camera_not_from_the_side() {
        let model = PandaModel::embedded().expect("model");
        let config = crate::config::Config::embedded_sim().expect("config");
        let q = JointVector::from(config.robot.home_q);
        let mut caps = Vec::new();
        panda_capsules(&model, &q, &mut caps);
        assert_eq!(caps.len(), PANDA_CAPSULES.len());
        let tcp = model.pose(&q, Frame::Tcp).translation.vector;
        // A point 5 cm below the TCP, seen from straight above the hand: hidden.
        let below = tcp - Vector3::new(0.0, 0.0, 0.05);
        let above = tcp + Vector3::new(0.0, 0.0, 1.0);
        assert!(hidden(&above, &below, &caps));
        // Seen from the side at the point's height, far from the arm: visible.
        let side = below + Vector3::new(0.0, 1.5, 0.0);
        assert!(!hidden(&side, &below, &caps));
    }

    #[test]
    fn a_rendered_hand_box_hides_what_lies_behind_it_only() {
        let eye = Vector3::new(0.0, 0.0, 1.0);
        // A 4 x 2 x 1 cm box turned 90 deg about z (its long side along y), 0.5 m up.
        let turned =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let part = RobotPart {
            shape: PartShape::Cuboid {
                centre: [0.0, 0.0, 0.5],
                orientation: [turned.i, turned.j, turned.k, turned.w],
                half: [0.02, 0.01, 0.005],
            },
            colour: PANDA_WHITE,
        };
        let parts = [part];
        let below = |x: f64, y: f64| Vector3::new(x, y, 0.0);
        // Straight below the box: hidden.
        assert!(hidden_by_parts(&eye, &below(0.0, 0.0), &parts));
        // 3 cm off along y (within the turned box's 2 cm half-length at half the distance):
        assert!(hidden_by_parts(&eye, &below(0.0, 0.03), &parts));
        // 3 cm off along x (past its 1 cm half-width at half the distance): visible.
        assert!(!hidden_by_parts(&eye, &below(0.03, 0.0), &parts));
        // A point above the box is not hidden by it.
        assert!(!hidden_by_parts(&eye, &Vector3::new(0.0, 0.0, 0.7), &parts));
        // A capsule part as [`hidden`] treats it.
        let bar = RobotPart {
            shape: PartShape::Capsule {
                a: [-1.0, 0.0, 0.5],
                b: [1.0, 0.0, 0.5],
                radius: 0.01,
            },
            colour: PANDA_WHITE,
        };
        assert!(hidden_by_parts(&eye, &below(0.5, 0.0), &[bar]));
        assert!(!hidden_by_parts(&eye, &below(0.0, 0.05), &[bar]));
    }
}
