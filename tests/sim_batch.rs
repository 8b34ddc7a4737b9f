//! The batch simulation as a user runs it (`graspd sim --scenario static|conveyor`), and
//! trials through the library: successes are earned (a hand that cannot capture fails,
//! an unreachable belt aborts cleanly), and the JSON contract holds.

use std::process::Command;

use graspd::config::Config;
use graspd::estimate::FilterKind;
use graspd::experiment::failure::FailureReason;
use graspd::experiment::trace::HEADER;
use graspd::experiment::trial::{
    Fidelity, Recording, Scenario, TrialSpec, run_trial, run_trial_recorded,
};
use graspd::model::PandaModel;
use graspd::object::ObjectClass;

fn graspd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_graspd"))
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = graspd().args(args).output().expect("run graspd");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn static_trials_report_the_contract() {
    let v = json(&[
        "sim",
        "--scenario",
        "static",
        "--objects",
        "orange,bottle",
        "--trials",
        "3",
        "--json",
    ]);
    let rows = v["results"].as_array().expect("results");
    assert_eq!(rows.len(), 2);
    let known: Vec<&str> = FailureReason::ALL.iter().map(|f| f.name()).collect();
    for r in rows {
        for key in [
            "scenario",
            "object",
            "speed",
            "filter",
            "trials",
            "successes",
            "success_rate",
            "failures",
        ] {
            assert!(r.get(key).is_some(), "missing {key}: {r}");
        }
        assert_eq!(r["scenario"], "static");
        assert_eq!(r["trials"], 3);
        // Every failed trial has a named reason.
        let failures = r["failures"].as_object().expect("failures");
        let failed: u64 = failures.values().filter_map(|n| n.as_u64()).sum();
        assert_eq!(
            failed + r["successes"].as_u64().expect("successes"),
            3,
            "{r}"
        );
        assert!(failures.keys().all(|k| known.contains(&k.as_str())), "{r}");
    }
    assert!(v["elapsed_s"].as_f64().is_some());
}

#[test]
fn without_mujoco_the_sim_says_physics_is_unavailable_and_how_to_get_it() {
    let out = graspd()
        .args(["sim", "--scenario", "static", "--trials", "1"])
        .env("GRASPD_MUJOCO_LIB", "/nonexistent/libmujoco.so.3.17.0")
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("contact physics (MuJoCo) is unavailable"),
        "{err}"
    );
    assert!(err.contains("pip download"), "{err}");
    assert!(out.stdout.is_empty(), "no results without physics");
}

#[test]
fn conveyor_trials_per_speed_and_filter() {
    let v = json(&[
        "sim",
        "--scenario",
        "conveyor",
        "--speeds",
        "0.06,0.14",
        "--filters",
        "pf,kf",
        "--trials",
        "3",
        "--json",
    ]);
    let rows = v["results"].as_array().expect("results");
    assert_eq!(rows.len(), 4);
    // With the camera model of issue 12 (calibration error, occlusion, fitted box errors)
    // trials fail for named reasons; the rows must account for every trial.
    for r in rows {
        assert_eq!(r["object"], "bowl");
        assert_eq!(r["trials"], 3);
        let failed: u64 = r["failures"]
            .as_object()
            .expect("failures")
            .values()
            .filter_map(|n| n.as_u64())
            .sum();
        assert_eq!(
            failed + r["successes"].as_u64().expect("successes"),
            3,
            "{r}"
        );
    }
}

#[test]
fn plots_are_written() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = graspd()
        .args([
            "sim",
            "--scenario",
            "all",
            "--trials",
            "1",
            "--speeds",
            "0.1",
            "--plot",
        ])
        .arg(dir.path())
        .output()
        .expect("run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["profile.svg", "success_vs_speed.svg"] {
        let text = std::fs::read_to_string(dir.path().join(f)).expect(f);
        assert!(text.starts_with("<svg") && text.len() > 1000, "{f}");
    }
}

