//! Mechanism 3, implausible partner command: a debounced comparison of two voltages.
//! The follower compares the master's applied front-wheel voltage of cycle k with its own
//! computed voltage of k (`command_tolerance_v`: must exceed the normal disagreement from
//! independent sensor noise); the master compares the follower's reported applied voltage of
//! k-1 with its own applied voltage of k-1, which the follower was sent
//! (`applied_tolerance_v`: nominally equal). `confirm_cycles` consecutive mismatches latch
//! the verdict.

/// Debounced voltage comparison.
#[derive(Debug, Clone, Copy)]
pub struct CommandCheck {
    tolerance_v: f64,
    confirm: super::debounce::Debounce,
    worst_v: f64,
}

impl CommandCheck {
    /// Mismatch beyond `tolerance_v` for `confirm_cycles` consecutive comparisons.
    pub fn new(tolerance_v: f64, confirm_cycles: u32) -> Self {
        Self {
            tolerance_v,
            confirm: super::debounce::Debounce::new(confirm_cycles),
            worst_v: 0.0,
        }
    }

    /// One comparison; returns true once the partner is judged faulty (latched).
    pub fn compare(&mut self, partner_v: f64, own_v: f64) -> bool {
        let d = (partner_v - own_v).abs();
        if d.is_finite() {
            self.worst_v = self.worst_v.max(d);
        }
        // A NaN difference is a mismatch (a non-finite voltage is never plausible).
        self.confirm.step(d.is_nan() || d > self.tolerance_v)
    }

    /// No comparison possible this cycle: the count restarts.
    pub fn skip(&mut self) {
        self.confirm.restart();
    }

    /// True once judged faulty.
    pub fn faulty(&self) -> bool {
        self.confirm.latched()
    }

    /// Largest finite |difference| seen so far \[V\] (for calibrating the tolerance).
    pub fn worst_difference_v(&self) -> f64 {
        self.worst_v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confirms_after_consecutive_mismatches_only() {
        let mut c = CommandCheck::new(1.0, 3);
        assert!(!c.compare(10.0, 10.9));
        assert!(!c.compare(12.0, 10.0));
        assert!(!c.compare(12.0, 10.0));
        assert!(!c.compare(10.0, 10.0)); // restart
        assert!(!c.compare(12.0, 10.0));
        c.skip();
        assert!(!c.compare(12.0, 10.0));
        assert!(!c.compare(12.0, 10.0));
        assert!(c.compare(f64::NAN, 10.0));
        assert!(c.compare(10.0, 10.0), "latched");
        assert_eq!(c.worst_difference_v(), 2.0);
    }
}
