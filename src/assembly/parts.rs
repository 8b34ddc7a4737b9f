//! The daemon's parts from the configuration: the cameras ([`super::cameras`]), the
//! detector ([`super::detector`]), the localizer, one tracker per class, the simulated hand
//! and world.
//!
//! The robot driver (built by [`super::robot`]), its model and the planner come from the
//! caller; tests swap single parts before [`crate::pipeline::Pipeline::start`].

use super::cameras::camera_sources;
use super::detector::detector_from_config;
use crate::config::Config;
use crate::control::clock;
use crate::gripper::{Gripper, GripperBackend};
use crate::model::PandaModel;
use crate::object::ObjectClass;
use crate::pipeline::config::PlannerKind;
use crate::pipeline::estimation::ClassTrackers;
use crate::pipeline::runner::{PipelineError, PipelineParts, SimWorldParts, VisionParts};
use crate::plan::task::TaskPlanner;
use crate::robot::RobotDriver;
use crate::sim::world::World;
use crate::sim::world_thread::{
    SharedSimGripper, SpawnScenario, SpawningWorld, StaticWorld, WorldModel, world_snapshots,
};
use crate::vision::Localizer;
use crate::vision::config::CaptureBackend;

/// The classes the pipeline tracks (`pipeline.target_classes`, empty = all).
pub fn tracked_classes(config: &Config) -> Vec<ObjectClass> {
    ObjectClass::ALL
        .into_iter()
        .filter(|c| {
            config.pipeline.target_classes.is_empty()
                || config.pipeline.target_classes.iter().any(|t| t == c.name())
        })
        .collect()
}

/// The sim world for `pipeline.planner`: the demo scene standing still for `idle`;
/// for `static` oranges and bottles spawned on the table in turn, for `conveyor` bowls put
/// on the belt running at `world.belt.speed` (or the `pipeline.target_classes` among them).
pub fn world_model(config: &Config) -> Box<dyn WorldModel> {
    let pick = |default: &[ObjectClass]| -> Vec<ObjectClass> {
        let t = tracked_classes(config);
        let chosen: Vec<ObjectClass> = default.iter().copied().filter(|c| t.contains(c)).collect();
        if chosen.is_empty() { t } else { chosen }
    };
    let seed = config.sim.seed;
    match config.pipeline.planner {
        PlannerKind::Idle => Box::new(StaticWorld),
        PlannerKind::Static => Box::new(SpawningWorld::new(
            &config.world,
            SpawnScenario::Table,
            pick(&[ObjectClass::Orange, ObjectClass::Bottle]),
            seed,
        )),
        PlannerKind::Conveyor => Box::new(SpawningWorld::new(
            &config.world,
            SpawnScenario::Belt(config.world.belt.speed),
            pick(&[ObjectClass::Bowl]),
            seed,
        )),
    }
}

/// Every part from the configuration, around the caller's robot `driver` (with its
/// `model`) and `planner`; the second value holds warnings for the log. The world is
/// [`World::demo`] (static) when anything is simulated; without `[[cameras]]` there is no
/// vision.
pub fn parts_from_config(
    config: &Config,
    model: PandaModel,
    driver: Box<dyn RobotDriver>,
    planner: Box<dyn TaskPlanner>,
) -> Result<(PipelineParts, Vec<String>), PipelineError> {
    parts_with_gripper(config, model, driver, planner, None)
}

/// As [`parts_from_config`], with the caller's `gripper` for a hardware hand
/// (`gripper.backend = "franka"` or `"qb_softhand"`; `graspd run` connects it).
pub fn parts_with_gripper(
    config: &Config,
    model: PandaModel,
    driver: Box<dyn RobotDriver>,
    planner: Box<dyn TaskPlanner>,
    hardware_gripper: Option<Box<dyn Gripper>>,
) -> Result<(PipelineParts, Vec<String>), PipelineError> {
    let mut notes = Vec::new();
    let needs_world = config.capture.backend == CaptureBackend::Sim
        || config.gripper.backend == GripperBackend::Sim;
    let initial = if config.pipeline.planner == PlannerKind::Idle {
        World::demo()
    } else {
        World {
            objects: Vec::new(),
            ..World::default()
        }
    };
    let (publisher, view) = world_snapshots(initial.clone(), clock::now_ns() as f64 * 1e-9);
    let sim_gripper = SharedSimGripper::new(&config.gripper);
    let gripper: Box<dyn Gripper> = match (config.gripper.backend, hardware_gripper) {
        (GripperBackend::Sim, _) => Box::new(sim_gripper.clone()),
        (_, Some(g)) => g,
        (other, None) => {
            return Err(PipelineError::Unsupported {
                key: "gripper.backend",
                value: format!("{other:?}"),
                why: "a hardware hand needs a build with the `hardware` feature \
                      (cargo build --release --features hardware), or use \"sim\""
                    .into(),
            });
        }
    };
    let vision = if config.cameras.is_empty() {
        None
    } else {
        let cameras = camera_sources(config, &view)?;
        let (detector, fallback) = detector_from_config(config)?;
        notes.extend(fallback);
        Some(VisionParts {
            cameras,
            detector,
            localizer: Localizer::new(&config.cameras, &config.localization)?,
            trackers: ClassTrackers::new(
                config.tracking.filter,
                &config.tracking,
                &tracked_classes(config),
            ),
        })
    };
    let world = needs_world.then(|| SimWorldParts {
        model: world_model(config),
        world: initial,
        publisher,
        gripper: sim_gripper,
    });
    Ok((
        PipelineParts {
            vision,
            model,
            driver,
            gripper,
            planner,
            world,
        },
        notes,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_classes_limit_the_trackers() {
        let mut config = Config::embedded_sim().expect("sim");
        assert_eq!(tracked_classes(&config).len(), 3);
        config.pipeline.target_classes = vec!["bowl".into()];
        assert_eq!(tracked_classes(&config), vec![ObjectClass::Bowl]);
    }
}
