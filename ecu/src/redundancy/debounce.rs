//! The confirmation every redundancy monitor shares: a finding latches after `confirm`
//! consecutive bad cycles, and a good cycle restarts the count.

/// Consecutive-cycle confirmation with a latched verdict.
#[derive(Debug, Clone, Copy)]
pub struct Debounce {
    confirm: u32,
    count: u32,
    latched: bool,
}

impl Debounce {
    /// Latches after `confirm_cycles` consecutive bad cycles.
    pub fn new(confirm_cycles: u32) -> Self {
        Self {
            confirm: confirm_cycles,
            count: 0,
            latched: false,
        }
    }

    /// One cycle's verdict; returns true once latched.
    pub fn step(&mut self, bad: bool) -> bool {
        self.count = if bad { self.count.saturating_add(1) } else { 0 };
        if self.count >= self.confirm {
            self.latched = true;
        }
        self.latched
    }

    /// No verdict possible this cycle: the count restarts (a latched verdict stays).
    pub fn restart(&mut self) {
        self.count = 0;
    }

    /// True once latched.
    pub fn latched(&self) -> bool {
        self.latched
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latches_after_consecutive_bad_cycles_only() {
        let mut d = Debounce::new(3);
        assert!(!d.step(true) && !d.step(true));
        assert!(!d.step(false), "a good cycle restarts");
        assert!(!d.step(true) && !d.step(true));
        d.restart();
        assert!(!d.step(true) && !d.step(true));
        assert!(d.step(true));
        assert!(d.step(false) && d.latched(), "latched");
    }
}
