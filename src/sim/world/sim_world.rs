//! One trial's world: the object (on the table or on the belt) in contact physics
//! ([`crate::sim::physics`]); the hand follows the TCP and contact alone decides what it
//! holds.
//!
//! Each trial draws the object's size, mass and friction from `[world.objects.<class>]`
//! (uniform in ± the configured ranges), its yaw, a small tilt and its position.
//!
//! On the belt the plate under the object runs at `v` along +y plus paper B's disturbance
//! ([`crate::sim::belt_disturbance`]) as a velocity: the belt's displacement is
//! `v (t − t_0) ŷ + d · S((t − t_d)/L)`, `t_d` the time the belt position under the
//! object reaches `disturbance_at_y`, `d` the trial's drawn displacement; the plate runs
//! at its time derivative (a 1 ms difference). The object follows the belt through
//! friction only. An object past the belt's end falls off.
//!
//! Before the grasp, while no box of the hand can reach the object, the table or the
//! belt and the object rests on its support, the physics coasts ([`ContactWorld::coast`]: the
//! object moves with its support, nothing is integrated), which is what a step computes
//! for that state at a fraction of the cost.
//!
//! Outcomes (the first one decides [`SimWorld::failure`]):
//! - the fingers stop closing ([`GraspOutcome`]): captured if the object is between the
//!   pads and the fingers stopped at its width ([`GraspCheck`]: both pads grip it with
//!   their inner faces, the squeezed part lies between them), else `missed_grasp`;
//! - a captured object that loses a finger's contact for [`LOST_CONTACT_S`], or whose
//!   material point between the pads moves [`SLIP_LIMIT_M`] from the TCP, has `slipped`;
//! - any contact of the hand with the table or the belt is a `collision`;
//! - after release the object must come to rest (speed below [`REST_SPEED`] for
//!   [`REST_S`], on the table or the belt and touched by no part of the hand, so a bowl
//!   still pinched or leaning on a pad is not yet placed) standing on the table within the
//!   place tolerance (horizontal), else `misplaced`.

use std::f64::consts::PI;

use nalgebra::{Isometry3, UnitQuaternion, Vector2, Vector3};
use rand::Rng;
use rand::rngs::SmallRng;
use serde::Serialize;

use super::config::WorldConfig;
use super::description::{Belt, SimObject, World};
use crate::gripper::{Motion, SimGripper};
use crate::object::ObjectClass;
use crate::sim::belt_disturbance::BeltDisturbance;
use crate::sim::physics::{
    BeltBody, ContactWorld, FingerCommand, GraspCheck, HandPhysics, HandWrench, ObjectBody,
    PhysicsError, SceneSpec, scene,
};

/// The trial's object.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialObject {
    /// What it is.
    pub class: ObjectClass,
    /// Centre of its bounding box (m, base frame).
    pub position: Vector3<f64>,
    /// Orientation (object z up when standing).
    pub orientation: UnitQuaternion<f64>,
    /// Bounding-box size `[x, y, z]` (m), this trial's draw.
    pub size: [f64; 3],
}

/// What happened when the fingers finished closing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraspOutcome {
    /// The object is between the pads, squeezed by their inner faces ([`GraspCheck`]).
    Captured,
    /// The hand closed without the object between its fingers.
    Missed,
}

/// Why the world says a trial failed (the first that happened); the trial reports it as
/// `experiment::failure::FailureReason`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum WorldFailure {
    /// The fingers closed without the object between them.
    MissedGrasp,
    /// A grasped object was lost before it was released.
    Slipped,
    /// The hand touched the table or the belt.
    Collision,
    /// The released object did not come to rest standing within the place tolerance.
    Misplaced,
}

impl WorldFailure {
    /// The name in JSON and tables.
    pub fn name(self) -> &'static str {
        match self {
            WorldFailure::MissedGrasp => "missed_grasp",
            WorldFailure::Slipped => "slipped",
            WorldFailure::Collision => "collision",
            WorldFailure::Misplaced => "misplaced",
        }
    }
}

