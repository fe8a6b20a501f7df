//! Mechanism 5, latent-fault test of the own winding's disable switch: every `period` cycles
//! each healthy channel (master and follower, half a period apart) asks for TEST_SWITCH (the
//! power stage pulses the switch's gate drive, far shorter than the winding's L/R, and reads
//! back that it opened) and expects SWITCH_TEST_OPENED in one of the next `window` frames'
//! actuator status. Missing: the switch
//! is stuck closed, a latent fault that would make a later passivation ineffective. The
//! finding is latched (reported, DEGRADED).

use bus_types::actuator_status;

/// Periodic switch test.
#[derive(Debug, Clone, Copy)]
pub struct SwitchTest {
    period: u32,
    window: u32,
    counter: u32,
    pending: Option<u64>,
    failed: bool,
    passed: u32,
}

impl SwitchTest {
    /// Every `period_cycles`, answer expected within `window_cycles` frames.
    pub fn new(period_cycles: u32, window_cycles: u32) -> Self {
        Self {
            period: period_cycles,
            window: window_cycles,
            counter: 0,
            pending: None,
            failed: false,
            passed: 0,
        }
    }

    /// Reads the frame of cycle `k`; returns true while a test is in progress (the winding is
    /// expected to be open: not a loss of the winding).
    pub fn observe(&mut self, k: u64, status: u32) -> bool {
        let Some(c) = self.pending else {
            return false;
        };
        if k <= c {
            return true;
        }
        if status & actuator_status::SWITCH_TEST_OPENED != 0 {
            self.pending = None;
            self.passed = self.passed.saturating_add(1);
            return true;
        }
        if k >= c + self.window as u64 {
            self.pending = None;
            self.failed = true;
        }
        true
    }

    /// The same, with the first test `offset_cycles` earlier (channel A tests half a period
    /// before B, so the two never test at once).
    pub fn with_offset(period_cycles: u32, window_cycles: u32, offset_cycles: u32) -> Self {
        Self {
            counter: offset_cycles.min(period_cycles.saturating_sub(1)),
            ..Self::new(period_cycles, window_cycles)
        }
    }

    /// Called once per cycle `k` in which the test may run (master, follower); true = request
    /// TEST_SWITCH in this cycle's command.
    pub fn request(&mut self, k: u64) -> bool {
        self.counter += 1;
        if self.counter >= self.period && self.pending.is_none() {
            self.counter = 0;
            self.pending = Some(k);
            true
        } else {
            false
        }
    }

    /// True once a test found the switch stuck closed (latched).
    pub fn failed(&self) -> bool {
        self.failed
    }

    /// Number of tests passed.
    pub fn passed(&self) -> u32 {
        self.passed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(works: bool) -> (u32, bool, Vec<u64>) {
        let mut t = SwitchTest::new(10, 2);
        let mut req = Vec::new();
        let mut asked = None;
        for k in 0..35u64 {
            let st = match asked {
                Some(c) if works && k == c + 1 => actuator_status::SWITCH_TEST_OPENED,
                _ => actuator_status::WINDING_CONNECTED,
            };
            t.observe(k, st);
            if t.request(k) {
                req.push(k);
                asked = Some(k);
            }
        }
        (t.passed(), t.failed(), req)
    }

    #[test]
    fn periodic_requests_and_verdicts() {
        let (passed, failed, req) = run(true);
        assert_eq!(req, vec![9, 19, 29]);
        assert_eq!((passed, failed), (3, false));
        let (passed, failed, _) = run(false);
        assert_eq!((passed, failed), (0, true));
    }
}
