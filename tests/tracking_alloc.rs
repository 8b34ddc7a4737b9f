//! After construction, a tracker's update, miss and predict allocate nothing: counted with
//! a global allocator (one test in this binary, so no other thread allocates meanwhile).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use graspd::estimate::{
    FilterKind, Likelihood, Observation, PfVariant, Resampling, TrackingConfig, build_tracker,
};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn updates_allocate_nothing() {
    // The counter works: one vector, one allocation.
    ALLOCATIONS.store(0, Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
    let v = std::hint::black_box(vec![1u8; 16]);
    COUNTING.store(false, Ordering::Relaxed);
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed), 1);
    drop(v);

    let base = TrackingConfig {
        particles: 1024,
        ..Default::default()
    };
    let mut configs = vec![];
    for variant in [PfVariant::Marginalized, PfVariant::Bootstrap] {
        for resampling in [Resampling::Systematic, Resampling::Multinomial] {
            for likelihood in [
                Likelihood::StudentT,
                Likelihood::Gaussian,
                Likelihood::Mixture,
            ] {
                for ess_threshold in [1.0, 0.5] {
                    configs.push((
                        FilterKind::Pf,
                        TrackingConfig {
                            pf_variant: variant,
                            resampling,
                            likelihood,
                            ess_threshold,
                            ..base.clone()
                        },
                    ));
                }
            }
        }
    }
    for kind in FilterKind::ALL {
        configs.push((kind, base.clone()));
    }
    for (kind, config) in configs {
        let mut tracker = build_tracker(kind, &config);
        let label = format!("{kind} {config:?}");
        // Warm up: first measurement, a few frames.
        for k in 0..5 {
            let t = k as f64 / 30.0;
            let _ = tracker.update(t, &Observation::at(0.1 + 0.06 * t, 0.4, 0.0));
        }
        ALLOCATIONS.store(0, Ordering::Relaxed);
        COUNTING.store(true, Ordering::Relaxed);
        for k in 5..200 {
            let t = k as f64 / 30.0;
            if k % 11 == 0 {
                tracker.miss(t);
                continue;
            }
            // Outliers, junk and a loss with re-initialization on the way.
            let x = if k % 17 == 0 { 0.3 } else { 0.1 + 0.06 * t };
            let _ = tracker.update(t, &Observation::at(x, 0.4, 0.0));
            let _ = tracker.update(t + 0.001, &Observation::at(f64::NAN, 0.4, 0.0));
            let _ = tracker.predict(t + 1.0);
            let _ = tracker.estimate();
            let _ = tracker.stats();
        }
        let t = 200.0 / 30.0 + 5.0;
        let _ = tracker.update(t, &Observation::at(0.2, 0.4, 0.0));
        COUNTING.store(false, Ordering::Relaxed);
        let n = ALLOCATIONS.load(Ordering::Relaxed);
        assert_eq!(n, 0, "{n} allocation(s) in updates of {label}");
        assert!(tracker.stats().initializations >= 2, "{label}");
    }
}