#[test]
fn bad_arguments_are_named() {
    for (args, needle) in [
        (
            vec!["sim", "--scenario", "static", "--objects", "banana"],
            "banana",
        ),
        (
            vec!["sim", "--scenario", "static", "--objects", "bowl"],
            "orange and the bottle",
        ),
        (
            vec!["sim", "--scenario", "conveyor", "--speeds", "-0.1"],
            "--speeds",
        ),
        (
            vec!["sim", "--scenario", "conveyor", "--filters", "magic"],
            "magic",
        ),
        (
            vec!["sim", "--scenario", "static", "--trials", "0"],
            "--trials",
        ),
    ] {
        let out = graspd().args(&args).output().expect("run");
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

fn spec(scenario: Scenario, class: ObjectClass, seed: u64) -> TrialSpec {
    TrialSpec {
        scenario,
        class,
        speed: if scenario == Scenario::Conveyor {
            0.06
        } else {
            0.0
        },
        filter: FilterKind::Kf,
        seed,
        fidelity: Fidelity::Model,
    }
}

#[test]
fn the_static_orange_and_bottle_succeed_in_most_seeded_trials_and_failures_are_named() {
    // Contact physics and the camera model of issue 12: not every trial succeeds, but a
    // grasp strategy that works succeeds in most; each failure names its reason.
    let model = PandaModel::embedded().expect("model");
    let config = Config::embedded_sim().expect("config");
    for class in [ObjectClass::Orange, ObjectClass::Bottle] {
        let results: Vec<_> = (1..=8u64)
            .map(|seed| {
                run_trial(
                    &config,
                    &model,
                    &spec(Scenario::Static, class, seed),
                    false,
                    false,
                )
                .expect("trial")
            })
            .collect();
        let ok = results.iter().filter(|r| r.success).count();
        assert!(ok > 4, "{}: {ok}/8 succeeded: {results:?}", class.name());
        for r in results.iter().filter(|r| !r.success) {
            assert!(r.failure.is_some(), "{r:?}");
        }
        for r in results.iter().filter(|r| r.success) {
            assert!(r.grasped && r.placed && r.failure.is_none(), "{r:?}");
        }
    }
}

#[test]
fn a_50_mm_hand_never_grasps_the_75_mm_orange_that_the_80_mm_hand_does() {
    // Issue 12: contact decides; a 50 mm stroke cannot close around a 75 mm orange.
    let model = PandaModel::embedded().expect("model");
    let mut config = Config::embedded_sim().expect("config");
    let seeds = 1..=6u64;
    let wide: Vec<_> = seeds
        .clone()
        .map(|seed| {
            run_trial(
                &config,
                &model,
                &spec(Scenario::Static, ObjectClass::Orange, seed),
                false,
                false,
            )
            .expect("trial")
        })
        .collect();
    assert!(
        wide.iter().filter(|r| r.grasped).count() >= 4,
        "the 80 mm hand should grasp most oranges: {wide:?}"
    );
    config.gripper.sim.max_opening_m = 0.05;
    for seed in seeds {
        let r = run_trial(
            &config,
            &model,
            &spec(Scenario::Static, ObjectClass::Orange, seed),
            false,
            false,
        )
        .expect("trial");
        assert!(!r.success && !r.grasped, "seed {seed}: {r:?}");
        assert!(r.failure.is_some(), "{r:?}");
    }
}

#[test]
fn an_unreachable_meeting_point_aborts_without_a_safety_stop() {
    let mut config = Config::embedded_sim().expect("config");
    // Nothing on the belt (x = 0.45 m ± 7 cm) is reachable with this box, even with a wild estimate.
    config.tasks.reach_min = [0.7, -0.5, 0.0];
    let model = PandaModel::embedded().expect("model");
    let r = run_trial(
        &config,
        &model,
        &spec(Scenario::Conveyor, ObjectClass::Bowl, 2),
        false,
        false,
    )
    .expect("trial");
    assert!(!r.success);
    assert!(
        r.abort
            .as_deref()
            .is_some_and(|a| a.contains("outside the reachable workspace")),
        "{r:?}"
    );
    assert!(r.safety_stop.is_none(), "{r:?}");
    assert_eq!(r.failure, Some(FailureReason::OutOfReach));
}

#[test]
fn trials_are_deterministic_for_a_seed() {
    let config = Config::embedded_sim().expect("config");
    let model = PandaModel::embedded().expect("model");
    let s = spec(Scenario::Conveyor, ObjectClass::Bowl, 7);
    let a = run_trial(&config, &model, &s, false, false).expect("a");
    let b = run_trial(&config, &model, &s, false, false).expect("b");
    assert_eq!(a.grasp_offset_m, b.grasp_offset_m);
    assert_eq!(a.cycle_time_s, b.cycle_time_s);
}

#[test]
fn json_rows_count_failures_by_reason_and_traces_have_the_contract_columns() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cmd = graspd();
    cmd.args([
        "sim",
        "--scenario",
        "conveyor",
        "--speeds",
        "0.14",
        "--filters",
        "kf,pf-paper",
        "--trials",
        "2",
        "--json",
        "--trace",
    ])
    .arg(dir.path());
    let out = cmd.output().expect("run graspd");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let rows = v["results"].as_array().expect("results");
    assert_eq!(rows.len(), 2);
    assert!(rows.iter().any(|r| r["filter"] == "pf-paper"), "{v}");
    for r in rows {
        let failures = r["failures"].as_object().expect("failures object");
        let failed: u64 = failures.values().map(|n| n.as_u64().expect("count")).sum();
        let trials = r["trials"].as_u64().expect("trials");
        let successes = r["successes"].as_u64().expect("successes");
        assert_eq!(failed, trials - successes, "{r}");
        let known: Vec<&str> = FailureReason::ALL.iter().map(|f| f.name()).collect();
        assert!(failures.keys().all(|k| known.contains(&k.as_str())), "{r}");
    }
    for k in 0..4 {
        let path = dir.path().join(format!("trial_{k:04}.csv"));
        let text = std::fs::read_to_string(&path).expect("trace file");
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(HEADER));
        let times: Vec<f64> = lines
            .map(|l| l.split(',').next().expect("t").parse().expect("number"))
            .collect();
        assert!(times.len() > 30, "{}", path.display());
        // One row per camera frame (30 fps), on the 1 ms clock.
        for w in times.windows(2) {
            assert!((w[1] - w[0] - 1.0 / 30.0).abs() <= 0.0011, "{w:?}");
        }
    }
}

