//! Every filter on noise-free tracks (issue 5 "Done when"), behind the `Tracker` trait.

use nalgebra::Vector3;

use super::*;

/// Noise-free track: position at time t.
type Truth = fn(f64) -> Vector3<f64>;

fn cv(t: f64) -> Vector3<f64> {
    Vector3::new(0.1 + 0.14 * t, 0.4 - 0.05 * t, 0.2)
}

/// Constant acceleration, a belt speeding up from 5 to 17 cm/s in 4 s (3 cm/s²) while the
/// object slides sideways (-2 cm/s²): 1 s predictions must use the acceleration (15 mm).
fn ca(t: f64) -> Vector3<f64> {
    Vector3::new(
        0.1 + 0.05 * t + 0.5 * 0.03 * t * t,
        0.4 - 0.01 * t - 0.5 * 0.02 * t * t,
        0.2,
    )
}

/// Gentle constant acceleration (belt speeding up by 2 cm/s²): the window filters have a
/// bias of about a·d² (classic module doc), 0.6 mm here with the default window.
fn ca_gentle(t: f64) -> Vector3<f64> {
    Vector3::new(
        0.1 + 0.05 * t + 0.5 * 0.01 * t * t,
        0.4 - 0.5 * 0.01 * t * t,
        0.2,
    )
}

/// Feeds 30 FPS frames of `truth` from 0 to `until` s; returns, over frames at t ≥ 2 s, the
/// largest filter error and the largest 1 s prediction error (m).
fn run(kind: FilterKind, truth: Truth, until: f64, dt_jitter: bool) -> (f64, f64) {
    run_seeded(kind, truth, until, dt_jitter, 1)
}

fn run_seeded(
    kind: FilterKind,
    truth: Truth,
    until: f64,
    dt_jitter: bool,
    seed: u64,
) -> (f64, f64) {
    let config = TrackingConfig {
        seed,
        ..Default::default()
    };
    let mut tr = build_tracker(kind, &config);
    let (mut worst_f, mut worst_p) = (0.0f64, 0.0f64);
    let mut k = 0;
    loop {
        let mut t = k as f64 / 30.0;
        if dt_jitter {
            // uneven steps and every 7th frame missed
            t += 0.004 * ((k * 31 % 9) as f64 / 9.0 - 0.5);
            if k % 7 == 3 {
                tr.miss(t);
                k += 1;
                continue;
            }
        }
        if t > until {
            break;
        }
        let p = truth(t);
        let outcome = tr.update(t, &Observation::at(p.x, p.y, p.z));
        assert!(
            outcome.is_ok(),
            "{kind} rejected a frame at {t}: {outcome:?}"
        );
        if t >= 2.0 {
            let e = tr.estimate().expect("estimate");
            worst_f = worst_f.max((e.position - p).norm());
            let ahead = tr.predict(t + 1.0).expect("prediction");
            worst_p = worst_p.max((ahead.position - truth(t + 1.0)).norm());
        }
        k += 1;
    }
    (worst_f, worst_p)
}

#[test]
fn every_filter_converges_on_constant_velocity() {
    for kind in FilterKind::ALL {
        let (f, _) = run(kind, cv, 4.0, false);
        assert!(f < 1e-3, "{kind}: filter error {f} m after 2 s");
    }
}

#[test]
fn every_filter_converges_on_gentle_constant_acceleration() {
    for kind in FilterKind::ALL {
        let (f, _) = run(kind, ca_gentle, 4.0, false);
        assert!(f < 1e-3, "{kind}: filter error {f} m after 2 s");
    }
}

#[test]
fn pf_and_kf_converge_and_predict_on_constant_velocity_and_acceleration() {
    for kind in [FilterKind::Pf, FilterKind::Kf] {
        for (name, truth) in [("cv", cv as Truth), ("ca", ca as Truth)] {
            let (f, p) = run(kind, truth, 4.0, false);
            assert!(f < 1e-3, "{kind} {name}: filter error {f} m");
            assert!(p < 2e-3, "{kind} {name}: 1 s prediction error {p} m");
        }
    }
}

#[test]
fn pf_predictions_hold_for_other_seeds_and_the_bootstrap_variant_is_worse() {
    let mut bootstrap_worst = 0.0f64;
    let mut marginalized_worst = 0.0f64;
    for seed in 2..5 {
        let (f, p) = run_seeded(FilterKind::Pf, ca, 4.0, false, seed);
        assert!(
            f < 1e-3 && p < 2e-3,
            "seed {seed}: filter {f} m, prediction {p} m"
        );
        marginalized_worst = marginalized_worst.max(p);
        let config = TrackingConfig {
            seed,
            pf_variant: PfVariant::Bootstrap,
            ..Default::default()
        };
        let mut tr = build_tracker(FilterKind::Pf, &config);
        for k in 0..=120 {
            let t = k as f64 / 30.0;
            let z = ca(t);
            tr.update(t, &Observation::at(z.x, z.y, z.z)).unwrap();
            if t >= 2.0 {
                let e = (tr.predict(t + 1.0).unwrap().position - ca(t + 1.0)).norm();
                bootstrap_worst = bootstrap_worst.max(e);
            }
        }
    }
    // The paper's bootstrap filter carries velocity and acceleration in samples: its 1 s
    // predictions wander by millimetres even on a noise-free track.
    assert!(
        bootstrap_worst > marginalized_worst,
        "{bootstrap_worst} vs {marginalized_worst}"
    );
}

