//! Monotonic clock and absolute-deadline sleeping for the 1 kHz loop.
//!
//! `std::thread::sleep` takes a relative duration, so oversleeping accumulates;
//! the loop instead sleeps with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`
//! to each absolute deadline, then spins the last few hundred microseconds,
//! which gives the lowest wake-up latency on a non-RT kernel (see DEPENDENCIES.md).

/// Nanoseconds of `CLOCK_MONOTONIC`.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `deadline_ns` (`CLOCK_MONOTONIC`), sleeping until `spin_ns` before it
/// and spinning the rest.
pub fn sleep_until_ns(deadline_ns: u64, spin_ns: u64) {
    let wake = deadline_ns.saturating_sub(spin_ns);
    if now_ns() < wake {
        let ts = libc::timespec {
            tv_sec: (wake / 1_000_000_000) as libc::time_t,
            tv_nsec: (wake % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: valid timespec; a null remainder pointer is allowed with TIMER_ABSTIME.
        // EINTR just ends the sleep early; the spin below finishes the wait.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            );
        }
    }
    while now_ns() < deadline_ns {
        std::hint::spin_loop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn never_wakes_before_the_deadline() {
        for _ in 0..20 {
            let deadline = now_ns() + 300_000;
            sleep_until_ns(deadline, 50_000);
            assert!(now_ns() >= deadline);
        }
    }
}
