//! The planner `pipeline.planner` names, built from the configuration: nothing
//! ([`IdlePlanner`]), or a [`TaskSequencer`] running paper A's [`PickPlace`] or paper B's
//! [`ConveyorGrasp`] one object after the other, placing each at its `[world.place]`.

use nalgebra::Vector3;

use crate::config::Config;
use crate::object::ObjectClass;
use crate::pipeline::config::PlannerKind;
use crate::plan::conveyor::ConveyorGrasp;
use crate::plan::idle::IdlePlanner;
use crate::plan::pick_place::PickPlace;
use crate::plan::sequencer::{ReturnSpeeds, TaskSequencer};
use crate::plan::task::TaskPlanner;

/// The place location of `class` (`[world.place]`, m).
pub fn place_of(config: &Config, class: ObjectClass) -> Vector3<f64> {
    let p = &config.world.place;
    Vector3::from(match class {
        ObjectClass::Orange => p.orange,
        ObjectClass::Bottle => p.bottle,
        ObjectClass::Bowl => p.bowl,
    })
}

/// The planner `pipeline.planner` names.
pub fn planner_from_config(config: &Config) -> Box<dyn TaskPlanner> {
    let c = config.clone();
    let speeds = ReturnSpeeds {
        v_max: config.tasks.segment_speed,
        w_max: config.tasks.segment_angular_speed,
        min_s: config.tasks.min_segment_s,
    };
    match config.pipeline.planner {
        PlannerKind::Idle => Box::new(IdlePlanner),
        PlannerKind::Static => Box::new(TaskSequencer::new(
            Box::new(move |class| {
                let s = &c.control.safety;
                PickPlace::new(
                    &c.tasks,
                    &c.motion,
                    class,
                    place_of(&c, class),
                    (s.workspace_min, s.workspace_max),
                )
                .map(|p| Box::new(p) as Box<dyn TaskPlanner>)
                .map_err(|e| e.to_string())
            }),
            speeds,
        )),
        PlannerKind::Conveyor => Box::new(TaskSequencer::new(
            Box::new(move |class| {
                Ok(
                    Box::new(ConveyorGrasp::new(&c.tasks, class, place_of(&c, class)))
                        as Box<dyn TaskPlanner>,
                )
            }),
            speeds,
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::sequencer::tests::input;
    use crate::plan::task::TaskStatus;

    #[test]
    fn the_configured_plans_are_built() {
        let mut config = Config::embedded_sim().expect("sim");
        config.pipeline.planner = PlannerKind::Static;
        let mut p = planner_from_config(&config);
        let mut actions = Vec::new();
        // The static plan waits for enough detections first.
        let status = p.step(&input(0.0, Some(ObjectClass::Orange), 1.0), &mut actions);
        assert!(matches!(
            status,
            TaskStatus::Waiting | TaskStatus::Running(_)
        ));
        config.pipeline.planner = PlannerKind::Idle;
        let mut idle = planner_from_config(&config);
        assert_eq!(
            idle.step(&input(0.0, Some(ObjectClass::Orange), 1.0), &mut actions),
            TaskStatus::Waiting
        );
    }
}
