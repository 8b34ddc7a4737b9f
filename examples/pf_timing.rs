//! Wall-clock and CPU time per frame of the particle filter on x and y at N = 32768 (update +
//! resample + 1 s prediction), the same configurations as `tools/pf_numpy_bench.py` (which
//! runs this for its side-by-side figure). CPU time is the thread's own, so it stays
//! meaningful on a loaded machine. `cargo run --release --example pf_timing [FRAMES [default|paper|all [N]]]`
//! (N: particles per axis, 32768 by default; a smaller N that fits the L2 cache shows how
//! much of the time is memory traffic).

use std::hint::black_box;
use std::time::Instant;

use graspd::estimate::particle_filter::{ParticleFilter, PfParams};
use graspd::estimate::{AxisFilter, Likelihood, PfVariant, Resampling, TrackingConfig};

fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn main() {
    let frames: u32 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(300);
    let default = TrackingConfig::default();
    let paper = TrackingConfig {
        pf_variant: PfVariant::Bootstrap,
        likelihood: Likelihood::Gaussian,
        resampling: Resampling::Multinomial,
        ..default.clone()
    };
    // An optional second argument runs one configuration only (e.g. under callgrind).
    let only = std::env::args().nth(2).filter(|o| o != "all");
    let particles: usize = std::env::args()
        .nth(3)
        .and_then(|a| a.parse().ok())
        .unwrap_or(default.particles);
    for (name, config) in [("default", default), ("paper", paper)] {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let p = PfParams {
            particles,
            ..PfParams::from_config(&config)
        };
        let (mut fx, mut fy) = (ParticleFilter::new(p, 1), ParticleFilter::new(p, 2));
        fx.init(0.0, 0.1, config.r);
        fy.init(0.0, 0.4, config.r);
        let wall = Instant::now();
        let cpu = thread_cpu_s();
        for k in 1..=frames {
            let t = f64::from(k) / 30.0;
            let noise = 0.003 * ((f64::from(k) * 12.9898).sin() * 43_758.545).fract();
            fx.update(t, 0.1 + 0.06 * t + noise, config.r);
            fy.update(t, 0.4 - noise, config.r);
            black_box((fx.predict(t + 1.0), fy.predict(t + 1.0)));
        }
        let cpu_ms = (thread_cpu_s() - cpu) / f64::from(frames) * 1e3;
        let wall_ms = wall.elapsed().as_secs_f64() / f64::from(frames) * 1e3;
        println!("{name} rust: {wall_ms:.3} ms/frame wall, {cpu_ms:.3} ms CPU");
    }
}