#[test]
fn pf_and_kf_handle_uneven_steps_and_missed_frames() {
    for kind in [FilterKind::Pf, FilterKind::Kf] {
        let (f, p) = run(kind, ca, 4.0, true);
        assert!(f < 1e-3, "{kind}: filter error {f} m");
        assert!(p < 2e-3, "{kind}: 1 s prediction error {p} m");
    }
}

#[test]
fn latency_is_compensated_by_capture_time() {
    // Detections arrive 120 ms after capture; the planner asks for the state "now".
    let latency = 0.12;
    for kind in [FilterKind::Pf, FilterKind::Kf] {
        let mut tr = build_tracker(kind, &TrackingConfig::default());
        for k in 0..90 {
            let capture = k as f64 / 30.0;
            let p = cv(capture);
            tr.update(capture, &Observation::at(p.x, p.y, p.z)).unwrap();
            let now = capture + latency;
            if capture >= 2.0 {
                let e = tr.predict(now).unwrap();
                assert!((e.position - cv(now)).norm() < 1e-3, "{kind} at {now}");
                // The stale estimate itself is ~17 mm behind at 0.14 m/s.
                assert!((tr.estimate().unwrap().position - cv(now)).norm() > 0.01);
            }
        }
    }
}

#[test]
fn rejected_measurements_leave_the_state_bit_identical() {
    for kind in FilterKind::ALL {
        let config = TrackingConfig {
            particles: 512,
            ..Default::default()
        };
        let mut clean = build_tracker(kind, &config);
        let mut dirty = build_tracker(kind, &config);
        for k in 0..40 {
            let t = k as f64 / 30.0;
            let p = cv(t);
            clean.update(t, &Observation::at(p.x, p.y, p.z)).unwrap();
            dirty.update(t, &Observation::at(p.x, p.y, p.z)).unwrap();
            let junk = [
                Observation::at(f64::NAN, p.y, p.z),
                Observation::at(p.x, f64::NEG_INFINITY, p.z),
                Observation::at(p.x, p.y, 50.0),
            ];
            for z in &junk {
                assert!(dirty.update(t + 0.01, z).is_err());
            }
            assert!(dirty.update(t, &Observation::at(p.x, p.y, p.z)).is_err());
        }
        assert_eq!(clean.estimate(), dirty.estimate(), "{kind}");
        assert_eq!(clean.predict(5.0), dirty.predict(5.0), "{kind}");
        let s = dirty.stats();
        assert_eq!(
            (s.rejected_non_finite, s.rejected_workspace, s.rejected_time),
            (80, 40, 40)
        );
    }
}

#[test]
fn filter_names_round_trip() {
    for kind in FilterKind::ALL {
        assert_eq!(kind.name().parse::<FilterKind>(), Ok(kind));
        assert_eq!(
            build_tracker(
                kind,
                &TrackingConfig {
                    particles: 8,
                    ..Default::default()
                }
            )
            .name(),
            kind.name()
        );
    }
    let e = "ukf".parse::<FilterKind>().unwrap_err();
    assert!(e.to_string().contains("ukf") && e.to_string().contains("kf-lf"));
}

/// z RMSE (m) of the `pf` tracker over frames at t ≥ 2 s of a belt object at constant height,
/// measured with 1 cm Gaussian noise and 3 % wrong detections (±10 cm), 30 FPS, 10 s.
fn pf_z_rmse(z_particles: usize, seed: u64) -> f64 {
    use rand::{Rng, SeedableRng, rngs::SmallRng};
    use rand_distr::{Distribution, Normal};
    let config = TrackingConfig {
        seed,
        z_particles,
        ..Default::default()
    };
    let mut tr = build_tracker(FilterKind::Pf, &config);
    let mut rng = SmallRng::seed_from_u64(seed ^ 0x5EED);
    let noise = Normal::new(0.0, 0.01).unwrap();
    let (mut sum, mut n) = (0.0, 0);
    for k in 0..300 {
        let t = k as f64 / 30.0;
        let truth = cv(t);
        let mut z = truth.map(|v| v + noise.sample(&mut rng));
        if rng.random::<f64>() < 0.03 {
            z.z += rng.random_range(-0.1..0.1);
        }
        let _ = tr.update(t, &Observation::at(z.x, z.y, z.z));
        if t >= 2.0 {
            let e = tr.estimate().unwrap().position.z - truth.z;
            sum += e * e;
            n += 1;
        }
    }
    (sum / n as f64).sqrt()
}

