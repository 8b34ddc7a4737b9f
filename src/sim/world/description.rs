//! The simulated world the renderer draws: a table, an optional conveyor belt and the
//! objects (paper A's orange and bottle, paper B's bowl). Plain data, base frame, metres.
//!
//! The daemon moves the objects (and the belt's `travel`) between frames; the renderer
//! only reads this struct.

use serde::{Deserialize, Serialize};

use crate::object::ObjectClass;

/// One object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimObject {
    /// What it is; decides its shape.
    pub class: ObjectClass,
    /// Centre of its bounding box in the base frame (m).
    pub position: [f64; 3],
    /// Rotation object → base, `[qx, qy, qz, qw]`; the object's z axis is its "up".
    pub orientation: [f64; 4],
    /// Extents of the bounding box in the object frame `[x, y, z]` (m). Orange: diameter
    /// = `size[0]`; bottle and bowl: diameter = `size[0]`, height = `size[2]`.
    pub size: [f64; 3],
    /// Base colour (linear RGB, 0–1).
    pub colour: [f32; 3],
}

impl SimObject {
    /// Points on its outline in the base frame, into `out` (cleared first):
    /// [`crate::object::surface_points`] of its class, pose and size.
    pub fn surface_points(&self, out: &mut Vec<nalgebra::Vector3<f64>>) {
        crate::object::surface_points(
            self.class,
            &nalgebra::Vector3::from(self.position),
            &crate::control::stats::unit_quaternion_xyzw(self.orientation),
            self.size,
            out,
        );
    }

    /// An upright object of typical size and colour standing on a surface at height `z`.
    pub fn standing(class: ObjectClass, x: f64, y: f64, z: f64) -> Self {
        let size = class.typical_size();
        SimObject {
            class,
            position: [x, y, z + size[2] / 2.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
            size,
            colour: class.typical_colour(),
        }
    }
}

/// The table top: a horizontal rectangle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// Centre of the top surface (m, base frame).
    pub centre: [f64; 2],
    /// Extent in x and y (m).
    pub size: [f64; 2],
    /// Height of the top surface (m).
    pub height: f64,
    /// Colour (linear RGB).
    pub colour: [f32; 3],
}

/// A conveyor belt on the table: a box whose top surface moves along `direction`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Belt {
    /// Centre of the belt's top surface (m, base frame).
    pub centre: [f64; 3],
    /// Length along the direction of travel (m).
    pub length: f64,
    /// Width across it (m).
    pub width: f64,
    /// Direction of travel in the base xy plane (rad from +x).
    pub yaw: f64,
    /// Distance the belt surface has moved (m); moves the texture.
    pub travel: f64,
    /// Colour (linear RGB).
    pub colour: [f32; 3],
}

/// The shape of a [`RobotPart`] (base frame, m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum PartShape {
    /// The segment `a`–`b` swept by a sphere of `radius` (an arm link).
    Capsule {
        /// One end of the axis.
        a: [f64; 3],
        /// The other end.
        b: [f64; 3],
        /// Radius.
        radius: f64,
    },
    /// A box (the hand's housing and fingers).
    Cuboid {
        /// Centre.
        centre: [f64; 3],
        /// Rotation box → base, `[qx, qy, qz, qw]`.
        orientation: [f64; 4],
        /// Half extents along the box's axes.
        half: [f64; 3],
    },
}

/// A piece of the arm or hand the renderer draws in front of or behind the objects.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotPart {
    /// Where and what.
    pub shape: PartShape,
    /// Colour (linear RGB, 0–1).
    pub colour: [f32; 3],
}

/// Everything the renderer draws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    /// The table.
    pub table: Table,
    /// The conveyor belt, if any.
    pub belt: Option<Belt>,
    /// The objects.
    pub objects: Vec<SimObject>,
    /// The arm's links and the hand, when they are in the picture (none by default).
    #[serde(default)]
    pub robot: Vec<RobotPart>,
    /// Direction towards the light (base frame, normalized by the renderer).
    pub light_direction: [f64; 3],
    /// Brightness of the light (1 = nominal).
    pub light_intensity: f32,
}

impl Default for World {
    /// Paper A's table under the top camera, a belt along y at x = 0.45 m, no objects.
    fn default() -> Self {
        World {
            table: Table {
                centre: [0.6, 0.3],
                size: [1.0, 1.6],
                height: 0.0,
                colour: [0.62, 0.60, 0.56],
            },
            belt: Some(Belt {
                centre: [0.45, 0.3, 0.06],
                length: 1.4,
                width: 0.3,
                yaw: std::f64::consts::FRAC_PI_2,
                travel: 0.0,
                colour: [0.10, 0.10, 0.11],
            }),
            objects: Vec::new(),
            robot: Vec::new(),
            light_direction: [0.3, 0.2, 1.0],
            light_intensity: 1.0,
        }
    }
}

impl World {
    /// The demo scene: an orange and a bottle on the table, a bowl on the belt.
    pub fn demo() -> Self {
        let mut w = World::default();
        let belt_z = w.belt.as_ref().map_or(0.0, |b| b.centre[2]);
        w.objects = vec![
            SimObject::standing(ObjectClass::Orange, 0.70, 0.30, w.table.height),
            SimObject::standing(ObjectClass::Bottle, 0.78, 0.50, w.table.height),
            SimObject::standing(ObjectClass::Bowl, 0.45, 0.25, belt_z),
        ];
        w
    }
}
