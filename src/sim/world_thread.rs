//! The simulated world shared by the sim cameras and the sim hand, in real time.
//!
//! One writer, the world thread, steps a [`WorldModel`] at `pipeline.world_rate_hz` and
//! publishes each state as an immutable [`SimWorldState`] snapshot (the [`World`] plus the
//! host time it is valid for). Any number of readers (the sim cameras, tests) take the
//! newest snapshot: publishing swaps an `Arc` under a mutex that is held only for that
//! swap or for cloning the `Arc`, never while rendering, and never by the 1 kHz loop.
//!
//! A [`SnapshotCamera`] renders the newest snapshot at its frame rate (deadlines
//! `epoch + k/fps`, so cameras started with one epoch expose together, like
//! hardware-triggered cameras) and stamps the frame with the snapshot's time: the
//! capture time is the instant the rendered world was in that state.
//!
//! The world model sees the hand: the controlled frame's pose from the loop and the
//! simulated gripper ([`SharedSimGripper`], also the planner's [`Gripper`]). It advances
//! the gripper. [`StaticWorld`] keeps the objects where they are and only moves the hand's
//! fingers (`SimGripper::advance`; the idle daemon's demo scene); [`SpawningWorld`] runs
//! the batch simulation's world ([`crate::sim::world::SimWorld`]: belt, spawning, contact
//! physics stepped in 1 ms substeps) in real time, one object after the other. The contact
//! wrench on the hand does not reach the arm here (the arm runs in its own thread; the
//! batch trials couple them).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use nalgebra::Isometry3;

use crate::control::clock;
use crate::gripper::{Gripper, GripperConfig, GripperError, GripperState, SimGripper};
use crate::sim::render::{RenderOptions, SimRenderer};
use crate::sim::world::World;
use crate::vision::camera::CameraModel;
use crate::vision::capture::{Camera, CameraError};
use crate::vision::frame::ImageFrame;

/// One published state of the world.
#[derive(Debug, Clone, PartialEq)]
pub struct SimWorldState {
    /// Host monotonic time (s) the state is valid for.
    pub time_s: f64,
    /// Increases with every publication.
    pub seq: u64,
    /// The world.
    pub world: World,
}

/// The writing end of the world snapshots (the world thread).
pub struct WorldPublisher {
    slot: Arc<Mutex<Arc<SimWorldState>>>,
    seq: u64,
}

/// A reading end; clone one per camera.
#[derive(Clone)]
pub struct WorldView {
    slot: Arc<Mutex<Arc<SimWorldState>>>,
}

/// Snapshots starting with `world` at host time `time_s`.
pub fn world_snapshots(world: World, time_s: f64) -> (WorldPublisher, WorldView) {
    let slot = Arc::new(Mutex::new(Arc::new(SimWorldState {
        time_s,
        seq: 0,
        world,
    })));
    (
        WorldPublisher {
            slot: Arc::clone(&slot),
            seq: 0,
        },
        WorldView { slot },
    )
}

impl WorldPublisher {
    /// Publishes the world as it is at host time `time_s`.
    pub fn publish(&mut self, time_s: f64, world: World) {
        self.seq += 1;
        let state = Arc::new(SimWorldState {
            time_s,
            seq: self.seq,
            world,
        });
        // A reader that panicked while holding the lock cannot have left the Arc half
        // written (it only clones it): take the slot back.
        let mut slot = self.slot.lock().unwrap_or_else(|p| p.into_inner());
        *slot = state;
    }
}

impl WorldView {
    /// The newest snapshot.
    pub fn latest(&self) -> Arc<SimWorldState> {
        let slot = self.slot.lock().unwrap_or_else(|p| p.into_inner());
        Arc::clone(&slot)
    }
}

/// The simulated hand, shared by the planner (through [`Gripper`]) and the world thread
/// (which advances its motion and tells it whether it holds the object).
#[derive(Clone)]
pub struct SharedSimGripper {
    inner: Arc<Mutex<SimGripper>>,
}

impl SharedSimGripper {
    /// An open hand with the `[gripper]` timing and capture model.
    pub fn new(config: &GripperConfig) -> Self {
        SharedSimGripper {
            inner: Arc::new(Mutex::new(SimGripper::new(config))),
        }
    }