/// A held object whose finger contact is gone this long has slipped out (s).
pub const LOST_CONTACT_S: f64 = 0.05;
/// A held object whose gripped point moved this far from the TCP has slipped (m).
pub const SLIP_LIMIT_M: f64 = 0.02;
/// A released object is at rest below this speed (m/s) …
pub const REST_SPEED: f64 = 0.005;
/// … held for this long (s).
pub const REST_S: f64 = 0.1;
/// Longest wait for a released object to come to rest (s).
pub const REST_TIMEOUT_S: f64 = 3.0;
/// Fingers whose opening changes slower than this (m/s) …
const FINGER_STOPPED_MPS: f64 = 0.002;
/// … over this long (s) have stopped: the opening's spread over the window, not its rate
/// at each step. Pads squeezing a slanted bowl wall chatter at ±2–6 mm/s from one 1 ms step
/// to the next while the opening stays within 0.02 mm (`graspd sim --scenario conveyor
/// --speeds 0.06 --filters pf --trials 1 --seed 30`, all four pad contacts on the wall from
/// t = 10.88 s): a rate test never saw them still and the hand "closed" until the plan's
/// timeout with the bowl lifted between the pads.
const FINGER_STOPPED_S: f64 = 0.03;
/// The openings kept for [`FINGER_STOPPED_S`]: one per physics step, both ends included.
const STILL_SAMPLES: usize = (FINGER_STOPPED_S / DT + 0.5) as usize + 1;

/// The fingers' opening over the last [`FINGER_STOPPED_S`], for the stop test.
#[derive(Debug, Clone, Copy)]
struct OpeningWindow {
    openings: [f64; STILL_SAMPLES],
    len: usize,
    next: usize,
}

impl OpeningWindow {
    fn new() -> Self {
        OpeningWindow {
            openings: [0.0; STILL_SAMPLES],
            len: 0,
            next: 0,
        }
    }

    fn push(&mut self, opening: f64) {
        self.openings[self.next] = opening;
        self.next = (self.next + 1) % STILL_SAMPLES;
        self.len = (self.len + 1).min(STILL_SAMPLES);
    }

    /// True once the window is full and the opening moved less than
    /// `FINGER_STOPPED_MPS · FINGER_STOPPED_S` within it.
    fn still(&self) -> bool {
        if self.len < STILL_SAMPLES {
            return false;
        }
        let (lo, hi) = self
            .openings
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &o| {
                (lo.min(o), hi.max(o))
            });
        hi - lo < FINGER_STOPPED_MPS * FINGER_STOPPED_S
    }
}
/// Physics steps are skipped only while the hand is this much farther (m) from the
/// object and its support than it can reach; the arm moves < 1 mm per step.
pub const COAST_MARGIN_M: f64 = 0.02;
/// … and while the object has rested on its support for this long (s) …
pub const COAST_REST_S: f64 = 0.1;
/// … moving slower than this relative to it (m/s) …
const COAST_REST_SPEED: f64 = 0.001;
/// … and turning slower than this (rad/s).
const COAST_REST_SPIN: f64 = 0.02;
/// The physics step (s): the control loop's period.
const DT: f64 = crate::robot::PERIOD_S;

/// Length of the belt in the render (m); objects past `spawn_y + BELT_LENGTH` fall off.
const BELT_LENGTH: f64 = 1.2;
/// Width of the belt (m), the render's.
const BELT_WIDTH: f64 = 0.3;

#[derive(Debug, Clone, Copy)]
struct Held {
    /// The object's material point at the TCP (between the pads) at capture, in the
    /// object's frame: slip is that point moving away from the TCP (the object may turn
    /// about it, e.g. the bowl held by its rim, without slipping).
    grip: nalgebra::Point3<f64>,
    lost_s: f64,
}

