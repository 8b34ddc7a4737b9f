//! The MJCF document of one trial: table, optional belt, the Franka Hand as a mocap body
//! that follows the arm's TCP, and one object with this trial's size, mass and friction.
//!
//! Frames: the hand body's frame *is* the TCP frame (`panda_hand_tcp`: z = approach, y =
//! the fingers' closing axis, origin between the finger pads). Base frame = MuJoCo world.
//!
//! The hand is a free body welded (stiffly, time constant 2 ms) to a mocap target that
//! the TCP moves, so that its contacts see its real velocity (friction acts on velocity;
//! a mocap body has none); it is gravity-compensated like the arm's payload.
//!
//! Hand (Franka Hand): two fingers on slide joints along ±y, coupled by an equality
//! constraint (one motor drives both, as in the real hand). A tendon measures the opening
//! `w = q_l + q_r` (distance between the pad faces); a position servo on it, its target
//! ramped at the closing speed to 10 mm past closed, with the force clamped to
//! ± `grip_force_n`, reproduces the hand's grasp: fingers close at constant speed and
//! squeeze the object with the grasp force once they touch it.
//! - stroke 80 mm (40 mm a finger) and continuous grasp force 70 N: Franka Emika, "Panda
//!   datasheet" / Franka Hand product page ("grasping force 70 N continuous, 140 N max",
//!   "stroke 80 mm"); the hand's mass 0.73 kg is already part of the arm model.
//! - finger pads 17 × 17 mm, 8 mm thick, centred on the TCP; fingers 15 g; finger joint
//!   armature 0.1 and damping 1: MuJoCo Menagerie `franka_emika_panda/hand.xml`
//!   (its `fingertip_pad_collision_1` box, half-size 8.5 × 4 × 8.5 mm at 0.1029 m from the
//!   flange, next to Franka's TCP at 0.1034 m).
//! - finger link above the pad and the hand housing: boxes, estimates of the real shapes'
//!   envelopes (finger 21 mm wide reaching to the housing at 58.4 mm from the flange, per
//!   Menagerie; housing ≈ 64 × 200 × 58 mm). Only the hand collides; the arm's links are
//!   not in the scene.
//!
//! Contact model (../shared/DEPENDENCIES.md, measured on this machine with this hand and
//! these objects): MuJoCo's default pyramidal cone lets held objects creep out (the
//! sphere fell after 2.3 s, the bottle slipped 62 mm); `cone="elliptic" impratio="10"`
//! held them (1.8–2.4 mm over 2 s), `noslip_iterations="5"` brought the slip to
//! 0.001–0.016 mm and `solref="0.004 1"` the finger penetration from 7.4 to 0.3–0.6 mm.
//! (`ContactWorld` runs the noslip iterations only while the hand touches the object.)
//! The time step is the control loop's 1 ms.
//!
//! Collision groups (`contype`/`conaffinity` bits): 1 table and belt frame, 2 belt
//! surface, 4 object, 8 hand. Hand–object, hand–environment and object–environment pairs
//! collide; the belt surface and its frame do not touch each other. The fingers never
//! touch the housing or each other (explicit excludes: a mocap body counts as welded to
//! the world, so MuJoCo's parent–child filter does not apply to its children).
//!
//! Belt: a thin plate on two slide joints (along and across the belt), driven by velocity
//! servos; the object rides on it by friction, so the belt's motion reaches it only through
//! contact. The plate's frame sits 1 mm below the plate and catches a hand that misses it.
//! Objects on the belt are spawned at belt speed (a ball put at rest on a moving belt rolls
//! at 2/7 of its speed, DEPENDENCIES).
//!
//! Bowl: a parallel hand can only grasp a 150 mm bowl by its wall, so the wall matters: a
//! frustum of [`BOWL_SEGMENTS`] flat wall boxes (thickness `wall_m`) from a foot of
//! 60 % of the rim radius up to the rim, and a disc as its bottom. The grasp straddles the
//! wall at the rim with one finger inside, one outside (see `plan::grasp_point`).

use std::f64::consts::PI;
use std::fmt::Write;

use nalgebra::{UnitQuaternion, Vector3};

use crate::object::ObjectClass;

/// Flat boxes that make the bowl's wall.
pub const BOWL_SEGMENTS: usize = 16;
/// Bowl foot radius as a fraction of the rim radius.
pub const BOWL_FOOT_FRACTION: f64 = 0.6;
/// Half-thickness of a finger pad along the closing axis (m), Menagerie's pad box.
pub const PAD_HALF_THICKNESS: f64 = 0.004;
/// Half-size of a finger pad across the closing axis and along the approach (m).
pub const PAD_HALF_SIZE: f64 = 0.0085;
/// Distance from the TCP back to the hand housing's face (m): 0.1034 − 0.0584.
pub const HOUSING_FACE_Z: f64 = -0.045;
/// Half-extents of the hand housing box (m): 64 × 200 × 58 mm (an envelope estimate).
pub const HOUSING_HALF: [f64; 3] = [0.032, 0.1, 0.029];
/// Half-extents of a finger link across and along the closing axis (m); its height runs
/// from the housing face down to the pad's top.
const LINK_HALF_XY: [f64; 2] = [0.0105, 0.005];
/// How far a finger link sits behind its pad face (m): only the pads grip.
const LINK_SETBACK: f64 = 0.002;

