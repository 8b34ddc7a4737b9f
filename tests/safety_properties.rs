//! Property: whatever the desired torque (including NaN and ±∞) and whatever came
//! before, every command leaving the safety layer is finite, within the Panda's
//! joint torque limits, and within 1 Nm (1000 Nm/s · 1 ms) of the previous command.
//! The state guard never accepts a non-finite state.

use std::time::Duration;

use graspd::config::SafetyConfig;
use graspd::control::safety::{CommandFilter, check_state};
use graspd::model::{JointLimits, JointVector};
use graspd::robot::RobotState;
use proptest::prelude::*;

fn any_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -500.0..500.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn commands_are_finite_limited_and_rate_limited(
        sequence in prop::collection::vec(prop::array::uniform7(any_value()), 1..60)
    ) {
        let config = SafetyConfig::default();
        let limits = JointLimits::panda().tau_max;
        let mut filter = CommandFilter::new(&config);
        let mut previous = JointVector::zeros();
        for desired in sequence {
            let (tau, _) = filter.filter(&JointVector::from(desired));
            for i in 0..7 {
                prop_assert!(tau[i].is_finite());
                prop_assert!(tau[i].abs() <= limits[i] + 1e-12, "joint {} torque {}", i, tau[i]);
                prop_assert!((tau[i] - previous[i]).abs() <= 1.0 + 1e-9, "joint {} rate", i);
            }
            previous = tau;
        }
    }

    #[test]
    fn state_guard_rejects_every_non_finite_state(
        q in prop::array::uniform7(any_value()),
        dq in prop::array::uniform7(any_value()),
    ) {
        let state = RobotState {
            q: JointVector::from(q),
            dq: JointVector::from(dq),
            tau_measured: JointVector::zeros(),
            time: Duration::ZERO,
        };
        let accepted = check_state(&state, &JointLimits::panda(), 0.03, 0.9).is_ok();
        if accepted {
            prop_assert!(state.q.iter().chain(state.dq.iter()).all(|v| v.is_finite()));
        }
        if q.iter().chain(dq.iter()).any(|v| !v.is_finite()) {
            prop_assert!(!accepted);
        }
    }
}