    /// Runs `f` on the hand (the world thread's access).
    pub fn with<R>(&self, f: impl FnOnce(&mut SimGripper) -> R) -> R {
        let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut g)
    }
}

impl Gripper for SharedSimGripper {
    fn name(&self) -> &str {
        "sim"
    }
    fn open(&mut self) -> Result<(), GripperError> {
        self.with(|g| g.open())
    }
    fn close(&mut self) -> Result<(), GripperError> {
        self.with(|g| g.close())
    }
    fn state(&mut self) -> Result<GripperState, GripperError> {
        self.with(|g| g.state())
    }
    fn closing_time(&self) -> Duration {
        self.with(|g| g.closing_time())
    }
    fn opening_time(&self) -> Duration {
        self.with(|g| g.opening_time())
    }
}

/// What the world model sees of the arm at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandView {
    /// Pose of the controlled frame (the TCP), base frame; `None` before the loop's first tick.
    pub tcp: Option<Isometry3<f64>>,
}

/// The dynamics of the simulated world, stepped by the world thread in real time.
pub trait WorldModel: Send {
    /// Advances `world` from `t − dt` to `t` (host time, s): moves the belt and the
    /// objects, advances `gripper` and decides whether a closing hand captured an object.
    fn step(
        &mut self,
        t: f64,
        dt: f64,
        hand: &HandView,
        gripper: &mut SimGripper,
        world: &mut World,
    );
}

/// Objects stay where they are; the hand's fingers move, and close on air.
#[derive(Debug, Clone, Copy, Default)]
pub struct StaticWorld;

impl WorldModel for StaticWorld {
    fn step(
        &mut self,
        _t: f64,
        dt: f64,
        _hand: &HandView,
        gripper: &mut SimGripper,
        _world: &mut World,
    ) {
        if gripper.advance(dt) {
            gripper.set_holding(false);
        }
    }
}

/// Where a [`SpawningWorld`] puts its objects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpawnScenario {
    /// At random poses in the table region (`[world] static_region_*`).
    Table,
    /// On the belt, running at this speed (m/s).
    Belt(f64),
}

/// Objects one after the other, with the batch simulation's dynamics
/// ([`crate::sim::world::SimWorld`]: the belt with paper B's disturbance, capture by the hand,
/// the object attached to the hand and released): an object of the next class in `classes`
/// is spawned; `REMOVE_AFTER_S` after it was released (or once it ran off the belt) it is
/// taken away, and the next one appears `SPAWN_GAP_S` later. Each grasp and release is logged.
pub struct SpawningWorld {
    config: crate::sim::world::WorldConfig,
    scenario: SpawnScenario,
    classes: Vec<crate::object::ObjectClass>,
    next: usize,
    rng: rand::rngs::SmallRng,
    current: Option<crate::sim::world::SimWorld>,
    released_at_t: Option<f64>,
    removed_at_t: Option<f64>,
    empty: World,
    placed: u64,
    spawned: u64,
}

/// Seconds an object stays where it was released before it is taken away.
pub const REMOVE_AFTER_S: f64 = 1.0;
/// Seconds between taking an object away and spawning the next.
pub const SPAWN_GAP_S: f64 = 2.0;

impl SpawningWorld {
    /// Objects of `classes` (in turn) per `scenario`, randomised by `seed`.
    pub fn new(
        config: &crate::sim::world::WorldConfig,
        scenario: SpawnScenario,
        classes: Vec<crate::object::ObjectClass>,
        seed: u64,
    ) -> Self {
        use rand::SeedableRng;
        let rng = rand::rngs::SmallRng::seed_from_u64(seed);
        let empty = crate::sim::world::empty_render_world(
            config,
            matches!(scenario, SpawnScenario::Belt(_)),
        );
        SpawningWorld {
            config: config.clone(),
            scenario,
            classes,
            next: 0,
            rng,
            current: None,
            released_at_t: None,
            removed_at_t: None,
            empty,
            placed: 0,
            spawned: 0,
        }
    }

