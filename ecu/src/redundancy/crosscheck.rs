//! Mechanism 4, sensor cross-check with attribution. Each channel compares its own reading of
//! cycle k-1 with the partner's reading of k-1. A disagreement beyond the tolerance for
//! `confirm` consecutive cycles is attributed with an independent reference that neither
//! candidate feeds: the candidate farther from it is the faulty one (an error common to the
//! reference shifts both distances alike and cancels in the comparison). The attribution must
//! be clear on the distances summed over at least `confirm` evaluations (closer < `ratio` x
//! farther); otherwise the check waits, and after
//! `timeout` more cycles declares the disagreement unattributable. Verdicts are latched: a
//! sensor found wrong stays excluded.
//!
//! References ([`Reference`]):
//! - angles (steering wheel, road wheel): the last agreed value (mean of both while they
//!   differ by at most half the tolerance) plus the trapezoidal integral of the mean of both
//!   channels' *rate* readings since: a stuck angle stays, the true one follows the rate, a
//!   bias jumps away from it. The rate sensors are separate sensors from the angle sensors.
//! - yaw rate: lateral acceleration / speed (kinematic, steady-state exact) and the nominal
//!   bicycle model driven by the road-wheel angle and speed (re-anchored to the agreed yaw
//!   rate while both agree); the distance is the sum of the distances to both.
//! - column torque: the own steering-wheel motor current times K_sb / G (the torsion bar holds
//!   the feel motor's torque through its gear; see docs/ecu.md for its accuracy).

/// Reference of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reference {
    /// Integrate this rate (mean of both channels' rate readings; None if unavailable).
    Rate(Option<f64>),
    /// Two direct reference values (None if unavailable this cycle).
    Direct(Option<(f64, f64)>),
    /// No independent reference exists.
    None,
}

/// State of one signal's cross-check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Attribution {
    /// The readings agree.
    Agree,
    /// Disagreement being confirmed or attributed.
    Pending,
    /// Own reading judged wrong (latched).
    Own,
    /// Partner's reading judged wrong (latched).
    Partner,
    /// Confirmed disagreement without a sound attribution (latched).
    Unattributable,
}

impl Attribution {
    /// A latched verdict.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            Attribution::Own | Attribution::Partner | Attribution::Unattributable
        )
    }
}

/// Cross-check of one signal.
#[derive(Debug, Clone, Copy)]
pub struct SignalCheck {
    tolerance: f64,
    confirm: u32,
    timeout: u32,
    ratio: f64,
    count: u32,
    waited: u32,
    anchor: Option<f64>,
    integral: f64,
    prev_rate: Option<f64>,
    state: Attribution,
    detected_after: u32,
    /// Distances of own and partner reading from the reference, summed over the evaluations
    /// of this disagreement: a reference with a transient error of its own (the column-torque
    /// reference lags at a steering reversal) decides on the sums, not on one cycle.
    sums: (f64, f64),
    evaluations: u32,
}

impl SignalCheck {
    /// Tolerance in the signal's unit; cycles as in `RedundancyConfig`.
    pub fn new(tolerance: f64, confirm_cycles: u32, timeout_cycles: u32, ratio: f64) -> Self {
        Self {
            tolerance,
            confirm: confirm_cycles,
            timeout: timeout_cycles,
            ratio,
            count: 0,
            waited: 0,
            anchor: None,
            integral: 0.0,
            prev_rate: None,
            state: Attribution::Agree,
            detected_after: 0,
            sums: (0.0, 0.0),
            evaluations: 0,
        }
    }

    /// Current state.
    pub fn state(&self) -> Attribution {
        self.state
    }

    /// Cycles of disagreement (over tolerance) before the verdict was latched.
    pub fn detected_after(&self) -> u32 {
        self.detected_after
    }

    /// True while the readings agree within half the tolerance (anchor condition).
    pub fn close(&self, own: f64, partner: f64) -> bool {
        (own - partner).abs() <= 0.5 * self.tolerance
    }

    /// One cycle with both readings valid.
    pub fn step(&mut self, own: f64, partner: f64, reference: Reference, dt: f64) -> Attribution {
        if self.state.is_final() {
            return self.state;
        }
        let diff = own - partner;
        if let Reference::Rate(r) = reference {
            match r {
                _ if self.close(own, partner) => {
                    self.anchor = Some(0.5 * (own + partner));
                    self.integral = 0.0;
                }
                Some(r) => {
                    self.integral += 0.5 * (r + self.prev_rate.unwrap_or(r)) * dt;
                }
                None => self.anchor = None,
            }
            self.prev_rate = r;
        }
        // NaN disagrees.
        if diff.abs() <= self.tolerance {
            self.count = 0;
            self.waited = 0;
            self.sums = (0.0, 0.0);
            self.evaluations = 0;
            self.state = Attribution::Agree;
            return self.state;
        }
        self.count = self.count.saturating_add(1);
        self.state = Attribution::Pending;
        if self.count < self.confirm {
            return self.state;
        }
        let refs = match reference {
            Reference::Rate(_) => self.anchor.map(|a| (a + self.integral, a + self.integral)),
            Reference::Direct(r) => r,
            Reference::None => {
                self.latch(Attribution::Unattributable);
                return self.state;
            }
        };
        if let Some((r1, r2)) = refs {
            let d_own = (own - r1).abs() + (own - r2).abs();
            let d_partner = (partner - r1).abs() + (partner - r2).abs();
            if d_own.is_nan() || d_partner.is_nan() {
                // a non-finite candidate is the wrong one
                if d_own.is_nan() != d_partner.is_nan() {
                    self.latch(if d_own.is_nan() {
                        Attribution::Own
                    } else {
                        Attribution::Partner
                    });
                    return self.state;
                }
            } else {
                self.sums.0 += d_own;
                self.sums.1 += d_partner;
                self.evaluations += 1;
                let (s_own, s_partner) = self.sums;
                if self.evaluations >= self.confirm
                    && s_own.min(s_partner) < self.ratio * s_own.max(s_partner)
                {
                    self.latch(if s_own > s_partner {
                        Attribution::Own
                    } else {
                        Attribution::Partner
                    });
                    return self.state;
                }
            }
        }
        self.waited = self.waited.saturating_add(1);
        if self.waited > self.timeout {
            self.latch(Attribution::Unattributable);
        }
        self.state
    }