/// A trial's world.
#[derive(Debug)]
pub struct SimWorld {
    config: WorldConfig,
    object: TrialObject,
    physics: ContactWorld,
    wrench: HandWrench,
    on_belt: bool,
    speed: f64,
    t: f64,
    disturbance: BeltDisturbance,
    /// Belt time (s since the spawn) the disturbance started.
    disturbance_started: Option<f64>,
    start: Vector3<f64>,
    held: Option<Held>,
    released: Option<Vector3<f64>>,
    release_t: f64,
    rest: Option<Vector3<f64>>,
    resting_s: f64,
    placed: bool,
    fell_off: bool,
    closes: u32,
    finger_window: OpeningWindow,
    motion_s: f64,
    failure: Option<WorldFailure>,
    tcp: Isometry3<f64>,
    hand_placed: bool,
    last_check: Option<GraspCheck>,
    support_rest_s: f64,
}

fn symmetric(rng: &mut SmallRng, half: f64) -> f64 {
    if half > 0.0 {
        rng.random_range(-half..=half)
    } else {
        0.0
    }
}

/// A parking pose for the hand before the loop's first tick: high above the base.
fn parked() -> Isometry3<f64> {
    Isometry3::from_parts(
        Vector3::new(0.3, 0.0, 0.6).into(),
        UnitQuaternion::from_euler_angles(PI, 0.0, 0.0),
    )
}

impl SimWorld {
    /// A static object of `class` at a random pose in the configured table region.
    pub fn new_static(
        config: &WorldConfig,
        gripper: &SimGripper,
        class: ObjectClass,
        rng: &mut SmallRng,
    ) -> Result<Self, PhysicsError> {
        let x = rng.random_range(config.static_region_min[0]..=config.static_region_max[0]);
        let y = rng.random_range(config.static_region_min[1]..=config.static_region_max[1]);
        let yaw = symmetric(rng, config.static_yaw_deg.to_radians());
        Self::with(
            config,
            gripper,
            class,
            [x, y, config.table_height],
            yaw,
            None,
            rng,
        )
    }

    /// An object of `class` put on the belt, which runs at `speed` (m/s) along +y.
    pub fn new_conveyor(
        config: &WorldConfig,
        gripper: &SimGripper,
        class: ObjectClass,
        speed: f64,
        rng: &mut SmallRng,
    ) -> Result<Self, PhysicsError> {
        let b = &config.belt;
        let lateral = symmetric(rng, b.spawn_lateral_m);
        let yaw = rng.random_range(-PI..PI);
        Self::with(
            config,
            gripper,
            class,
            [b.x + lateral, b.spawn_y, b.height],
            yaw,
            Some(speed),
            rng,
        )
    }

