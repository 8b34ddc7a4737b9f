//! Capture time and sequence number of a dequeued V4L2 buffer.
//!
//! `struct v4l2_buffer` carries a `timestamp` (`struct timeval`) and `flags`; the bits
//! `V4L2_BUF_FLAG_TIMESTAMP_MASK = 0xe000` say which clock stamped it
//! (`V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC = 0x2000`: `CLOCK_MONOTONIC`, the clock of the
//! rest of the pipeline), and `V4L2_BUF_FLAG_TSTAMP_SRC_MASK = 0x70000` when
//! (`SOE = 0x10000`: start of exposure, what uvcvideo reports; `EOF = 0`: end of frame).
//! The driver's stamp is used when it is monotonic, non-zero and not later than the
//! dequeue time; otherwise the dequeue time is the capture time (later by the transfer
//! and decode latency) and the camera says so once in its log.
//!
//! Sequence numbers: the driver counts captured frames (`sequence`, 32 bits); a gap
//! means the driver dropped frames for want of a free buffer. [`SequenceCounter`] turns
//! them into the frame's 64-bit [`crate::vision::ImageFrame::sequence`], continuing across
//! reconnections (the driver restarts at 0) and counting the gaps.

use std::time::Duration;

/// `V4L2_BUF_FLAG_TIMESTAMP_MASK`.
pub const TIMESTAMP_MASK: u32 = 0x0000_e000;
/// `V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC`.
pub const TIMESTAMP_MONOTONIC: u32 = 0x0000_2000;
/// `V4L2_BUF_FLAG_TSTAMP_SRC_MASK`.
pub const TSTAMP_SRC_MASK: u32 = 0x0007_0000;
/// `V4L2_BUF_FLAG_TSTAMP_SRC_SOE`.
pub const TSTAMP_SRC_SOE: u32 = 0x0001_0000;

/// Where a frame's capture time came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StampSource {
    /// The driver, at the start of exposure.
    DriverStartOfExposure,
    /// The driver, at the end of the frame.
    DriverEndOfFrame,
    /// The dequeue time, because the driver's stamp is not usable (the reason).
    Dequeue(&'static str),
}

/// The capture time of a buffer with `flags` and driver stamp `sec`/`usec`, dequeued at
/// `dequeued` (both on `CLOCK_MONOTONIC`).
pub fn capture_time(
    flags: u32,
    sec: i64,
    usec: i64,
    dequeued: Duration,
) -> (Duration, StampSource) {
    if flags & TIMESTAMP_MASK != TIMESTAMP_MONOTONIC {
        return (
            dequeued,
            StampSource::Dequeue("the driver's buffer timestamps are not on CLOCK_MONOTONIC"),
        );
    }
    if sec < 0 || !(0..1_000_000).contains(&usec) || (sec == 0 && usec == 0) {
        return (
            dequeued,
            StampSource::Dequeue("the driver leaves the buffer timestamps empty or invalid"),
        );
    }
    let stamp = Duration::new(sec as u64, (usec * 1000) as u32);
    if stamp > dequeued {
        return (
            dequeued,
            StampSource::Dequeue("the driver's buffer timestamps lie in the future"),
        );
    }
    let source = if flags & TSTAMP_SRC_MASK == TSTAMP_SRC_SOE {
        StampSource::DriverStartOfExposure
    } else {
        StampSource::DriverEndOfFrame
    };
    (stamp, source)
}

/// Turns the driver's 32-bit frame counter into a 64-bit sequence that continues across
/// reconnections, and counts the frames the driver skipped.
#[derive(Debug, Clone, Default)]
pub struct SequenceCounter {
    /// Sequence of the next frame if no frame is skipped.
    next: u64,
    /// Driver counter of the last frame of this stream.
    last_driver: Option<u32>,
    /// Frames the driver dropped (gaps in its counter).
    skipped: u64,
}

impl SequenceCounter {
    /// A counter whose first frame gets `first`.
    pub fn starting_at(first: u64) -> Self {
        SequenceCounter {
            next: first,
            ..SequenceCounter::default()
        }
    }

    /// A new stream (after a reconnection): its counter restarts, ours continues.
    pub fn restart_stream(&mut self) {
        self.last_driver = None;
    }

    /// The sequence of a frame with driver counter `driver`.
    pub fn frame(&mut self, driver: u32) -> u64 {
        let gap = match self.last_driver {
            // A counter that runs backwards or wraps: no gap is known.
            Some(last) if driver > last => u64::from(driver - last - 1),
            _ => 0,
        };
        self.last_driver = Some(driver);
        self.skipped += gap;
        let sequence = self.next + gap;
        self.next = sequence + 1;
        sequence
    }

    /// Frames the driver skipped so far.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// The sequence the next frame gets if none is skipped.
    pub fn next(&self) -> u64 {
        self.next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SOE_MONO: u32 = TIMESTAMP_MONOTONIC | TSTAMP_SRC_SOE;

    #[test]
    fn uses_the_drivers_monotonic_stamp() {
        let dq = Duration::from_millis(5_000_040);
        let (t, src) = capture_time(SOE_MONO | 0x1, 5000, 7, dq);
        assert_eq!(t, Duration::new(5000, 7_000));
        assert_eq!(src, StampSource::DriverStartOfExposure);
        let (t, src) = capture_time(TIMESTAMP_MONOTONIC, 4999, 999_999, dq);
        assert_eq!(t, Duration::new(4999, 999_999_000));
        assert_eq!(src, StampSource::DriverEndOfFrame);
    }

    #[test]
    fn falls_back_to_the_dequeue_time_with_a_reason() {
        let dq = Duration::from_secs(100);
        for (flags, sec, usec) in [
            (0x4000 | TSTAMP_SRC_SOE, 90, 0), // TIMESTAMP_COPY
            (0, 90, 0),                       // unknown clock
            (SOE_MONO, 0, 0),                 // empty
            (SOE_MONO, 90, 1_000_000),        // invalid usec
            (SOE_MONO, -1, 0),
            (SOE_MONO, 101, 0), // after the dequeue
        ] {
            let (t, src) = capture_time(flags, sec, usec, dq);
            assert_eq!(t, dq, "flags {flags:#x} {sec}.{usec}");
            assert!(matches!(src, StampSource::Dequeue(_)), "{src:?}");
        }
    }

    #[test]
    fn sequences_count_gaps_and_continue_across_reconnections() {
        let mut c = SequenceCounter::starting_at(0);
        assert_eq!(c.frame(7), 0);
        assert_eq!(c.frame(8), 1);
        assert_eq!(c.frame(11), 4); // the driver dropped 9 and 10
        assert_eq!(c.skipped(), 2);
        c.restart_stream();
        assert_eq!(c.frame(0), 5);
        assert_eq!(c.frame(1), 6);
        // A wrap of the driver's counter is not a gap.
        let mut c = SequenceCounter::starting_at(10);
        assert_eq!(c.frame(u32::MAX), 10);
        assert_eq!(c.frame(0), 11);
        assert_eq!(c.next(), 12);
        assert_eq!(c.skipped(), 0);
    }
}
