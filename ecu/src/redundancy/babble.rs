//! Mechanism 2, babbling partner: a partner that sends more than one cross-link per cycle, or
//! samples that arrive but are corrupt or meaningless, for `cycles` consecutive cycles is
//! judged faulty (latched). One extra sample (a late one followed by the punctual one) does
//! not count: it takes the condition on consecutive cycles.

/// Babbling-partner detector.
#[derive(Debug, Clone, Copy)]
pub struct BabbleDetector {
    cycles: u32,
    count: u32,
    arrivals: u32,
    garbage: bool,
    babbling: bool,
}

impl BabbleDetector {
    /// Faulty after `cycles` consecutive babbling cycles.
    pub fn new(cycles: u32) -> Self {
        Self {
            cycles,
            count: 0,
            arrivals: 0,
            garbage: false,
            babbling: false,
        }
    }

    /// Records a partner read: `arrivals` samples came in since the previous read, and the
    /// one taken was `garbage` (corrupt / nonsense).
    pub fn record(&mut self, arrivals: u32, garbage: bool) {
        self.arrivals = self.arrivals.saturating_add(arrivals);
        self.garbage |= garbage;
    }

    /// Closes a cycle; returns true once the partner is judged babbling (latched).
    pub fn end_cycle(&mut self) -> bool {
        let bad = self.arrivals > 1 || self.garbage;
        self.count = if bad { self.count.saturating_add(1) } else { 0 };
        if self.count >= self.cycles {
            self.babbling = true;
        }
        self.arrivals = 0;
        self.garbage = false;
        self.babbling
    }

    /// True once judged babbling.
    pub fn babbling(&self) -> bool {
        self.babbling
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn needs_consecutive_babbling_cycles() {
        let mut b = BabbleDetector::new(3);
        for _ in 0..5 {
            b.record(1, false);
            assert!(!b.end_cycle());
        }
        // isolated double arrival (late + punctual) and a single corrupted sample: tolerated
        b.record(2, false);
        assert!(!b.end_cycle());
        b.record(1, true);
        assert!(!b.end_cycle());
        b.record(1, false);
        assert!(!b.end_cycle());
        // two reads per cycle (follower) with one sample each is normal
        b.record(0, false);
        b.record(1, false);
        assert!(!b.end_cycle());
        for i in 0..3 {
            b.record(5, false);
            assert_eq!(b.end_cycle(), i == 2);
        }
        b.record(1, false);
        assert!(b.end_cycle(), "latched");
        let mut g = BabbleDetector::new(2);
        g.record(1, true);
        assert!(!g.end_cycle());
        g.record(1, true);
        assert!(g.end_cycle());
    }
}
