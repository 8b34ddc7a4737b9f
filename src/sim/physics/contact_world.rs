//! One trial's physics, stepped at 1 ms: the hand follows the TCP it is given, the
//! fingers follow the hand's command, the belt runs at the velocity it is given, and each
//! step reports what the contacts say.
//!
//! Per step, from the active contacts (force `f_c` at point `p_c` on the hand's geoms):
//! - the wrench of the world on the hand at the TCP, `F = Σ f_c`, `M = Σ (p_c − p_T) × f_c`
//!   (the held object's weight and inertia and every push reach the arm through it:
//!   [`HandWrench`] feeds `τ_ext = Jᵀ [F; M]` into the simulated robot);
//! - whether each finger touches the object, and whether it does so with the inner face of
//!   its pad (the contact normal within [`INNER_FACE_DEG`] of the finger's closing
//!   direction): a pad pressing on the object with its bottom or edge is no grip;
//! - whether the hand touches the table or the belt (a collision).
//!
//! [`ContactWorld::grasp`] judges a grasp when the fingers have stopped: the object is
//! between the pads (both pads grip it with their inner faces, and the part they squeeze
//! lies between them along the closing axis: the centre of the orange or the bottle, the
//! wall of the bowl) and the fingers stopped at that part's width.
//!
//! No allocation happens in [`ContactWorld::step`].

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use super::engine::{Kind, PhysicsError, Simulation};
use super::scene::{self, BOWL_FOOT_FRACTION, ObjectBody, PAD_HALF_SIZE, SceneSpec};
use crate::object::ObjectClass;

/// A pad's contact with the object is on the pad's inner face when the contact normal is
/// within this angle (deg) of the finger's closing direction. 45°: between a face contact
/// (0°, or the bowl wall's 25° slant) and a contact on the pad's bottom or edge (≥ 60°
/// for a pad resting on the orange's top cap).
pub const INNER_FACE_DEG: f64 = 45.0;
/// The fingers stopped at the object's width when the opening is within this (m) below
/// the width: the pads sink 0.3–0.6 mm each into the object at the grasp force
/// (../shared/DEPENDENCIES.md), plus the object's own give; 3 mm covers that and no pad
/// resting on the object's top (which stops 10 mm or more short of its width).
pub const WIDTH_TOLERANCE_BELOW_M: f64 = 0.003;
/// … or this much above it (m): the pads cannot stop wider than the object unless
/// something else holds them open.
pub const WIDTH_TOLERANCE_ABOVE_M: f64 = 0.002;

/// Noslip iterations while the hand touches the object (../shared/DEPENDENCIES.md).
pub const NOSLIP_ITERATIONS: u32 = 5;

/// What a geom belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    Environment,
    LeftPad,
    LeftLink,
    RightPad,
    RightLink,
    Housing,
    Object,
}

impl Part {
    fn is_hand(self) -> bool {
        !matches!(self, Part::Environment | Part::Object)
    }
}

/// The grasp as the contacts judge it when the fingers have stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspCheck {
    /// The left pad touches the object with its inner face.
    pub left_grip: bool,
    /// The right pad touches the object with its inner face.
    pub right_grip: bool,
    /// The squeezed part (the orange's or bottle's centre, the bowl's wall) lies between
    /// the pads along the closing axis.
    pub between: bool,
    /// The opening between the pads (m).
    pub opening: f64,
    /// The width of the squeezed part along the closing axis: smallest and largest
    /// opening the fingers may stop at (m).
    pub width: (f64, f64),
}

impl GraspCheck {
    /// Every condition holds: the object is grasped.
    pub fn grasped(&self) -> bool {
        self.left_grip
            && self.right_grip
            && self.between
            && self.opening >= self.width.0
            && self.opening <= self.width.1
    }
}

/// What the fingers are told.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FingerCommand {
    /// Close at the closing speed and squeeze with the grasp force.
    Close,
    /// Open at the opening speed to the full stroke.
    Open,
}

