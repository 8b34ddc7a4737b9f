//! One particle-filter frame at N = 32768 (issue 5): update (propagate, weigh, normalize,
//! resample) + 1 s prediction, for x and y; and the whole 3-axis tracker.
//! Target: ≤ 0.5 ms per frame for the default filter on x and y (issue 16; ≤ 1 ms in issue
//! 5; 30 FPS leaves 33 ms). Run: `cargo bench --bench tracking`, or one of them with a short
//! measurement: `cargo bench --bench tracking -- --measurement-time 5 pf_frame_xy_32768_default`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use graspd::estimate::particle_filter::{ParticleFilter, PfParams};
use graspd::estimate::{
    AxisFilter, FilterKind, Likelihood, Observation, PfVariant, Resampling, TrackingConfig,
    build_tracker,
};

const FPS: f64 = 30.0;

/// A bounded back-and-forth track (criterion runs millions of frames) with ±3 mm noise,
/// deterministic.
fn measurement(k: u64) -> (f64, f64, f64) {
    let t = k as f64 / FPS;
    let wobble = |s: u64| {
        ((s.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as f64 / 16_777_216.0 - 0.5) * 0.006
    };
    (
        t,
        0.3 + 0.2 * (0.3 * t).sin() + wobble(2 * k),
        0.4 + 0.02 * (0.1 * t).cos() + wobble(2 * k + 1),
    )
}

fn two_axes(c: &mut Criterion, name: &str, config: TrackingConfig) {
    let p = PfParams::from_config(&config);
    let mut fx = ParticleFilter::new(p, 1);
    let mut fy = ParticleFilter::new(p, 2);
    let (t0, x0, y0) = measurement(0);
    fx.init(t0, x0, config.r);
    fy.init(t0, y0, config.r);
    let mut k = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            k += 1;
            let (t, x, y) = measurement(k);
            fx.update(t, x, config.r);
            fy.update(t, y, config.r);
            black_box((fx.predict(t + 1.0), fy.predict(t + 1.0)))
        })
    });
}

fn bench(c: &mut Criterion) {
    let default = TrackingConfig::default();
    two_axes(c, "pf_frame_xy_32768_default", default.clone());
    two_axes(
        c,
        "pf_frame_xy_32768_bootstrap_gaussian_multinomial_paper",
        TrackingConfig {
            pf_variant: PfVariant::Bootstrap,
            likelihood: Likelihood::Gaussian,
            resampling: Resampling::Multinomial,
            ..default.clone()
        },
    );
    two_axes(
        c,
        "pf_frame_xy_32768_bootstrap_gaussian_systematic",
        TrackingConfig {
            pf_variant: PfVariant::Bootstrap,
            likelihood: Likelihood::Gaussian,
            ..default.clone()
        },
    );
    two_axes(
        c,
        "pf_frame_xy_32768_marginalized_gaussian",
        TrackingConfig {
            likelihood: Likelihood::Gaussian,
            ..default.clone()
        },
    );
    two_axes(
        c,
        "pf_frame_xy_32768_marginalized_mixture",
        TrackingConfig {
            likelihood: Likelihood::Mixture,
            ..default.clone()
        },
    );

    let mut tracker = build_tracker(FilterKind::Pf, &default);
    let mut k = 0;
    c.bench_function("pf_tracker_frame_xyz_32768_default", |b| {
        b.iter(|| {
            k += 1;
            let (t, x, y) = measurement(k);
            let _ = tracker.update(t, &Observation::at(x, y, 0.0));
            black_box(tracker.predict(t + 1.0))
        })
    });
    assert_eq!(
        tracker.stats().rejected(),
        0,
        "the bench must feed valid frames"
    );
    let mut kf = build_tracker(FilterKind::Kf, &default);
    let mut k = 0;
    c.bench_function("kf_tracker_frame_xyz", |b| {
        b.iter(|| {
            k += 1;
            let (t, x, y) = measurement(k);
            let _ = kf.update(t, &Observation::at(x, y, 0.0));
            black_box(kf.predict(t + 1.0))
        })
    });
    assert_eq!(kf.stats().rejected(), 0, "the bench must feed valid frames");
}

criterion_group!(benches, bench);
criterion_main!(benches);