#[test]
fn at_2_cm_per_s_the_trace_shows_the_disturbance_while_the_bowl_is_tracked() {
    let config = Config::embedded_sim().expect("config");
    let model = PandaModel::embedded().expect("model");
    let grasp_or_later = [
        "lift",
        "carry to place",
        "lower to place",
        "release",
        "return",
        "done",
        "aborted",
    ];
    let mut shown = 0;
    for seed in 1..=3 {
        let s = TrialSpec {
            speed: 0.02,
            filter: FilterKind::Pf,
            ..spec(Scenario::Conveyor, ObjectClass::Bowl, seed)
        };
        let recording = Recording {
            profile: false,
            trace: true,
        };
        let r = run_trial_recorded(&config, &model, &s, recording, false).expect("trial");
        let first = r.trace.first().expect("rows");
        // Without the disturbance the bowl moves along the belt line at 2 cm/s.
        let off_the_belt_line = |row: &graspd::experiment::trace::TraceRow| {
            let dy = row.object[1] - (first.object[1] + 0.02 * (row.t - first.t));
            let dx = row.object[0] - first.object[0];
            (dx * dx + dy * dy).sqrt()
        };
        // Tracked: a camera sees the bowl, the tracker has an estimate, the hand has not
        // taken it (from the hover point down the hand hides it from the top camera).
        let tracked_and_disturbed = r.trace.iter().any(|row| {
            row.cameras_seeing >= 1
                && row.estimate.is_some()
                && !grasp_or_later.contains(&row.phase)
                && off_the_belt_line(row) >= 0.004
        });
        if tracked_and_disturbed {
            shown += 1;
        }
    }
    assert_eq!(
        shown, 3,
        "the disturbance must come while the bowl is tracked"
    );
}

