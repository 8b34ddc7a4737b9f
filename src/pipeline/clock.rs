//! Mapping between the host's monotonic clock (camera capture times) and the robot's
//! clock (the loop's state time, which the planner and the loop's streamed trajectory
//! points use).
//!
//! The loop stamps each state it reads twice: with the robot's time `t_r` (the state's
//! own time) and with the host time `h_r` at which `read_state` returned. The offset of
//! that read is `o = h_r − t_r`, and robot time of a later host instant `h` is
//!
//! `t(h) = h − o = t_r + (h − h_r)`
//!
//! i.e. the robot clock is assumed to run at host rate since its last state. The offset
//! is exact at every read, so it follows at once a robot clock that stood still: the sim
//! robot advances only with the loop's ticks, and after a host stall of `S` seconds its
//! clock is `S` behind. (An earlier estimate from the planner's own read times, a lower
//! envelope with a 0.5 s/s upward leak, needed `2S` to catch up; meanwhile the planner ran
//! ahead of the robot and streamed trajectory points up to `S` into the robot's future.)
//!
//! For a real Franka `h_r` is later than the state's creation by the network and driver
//! latency (≈ 0.1–0.3 ms), which is the same bias every camera measurement carries.

/// The host → robot clock offset of the newest state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RobotClock {
    offset: Option<f64>,
}

impl RobotClock {
    /// No state yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// One state: robot time `robot_s`, read by the loop at host time `host_read_s` (both
    /// s). Non-finite stamps, and a state the loop never read (`host_read_s` ≤ 0), are
    /// ignored: the previous offset stays.
    pub fn observe(&mut self, host_read_s: f64, robot_s: f64) {
        let offset = host_read_s - robot_s;
        if host_read_s > 0.0 && offset.is_finite() {
            self.offset = Some(offset);
        }
    }

    /// The current offset `o = h_r − t_r` (s), once a state was seen.
    pub fn offset(&self) -> Option<f64> {
        self.offset
    }

    /// Robot time of host time `host_s`, once a state was seen.
    pub fn to_robot(&self, host_s: f64) -> Option<f64> {
        self.offset.map(|o| host_s - o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn follows_a_robot_clock_that_stood_still_at_once() {
        let mut c = RobotClock::new();
        assert_eq!(c.to_robot(1.0), None);
        // Robot time 0.0 read at host 100.0005: offset 100.0005.
        c.observe(100.0005, 0.0);
        assert!((c.to_robot(100.0105).unwrap_or(f64::NAN) - 0.010).abs() < 1e-12);
        // A 1.5 s host stall: the sim robot's clock stood still at 0.010 s, the next
        // state (robot 0.011) is read at host 101.5115. The very next mapping is exact.
        c.observe(101.5115, 0.011);
        let t = c.to_robot(101.5125).unwrap_or(f64::NAN);
        assert!((t - 0.012).abs() < 1e-12, "{t}");
        // A state the loop never read, and non-finite stamps, change nothing.
        let o = c.offset();
        c.observe(0.0, 5.0);
        c.observe(f64::NAN, 1.0);
        c.observe(102.0, f64::INFINITY);
        assert_eq!(c.offset(), o);
    }

    proptest! {
        #[test]
        fn maps_each_read_back_to_its_robot_time(
            reads in proptest::collection::vec((0.0f64..1.0, 1e-4f64..0.01), 1..50),
        ) {
            // Host and robot advance by independent steps (stalls, skipped ticks).
            let mut c = RobotClock::new();
            let (mut h, mut t) = (10.0, 0.0);
            for (dh, dt) in reads {
                h += dh + dt;
                t += dt;
                c.observe(h, t);
                let back = c.to_robot(h).unwrap_or(f64::NAN);
                prop_assert!((back - t).abs() < 1e-9, "{back} vs {t}");
            }
        }
    }
}
