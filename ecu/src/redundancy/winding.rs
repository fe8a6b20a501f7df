//! Mechanism 6, own winding current plausibility: each winding of the redundant motor obeys
//! 2L di/dt = v - 2R i - K r_s omega_w on its own (the two windings are decoupled, see
//! docs/model.md "Dual-winding front-wheel motor"), so the current this channel's winding
//! must carry follows from the voltage the channel applied and the road-wheel rate. A stuck
//! inverter (it applies a voltage of its own) shows as a current the applied voltage cannot
//! explain; `confirm` consecutive cycles beyond `tolerance_a` find it, and the channel
//! passivates its own winding.

/// The expected current of the own winding and the debounced comparison with the measured.
#[derive(Debug, Clone, Copy)]
pub struct WindingMonitor {
    /// exp(-dt / tau) of the winding's L/R for the period it was made for.
    decay: f64,
    period_s: f64,
    tau_s: f64,
    /// One winding's resistance, 2 R [ohm].
    resistance_ohm: f64,
    /// Back-EMF per road-wheel rate, K r_s [V s/rad].
    emf_per_rate: f64,
    tolerance_a: f64,
    confirm: super::debounce::Debounce,
    expected_a: f64,
}

impl WindingMonitor {
    /// `resistance_ohm` is the pair's R (one winding has 2 R); `tau_s` = L / R.
    pub fn new(
        resistance_ohm: f64,
        tau_s: f64,
        emf_per_rate: f64,
        tolerance_a: f64,
        confirm_cycles: u32,
    ) -> Self {
        Self {
            decay: 0.0,
            period_s: 0.0,
            tau_s,
            resistance_ohm: 2.0 * resistance_ohm,
            emf_per_rate,
            tolerance_a,
            confirm: super::debounce::Debounce::new(confirm_cycles),
            expected_a: 0.0,
        }
    }

    /// One cycle: `applied_v` is the voltage the channel applied over the period just
    /// integrated, `rate_rad_s` the road-wheel rate, `measured_a` the winding current now.
    /// Returns true once the winding is judged faulty (latched). Call `reset` for cycles in
    /// which the winding does not conduct.
    pub fn step(&mut self, dt_s: f64, applied_v: f64, rate_rad_s: f64, measured_a: f64) -> bool {
        if dt_s != self.period_s {
            self.decay = (-dt_s / self.tau_s).exp();
            self.period_s = dt_s;
        }
        let steady = (applied_v - self.emf_per_rate * rate_rad_s) / self.resistance_ohm;
        self.expected_a = self.decay * self.expected_a + (1.0 - self.decay) * steady;
        let off = (measured_a - self.expected_a).abs();
        // No re-anchoring on the measurement: the model is a stable first-order filter of the
        // applied voltage (its own errors decay within L/R), while a stuck inverter's current
        // builds up over the same L/R and would be followed by an anchored model.
        self.confirm.step(off.is_nan() || off > self.tolerance_a)
    }

    /// The winding did not conduct (or no frame came): the model restarts at 0 A.
    pub fn reset(&mut self) {
        self.expected_a = 0.0;
        self.confirm.restart();
    }

    /// The current the model expects now \[A\].
    pub fn expected_a(&self) -> f64 {
        self.expected_a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A winding driven at 6 V at stall settles at 6 / (2 x 0.21) = 14.29 A: the monitor
    /// tracks it without a finding; the same current at 0 V applied is found.
    #[test]
    fn tracks_the_rl_response_and_finds_a_current_the_voltage_cannot_explain() {
        let (r, tau, dt) = (0.21, 0.52e-3 / 0.21, 1e-3);
        let mut m = WindingMonitor::new(r, tau, 0.65 * 17.4, 3.0, 5);
        // Exact RL response of one winding (2R, 2L: same tau) to a 6 V step.
        let mut i: f64 = 0.0;
        for _ in 0..50 {
            i = i * (-dt / tau).exp() + (1.0 - (-dt / tau).exp()) * 6.0 / (2.0 * r);
            assert!(!m.step(dt, 6.0, 0.0, i), "healthy response flagged");
        }
        assert!((i - 6.0 / 0.42).abs() < 1e-6);
        let mut found = None;
        for k in 0..20 {
            if m.step(dt, 0.0, 0.0, i) {
                found.get_or_insert(k);
            }
        }
        assert_eq!(found, Some(4), "found on the 5th cycle");
    }
}