    fn spawn(&mut self, gripper: &SimGripper) {
        let Some(&class) = self.classes.get(self.next % self.classes.len().max(1)) else {
            return;
        };
        self.next += 1;
        self.spawned += 1;
        let made = match self.scenario {
            SpawnScenario::Table => {
                crate::sim::world::SimWorld::new_static(&self.config, gripper, class, &mut self.rng)
            }
            SpawnScenario::Belt(speed) => crate::sim::world::SimWorld::new_conveyor(
                &self.config,
                gripper,
                class,
                speed,
                &mut self.rng,
            ),
        };
        let w = match made {
            Ok(w) => w,
            Err(e) => {
                // No physics, no objects: the scene stays empty (logged once per spawn).
                tracing::error!(
                    "sim world: cannot put the {} in the scene: {e}",
                    class.name()
                );
                return;
            }
        };
        let p = w.object().position;
        tracing::info!(
            "sim world: object {} ({}) put at ({:.3}, {:.3}, {:.3}) m",
            self.spawned,
            class.name(),
            p.x,
            p.y,
            p.z
        );
        self.current = Some(w);
        self.released_at_t = None;
    }
}

impl WorldModel for SpawningWorld {
    fn step(
        &mut self,
        t: f64,
        dt: f64,
        hand: &HandView,
        gripper: &mut SimGripper,
        world: &mut World,
    ) {
        if self.current.is_none() && self.removed_at_t.is_none_or(|r| t - r >= SPAWN_GAP_S) {
            self.removed_at_t = None;
            self.spawn(gripper);
        }
        let Some(w) = self.current.as_mut() else {
            if gripper.advance(dt) {
                gripper.set_holding(false);
            }
            world.clone_from(&self.empty);
            return;
        };
        let outcome = match &hand.tcp {
            Some(tcp) => match w.step(dt, tcp, gripper) {
                Ok(o) => o,
                Err(e) => {
                    tracing::error!(
                        "sim world: the physics failed ({e}); the object is taken away"
                    );
                    self.current = None;
                    self.removed_at_t = Some(t);
                    return;
                }
            },
            None => {
                gripper.advance(dt);
                None
            }
        };
        let class = w.object().class.name();
        match outcome {
            Some(crate::sim::world::GraspOutcome::Captured) => {
                tracing::info!("sim world: the {class} was grasped");
            }
            Some(crate::sim::world::GraspOutcome::Missed) => {
                tracing::info!("sim world: the hand closed without the {class}");
            }
            None => {}
        }
        if self.released_at_t.is_none()
            && w.settled()
            && let Some(r) = w.rest_position().or(w.released_at())
        {
            self.released_at_t = Some(t);
            let goal = w.place_location();
            let off = ((r.x - goal.x).powi(2) + (r.y - goal.y).powi(2)).sqrt();
            if w.placed() {
                self.placed += 1;
            }
            tracing::info!(
                "sim world: the {class} came to rest {off:.3} m from its place location ({}; {} of {} objects placed)",
                if w.placed() {
                    "placed"
                } else {
                    "missed the place"
                },
                self.placed,
                self.spawned
            );
        }
        let done = self
            .released_at_t
            .is_some_and(|r| t - r >= REMOVE_AFTER_S && !w.is_held());
        if w.fell_off() {
            tracing::info!("sim world: the {class} ran off the end of the belt");
        }
        *world = w.render_world();
        if done || w.fell_off() {
            self.current = None;
            self.removed_at_t = Some(t);
        }
    }
}

/// A camera rendering the newest world snapshot at a fixed frame rate.
pub struct SnapshotCamera {
    renderer: SimRenderer,
    view: WorldView,
    options: RenderOptions,
    epoch_ns: u64,
    period_ns: u64,
    next_index: u64,
    sequence: u64,
    late_frames: u64,
}

impl SnapshotCamera {
    /// Renders through `model` at `fps`, deadlines `epoch_ns + k/fps` (`CLOCK_MONOTONIC` ns).
    pub fn new(
        model: &CameraModel,
        view: WorldView,
        fps: f64,
        options: RenderOptions,
        epoch_ns: u64,
    ) -> Self {
        let period_ns = if fps.is_finite() && fps > 0.0 {
            (1e9 / fps) as u64
        } else {
            33_333_333
        };
        SnapshotCamera {
            renderer: SimRenderer::new(model),
            view,
            options,
            epoch_ns,
            period_ns: period_ns.max(1),
            next_index: 0,
            sequence: 0,
            late_frames: 0,
        }
    }

    /// Frame deadlines that had passed before the camera got to them (skipped).
    pub fn late_frames(&self) -> u64 {
        self.late_frames
    }
}

