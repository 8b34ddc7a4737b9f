//! The simulated robot as a user of the driver trait sees it.

use graspd::model::{JointVector, PandaModel};
use graspd::robot::{Pacing, RobotDriver, SimRobot, SimRobotOptions};

const READY: [f64; 7] = graspd::model::PANDA_READY_Q;

fn options() -> SimRobotOptions {
    SimRobotOptions {
        initial_q: JointVector::from(READY),
        initial_dq: JointVector::zeros(),
        viscous_friction: JointVector::zeros(),
        joint_noise_std: 0.0,
        torque_noise_std: 0.0,
        gravity_compensation: true,
        pacing: Pacing::Virtual,
        seed: 7,
    }
}

fn model() -> PandaModel {
    PandaModel::embedded().expect("embedded model")
}

#[test]
fn conserves_energy_with_zero_torque_and_no_friction() {
    // No gravity compensation: the arm swings under gravity; KE + PE must stay constant.
    let mut o = options();
    o.gravity_compensation = false;
    o.initial_q = JointVector::from([0.3, 0.0, 0.2, -1.2, 0.1, 1.4, 0.2]);
    o.initial_dq = JointVector::from([0.2, -0.1, 0.3, 0.1, -0.4, 0.2, 0.5]);
    let mut sim = SimRobot::new(model(), o);
    let e0 = sim.energy();
    let mut worst: f64 = 0.0;
    let mut free_ticks = 0;
    for _ in 0..1000 {
        sim.send_torque(&JointVector::zeros())
            .expect("finite torque");
        if sim.limit_hits() > 0 {
            break; // a hard stop removes energy by design: measure only the free swing
        }
        free_ticks += 1;
        worst = worst.max((sim.energy() - e0).abs());
    }
    assert!(
        free_ticks >= 300,
        "free swing too short to test: {free_ticks} ticks"
    );
    assert!(
        worst < 1e-6 * e0.abs().max(1.0),
        "energy drift {worst} J of {e0} J"
    );
}

#[test]
fn gravity_compensated_arm_keeps_its_kinetic_energy_and_rests_when_still() {
    let mut sim = SimRobot::new(model(), options());
    for _ in 0..1000 {
        sim.send_torque(&JointVector::zeros()).expect("send");
    }
    assert!(
        (sim.true_q() - JointVector::from(READY)).amax() < 1e-9,
        "floats in place"
    );
    let mut o = options();
    o.initial_dq = JointVector::from([0.1, 0.0, -0.1, 0.1, 0.2, -0.1, 0.3]);
    let mut sim = SimRobot::new(model(), o);
    let ke0 = model().kinetic_energy(&sim.true_q(), &sim.true_dq());
    for _ in 0..300 {
        sim.send_torque(&JointVector::zeros()).expect("send");
    }
    let ke = model().kinetic_energy(&sim.true_q(), &sim.true_dq());
    assert!((ke - ke0).abs() < 1e-6 * ke0, "KE {ke0} → {ke}");
}

#[test]
fn viscous_friction_dissipates() {
    let mut o = options();
    o.viscous_friction = JointVector::from_element(2.0);
    o.initial_dq = JointVector::from_element(0.3);
    let mut sim = SimRobot::new(model(), o);
    for _ in 0..3000 {
        sim.send_torque(&JointVector::zeros()).expect("send");
    }
    assert!(sim.true_dq().amax() < 0.01, "{}", sim.true_dq());
}

#[test]
fn joint_limits_are_hard_stops() {
    let mut sim = SimRobot::new(model(), options());
    let mut tau = JointVector::zeros();
    tau[6] = 5.0; // joint 7 pushed towards +2.8973
    for _ in 0..5000 {
        sim.send_torque(&tau).expect("send");
    }
    assert!(sim.limit_hits() > 0);
    assert!(sim.true_q()[6] <= 2.8973 + 1e-12);
    assert!(sim.true_dq()[6] <= 1e-12);
}

#[test]
fn deterministic_for_a_seed_and_noise_depends_on_it() {
    let run = |seed: u64| {
        let mut o = options();
        o.seed = seed;
        o.joint_noise_std = 1e-4;
        o.torque_noise_std = 0.05;
        let mut sim = SimRobot::new(model(), o);
        let mut out = Vec::new();
        for k in 0..200 {
            let s = sim.read_state().expect("state");
            out.push(s.q[0].to_bits());
            sim.send_torque(&JointVector::from_element(0.01 * (k as f64).sin()))
                .expect("send");
        }
        out
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3), run(4));
}

#[test]
fn rejects_non_finite_commands_and_reports_time() {
    let mut sim = SimRobot::new(model(), options());
    assert!(
        sim.send_torque(&JointVector::from_element(f64::NAN))
            .is_err()
    );
    sim.send_torque(&JointVector::zeros()).expect("send");
    let s = sim.read_state().expect("state");
    assert_eq!(s.time.as_micros(), 1000);
    // Measured torque includes the robot's gravity compensation.
    let g = model().gravity(&s.q);
    assert!((s.tau_measured - g).amax() < 1e-12);
}