#[test]
fn z_with_few_particles_is_as_accurate_as_with_many() {
    let seeds = 1..=6;
    let few: f64 = seeds.clone().map(|s| pf_z_rmse(4096, s)).sum::<f64>() / 6.0;
    let many: f64 = seeds.map(|s| pf_z_rmse(32768, s)).sum::<f64>() / 6.0;
    eprintln!("z RMSE: 4096 particles {few:.5} m, 32768 particles {many:.5} m");
    assert!(few <= 1.1 * many, "4096: {few} m, 32768: {many} m");
    assert!(few < 0.004, "{few} m");
}

/// Feeds a noisy constant-velocity track at 30 FPS for `frames` frames.
fn feed(tracker: &mut dyn Tracker, frames: usize) {
    let mut noise = 0x2545_f491_4f6c_dd1d_u64;
    for k in 0..frames {
        let t = k as f64 / 30.0;
        let mut n = || {
            noise ^= noise << 13;
            noise ^= noise >> 7;
            noise ^= noise << 17;
            (noise % 2001) as f64 / 1000.0 - 1.0 // ±1, uniform
        };
        let p = cv(t) + Vector3::new(n(), n(), n()) * 0.004;
        tracker
            .update(t, &Observation::at(p.x, p.y, p.z))
            .expect("accepted");
    }
}

#[test]
fn the_particle_filters_covariance_is_the_weighted_spread_of_its_particles() {
    // Both with resampling every frame (equal weights) and without (ESS threshold 0:
    // the weights of the last update).
    for ess_threshold in [1.0, 0.0] {
        let config = TrackingConfig {
            particles: 2000,
            z_particles: 500,
            ess_threshold,
            ..Default::default()
        };
        let mut tracker = particle_filter::tracker(&config);
        assert_eq!(tracker.position_covariance(), None, "no estimate yet");
        feed(&mut tracker, 45);
        let cov = tracker.position_covariance().expect("covariance");
        for (axis, f) in tracker.axes().iter().enumerate() {
            let (s, _, _) = f.particles();
            let n = s.len() as f64;
            let w: Vec<f64> = f.weights().map_or(vec![1.0 / n; s.len()], <[f64]>::to_vec);
            assert_eq!(w.len(), s.len());
            let total: f64 = w.iter().sum();
            let mean = s.iter().zip(&w).map(|(x, w)| x * w).sum::<f64>() / total;
            let var = s
                .iter()
                .zip(&w)
                .map(|(x, w)| w * (x - mean).powi(2))
                .sum::<f64>()
                / total;
            assert!(
                (cov[(axis, axis)] - var).abs() <= 1e-9 * var,
                "axis {axis} (ESS threshold {ess_threshold}): {} vs {var}",
                cov[(axis, axis)]
            );
            // Not an exploded cloud (a resampled one may have collapsed to µm: z here).
            assert!((0.0..1e-3).contains(&var), "axis {axis}: {var} m²");
        }
        assert_eq!(cov[(0, 1)], 0.0, "independent axes");
        tracker.reset();
        assert_eq!(tracker.position_covariance(), None, "lost");
    }
}

#[test]
fn the_kalman_filters_covariance_is_the_position_block_of_p() {
    let config = TrackingConfig::default();
    let mut kf = kalman::tracker(&config);
    feed(&mut kf, 40);
    let cov = kf.position_covariance().expect("covariance");
    for (axis, f) in kf.axes().iter().enumerate() {
        assert_eq!(cov[(axis, axis)], f.covariance()[(0, 0)]);
    }
    assert_eq!(cov[(1, 2)], 0.0);
    // Below R after 40 frames.
    assert!(cov[(0, 0)] > 0.0 && cov[(0, 0)] < config.r, "{cov}");
    // KF-LF: the Kalman filter's.
    let mut kflf = kf_linfit::tracker(&config);
    feed(&mut kflf, 40);
    assert_eq!(kflf.position_covariance(), Some(cov));
}

#[test]
fn the_linear_fit_has_the_variance_of_its_fitted_line_and_the_window_filters_none() {
    let config = TrackingConfig {
        window: 3,
        ..Default::default()
    };
    let mut lf = build_tracker(FilterKind::LinFit, &config);
    for (t, z) in [(0.0, 0.2), (1.0, 0.21), (2.0, 0.2)] {
        lf.update(t, &Observation::at(z, 0.4 + 0.01 * t, 0.1))
            .expect("accepted");
    }
    let cov = lf.position_covariance().expect("covariance");
    // x: residuals −⅓, ⅔, −⅓ (×1 cm) about the flat line ⅓ cm up: σ̂² = (⅔ cm²)/(3 − 2),
    // Var α = σ̂² (1/3 + 1²/2) = 5/9 cm² at the newest time. y lies on a line: 0.
    assert!((cov[(0, 0)] - 5.0 / 9.0 * 1e-4).abs() < 1e-12, "{cov}");
    assert!(cov[(1, 1)].abs() < 1e-12, "{cov}");
    for kind in [FilterKind::Fir, FilterKind::Avg, FilterKind::Median] {
        let mut f = build_tracker(kind, &config);
        feed(f.as_mut(), 10);
        assert_eq!(f.position_covariance(), None, "{kind}");
    }
}