/// One box of the hand's collision geometry, in the hand (TCP) frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandBox {
    /// Centre (m, hand frame: z the approach axis, y the closing axis).
    pub centre: Vector3<f64>,
    /// Half-extents along the hand frame's axes (m).
    pub half: Vector3<f64>,
}

impl HandBox {
    /// The base-frame height of the box's lowest point with the hand at `tcp`.
    pub fn lowest_z(&self, tcp: &nalgebra::Isometry3<f64>) -> f64 {
        let r = tcp.rotation.to_rotation_matrix();
        let centre = tcp * nalgebra::Point3::from(self.centre);
        centre.z - (0..3).map(|i| r[(2, i)].abs() * self.half[i]).sum::<f64>()
    }

    /// Distance (m) from `point` (hand frame) to the box; 0 inside it.
    pub fn distance_to(&self, point: &Vector3<f64>) -> f64 {
        (point - self.centre)
            .abs()
            .zip_map(&self.half, |x, h| (x - h).max(0.0))
            .norm()
    }
}

/// The hand's collision boxes (housing, both pads, both finger links) at an `opening`
/// between the pad faces (m), in the hand frame: the same geometry [`mjcf`] writes.
pub fn hand_boxes(opening: f64) -> [HandBox; 5] {
    let (p, s) = (PAD_HALF_THICKNESS, PAD_HALF_SIZE);
    let link_half_h = (-HOUSING_FACE_Z - s) / 2.0;
    let link_z = HOUSING_FACE_Z + link_half_h;
    let half_open = 0.5 * opening.max(0.0);
    let pad = |sign: f64| HandBox {
        centre: Vector3::new(0.0, sign * (half_open + p), 0.0),
        half: Vector3::new(s, p, s),
    };
    let link = |sign: f64| HandBox {
        centre: Vector3::new(
            0.0,
            sign * (half_open + LINK_SETBACK + LINK_HALF_XY[1]),
            link_z,
        ),
        half: Vector3::new(LINK_HALF_XY[0], LINK_HALF_XY[1], link_half_h),
    };
    [
        HandBox {
            centre: Vector3::new(0.0, 0.0, HOUSING_FACE_Z - HOUSING_HALF[2]),
            half: Vector3::from(HOUSING_HALF),
        },
        pad(1.0),
        pad(-1.0),
        link(1.0),
        link(-1.0),
    ]
}

/// Servo stiffness of the finger opening (N/m): saturates at the grasp force within
/// 5 mm of position error, so the squeeze is the grasp force for any object size.
const FINGER_KP_PER_N: f64 = 1.0 / 0.005;

/// The hand's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandPhysics {
    /// Largest opening between the pad faces (m).
    pub max_opening_m: f64,
    /// Squeeze force at the pads (N).
    pub grip_force_n: f64,
    /// Rate of the opening while closing (m/s).
    pub closing_speed_mps: f64,
    /// Rate of the opening while opening (m/s).
    pub opening_speed_mps: f64,
}

/// This trial's object, as it is put in the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectBody {
    /// What it is.
    pub class: ObjectClass,
    /// Bounding box `[x, y, z]` (m).
    pub size: [f64; 3],
    /// Mass (kg).
    pub mass: f64,
    /// Sliding friction coefficient.
    pub friction: f64,
    /// Rolling friction (m).
    pub rolling_friction: f64,
    /// Wall thickness (bowl) (m).
    pub wall: f64,
    /// Bounding-box centre at spawn (m).
    pub position: Vector3<f64>,
    /// Orientation at spawn.
    pub orientation: UnitQuaternion<f64>,
    /// Linear velocity at spawn (m/s).
    pub velocity: Vector3<f64>,
}

/// The belt's geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeltBody {
    /// x of its centre line (m).
    pub x: f64,
    /// Height of the belt surface (m).
    pub height: f64,
    /// y where it starts (m); it runs along +y.
    pub start_y: f64,
    /// Length (m).
    pub length: f64,
    /// Width (m).
    pub width: f64,
}

/// Everything a trial's scene holds.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSpec {
    /// Height of the table top (m).
    pub table_height: f64,
    /// Table centre `[x, y]` and size `[x, y]` (m).
    pub table_centre: [f64; 2],
    /// Table extent (m).
    pub table_size: [f64; 2],
    /// The belt, if any.
    pub belt: Option<BeltBody>,
    /// The hand.
    pub hand: HandPhysics,
    /// The object.
    pub object: ObjectBody,
}

