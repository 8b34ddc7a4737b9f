//! One trial's physics, stepped at 1 ms: the hand follows the TCP it is given, the
//! fingers follow the hand's command, the belt runs at the velocity it is given, and each
//! step reports what the contacts say.
//!
//! Per step, from the active contacts (force `f_c` at point `p_c` on the hand's geoms):
//! - the wrench of the world on the hand at the TCP, `F = Σ f_c`, `M = Σ (p_c − p_T) × f_c`
//!   (the held object's weight and inertia and every push reach the arm through it:
//!   [`HandWrench`] feeds `τ_ext = Jᵀ [F; M]` into the simulated robot);
//! - whether each finger touches the object;
//! - whether the hand touches the table or the belt (a collision).
//!
//! No allocation happens in [`ContactWorld::step`].

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use super::engine::{Kind, PhysicsError, Simulation};
use super::scene::{self, SceneSpec};

/// What a geom belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    Environment,
    LeftFinger,
    RightFinger,
    Housing,
    Object,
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
    /// The left finger touches the object.
    pub left_on_object: bool,
    /// The right finger touches the object.
    pub right_on_object: bool,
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
    mocap: i32,
    hand_body: i32,
    hand_qpos: i32,
    hand_dof: i32,
    object_body: i32,
    object_qvel: i32,
    finger_qpos: i32,
    finger_dof: i32,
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
        let parts = (0..sim.geom_count() as i32)
            .map(|g| {
                let b = sim.geom_body(g);
                if b == left {
                    Part::LeftFinger
                } else if b == right {
                    Part::RightFinger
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
        let object_qvel = sim.joint_dof_address(object_joint);
        let finger_joint = sim.id(Kind::Joint, "finger_l")?;
        let right_joint = sim.id(Kind::Joint, "finger_r")?;
        let finger_qpos = sim.joint_qpos_address(finger_joint);
        let finger_dof = sim.joint_dof_address(finger_joint);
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
        if let Some((vy, _)) = belt {
            sim.set_ctrl(vy, v.y);
            let belt_joint = sim.id(Kind::Joint, "belt_y")?;
            let adr = sim.joint_dof_address(belt_joint);
            sim.set_qvel(adr, v.y);
        }
        let mut world = ContactWorld {
            sim,
            parts,
            mocap,
            hand_body: hand,
            hand_qpos,
            hand_dof,
            object_body,
            object_qvel,
            finger_qpos,
            finger_dof,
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
        self.sim.step(1)?;
        self.contacts = self.read_contacts();
        Ok(self.contacts)
    }

    fn read_contacts(&self) -> StepContacts {
        let mut c = StepContacts::default();
        // Moments about the hand body's origin, the TCP (it lags the target by the weld).
        let (p_t, _) = self.sim.body_pose(self.hand_body);
        for i in 0..self.sim.contact_count() {
            let k = self.sim.contact(i);
            let part = |g: i32| {
                usize::try_from(g)
                    .ok()
                    .and_then(|g| self.parts.get(g).copied())
                    .unwrap_or(Part::Environment)
            };
            let (a, b) = (part(k.geoms[0]), part(k.geoms[1]));
            let hand = |p: Part| matches!(p, Part::LeftFinger | Part::RightFinger | Part::Housing);
            // Force on the hand: geoms[0] pushes geoms[1] with `force`.
            let on_hand = match (hand(a), hand(b)) {
                (false, true) => Some(k.force),
                (true, false) => Some(-k.force),
                _ => None,
            };
            if let Some(f) = on_hand {
                c.force += f;
                c.moment += (k.position - p_t).cross(&f);
            }
            for (x, y) in [(a, b), (b, a)] {
                match (x, y) {
                    (Part::LeftFinger, Part::Object) => c.left_on_object = true,
                    (Part::RightFinger, Part::Object) => c.right_on_object = true,
                    (Part::LeftFinger | Part::RightFinger | Part::Housing, Part::Environment) => {
                        c.hand_on_environment = true
                    }
                    (Part::Object, Part::Environment) => c.object_on_environment = true,
                    _ => {}
                }
            }
        }
        c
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

    /// The opening's rate of change (m/s).
    pub fn opening_rate(&self) -> f64 {
        2.0 * self.sim.qvel(self.finger_dof)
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
