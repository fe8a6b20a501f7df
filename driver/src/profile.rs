//! Open-loop time profiles: the value (driver torque [N m] or steering-wheel angle \[rad\]) a
//! scripted driver prescribes at time t.
//!
//! Each shape is a closed-form function of t, so a profile is exact at any sample time and the
//! same in every run mode. All shapes are continuous except an ideal step (`ramp_s = 0`), which
//! the user asks for explicitly. Tables interpolate linearly and hold their end values.

/// A time profile in SI units (N m or rad).
#[derive(Debug, Clone, PartialEq)]
pub enum Profile {
    /// 0 until `start_s`, linear rise over `ramp_s` to `amplitude`, held `hold_s` (may be
    /// infinite), linear fall over `release_s` to 0.
    Step {
        /// Step height.
        amplitude: f64,
        /// Start of the rise \[s\].
        start_s: f64,
        /// Rise time \[s\] (0 = ideal step).
        ramp_s: f64,
        /// Hold time at full value \[s\].
        hold_s: f64,
        /// Fall time \[s\].
        release_s: f64,
    },
    /// 0 until `start_s`, then `rate * (t - start_s)`, saturated at `limit` if given.
    Ramp {
        /// Slope [unit/s], signed.
        rate: f64,
        /// Start of the ramp \[s\].
        start_s: f64,
        /// Final value (same sign as `rate`).
        limit: Option<f64>,
    },
    /// `amplitude * sin(2 pi f (t - start_s))` on `[start_s, end_s)`, 0 elsewhere.
    Sine {
        /// Peak value.
        amplitude: f64,
        /// Frequency \[Hz\].
        frequency_hz: f64,
        /// Start \[s\].
        start_s: f64,
        /// End \[s\] (start + whole or half periods, or infinite).
        end_s: f64,
    },
    /// Two trapezoidal pulses of half a period each: `+amplitude`, then `-amplitude`.
    PulsePair {
        /// Plateau value of the first pulse.
        amplitude: f64,
        /// Start \[s\].
        start_s: f64,
        /// Duration of both pulses \[s\].
        period_s: f64,
        /// Edge time of each pulse \[s\].
        ramp_s: f64,
    },
    /// FMVSS 126 sine with dwell: a sine of `frequency_hz` up to its second peak (3/4 period),
    /// held `dwell_s`, then the last quarter period back to 0.
    SineWithDwell {
        /// First peak value (the second peak is `-amplitude`).
        amplitude: f64,
        /// Sine frequency \[Hz\] (0.7 Hz in FMVSS 126).
        frequency_hz: f64,
        /// Dwell \[s\] (0.5 s in FMVSS 126).
        dwell_s: f64,
        /// Beginning of steer \[s\].
        start_s: f64,
    },
    /// Piecewise-linear table.
    Table(Table),
}

impl Profile {
    /// Value at time `t_s`. Allocation-free; the table variant advances a cursor.
    pub fn value(&mut self, t_s: f64) -> f64 {
        match self {
            Profile::Step {
                amplitude,
                start_s,
                ramp_s,
                hold_s,
                release_s,
            } => {
                let tau = t_s - *start_s;
                let up = *ramp_s;
                let down = up + *hold_s;
                if tau < 0.0 {
                    0.0
                } else if tau < up {
                    *amplitude * tau / up
                } else if tau < down {
                    *amplitude
                } else if tau < down + *release_s {
                    *amplitude * (1.0 - (tau - down) / *release_s)
                } else {
                    0.0
                }
            }
            Profile::Ramp {
                rate,
                start_s,
                limit,
            } => {
                let tau = (t_s - *start_s).max(0.0);
                let v = *rate * tau;
                match limit {
                    Some(l) if v.abs() > l.abs() => *l,
                    _ => v,
                }
            }
            Profile::Sine {
                amplitude,
                frequency_hz,
                start_s,
                end_s,
            } => {
                if t_s < *start_s || t_s >= *end_s {
                    0.0
                } else {
                    *amplitude * (core::f64::consts::TAU * *frequency_hz * (t_s - *start_s)).sin()
                }
            }
            Profile::PulsePair {
                amplitude,
                start_s,
                period_s,
                ramp_s,
            } => {
                let half = *period_s / 2.0;
                let tau = t_s - *start_s;
                *amplitude * (trapezoid(tau, half, *ramp_s) - trapezoid(tau - half, half, *ramp_s))
            }
            Profile::SineWithDwell {
                amplitude,
                frequency_hz,
                dwell_s,
                start_s,
            } => {
                let tau = t_s - *start_s;
                let period = 1.0 / *frequency_hz;
                let w = core::f64::consts::TAU * *frequency_hz;
                if tau < 0.0 {
                    0.0
                } else if tau < 0.75 * period {
                    *amplitude * (w * tau).sin()
                } else if tau < 0.75 * period + *dwell_s {
                    -*amplitude
                } else if tau < period + *dwell_s {
                    *amplitude * (w * (tau - *dwell_s)).sin()
                } else {
                    0.0
                }
            }
            Profile::Table(t) => t.value(t_s),
        }
    }
}