fn quat(q: &UnitQuaternion<f64>) -> String {
    format!("{} {} {} {}", q.w, q.i, q.j, q.k)
}

/// The MJCF document of `spec`.
pub fn mjcf(spec: &SceneSpec) -> String {
    let mut x = String::with_capacity(8192);
    let h = &spec.hand;
    let half_open = h.max_opening_m / 2.0;
    let kp = h.grip_force_n * FINGER_KP_PER_N;
    // `write!` into a String cannot fail.
    let _ = write!(
        x,
        r#"<mujoco model="graspd trial">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10" noslip_iterations="5"/>
  <size memory="8M"/>
  <default>
    <geom solref="0.004 1" friction="0.1 0.005 0.0001"/>
  </default>
  <worldbody>
"#
    );
    let [cx, cy] = spec.table_centre;
    let [sx, sy] = spec.table_size;
    let th = spec.table_height;
    let _ = writeln!(
        x,
        r#"    <geom name="table" type="box" pos="{cx} {cy} {}" size="{} {} 0.025" contype="1" conaffinity="0"/>"#,
        th - 0.025,
        sx / 2.0,
        sy / 2.0
    );
    if let Some(b) = &spec.belt {
        let frame_top = b.height - 0.001;
        let frame_half_h = ((frame_top - th) / 2.0).max(0.0005);
        let _ = writeln!(
            x,
            r#"    <geom name="belt_frame" type="box" pos="{} {} {}" size="{} {} {frame_half_h}" contype="1" conaffinity="0"/>"#,
            b.x,
            b.start_y + b.length / 2.0,
            frame_top - frame_half_h,
            b.width / 2.0,
            b.length / 2.0,
        );
        // The plate is twice the belt's length so that it still lies under the object
        // after carrying it the belt's whole length.
        let _ = writeln!(
            x,
            r#"    <body name="belt_plate" pos="{} {} {}">
      <joint name="belt_y" type="slide" axis="0 1 0" damping="0"/>
      <joint name="belt_x" type="slide" axis="1 0 0" damping="0"/>
      <geom name="belt_surface" type="box" pos="0 {} 0" size="{} {} 0.002" mass="2" contype="2" conaffinity="0"/>
    </body>"#,
            b.x,
            b.start_y,
            b.height - 0.002,
            b.length - 0.1,
            b.width / 2.0,
            b.length,
        );
    }
    hand_body(&mut x, half_open);
    object_body(&mut x, &spec.object);
    let _ = write!(
        x,
        r#"  </worldbody>
  <contact>
    <exclude body1="finger_l" body2="finger_r"/>
    <exclude body1="hand" body2="finger_l"/>
    <exclude body1="hand" body2="finger_r"/>
  </contact>
  <tendon>
    <fixed name="opening">
      <joint joint="finger_l" coef="1"/>
      <joint joint="finger_r" coef="1"/>
    </fixed>
  </tendon>
  <equality>
    <weld body1="hand_target" body2="hand" solref="0.002 1" solimp="0.99 0.999 0.0001"/>
    <joint joint1="finger_l" joint2="finger_r" solref="0.005 1" solimp="0.95 0.99 0.001"/>
  </equality>
  <actuator>
    <general name="fingers" tendon="opening" gaintype="fixed" biastype="affine" ctrlrange="-0.02 {}" forcerange="{} {}" gainprm="{kp}" biasprm="0 {} {}"/>
"#,
        h.max_opening_m,
        -h.grip_force_n,
        h.grip_force_n,
        -kp,
        -2.0 * (kp * 0.06).sqrt()
    );
    if spec.belt.is_some() {
        let _ = writeln!(
            x,
            r#"    <velocity name="belt_vy" joint="belt_y" kv="2000"/>
    <velocity name="belt_vx" joint="belt_x" kv="2000"/>"#
        );
    }
    x.push_str("  </actuator>\n</mujoco>\n");
    x
}

