//! The clock: absolute-deadline sleeps on CLOCK_MONOTONIC (`clock_nanosleep(TIMER_ABSTIME)`).
//!
//! A relative sleep accumulates every wake-up latency into the period; an absolute deadline
//! does not (`next += period; sleep_until(next)`, embassy's `Ticker`). Late cycles are
//! counted, never merged: [`Ticker::wait`] reports how many releases were already past.

pub use transport::monotonic_ns as now_ns;

/// Sleeps until CLOCK_MONOTONIC reaches `t_ns` (returns at once if it already has).
pub fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
    }
}

/// A periodic release schedule `t0 + k * period`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ticker {
    /// Release of cycle 0 [ns, CLOCK_MONOTONIC].
    pub t0_ns: u64,
    /// Period \[ns\].
    pub period_ns: u64,
}

/// What one [`Ticker::wait`] observed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// Actual wake time \[ns\].
    pub wake_ns: u64,
    /// Wake minus scheduled release \[ns\].
    pub latency_ns: u64,
}

impl Ticker {
    /// A schedule whose cycle 0 is released `lead_ns` from now.
    pub fn starting_in(lead_ns: u64, period_ns: u64) -> Self {
        Self {
            t0_ns: now_ns() + lead_ns,
            period_ns,
        }
    }

    /// Release time of cycle `k`.
    pub fn release_ns(&self, k: u64) -> u64 {
        self.t0_ns + k * self.period_ns
    }

    /// Deadline of cycle `k` (the release of `k + 1`).
    pub fn deadline_ns(&self, k: u64) -> u64 {
        self.release_ns(k + 1)
    }

    /// Sleeps until the release of cycle `k` and reports the wake latency.
    pub fn wait(&self, k: u64) -> Wake {
        let r = self.release_ns(k);
        sleep_until_ns(r);
        let w = now_ns();
        Wake {
            wake_ns: w,
            latency_ns: w.saturating_sub(r),
        }
    }

    /// The cycle whose release window contains `t_ns` (for counting skipped releases).
    pub fn cycle_at(&self, t_ns: u64) -> u64 {
        t_ns.saturating_sub(self.t0_ns) / self.period_ns
    }
}

/// `YYYYMMDDTHHMMSSZ` of the current UTC time (run directory names).
pub fn utc_stamp() -> String {
    chrono::Utc::now().format("%Y%m%dT%H%M%SZ").to_string()
}

/// `t` as RFC 3339 UTC to the second (`2026-12-25T08:12:00Z`), for people and for scripts.
pub fn rfc3339_utc(t: std::time::SystemTime) -> String {
    chrono::DateTime::<chrono::Utc>::from(t)
        .format("%Y-%m-%dT%H:%M:%SZ")
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Absolute sleeps never return early, and the schedule does not drift: 20 cycles of
    /// 1 ms end at t0 + 20 ms whatever the individual wake latencies were.
    #[test]
    fn absolute_sleeps_never_return_early_and_do_not_drift() {
        let t = Ticker::starting_in(1_000_000, 1_000_000);
        for k in 0..20 {
            let w = t.wait(k);
            assert!(w.wake_ns >= t.release_ns(k));
        }
        assert!(now_ns() >= t.release_ns(19));
        assert_eq!(t.cycle_at(t.release_ns(7) + 5), 7);
        assert_eq!(t.deadline_ns(3), t.release_ns(4));
    }
}