/// What one step's contacts said.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepContacts {
    /// The hand's housing touches the object.
    pub hand_on_object: bool,
    /// The left finger (pad or link) touches the object.
    pub left_on_object: bool,
    /// The right finger (pad or link) touches the object.
    pub right_on_object: bool,
    /// The left pad touches the object with its inner face.
    pub left_grip: bool,
    /// The right pad touches the object with its inner face.
    pub right_grip: bool,
    /// A hand geom touches the table or the belt.
    pub hand_on_environment: bool,
    /// The object touches the table or the belt.
    pub object_on_environment: bool,
    /// Force of the world on the hand (N, base frame).
    pub force: Vector3<f64>,
    /// Moment of the world on the hand about the TCP (Nm, base frame).
    pub moment: Vector3<f64>,
}

/// A trial's physics.
#[derive(Debug)]
pub struct ContactWorld {
    sim: Simulation,
    parts: Vec<Part>,
    object: ObjectBody,
    mocap: i32,
    hand_body: i32,
    hand_qpos: i32,
    hand_dof: i32,
    object_body: i32,
    object_qpos: i32,
    object_qvel: i32,
    /// The belt plate's (qpos, dof) addresses along y and x.
    belt_joints: Option<([i32; 2], [i32; 2])>,
    noslip: bool,
    finger_qpos: i32,
    fingers: i32,
    belt: Option<(i32, i32)>,
    target: f64,
    max_opening: f64,
    closing_speed: f64,
    opening_speed: f64,
    tcp: Isometry3<f64>,
    contacts: StepContacts,
}

impl ContactWorld {
    /// Builds the scene of `spec` with the hand at `tcp`.
    pub fn new(spec: &SceneSpec, tcp: &Isometry3<f64>) -> Result<Self, PhysicsError> {
        let mut sim = Simulation::from_xml(&scene::mjcf(spec))?;
        let body = |sim: &Simulation, name: &str| sim.id(Kind::Body, name);
        let hand = body(&sim, "hand")?;
        let left = body(&sim, "finger_l")?;
        let right = body(&sim, "finger_r")?;
        let object_body = body(&sim, "object")?;
        let left_pad = sim.id(Kind::Geom, "finger_l_pad")?;
        let right_pad = sim.id(Kind::Geom, "finger_r_pad")?;
        let parts = (0..sim.geom_count() as i32)
            .map(|g| {
                let b = sim.geom_body(g);
                if g == left_pad {
                    Part::LeftPad
                } else if g == right_pad {
                    Part::RightPad
                } else if b == left {
                    Part::LeftLink
                } else if b == right {
                    Part::RightLink
                } else if b == hand {
                    Part::Housing
                } else if b == object_body {
                    Part::Object
                } else {
                    Part::Environment
                }
            })
            .collect();
        let mocap = sim.mocap_id(body(&sim, "hand_target")?);
        let hand_joint = sim.id(Kind::Joint, "hand")?;
        let hand_qpos = sim.joint_qpos_address(hand_joint);
        let hand_dof = sim.joint_dof_address(hand_joint);
        let object_joint = sim.id(Kind::Joint, "object")?;
        let object_qpos = sim.joint_qpos_address(object_joint);
        let object_qvel = sim.joint_dof_address(object_joint);
        let finger_joint = sim.id(Kind::Joint, "finger_l")?;
        let right_joint = sim.id(Kind::Joint, "finger_r")?;
        let finger_qpos = sim.joint_qpos_address(finger_joint);
        let fingers = sim.id(Kind::Actuator, "fingers")?;
        let belt = if spec.belt.is_some() {
            Some((
                sim.id(Kind::Actuator, "belt_vy")?,
                sim.id(Kind::Actuator, "belt_vx")?,
            ))
        } else {
            None
        };
        // Start with the fingers open and the object at its spawn velocity.
        let half = spec.hand.max_opening_m / 2.0;
        sim.set_qpos(finger_qpos, half);
        let right_qpos = sim.joint_qpos_address(right_joint);
        sim.set_qpos(right_qpos, half);
        let v = spec.object.velocity;
        for (i, vi) in v.iter().enumerate() {
            sim.set_qvel(object_qvel + i as i32, *vi);
        }
        let mut belt_joints = None;
        if let Some((vy, _)) = belt {
            sim.set_ctrl(vy, v.y);
            let jy = sim.id(Kind::Joint, "belt_y")?;
            let jx = sim.id(Kind::Joint, "belt_x")?;
            let qpos = [sim.joint_qpos_address(jy), sim.joint_qpos_address(jx)];
            let dofs = [sim.joint_dof_address(jy), sim.joint_dof_address(jx)];
            sim.set_qvel(dofs[0], v.y);
            belt_joints = Some((qpos, dofs));
        }
        // Noslip only while the hand touches the object (see `step`).
        sim.set_noslip_iterations(0);
        let mut world = ContactWorld {
            sim,
            parts,
            object: spec.object.clone(),
            mocap,
            hand_body: hand,
            hand_qpos,
            hand_dof,
            object_body,
            object_qpos,
            object_qvel,
            belt_joints,
            noslip: false,
            finger_qpos,
            fingers,
            belt,
            target: spec.hand.max_opening_m,
            max_opening: spec.hand.max_opening_m,
            closing_speed: spec.hand.closing_speed_mps,
            opening_speed: spec.hand.opening_speed_mps,
            tcp: *tcp,
            contacts: StepContacts::default(),
        };
        world.sim.set_ctrl(world.fingers, world.target);
        world.teleport_hand(tcp)?;
        Ok(world)
    }

