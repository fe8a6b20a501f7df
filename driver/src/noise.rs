//! Seeded torque noise: the small, random torque a human hand adds on top of its intent.
//!
//! Gaussian samples come from a ChaCha8 stream seeded with the run seed (Box-Muller, so no
//! extra distribution crate), optionally low-pass filtered to a bandwidth. The filter gain is
//! chosen so `sigma_nm` is the standard deviation of the *output* whatever the bandwidth.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Noise settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseConfig {
    /// Output standard deviation [N m]; 0 = off.
    pub sigma_nm: f64,
    /// First-order low-pass cutoff \[Hz\]; 0 = white (independent per cycle).
    pub cutoff_hz: f64,
}

/// Noise generator state.
#[derive(Debug, Clone)]
pub struct TorqueNoise {
    cfg: NoiseConfig,
    rng: ChaCha8Rng,
    filtered_nm: f64,
    primed: bool,
}

impl TorqueNoise {
    /// A generator for `cfg`, seeded with `seed`.
    pub fn new(cfg: NoiseConfig, seed: u64) -> Self {
        Self {
            cfg,
            rng: ChaCha8Rng::seed_from_u64(seed),
            filtered_nm: 0.0,
            primed: false,
        }
    }

    /// One standard normal sample.
    fn normal(&mut self) -> f64 {
        // u1 in (0, 1] so ln(u1) is finite.
        let u1: f64 = 1.0 - self.rng.gen::<f64>();
        let u2: f64 = self.rng.gen::<f64>();
        (-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()
    }

    /// The next noise torque [N m] for a cycle of `dt_s`.
    pub fn sample(&mut self, dt_s: f64) -> f64 {
        if self.cfg.sigma_nm == 0.0 {
            return 0.0;
        }
        let z = self.normal();
        // A zero or NaN period cannot set a bandwidth: fall back to white noise.
        if self.cfg.cutoff_hz == 0.0 || dt_s.is_nan() || dt_s <= 0.0 {
            return self.cfg.sigma_nm * z;
        }
        // y_k = a y_{k-1} + (1 - a) g w_k has stationary variance (1-a)/(1+a) g^2; pick g so that
        // it equals sigma^2, and start from the stationary distribution (no warm-up transient).
        let a = (-core::f64::consts::TAU * self.cfg.cutoff_hz * dt_s).exp();
        if !self.primed {
            self.primed = true;
            self.filtered_nm = self.cfg.sigma_nm * z;
            return self.filtered_nm;
        }
        let g = self.cfg.sigma_nm * ((1.0 + a) / (1.0 - a)).sqrt();
        self.filtered_nm = a * self.filtered_nm + (1.0 - a) * g * z;
        self.filtered_nm
    }
}