    /// One cycle in which a comparison is impossible (a reading invalid or absent): the
    /// confirmation restarts and the angle reference loses its anchor.
    pub fn skip(&mut self) {
        self.skip_with(Reference::None, 0.0);
    }

    /// [`Self::skip`] for a cycle whose reference is still known: an angle reference keeps its
    /// anchor and goes on integrating the rate, so a reading the input monitor rejects for a
    /// cycle (the jump of a bias) does not lose the reference the attribution needs.
    pub fn skip_with(&mut self, reference: Reference, dt: f64) {
        if self.state.is_final() {
            return;
        }
        self.count = 0;
        self.waited = 0;
        self.sums = (0.0, 0.0);
        self.evaluations = 0;
        self.state = Attribution::Agree;
        match reference {
            Reference::Rate(Some(r)) if self.anchor.is_some() => {
                self.integral += 0.5 * (r + self.prev_rate.unwrap_or(r)) * dt;
                self.prev_rate = Some(r);
            }
            _ => {
                self.anchor = None;
                self.prev_rate = None;
            }
        }
    }

    fn latch(&mut self, a: Attribution) {
        self.detected_after = self.count;
        self.state = a;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sine of steering-wheel angle, one channel stuck (or biased) from `onset`; returns the
    /// verdict and the cycle it came.
    fn angle_run(stuck_own: bool, bias: f64, onset: usize) -> (Attribution, usize) {
        let mut c = SignalCheck::new(0.02, 5, 200, 0.5);
        let dt = 1e-3;
        let w = std::f64::consts::PI;
        let mut frozen = 0.0;
        for k in 0..3000 {
            let t = k as f64 * dt;
            let truth = 0.5 * (w * t).sin();
            let rate = 0.5 * w * (w * t).cos();
            if k == onset {
                frozen = truth;
            }
            let faulty = if k < onset {
                truth
            } else if bias != 0.0 {
                truth + bias
            } else {
                frozen
            };
            let (own, partner) = if stuck_own {
                (faulty, truth)
            } else {
                (truth, faulty)
            };
            // both rate sensors slightly wrong in the same way: cancels
            let a = c.step(own, partner, Reference::Rate(Some(rate * 1.03)), dt);
            if a.is_final() {
                return (a, k);
            }
        }
        (c.state(), usize::MAX)
    }

    #[test]
    fn stuck_angle_is_attributed_to_the_stuck_side_either_way() {
        let (a, k) = angle_run(true, 0.0, 400);
        assert_eq!(a, Attribution::Own);
        // expected: the first cycle the truth is more than 0.02 rad from the frozen value,
        // plus 4 more cycles of confirmation and 4 more of attribution (the verdict rests on
        // the distances summed over `confirm` = 5 evaluations)
        let truth = |k: usize| 0.5 * (std::f64::consts::PI * k as f64 * 1e-3).sin();
        let first = (400..)
            .find(|&j| (truth(j) - truth(400)).abs() > 0.02)
            .unwrap();
        assert_eq!(k, first + 8);
        let (a, _) = angle_run(false, 0.0, 400);
        assert_eq!(a, Attribution::Partner);
    }

    #[test]
    fn bias_is_attributed_to_the_biased_side() {
        assert_eq!(angle_run(true, 0.05, 700).0, Attribution::Own);
        let (a, k) = angle_run(false, -0.05, 700);
        assert_eq!((a, k), (Attribution::Partner, 708));
    }

    #[test]
    fn no_reference_is_unattributable_and_noise_within_tolerance_agrees() {
        let mut c = SignalCheck::new(0.3, 5, 200, 0.5);
        for i in 0..1000 {
            let n = if i % 2 == 0 { 0.14 } else { -0.14 };
            assert_eq!(c.step(n, -n, Reference::None, 1e-3), Attribution::Agree);
        }
        for i in 0..5 {
            let a = c.step(1.0, 0.0, Reference::None, 1e-3);
            assert_eq!(a.is_final(), i == 4);
        }
        assert_eq!(c.state(), Attribution::Unattributable);
    }

    #[test]
    fn ambiguous_reference_waits_then_gives_up() {
        let mut c = SignalCheck::new(0.01, 5, 20, 0.5);
        // reference exactly between the candidates
        for k in 0..30 {
            let a = c.step(0.05, 0.0, Reference::Direct(Some((0.025, 0.025))), 1e-3);
            assert_eq!(a == Attribution::Unattributable, k >= 4 + 20);
        }
        let mut d = SignalCheck::new(0.01, 5, 20, 0.5);
        for _ in 0..9 {
            d.step(0.05, 0.0, Reference::Direct(Some((0.002, -0.004))), 1e-3);
        }
        assert_eq!(d.state(), Attribution::Own);
    }
}