    fn with(
        config: &WorldConfig,
        gripper: &SimGripper,
        class: ObjectClass,
        [x, y, surface]: [f64; 3],
        yaw: f64,
        belt_speed: Option<f64>,
        rng: &mut SmallRng,
    ) -> Result<Self, PhysicsError> {
        let p = config.objects.of(class);
        let scale = 1.0 + symmetric(rng, p.size_variation_m) / p.size_m[0];
        let size = p.size_m.map(|s| s * scale);
        let mass = p.mass_kg + symmetric(rng, p.mass_variation_kg);
        let friction = p.friction + symmetric(rng, p.friction_variation);
        let tilt_dir = rng.random_range(-PI..PI);
        let tilt = rng.random_range(0.0..=1.0) * p.tilt_deg.to_radians();
        let orientation = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(tilt_dir.cos(), tilt_dir.sin(), 0.0)),
            tilt,
        ) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        // 1 mm above the surface: the object settles onto it in the first steps.
        let position = Vector3::new(x, y, surface + size[2] / 2.0 + 0.001);
        let speed = belt_speed.unwrap_or(0.0);
        let disturbance = BeltDisturbance::draw(&config.belt, rng);
        let b = &config.belt;
        let spec = SceneSpec {
            table_height: config.table_height,
            table_centre: [0.6, 0.3],
            table_size: [1.0, 1.6],
            belt: belt_speed.map(|_| BeltBody {
                x: b.x,
                height: b.height,
                start_y: b.spawn_y - 0.1,
                length: BELT_LENGTH + 0.2,
                width: BELT_WIDTH,
            }),
            hand: HandPhysics {
                max_opening_m: gripper.config().max_opening_m,
                grip_force_n: gripper.config().grip_force_n,
                closing_speed_mps: gripper.closing_speed_mps(),
                opening_speed_mps: gripper.opening_speed_mps(),
            },
            object: ObjectBody {
                class,
                size,
                mass,
                friction,
                rolling_friction: p.rolling_friction_m,
                wall: p.wall_m * scale,
                position,
                orientation,
                velocity: Vector3::new(0.0, speed, 0.0),
            },
        };
        let tcp = parked();
        let physics = ContactWorld::new(&spec, &tcp)?;
        Ok(SimWorld {
            config: config.clone(),
            object: TrialObject {
                class,
                position,
                orientation,
                size,
            },
            physics,
            wrench: HandWrench::new(),
            on_belt: belt_speed.is_some(),
            speed,
            t: 0.0,
            disturbance,
            disturbance_started: None,
            start: position,
            held: None,
            released: None,
            release_t: 0.0,
            rest: None,
            resting_s: 0.0,
            placed: false,
            fell_off: false,
            closes: 0,
            finger_window: OpeningWindow::new(),
            motion_s: 0.0,
            failure: None,
            tcp,
            hand_placed: false,
            last_check: None,
            support_rest_s: 0.0,
        })
    }

    /// The object now.
    pub fn object(&self) -> &TrialObject {
        &self.object
    }

    /// World time (s).
    pub fn time(&self) -> f64 {
        self.t
    }

    /// True while the hand holds the object.
    pub fn is_held(&self) -> bool {
        self.held.is_some()
    }

    /// Where the object was let go, once released.
    pub fn released_at(&self) -> Option<Vector3<f64>> {
        self.released
    }

    /// Where the released object came to rest, once it did.
    pub fn rest_position(&self) -> Option<Vector3<f64>> {
        self.rest
    }

    /// True once nothing more can happen to the released object: it came to rest, or
    /// [`REST_TIMEOUT_S`] passed.
    pub fn settled(&self) -> bool {
        self.released.is_some() && (self.rest.is_some() || self.t - self.release_t > REST_TIMEOUT_S)
    }

    /// True if the object ran off the end of the belt or off the table.
    pub fn fell_off(&self) -> bool {
        self.fell_off
    }

    /// How often the hand finished closing.
    pub fn closes(&self) -> u32 {
        self.closes
    }

    /// The contacts' judgement the last time the fingers stopped closing.
    pub fn last_grasp_check(&self) -> Option<GraspCheck> {
        self.last_check
    }

    /// The first failure the world saw, if any.
    pub fn failure(&self) -> Option<WorldFailure> {
        self.failure
    }

    /// The hand's contact wrench, shared with the simulated robot (`τ = Jᵀ w`).
    pub fn hand_wrench(&self) -> &HandWrench {
        &self.wrench
    }

    /// The opening between the finger pads (m).
    pub fn finger_opening(&self) -> f64 {
        self.physics.opening()
    }

    /// Direction the hand must approach the object along (unit, base frame): from the
    /// top for the orange and the bowl, from the side (+y) for the bottle (paper A).
    pub fn approach(class: ObjectClass) -> Vector3<f64> {
        match class {
            ObjectClass::Bottle => Vector3::new(0.0, 1.0, 0.0),
            ObjectClass::Orange | ObjectClass::Bowl => Vector3::new(0.0, 0.0, -1.0),
        }
    }

    /// The configured place location of the object's class.
    pub fn place_location(&self) -> Vector3<f64> {
        place_location(&self.config, self.object.class)
    }

    /// True when the released object came to rest standing on the table within the
    /// place tolerance (horizontal distance).
    pub fn placed(&self) -> bool {
        self.placed
    }

    fn fail(&mut self, why: WorldFailure) {
        self.failure.get_or_insert(why);
    }

    /// Advances the world by `dt` (whole 1 ms physics steps) with the hand at `tcp`.
    /// Returns the grasp outcome on the step the fingers stop closing.
    pub fn step(
        &mut self,
        dt: f64,
        tcp: &Isometry3<f64>,
        gripper: &mut SimGripper,
    ) -> Result<Option<GraspOutcome>, PhysicsError> {
        let steps = ((dt / DT).round() as u32).max(1);
        let mut outcome = None;
        for _ in 0..steps {
            if let Some(o) = self.step_once(tcp, gripper)? {
                outcome = Some(o);
            }
        }
        Ok(outcome)
    }

    fn belt_velocity(&mut self) -> [f64; 2] {
        if !self.on_belt {
            return [0.0, 0.0];
        }
        let belt_y = self.start.y + self.speed * self.t;
        if self.disturbance_started.is_none() && belt_y >= self.disturbance.at_y {
            self.disturbance_started = Some(self.t);
        }
        let rate = self.disturbance_started.map_or(Vector2::zeros(), |t0| {
            (self.disturbance.offset(self.t + DT - t0) - self.disturbance.offset(self.t - t0)) / DT
        });
        [rate.x, self.speed + rate.y]
    }

    /// The trial's belt disturbance (drawn for every world; only the belt applies it).
    pub fn disturbance(&self) -> &BeltDisturbance {
        &self.disturbance
    }

    /// The displacement the disturbance has added to the belt so far (m, base x and y).
    pub fn disturbance_offset(&self) -> Vector2<f64> {
        self.disturbance_started
            .map_or(Vector2::zeros(), |t0| self.disturbance.offset(self.t - t0))
    }

    /// True while the disturbance is displacing the belt.
    pub fn disturbance_active(&self) -> bool {
        self.disturbance_started
            .is_some_and(|t0| self.disturbance.is_active(self.t - t0))
    }

    fn step_once(
        &mut self,
        tcp: &Isometry3<f64>,
        gripper: &mut SimGripper,
    ) -> Result<Option<GraspOutcome>, PhysicsError> {
        self.t += DT;
        self.tcp = *tcp;
        if !self.hand_placed {
            // The hand starts where the arm is (not swept there from the parking pose).
            self.physics.teleport_hand(tcp)?;
            self.hand_placed = true;
        }
        let motion = gripper.motion();
        let command = motion.map(|m| match m {
            Motion::Closing => FingerCommand::Close,
            Motion::Opening => FingerCommand::Open,
        });
        let belt = self.belt_velocity();
        let contacts = if command.is_none() && self.out_of_reach(tcp) {
            self.physics.coast(tcp, belt)?
        } else {
            self.physics.step(tcp, command, belt)?
        };
        self.track_support_rest();
        self.wrench.set(&contacts.force, &contacts.moment);
        let pose = self.physics.object_pose();
        self.object.position = pose.translation.vector;
        self.object.orientation = pose.rotation;
        if contacts.hand_on_environment {
            if self.failure.is_none() {
                let r = tcp.rotation;
                tracing::debug!(t = self.t, tcp = ?tcp.translation.vector, closing = ?(r * Vector3::y()), approach = ?(r * Vector3::z()), "the hand touched the table or the belt");
            }
            self.fail(WorldFailure::Collision);
        }

        // The fingers: moving while commanded and not yet still.
        let opening = self.physics.opening();
        let max = self.physics.max_opening();
        if motion.is_some() {
            self.motion_s += DT;
        } else {
            self.motion_s = 0.0;
        }
        self.finger_window.push(opening);
        let stopped = self.motion_s > 0.05 && self.finger_window.still();
        let mut outcome = None;
        match motion {
            Some(Motion::Closing) if stopped => {
                gripper.finish_motion();
                self.closes += 1;
                let check = self.physics.grasp();
                self.last_check = Some(check);
                if check.grasped() && self.released.is_none() && !self.fell_off {
                    self.held = Some(Held {
                        grip: pose.inverse_transform_point(&tcp.translation.vector.into()),
                        lost_s: 0.0,
                    });
                    outcome = Some(GraspOutcome::Captured);
                } else {
                    tracing::debug!(
                        t = self.t,
                        ?check,
                        "the fingers stopped without the object between them"
                    );
                    self.fail(WorldFailure::MissedGrasp);
                    outcome = Some(GraspOutcome::Missed);
                }
            }
            Some(Motion::Opening) => {
                if let Some(_held) = self.held.take() {
                    self.released = Some(self.object.position);
                    self.release_t = self.t;
                }
                if opening >= max - 0.0005 || stopped && self.physics.opening_target() >= max {
                    gripper.finish_motion();
                }
            }
            _ => {}
        }

        // A held object must stay between the fingers.
        if let Some(held) = self.held.as_mut() {
            if contacts.left_on_object && contacts.right_on_object {
                held.lost_s = 0.0;
            } else {
                held.lost_s += DT;
            }
            let drift = (pose * held.grip).coords - tcp.translation.vector;
            if held.lost_s >= LOST_CONTACT_S || drift.norm() > SLIP_LIMIT_M {
                self.held = None;
                self.fail(WorldFailure::Slipped);
            }
        }
        let holding = self.held.is_some();
        let reported = if opening >= max - 0.0005 {
            1.0
        } else if opening < 0.0005 {
            0.0
        } else {
            opening / max
        };
        gripper.set_measured(reported, holding);

        // After release: wait for the object to rest, then judge the place.
        if self.released.is_some() && self.rest.is_none() {
            let (v, _) = self.physics.object_velocity();
            let touched =
                contacts.hand_on_object || contacts.left_on_object || contacts.right_on_object;
            if v.norm() < REST_SPEED && contacts.object_on_environment && !touched {
                self.resting_s += DT;
            } else {
                self.resting_s = 0.0;
            }
            if self.resting_s >= REST_S {
                let at = self.object.position;
                self.rest = Some(at);
                self.placed = self.judge_place(&at);
                if !self.placed {
                    self.fail(WorldFailure::Misplaced);
                }
            } else if self.t - self.release_t > REST_TIMEOUT_S {
                self.fail(WorldFailure::Misplaced);
            }
        }
        let p = self.object.position;
        if (self.on_belt
            && self.held.is_none()
            && self.released.is_none()
            && p.y > self.start.y + BELT_LENGTH)
            || p.z < self.config.table_height - 0.05
        {
            self.fell_off = true;
        }
        Ok(outcome)
    }

    /// True while nothing can touch anything but the object its support, so a physics
    /// step may be skipped ([`ContactWorld::coast`]): before the grasp, the object at rest
    /// on its support (relative to the belt) for [`COAST_REST_S`], and every box of the
    /// hand's collision geometry ([`scene::hand_boxes`] at the fingers' opening, placed at
    /// the TCP) more than [`COAST_MARGIN_M`] from the object's bounding sphere and above
    /// the top of the table and the belt.
    fn out_of_reach(&self, tcp: &Isometry3<f64>) -> bool {
        if self.held.is_some()
            || self.released.is_some()
            || self.closes > 0
            || self.support_rest_s < COAST_REST_S
        {
            return false;
        }
        let s = self.object.size;
        let object_r = 0.5 * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
        let support = if self.on_belt {
            self.config.belt.height.max(self.config.table_height)
        } else {
            self.config.table_height
        };
        let object_local = tcp
            .inverse_transform_point(&self.object.position.into())
            .coords;
        scene::hand_boxes(self.physics.opening()).iter().all(|b| {
            b.lowest_z(tcp) > support + COAST_MARGIN_M
                && b.distance_to(&object_local) > object_r + COAST_MARGIN_M
        })
    }

    /// How long the object has rested on its support (relative to the belt).
    fn track_support_rest(&mut self) {
        let (v, w) = self.physics.object_velocity();
        let [bx, by] = self.physics.belt_velocity();
        let relative = (v - Vector3::new(bx, by, 0.0)).norm();
        if self.physics.contacts().object_on_environment
            && relative < COAST_REST_SPEED
            && w.norm() < COAST_REST_SPIN
        {
            self.support_rest_s += DT;
        } else {
            self.support_rest_s = 0.0;
        }
    }

    /// Standing (its up axis within 20° of vertical, its bottom on the table top) and
    /// within the tolerance of the place location, horizontally.
    fn judge_place(&self, at: &Vector3<f64>) -> bool {
        let goal = self.place_location();
        let up = self.object.orientation * Vector3::z();
        let standing = self.object.class == ObjectClass::Orange || up.z > 20f64.to_radians().cos();
        let on_table = (at.z - self.object.size[2] / 2.0 - self.config.table_height).abs() < 0.01;
        let near = ((at.x - goal.x).powi(2) + (at.y - goal.y).powi(2)).sqrt()
            <= self.config.place.tolerance_m;
        standing && on_table && near
    }

    /// The render description of this world (table, belt, the object).
    pub fn render_world(&self) -> World {
        let mut w = empty_render_world(&self.config, self.on_belt);
        if let Some(belt) = w.belt.as_mut() {
            belt.travel = self.speed * self.t;
        }
        let o = &self.object;
        let q = o.orientation;
        w.objects = vec![SimObject {
            class: o.class,
            position: o.position.into(),
            orientation: [q.i, q.j, q.k, q.w],
            size: o.size,
            colour: o.class.typical_colour(),
        }];
        w
    }
}