/// Unit trapezoid on `[0, width]` with linear edges of `ramp` (0 outside).
fn trapezoid(tau: f64, width: f64, ramp: f64) -> f64 {
    if tau < 0.0 || tau >= width {
        0.0
    } else if ramp > 0.0 && tau < ramp {
        tau / ramp
    } else if ramp > 0.0 && tau > width - ramp {
        (width - tau) / ramp
    } else {
        1.0
    }
}

/// Piecewise-linear interpolation table with strictly increasing times; holds the first value
/// before the first point and the last value after the last one.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    t_s: Vec<f64>,
    v: Vec<f64>,
    /// Index of the segment used last: time normally only moves forward, so the lookup is O(1).
    cursor: usize,
}

impl Table {
    /// Builds a table; on error returns the index of the offending point and why.
    pub fn new(points: Vec<(f64, f64)>) -> Result<Table, (usize, String)> {
        if points.is_empty() {
            return Err((0, "the table has no points".into()));
        }
        for (i, &(t, v)) in points.iter().enumerate() {
            if !t.is_finite() || !v.is_finite() {
                return Err((i, format!("point ({t}, {v}) is not finite")));
            }
            if i > 0 && t <= points[i - 1].0 {
                return Err((
                    i,
                    format!("time {t} s is not greater than the previous time {} s (times must increase)", points[i - 1].0),
                ));
            }
        }
        Ok(Table {
            t_s: points.iter().map(|p| p.0).collect(),
            v: points.iter().map(|p| p.1).collect(),
            cursor: 0,
        })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True if the table has no points (never, once built).
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// Interpolated value at `t_s`.
    pub fn value(&mut self, t_s: f64) -> f64 {
        let n = self.t_s.len();
        if n == 1 || t_s <= self.t_s[0] || t_s.is_nan() {
            return self.v[0];
        }
        if t_s >= self.t_s[n - 1] {
            return self.v[n - 1];
        }
        // Find i with t[i] <= t < t[i+1]: forward from the cursor, or a binary search when the
        // caller went back in time.
        let mut i = self.cursor.min(n - 2);
        if t_s < self.t_s[i] {
            i = self.t_s.partition_point(|&x| x <= t_s) - 1;
        } else {
            while t_s >= self.t_s[i + 1] {
                i += 1;
            }
        }
        self.cursor = i;
        let (t0, t1) = (self.t_s[i], self.t_s[i + 1]);
        let (v0, v1) = (self.v[i], self.v[i + 1]);
        v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Reference lookup without a cursor: linear scan.
    fn scan(points: &[(f64, f64)], t: f64) -> f64 {
        if t <= points[0].0 {
            return points[0].1;
        }
        for w in points.windows(2) {
            if t < w[1].0 {
                return w[0].1 + (w[1].1 - w[0].1) * (t - w[0].0) / (w[1].0 - w[0].0);
            }
        }
        points[points.len() - 1].1
    }

    proptest! {
        /// The cursor is only an optimisation: any query order gives the plain scan's value.
        #[test]
        fn table_lookup_in_any_order_equals_a_plain_scan(
            steps in proptest::collection::vec((0.01f64..2.0, -10.0f64..10.0), 1..20),
            queries in proptest::collection::vec(-1.0f64..30.0, 1..50),
        ) {
            let mut t = 0.0;
            let points: Vec<(f64, f64)> = steps.iter().map(|&(dt, v)| { t += dt; (t, v) }).collect();
            let mut table = Table::new(points.clone()).unwrap();
            for q in queries {
                let got = table.value(q);
                let want = scan(&points, q);
                prop_assert!((got - want).abs() <= 1e-12 * (1.0 + want.abs()), "t = {q}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn ideal_step_jumps_at_start() {
        let mut p = Profile::Step {
            amplitude: 2.0,
            start_s: 1.0,
            ramp_s: 0.0,
            hold_s: 1.0,
            release_s: 0.0,
        };
        assert_eq!(
            (p.value(0.999), p.value(1.0), p.value(1.999), p.value(2.0)),
            (0.0, 2.0, 2.0, 0.0)
        );
    }
}
