//! Small numeric helpers shared by the controllers: the boundary-layer saturation of eq 62,
//! a fixed-size matrix exponential for exact zero-order-hold discretisation, and a first-order
//! low-pass filter. All allocation-free and panic-free.

/// Saturation function of eq 62: `x` clipped to [-1, 1]; NaN maps to 0 so a bad number can
/// never push a controller to full authority.
pub fn sat(x: f64) -> f64 {
    if x.is_nan() {
        0.0
    } else {
        x.clamp(-1.0, 1.0)
    }
}

/// `x` clipped to [-limit, limit] (limit >= 0); NaN maps to 0.
pub fn clamp_abs(x: f64, limit: f64) -> f64 {
    if x.is_nan() {
        0.0
    } else {
        x.clamp(-limit, limit)
    }
}

/// Product of two N x N matrices.
fn matmul<const N: usize>(a: &[[f64; N]; N], b: &[[f64; N]; N]) -> [[f64; N]; N] {
    let mut c = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            let mut s = 0.0;
            for k in 0..N {
                s += a[i][k] * b[k][j];
            }
            c[i][j] = s;
        }
    }
    c
}

/// Matrix exponential by scaling and squaring with an 18-term Taylor series. Accurate to
/// round-off for the small, well-conditioned matrices used here (|A h| of order 1); used once
/// per period change, never in the hot loop unless the period changes.
pub fn expm<const N: usize>(a: &[[f64; N]; N]) -> [[f64; N]; N] {
    let mut norm = 0.0_f64;
    for row in a {
        let s: f64 = row.iter().map(|x| x.abs()).sum();
        norm = norm.max(s);
    }
    // Scale so that the norm is below 0.5, where 18 Taylor terms are far below round-off.
    let mut squarings = 0u32;
    let mut scale = 1.0;
    while norm * scale > 0.5 && squarings < 60 {
        scale *= 0.5;
        squarings += 1;
    }
    let mut x = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            x[i][j] = a[i][j] * scale;
        }
    }
    let mut result = [[0.0; N]; N];
    let mut term = [[0.0; N]; N];
    for i in 0..N {
        result[i][i] = 1.0;
        term[i][i] = 1.0;
    }
    for k in 1..=18 {
        term = matmul(&term, &x);
        let inv_k = 1.0 / k as f64;
        for row in term.iter_mut() {
            for v in row.iter_mut() {
                *v *= inv_k;
            }
        }
        for i in 0..N {
            for j in 0..N {
                result[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..squarings {
        result = matmul(&result, &result);
    }
    result
}

/// First-order low-pass `tau y' + y = u`, discretised exactly for a held input.
#[derive(Debug, Clone, Copy)]
pub struct LowPass {
    tau_s: f64,
    y: f64,
    primed: bool,
    // exp(-dt/tau) for the last dt: the period rarely changes, exp is not free
    dt_s: f64,
    decay: f64,
}

impl LowPass {
    /// A filter with time constant `tau_s` \[s\] (0 = pass-through).
    pub fn new(tau_s: f64) -> Self {
        Self {
            tau_s: tau_s.max(0.0),
            y: 0.0,
            primed: false,
            dt_s: f64::NAN,
            decay: 0.0,
        }
    }
    /// Filters `u` over a step of `dt_s`; the first call starts at `u` (no start-up transient).
    pub fn step(&mut self, u: f64, dt_s: f64) -> f64 {
        if !self.primed || self.tau_s <= 0.0 {
            self.y = u;
            self.primed = true;
        } else {
            if dt_s != self.dt_s {
                self.dt_s = dt_s;
                self.decay = (-dt_s / self.tau_s).exp();
            }
            let a = self.decay;
            self.y = a * self.y + (1.0 - a) * u;
        }
        self.y
    }
    /// Sets the output to `y` (bumpless restart).
    pub fn reset_to(&mut self, y: f64) {
        self.y = y;
        self.primed = true;
    }
    /// Forgets the state; the next `step` starts at its input.
    pub fn clear(&mut self) {
        self.primed = false;
    }
    /// The current output.
    pub fn value(&self) -> f64 {
        self.y
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn expm_of_rotation_generator_is_a_rotation() {
        // exp([[0, -w], [w, 0]] t) = [[cos, -sin], [sin, cos]]
        let w = 3.7;
        let m = expm(&[[0.0, -w], [w, 0.0]]);
        assert_relative_eq!(m[0][0], w.cos(), epsilon = 1e-13);
        assert_relative_eq!(m[1][0], w.sin(), epsilon = 1e-13);
        assert_relative_eq!(m[0][1], -w.sin(), epsilon = 1e-13);
    }

    #[test]
    fn expm_of_jordan_block_has_the_t_exp_term() {
        let (l, t) = (-2.0, 0.7);
        let m = expm(&[[l * t, t], [0.0, l * t]]);
        assert_relative_eq!(m[0][0], (l * t).exp(), epsilon = 1e-14);
        assert_relative_eq!(m[0][1], t * (l * t).exp(), epsilon = 1e-14);
    }

    #[test]
    fn low_pass_step_response_is_exponential() {
        let mut f = LowPass::new(0.02);
        f.reset_to(0.0);
        let mut y = 0.0;
        for _ in 0..20 {
            y = f.step(1.0, 1e-3);
        }
        assert_relative_eq!(y, 1.0 - (-1.0_f64).exp(), epsilon = 1e-12);
        assert_eq!(sat(f64::NAN), 0.0);
        assert_eq!(sat(-3.0), -1.0);
    }
}