    fn place_hand(&mut self, tcp: &Isometry3<f64>) {
        self.tcp = *tcp;
        self.sim
            .set_mocap(self.mocap, &tcp.translation.vector, &tcp.rotation);
    }

    /// Puts the hand at `tcp` at rest at once (its target and its body), e.g. where the
    /// arm starts; later steps move it through the weld.
    pub fn teleport_hand(&mut self, tcp: &Isometry3<f64>) -> Result<(), PhysicsError> {
        self.place_hand(tcp);
        let p = tcp.translation.vector;
        let q = tcp.rotation;
        for (i, v) in [p.x, p.y, p.z, q.w, q.i, q.j, q.k].into_iter().enumerate() {
            self.sim.set_qpos(self.hand_qpos + i as i32, v);
        }
        for i in 0..6 {
            self.sim.set_qvel(self.hand_dof + i, 0.0);
        }
        self.sim.forward()
    }

    /// One 1 ms step: the hand moves to `tcp`, the fingers follow `command`, the belt
    /// runs at `belt_velocity` (m/s, base-frame x and y; ignored without a belt).
    pub fn step(
        &mut self,
        tcp: &Isometry3<f64>,
        command: Option<FingerCommand>,
        belt_velocity: [f64; 2],
    ) -> Result<StepContacts, PhysicsError> {
        self.place_hand(tcp);
        let dt = self.sim.timestep();
        match command {
            // 10 mm past closed keeps the servo saturated at the grasp force.
            Some(FingerCommand::Close) => {
                self.target = (self.target - self.closing_speed * dt).max(-0.01)
            }
            Some(FingerCommand::Open) => {
                self.target = (self.target + self.opening_speed * dt).min(self.max_opening)
            }
            None => {}
        }
        self.sim.set_ctrl(self.fingers, self.target);
        if let Some((vy, vx)) = self.belt {
            self.sim.set_ctrl(vy, belt_velocity[1]);
            self.sim.set_ctrl(vx, belt_velocity[0]);
        }
        // The noslip solver keeps a squeezed object from creeping out of the pads
        // (../shared/DEPENDENCIES.md: slip 1.8–2.4 mm in 2 s without it, 0.001–0.016 mm
        // with 5 iterations); it costs a third of a step, so it runs while the hand
        // touches the object (from the step after the first touch) and not otherwise.
        let touching = self.contacts.left_on_object
            || self.contacts.right_on_object
            || self.contacts.hand_on_object;
        if touching != self.noslip {
            self.sim
                .set_noslip_iterations(if touching { NOSLIP_ITERATIONS } else { 0 });
            self.noslip = touching;
        }
        self.sim.step(1)?;
        self.contacts = self.read_contacts();
        Ok(self.contacts)
    }