impl Camera for SnapshotCamera {
    fn name(&self) -> &str {
        &self.renderer.model().name
    }

    fn grab(&mut self) -> Result<ImageFrame, CameraError> {
        // Wait for the next frame deadline that has not passed, like a free-running camera.
        let now = clock::now_ns();
        let due = self.epoch_ns + self.next_index * self.period_ns;
        if due + self.period_ns < now {
            let behind = (now - due) / self.period_ns;
            self.late_frames += behind;
            self.next_index += behind;
        }
        let deadline = self.epoch_ns + self.next_index * self.period_ns;
        clock::sleep_until_ns(deadline, 0);
        self.next_index += 1;
        let state = self.view.latest();
        let mut frame = ImageFrame::new_rgb8(&self.renderer.model().name, 0, 0);
        self.renderer
            .render(&state.world, self.sequence, &self.options, &mut frame, None);
        frame.sequence = self.sequence;
        frame.capture_time = Duration::from_secs_f64(state.time_s.max(0.0));
        self.sequence += 1;
        Ok(frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::object::ObjectClass;

    #[test]
    fn readers_see_the_newest_snapshot_whole() {
        let (mut publisher, view) = world_snapshots(World::demo(), 1.0);
        let other = view.clone();
        assert_eq!(view.latest().seq, 0);
        let mut w = World::demo();
        w.objects.retain(|o| o.class == ObjectClass::Orange);
        publisher.publish(2.0, w.clone());
        let s = other.latest();
        assert_eq!((s.seq, s.time_s), (1, 2.0));
        assert_eq!(s.world, w);
        let writer = std::thread::spawn(move || {
            for k in 0..2000u32 {
                let w = World {
                    light_intensity: k as f32,
                    ..World::default()
                };
                publisher.publish(f64::from(k), w);
            }
        });
        for _ in 0..2000 {
            let s = view.latest();
            // Time and content were published together.
            if s.seq > 1 {
                assert_eq!(f64::from(s.world.light_intensity), s.time_s);
            }
        }
        writer.join().expect("writer");
    }

    #[test]
    fn static_world_moves_only_the_fingers() {
        let config = Config::embedded_sim().expect("sim");
        let mut gripper = SimGripper::new(&config.gripper);
        gripper.close().expect("close");
        let mut world = World::demo();
        let before = world.clone();
        let mut model = StaticWorld;
        for k in 0..200 {
            model.step(
                f64::from(k) * 0.01,
                0.01,
                &HandView { tcp: None },
                &mut gripper,
                &mut world,
            );
        }
        let s = gripper.state().expect("state");
        assert_eq!(s.opening, 0.0);
        assert!(!s.holding);
        assert_eq!(world, before);
    }

    #[test]
    fn snapshot_camera_stamps_with_the_world_time_and_paces() {
        let config = Config::embedded_sim().expect("sim");
        let model = CameraModel::from_config(&config.cameras[0]).expect("camera");
        let (mut publisher, view) = world_snapshots(World::demo(), 5.0);
        let epoch = clock::now_ns();
        let mut cam = SnapshotCamera::new(
            &model,
            view,
            100.0,
            RenderOptions {
                noise_std: 0.0,
                seed: 1,
            },
            epoch,
        );
        let a = cam.grab().expect("frame");
        publisher.publish(6.5, World::default());
        let b = cam.grab().expect("frame");
        assert_eq!(a.capture_time, Duration::from_secs_f64(5.0));
        assert_eq!(b.capture_time, Duration::from_secs_f64(6.5));
        assert_eq!((a.sequence, b.sequence, a.camera.as_str()), (0, 1, "top"));
        assert_ne!(a.data, b.data, "the objects are gone in the second frame");
        // The second frame was not exposed before its deadline, 10 ms after the epoch.
        assert!(clock::now_ns() >= epoch + 10_000_000);
    }

    #[test]
    fn shared_gripper_is_one_hand() {
        let config = Config::embedded_sim().expect("sim");
        let mut planner_side = SharedSimGripper::new(&config.gripper);
        let world_side = planner_side.clone();
        planner_side.close().expect("close");
        world_side.with(|g| g.advance(10.0));
        let s = planner_side.state().expect("state");
        assert_eq!(s.opening, 0.0);
        assert_eq!(planner_side.closing_time(), Duration::from_secs_f64(0.8));
    }
}
