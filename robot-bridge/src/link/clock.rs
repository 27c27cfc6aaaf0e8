//! OS timing for the links: the wall clock the samples are stamped with, and absolute
//! deadlines on the monotonic clock.

use std::time::Instant;

/// CLOCK_REALTIME in ns since the Unix epoch (a vDSO read: no system call, no allocation).
pub fn wall_clock_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

pub(super) fn sleep_until(deadline: Instant) {
    // Absolute deadline on CLOCK_MONOTONIC, as std's Instant uses: no drift.
    let now = Instant::now();
    if deadline <= now {
        return;
    }
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    let wait = deadline - now;
    let mut target_ns =
        ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128 + wait.as_nanos() as i128;
    let target = libc::timespec {
        tv_sec: (target_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: {
            target_ns %= 1_000_000_000;
            target_ns as libc::c_long
        },
    };
    loop {
        // SAFETY: the timespec is valid; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &target,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            break;
        }
    }
}