fn hand_body(x: &mut String, half_open: f64) {
    let p = PAD_HALF_THICKNESS;
    let s = PAD_HALF_SIZE;
    let [hx, hy, housing_half_h] = HOUSING_HALF;
    let [lx, ly] = LINK_HALF_XY;
    // Finger link: from the housing face down to the pad's top, set back 2 mm from the
    // pad face so that only the pads grip.
    let link_half_h = (-HOUSING_FACE_Z - s) / 2.0;
    let link_z = HOUSING_FACE_Z + link_half_h;
    // The mocap body is only the target: friction needs the hand's real velocity, which a
    // mocap body does not have (MuJoCo moves it kinematically), so the hand is a free
    // body welded to the target (and gravity-compensated, as the arm holds it).
    let _ = writeln!(
        x,
        r#"    <body name="hand_target" mocap="true" pos="0.3 0 0.5"/>
    <body name="hand" pos="0.3 0 0.5" gravcomp="1">
      <freejoint name="hand"/>
      <inertial pos="0 0 {}" mass="0.73" diaginertia="0.001 0.0025 0.0017"/>
      <geom name="housing" type="box" pos="0 0 {}" size="{hx} {hy} {housing_half_h}" contype="8" conaffinity="7" mass="0"/>"#,
        HOUSING_FACE_Z - housing_half_h,
        HOUSING_FACE_Z - housing_half_h
    );
    for (name, sign) in [("finger_l", 1.0), ("finger_r", -1.0)] {
        let _ = writeln!(
            x,
            r#"      <body name="{name}" gravcomp="1">
        <joint name="{name}" type="slide" axis="0 {sign} 0" range="0 {half_open}" armature="0.1" damping="1"/>
        <inertial pos="0 {} 0" mass="0.015" diaginertia="2.375e-6 2.375e-6 7.5e-7"/>
        <geom name="{name}_pad" type="box" pos="0 {} 0" size="{s} {p} {s}" contype="8" conaffinity="7" condim="4" friction="0.1 0.005 0.0001"/>
        <geom name="{name}_link" type="box" pos="0 {} {link_z}" size="{lx} {ly} {link_half_h}" contype="8" conaffinity="7"/>
      </body>"#,
            sign * p,
            sign * p,
            sign * (LINK_SETBACK + ly),
        );
    }
    x.push_str("    </body>\n");
}

fn object_body(x: &mut String, o: &ObjectBody) {
    let pos = o.position;
    let _ = writeln!(
        x,
        r#"    <body name="object" pos="{} {} {}" quat="{}">
      <freejoint name="object"/>"#,
        pos.x,
        pos.y,
        pos.z,
        quat(&o.orientation)
    );
    let mu = o.friction;
    let roll = o.rolling_friction;
    let attrs = |condim: u8| {
        format!(r#"contype="4" conaffinity="11" condim="{condim}" friction="{mu} 0.005 {roll}""#)
    };
    match o.class {
        ObjectClass::Orange => {
            let _ = writeln!(
                x,
                r#"      <geom name="object_0" type="sphere" size="{}" mass="{}" {}/>"#,
                o.size[0] / 2.0,
                o.mass,
                attrs(6)
            );
        }
        ObjectClass::Bottle => {
            let _ = writeln!(
                x,
                r#"      <geom name="object_0" type="cylinder" size="{} {}" mass="{}" {}/>"#,
                o.size[0] / 2.0,
                o.size[2] / 2.0,
                o.mass,
                attrs(4)
            );
        }
        ObjectClass::Bowl => bowl_geoms(x, o, &attrs(4)),
    }
    x.push_str("    </body>\n");
}

/// The bowl's wall segments and bottom, in the object frame (origin = bounding-box centre).
fn bowl_geoms(x: &mut String, o: &ObjectBody, attrs: &str) {
    let rim = o.size[0] / 2.0;
    let height = o.size[2];
    let wall = o.wall;
    let foot = rim * BOWL_FOOT_FRACTION;
    let bottom_z = -height / 2.0;
    // Bottom disc, then the wall: each segment's outer face runs from (foot, bottom) to
    // (rim, top) in the radial–vertical plane.
    let n = BOWL_SEGMENTS as f64;
    let slant = ((rim - foot).powi(2) + height.powi(2)).sqrt();
    let tilt = (rim - foot).atan2(height);
    let r_mid = (rim + foot) / 2.0;
    let half_chord = r_mid * (PI / n).tan() * 1.05;
    let wall_mass = o.mass * 0.8 / n;
    let _ = writeln!(
        x,
        r#"      <geom name="object_bottom" type="cylinder" pos="0 0 {}" size="{foot} {}" mass="{}" {attrs}/>"#,
        bottom_z + wall / 2.0,
        wall / 2.0,
        o.mass * 0.2
    );
    for k in 0..BOWL_SEGMENTS {
        let yaw = 2.0 * PI * k as f64 / n;
        // Centre of the box: halfway up the slant, moved inward by half the wall.
        let r = r_mid - (wall / 2.0) * tilt.cos();
        let z = (wall / 2.0) * tilt.sin();
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), tilt);
        let _ = writeln!(
            x,
            r#"      <geom name="object_{k}" type="box" pos="{} {} {}" quat="{}" size="{} {half_chord} {}" mass="{wall_mass}" {attrs}/>"#,
            r * yaw.cos(),
            r * yaw.sin(),
            z,
            quat(&q),
            wall / 2.0,
            slant / 2.0,
        );
    }
}