fn static_successes(config: &Config, model: &PandaModel, trials: u64) -> usize {
    (1..=trials)
        .filter(|seed| {
            run_trial(
                config,
                model,
                &spec(Scenario::Static, ObjectClass::Orange, *seed),
                false,
                false,
            )
            .expect("trial")
            .success
        })
        .count()
}

#[test]
fn a_2_cm_calibration_error_fails_clearly_more_static_grasps() {
    let config = Config::embedded_sim().expect("config");
    let model = PandaModel::embedded().expect("model");
    let mut wrong = config.clone();
    wrong.world.perception.calibration_error_position_m = 0.02;
    let trials = 24;
    let good = static_successes(&config, &model, trials);
    let bad = static_successes(&wrong, &model, trials);
    assert!(
        bad + 3 <= good,
        "default {good}/{trials}, 2 cm calibration error {bad}/{trials}"
    );
}

#[test]
fn the_hand_occludes_the_bowl_during_the_top_down_descent() {
    let mut config = Config::embedded_sim().expect("config");
    // No dropouts or wrong boxes: a camera without a box is then an occluded one.
    config.world.perception.dropout.drop_good = 0.0;
    config.world.perception.dropout.drop_bad = 0.0;
    config.world.perception.outlier_rate = 0.0;
    let model = PandaModel::embedded().expect("model");
    let mut occluded_in_descent = 0;
    // The hand hides the bowl from the top camera in some descents only (it takes the bowl
    // by its rim, off the top camera's line of sight to most of the bowl): 1 in 10 seeds on
    // 2026-12-18's main, none of seeds 1-10 on 2026-12-25's (the plan's and the filter's
    // changes move the meeting points). So the seeds are tried until one shows it.
    let mut seeds = 0;
    for seed in 1..=40 {
        if occluded_in_descent > 0 {
            break;
        }
        seeds = seed;
        let s = TrialSpec {
            speed: 0.06,
            ..spec(Scenario::Conveyor, ObjectClass::Bowl, seed)
        };
        let recording = Recording {
            profile: false,
            trace: true,
        };
        let r = run_trial_recorded(&config, &model, &s, recording, false).expect("trial");
        assert!(r.perception.occluded + r.perception.truncated > 0, "{r:?}");
        for row in &r.trace {
            if row.cameras_seeing < 2
                && row.estimate.is_some()
                && row.phase == "descend with the object, grasp"
            {
                occluded_in_descent += 1;
            }
        }
    }
    assert!(
        occluded_in_descent > 0,
        "no occlusion during any descent of {seeds} seeds"
    );
}

#[test]
fn at_14_cm_per_s_bowls_that_ran_out_of_reach_are_grasped() {
    // Seeds whose 14 cm/s pf trial aborted out_of_reach (the arm waited for a plan until the
    // bowl had passed) before the conveyor plan predicted through the hand's occlusion and
    // descended without swinging back over the bowl (issue 13); now the hand takes them.
    let config = Config::embedded_sim().expect("config");
    let model = PandaModel::embedded().expect("model");
    let mut grasped = 0;
    for seed in [4, 8, 18] {
        let s = TrialSpec {
            speed: 0.14,
            filter: FilterKind::Pf,
            ..spec(Scenario::Conveyor, ObjectClass::Bowl, seed)
        };
        let r = run_trial(&config, &model, &s, false, false).expect("trial");
        assert!(
            !matches!(
                r.failure,
                Some(
                    FailureReason::OutOfReach
                        | FailureReason::NoMeetingPoint
                        | FailureReason::LostTrack
                        | FailureReason::StaleEstimate
                )
            ),
            "seed {seed}: {r:?}"
        );
        grasped += usize::from(r.grasped);
    }
    assert!(grasped >= 2, "{grasped} of 3 grasped");
}