    /// One 1 ms step in which nothing can touch anything but the object its support (the
    /// caller makes sure: the hand is out of reach of the object, the table and the
    /// belt, the fingers are still, and the object rests on the table or rides the belt
    /// without sliding): the hand goes to `tcp` with `tcp`'s velocity, the belt and the
    /// object on it move by `belt_velocity` (m/s, base x and y), and nothing is
    /// integrated. What a full step would compute for this state is exactly that, at a
    /// fraction of the cost (the object's contact with its support keeps it at rest
    /// relative to the support; `ContactWorld` tests compare both).
    pub fn coast(
        &mut self,
        tcp: &Isometry3<f64>,
        belt_velocity: [f64; 2],
    ) -> Result<StepContacts, PhysicsError> {
        let dt = self.sim.timestep();
        let prev = self.tcp;
        self.place_hand(tcp);
        let p = tcp.translation.vector;
        let q = tcp.rotation;
        let v = (p - prev.translation.vector) / dt;
        let w = q.inverse() * ((q * prev.rotation.inverse()).scaled_axis() / dt);
        for (i, x) in [p.x, p.y, p.z, q.w, q.i, q.j, q.k].into_iter().enumerate() {
            self.sim.set_qpos(self.hand_qpos + i as i32, x);
        }
        for (i, x) in [v.x, v.y, v.z, w.x, w.y, w.z].into_iter().enumerate() {
            self.sim.set_qvel(self.hand_dof + i as i32, x);
        }
        if let Some((qpos, dofs)) = self.belt_joints {
            let [vx, vy] = belt_velocity;
            for (k, vk) in [(0, vy), (1, vx)] {
                self.sim.set_qpos(qpos[k], self.sim.qpos(qpos[k]) + vk * dt);
                self.sim.set_qvel(dofs[k], vk);
            }
            let (o, ov) = (self.object_qpos, self.object_qvel);
            self.sim.set_qpos(o, self.sim.qpos(o) + vx * dt);
            self.sim.set_qpos(o + 1, self.sim.qpos(o + 1) + vy * dt);
            for (i, x) in [vx, vy, 0.0, 0.0, 0.0, 0.0].into_iter().enumerate() {
                self.sim.set_qvel(ov + i as i32, x);
            }
        }
        self.sim.kinematics();
        self.sim.add_time(dt);
        self.contacts = StepContacts {
            object_on_environment: true,
            ..StepContacts::default()
        };
        Ok(self.contacts)
    }

    /// The belt plate's velocity (m/s, base x and y; zero without a belt).
    pub fn belt_velocity(&self) -> [f64; 2] {
        self.belt_joints.map_or([0.0, 0.0], |(_, d)| {
            [self.sim.qvel(d[1]), self.sim.qvel(d[0])]
        })
    }

    fn read_contacts(&self) -> StepContacts {
        let mut c = StepContacts::default();
        // Moments about the hand body's origin, the TCP (it lags the target by the weld).
        let (p_t, q_t) = self.sim.body_pose(self.hand_body);
        // The left finger sits at +y of the hand and closes along −y; the right one the
        // other way.
        let closing_left = q_t * -Vector3::y();
        let inner = INNER_FACE_DEG.to_radians().cos();
        for i in 0..self.sim.contact_count() {
            let k = self.sim.contact(i);
            let part = |g: i32| {
                usize::try_from(g)
                    .ok()
                    .and_then(|g| self.parts.get(g).copied())
                    .unwrap_or(Part::Environment)
            };
            let (a, b) = (part(k.geoms[0]), part(k.geoms[1]));
            // Force on the hand: geoms[0] pushes geoms[1] with `force`.
            let on_hand = match (a.is_hand(), b.is_hand()) {
                (false, true) => Some(k.force),
                (true, false) => Some(-k.force),
                _ => None,
            };
            if let Some(f) = on_hand {
                c.force += f;
                c.moment += (k.position - p_t).cross(&f);
            }
            for (x, y, n) in [(a, b, k.normal), (b, a, -k.normal)] {
                // `n` points from `x` into `y`.
                match (x, y) {
                    (Part::LeftPad, Part::Object) => {
                        c.left_on_object = true;
                        c.left_grip |= n.dot(&closing_left) >= inner;
                    }
                    (Part::RightPad, Part::Object) => {
                        c.right_on_object = true;
                        c.right_grip |= n.dot(&-closing_left) >= inner;
                    }
                    (Part::Housing, Part::Object) => c.hand_on_object = true,
                    (Part::LeftLink, Part::Object) => c.left_on_object = true,
                    (Part::RightLink, Part::Object) => c.right_on_object = true,
                    (p, Part::Environment) if p.is_hand() => c.hand_on_environment = true,
                    (Part::Object, Part::Environment) => c.object_on_environment = true,
                    _ => {}
                }
            }
        }
        c
    }