/// The configured place location of `class`.
pub fn place_location(config: &WorldConfig, class: ObjectClass) -> Vector3<f64> {
    let p = &config.place;
    Vector3::from(match class {
        ObjectClass::Orange => p.orange,
        ObjectClass::Bottle => p.bottle,
        ObjectClass::Bowl => p.bowl,
    })
}

/// The render description of the table (and the belt, if `belt`) without objects.
pub fn empty_render_world(config: &WorldConfig, belt: bool) -> World {
    let mut w = World::default();
    w.table.height = config.table_height;
    if belt {
        if let Some(r) = w.belt.as_mut() {
            let b = &config.belt;
            *r = Belt {
                centre: [b.x, b.spawn_y + BELT_LENGTH / 2.0, b.height],
                length: BELT_LENGTH + 0.2,
                width: BELT_WIDTH,
                yaw: PI / 2.0,
                travel: 0.0,
                colour: r.colour,
            };
        }
    } else {
        w.belt = None;
    }
    w.objects.clear();
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::gripper::Gripper;
    use rand::SeedableRng;

    #[test]
    fn fingers_chattering_in_place_have_stopped_and_closing_ones_have_not() {
        // Pads on a wall: the step-to-step rate swings ±6 mm/s, the opening stays within
        // 0.012 mm (the probe of seed 30 at 6 cm/s).
        let mut w = OpeningWindow::new();
        for k in 0..STILL_SAMPLES {
            let chatter = if k % 2 == 0 { 0.000_006 } else { -0.000_006 };
            w.push(0.0072 + chatter - 0.000_000_5 * k as f64);
            assert_eq!(w.still(), k + 1 == STILL_SAMPLES, "sample {k}");
        }
        // Closing at the hand's 0.1 m/s: 0.1 mm per step.
        let mut w = OpeningWindow::new();
        for k in 0..3 * STILL_SAMPLES {
            w.push(0.08 - 0.0001 * k as f64);
            assert!(!w.still());
        }
        // A slow creep just above the threshold over the window is still moving; one just
        // below has stopped.
        for (rate, still) in [(0.0021, false), (0.0019, true)] {
            let mut w = OpeningWindow::new();
            for k in 0..STILL_SAMPLES {
                w.push(0.03 - rate * DT * k as f64);
            }
            assert_eq!(w.still(), still, "{rate} m/s");
        }
    }

    /// Steps the world with the TCP moving in a straight line from `from` to `to` at
    /// `speed` (m/s), keeping its orientation; `each` sees the world after every step.
    fn glide(
        world: &mut SimWorld,
        gripper: &mut SimGripper,
        from: &Isometry3<f64>,
        to: Vector3<f64>,
        speed: f64,
        each: &mut dyn FnMut(&SimWorld),
    ) -> Isometry3<f64> {
        let start = from.translation.vector;
        let steps = (((to - start).norm() / speed) / DT).ceil().max(1.0) as u32;
        let mut tcp = *from;
        for k in 1..=steps {
            let p = start + (to - start) * (f64::from(k) / f64::from(steps));
            tcp = Isometry3::from_parts(p.into(), from.rotation);
            world.step(DT, &tcp, gripper).expect("step");
            each(world);
        }
        tcp
    }

    fn touched(world: &SimWorld) -> bool {
        let c = world.physics.contacts();
        c.hand_on_object || c.left_on_object || c.right_on_object
    }

    /// A released object that a finger still pushes slowly across the table is not at rest:
    /// the rest that judges a place starts only once no part of the hand touches it.
    #[test]
    fn a_released_object_still_touched_by_a_finger_is_not_at_rest() {
        let config = Config::embedded_sim().expect("sim config");
        let mut gripper = SimGripper::new(&config.gripper);
        let mut rng = SmallRng::seed_from_u64(7);
        let mut world =
            SimWorld::new_static(&config.world, &gripper, ObjectClass::Orange, &mut rng)
                .expect("world");
        let mut nothing = |_: &SimWorld| {};
        let parked = parked();
        let tcp = glide(
            &mut world,
            &mut gripper,
            &parked,
            parked.translation.vector,
            1.0,
            &mut nothing,
        );
        for _ in 0..300 {
            world.step(DT, &tcp, &mut gripper).expect("settle");
        }
        let centre = world.object().position;
        let above = glide(
            &mut world,
            &mut gripper,
            &tcp,
            centre + Vector3::new(0.0, 0.0, 0.12),
            0.3,
            &mut nothing,
        );
        let at = glide(&mut world, &mut gripper, &above, centre, 0.1, &mut nothing);
        gripper.close().expect("close");
        for _ in 0..2000 {
            world.step(DT, &at, &mut gripper).expect("close");
            if world.is_held() {
                break;
            }
        }
        assert!(
            world.is_held(),
            "the orange was not grasped: {:?}",
            world.last_grasp_check()
        );
        gripper.open().expect("open");
        for _ in 0..30 {
            world.step(DT, &at, &mut gripper).expect("open");
        }
        assert!(world.released_at().is_some());

        // Push it with a pad along the closing axis at 3 mm/s (slower than REST_SPEED),
        // then lift the hand away; note which steps the hand touched it.
        let window = (REST_S / DT).round() as usize;
        let mut history: Vec<bool> = Vec::new();
        let mut rest_step = None;
        let mut watch = |w: &SimWorld| {
            history.push(touched(w));
            if rest_step.is_none() && w.rest_position().is_some() {
                rest_step = Some(history.len());
            }
        };
        let closing = at.rotation * Vector3::y();
        let pushed = glide(
            &mut world,
            &mut gripper,
            &at,
            centre + closing * 0.012,
            0.003,
            &mut watch,
        );
        let _ = glide(
            &mut world,
            &mut gripper,
            &pushed,
            pushed.translation.vector + Vector3::new(0.0, 0.0, 0.15),
            0.1,
            &mut watch,
        );
        for _ in 0..1000 {
            world.step(DT, &parked, &mut gripper).expect("wait");
            watch(&world);
        }
        let pushes = history.iter().filter(|&&t| t).count();
        assert!(
            pushes > 2 * window,
            "the pad touched the orange for only {pushes} steps"
        );
        let rest = rest_step.expect("the orange came to rest after the hand left");
        let before = &history[rest.saturating_sub(window)..rest];
        assert!(
            before.iter().all(|&t| !t),
            "rest declared at step {rest} while the hand touched the orange in the {window} steps before"
        );
    }
}