#[test]
fn at_20_cm_per_s_the_quicker_gaits_take_bowls_the_nominal_gait_cannot_reach() {
    // Issue 13: at 20 cm/s the bowl is past the waiting pose when it is first planned; the
    // nominal approach and descent find no meeting in reach (session 8: 4 of 100 grasped),
    // the quicker gaits of `[tasks] approach_speed_max` / `descend_min_s` do.
    let model = PandaModel::embedded().expect("model");
    let quick = Config::embedded_sim().expect("config");
    let mut nominal = quick.clone();
    nominal.tasks.approach_speed_max = nominal.tasks.approach_speed;
    nominal.tasks.descend_min_s = nominal.tasks.descend_s;
    let seeds = [1u64, 2, 3, 4];
    let run = |config: &Config, seed: u64| {
        let s = TrialSpec {
            speed: 0.20,
            filter: FilterKind::Pf,
            ..spec(Scenario::Conveyor, ObjectClass::Bowl, seed)
        };
        run_trial(config, &model, &s, false, false).expect("trial")
    };
    let mut nominal_grasped = 0;
    for seed in seeds {
        let r = run(&nominal, seed);
        nominal_grasped += usize::from(r.grasped);
        if !r.grasped {
            assert!(
                matches!(
                    r.failure,
                    Some(
                        FailureReason::NoMeetingPoint
                            | FailureReason::OutOfReach
                            | FailureReason::RanOffBelt
                    )
                ),
                "nominal gait, seed {seed}: {r:?}"
            );
        }
    }
    let quick_ok = seeds
        .iter()
        .filter(|&&seed| {
            let r = run(&quick, seed);
            assert!(r.success || r.failure.is_some(), "seed {seed}: {r:?}");
            r.success
        })
        .count();
    assert!(
        nominal_grasped <= 1,
        "nominal gait: {nominal_grasped} of 4 grasped"
    );
    assert!(quick_ok >= 3, "quicker gaits: {quick_ok} of 4 succeeded");
}

#[test]
fn a_held_bowl_is_set_down_without_tripping_the_velocity_guard() {
    // Before `Move::set_down` these seeds (pf, 6 cm/s) ended in a safety stop of joint 6
    // during `lower to place` (2.40–2.66 rad/s against 2.35): the bowl, hanging tilted from
    // its rim, hit the table at ≈0.3 m/s. Now the last `touchdown_m` is at most
    // `touchdown_speed`, and the release starts on contact.
    let config = Config::embedded_sim().expect("config");
    let model = PandaModel::embedded().expect("model");
    let mut set_down = 0;
    for seed in [7u64, 12, 14] {
        let s = TrialSpec {
            filter: FilterKind::Pf,
            ..spec(Scenario::Conveyor, ObjectClass::Bowl, seed)
        };
        let r = run_trial(&config, &model, &s, true, false).expect("trial");
        if !r.grasped {
            continue;
        }
        let last = r.steps.last().map(|(name, _)| *name);
        let lowering = matches!(last, Some("lower to place" | "release"));
        assert!(
            !(lowering && r.safety_stop.is_some()),
            "seed {seed}: {:?} in {last:?}",
            r.safety_stop
        );
        if r.steps.iter().any(|(name, _)| *name == "lower to place") {
            set_down += 1;
        }
    }
    assert!(
        set_down > 0,
        "no trial reached the set-down: the test proves nothing"
    );
}