    /// Judges the grasp now (call it when the fingers have stopped): see [`GraspCheck`].
    pub fn grasp(&self) -> GraspCheck {
        let (p_t, q_t) = self.sim.body_pose(self.hand_body);
        let y = q_t * Vector3::y();
        let pose = self.object_pose();
        let o = &self.object;
        let opening = self.opening();
        let up = pose.rotation * Vector3::z();
        let centre = pose.translation.vector;
        let (between, width) = match o.class {
            ObjectClass::Orange => {
                let w = o.size[0];
                ((centre - p_t).dot(&y).abs() < opening / 2.0, w)
            }
            ObjectClass::Bottle => {
                // A line through the axis at angle θ to it crosses the cylinder over d/sin θ.
                let sin = (1.0 - y.dot(&up).powi(2)).max(1e-6).sqrt();
                let w = (o.size[0] / sin).min(o.size[2]);
                ((centre - p_t).dot(&y).abs() < opening / 2.0, w)
            }
            ObjectClass::Bowl => {
                // The wall: the pads' midpoint lies (horizontally, in the bowl's frame)
                // between the foot and the rim, within a wall's thickness.
                let rel = pose.rotation.inverse() * (p_t - centre);
                let radial = rel.xy().norm();
                let rim = o.size[0] / 2.0;
                let foot = rim * BOWL_FOOT_FRACTION;
                let between = radial >= foot - o.wall && radial <= rim + o.wall;
                // Vertical pads on the slanted wall touch it at their edges: the wall's
                // horizontal thickness plus its slant over the pads' height.
                let tan = (rim - foot) / o.size[2];
                let cos = 1.0 / (1.0 + tan * tan).sqrt();
                let w = o.wall / cos + 2.0 * PAD_HALF_SIZE * tan;
                return GraspCheck {
                    left_grip: self.contacts.left_grip,
                    right_grip: self.contacts.right_grip,
                    between,
                    opening,
                    width: (
                        o.wall - WIDTH_TOLERANCE_BELOW_M / 2.0,
                        w + WIDTH_TOLERANCE_ABOVE_M,
                    ),
                };
            }
        };
        GraspCheck {
            left_grip: self.contacts.left_grip,
            right_grip: self.contacts.right_grip,
            between,
            opening,
            width: (
                width - WIDTH_TOLERANCE_BELOW_M,
                width + WIDTH_TOLERANCE_ABOVE_M,
            ),
        }
    }

    /// The last step's contacts.
    pub fn contacts(&self) -> &StepContacts {
        &self.contacts
    }

    /// The object's pose (its bounding-box centre and orientation).
    pub fn object_pose(&self) -> Isometry3<f64> {
        let (p, q) = self.sim.body_pose(self.object_body);
        Isometry3::from_parts(p.into(), q)
    }

    /// The object's linear and angular velocity (m/s, rad/s; base frame).
    pub fn object_velocity(&self) -> (Vector3<f64>, Vector3<f64>) {
        let a = self.object_qvel;
        let v = Vector3::new(self.sim.qvel(a), self.sim.qvel(a + 1), self.sim.qvel(a + 2));
        let w = Vector3::new(
            self.sim.qvel(a + 3),
            self.sim.qvel(a + 4),
            self.sim.qvel(a + 5),
        );
        (v, w)
    }

    /// The opening between the pad faces (m).
    pub fn opening(&self) -> f64 {
        2.0 * self.sim.qpos(self.finger_qpos)
    }

    /// The fingers' servo target (m).
    pub fn opening_target(&self) -> f64 {
        self.target
    }

    /// The largest opening (m).
    pub fn max_opening(&self) -> f64 {
        self.max_opening
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.sim.time()
    }

    /// The hand's orientation as last set.
    pub fn hand_orientation(&self) -> UnitQuaternion<f64> {
        self.tcp.rotation
    }
}
