//! Mapping between the host's monotonic clock (camera capture times) and the robot's
//! clock (the loop's state time, which the planner and the loop's streamed trajectory
//! points use).
//!
//! Each planner step reads the loop's newest state, stamped with robot time `t_r`, at
//! host time `h`. The state was read at host time `t_r + o` (o = the true offset) and is
//! read back at least as late, so every sample `s = h − t_r` satisfies `s ≥ o`. The
//! estimate is the lower envelope of the samples with a slow upward leak `λ`:
//!
//! `ô_k = min(ô_{k−1} + λ·(h_k − h_{k−1}), s_k)`
//!
//! The leak (0.5 s per s) lets the estimate follow an offset that grows, e.g. a simulated
//! robot whose clock falls behind when the loop skips late ticks (down to half speed); at
//! 200 planner steps per second it lifts the estimate by at most 2.5 ms between samples,
//! so the estimate stays within a few ms of the newest samples' minimum. Robot time of a
//! host instant is then `h − ô`.

/// Upward leak of the offset estimate (s of offset per s of host time).
pub const OFFSET_LEAK: f64 = 0.5;

/// The host → robot clock offset estimate.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RobotClock {
    offset: Option<f64>,
    last_host: f64,
}

impl RobotClock {
    /// No sample yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// One sample: robot time `robot_s` read at host time `host_s` (both s). Non-finite
    /// samples are ignored.
    pub fn observe(&mut self, host_s: f64, robot_s: f64) {
        let sample = host_s - robot_s;
        if !sample.is_finite() {
            return;
        }
        self.offset = Some(match self.offset {
            None => sample,
            Some(o) => {
                let leaked = o + OFFSET_LEAK * (host_s - self.last_host).max(0.0);
                leaked.min(sample)
            }
        });
        self.last_host = host_s;
    }

    /// The current offset estimate `ô` (s), once a sample was seen.
    pub fn offset(&self) -> Option<f64> {
        self.offset
    }

    /// Robot time of host time `host_s`, once a sample was seen.
    pub fn to_robot(&self, host_s: f64) -> Option<f64> {
        self.offset.map(|o| host_s - o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn takes_the_lower_envelope_and_follows_a_growing_offset() {
        let mut c = RobotClock::new();
        assert_eq!(c.to_robot(1.0), None);
        // True offset 100 s, reading delays 0.2–0.9 ms.
        for (k, delay) in [0.0009, 0.0002, 0.0005].iter().enumerate() {
            let t_r = k as f64 * 0.005;
            c.observe(100.0 + t_r + delay, t_r);
        }
        let o = c.offset().expect("sampled");
        assert!((100.0..=100.0005 + 1e-9).contains(&o), "{o}");
        // The robot clock falls 5 ms behind (skipped ticks): the estimate follows.
        for k in 3..40 {
            let h = 100.0 + k as f64 * 0.005;
            c.observe(h + 0.0002, h - 100.0 - 0.005);
        }
        let o = c.offset().expect("sampled");
        assert!((o - 100.0052).abs() < 1e-6, "{o}");
        // A robot clock running at 80 % of the host's (a debug build's late loop).
        let mut c = RobotClock::new();
        for k in 0..400 {
            let h = k as f64 * 0.005;
            c.observe(h, 0.8 * h);
        }
        let o = c.offset().expect("sampled");
        assert!((o - 0.2 * 399.0 * 0.005).abs() < 0.003, "{o}");
        c.observe(f64::NAN, 1.0);
        assert_eq!(c.offset(), Some(o));
    }

    proptest! {
        #[test]
        fn never_above_the_smallest_recent_sample(delays in proptest::collection::vec(0.0f64..0.002, 1..50)) {
            let mut c = RobotClock::new();
            let mut min_sample = f64::INFINITY;
            for (k, d) in delays.iter().enumerate() {
                let t_r = k as f64 * 0.005;
                let h = 7.0 + t_r + d;
                c.observe(h, t_r);
                min_sample = min_sample.min(h - t_r);
            }
            let o = c.offset().unwrap_or(f64::NAN);
            // At or above the true offset 7 s and at most the leak above the envelope.
            prop_assert!(o >= 7.0 - 1e-12);
            prop_assert!(o <= min_sample + OFFSET_LEAK * 0.005 * delays.len() as f64 + 0.0021);
        }
    }
}
