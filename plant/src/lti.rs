//! Exact zero-order-hold discretisation of the linear steering subsystems.
//!
//! The steering-wheel (47 Hz) and front-wheel (up to 451 Hz) subsystems are stiff for a 1 ms
//! step (docs/physics.md 5.3: explicit Euler unstable, RK4 marginal), but they are linear and
//! time-invariant, and their inputs (motor voltage, driver torque, aligning torque) are held
//! over a cycle. So `x[k+1] = Phi x[k] + Gamma u[k]` with `Phi = exp(A h)` and
//! `Gamma = int_0^h exp(A s) ds B` is exact, unconditionally stable, and costs one small
//! matrix-vector product per step. Both come out of one exponential of the augmented matrix
//! `[[A, B], [0, 0]] h` (Van Loan), evaluated with nalgebra's Pade scaling-and-squaring `exp()`.
//! Everything is fixed-size, so re-discretising (on a period change) does not allocate.

use nalgebra::{Const, DimMin, SMatrix, SVector};

/// A discretised LTI system with `N` states and `M` inputs; `T` must be `N + M`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zoh<const N: usize, const M: usize> {
    /// State transition matrix exp(A h).
    pub phi: SMatrix<f64, N, N>,
    /// Input matrix of the held input.
    pub gamma: SMatrix<f64, N, M>,
}

impl<const N: usize, const M: usize> Zoh<N, M> {
    /// Discretises `(a, b)` for step `h_s`; `T = N + M` (checked at compile time).
    pub fn new<const T: usize>(a: &SMatrix<f64, N, N>, b: &SMatrix<f64, N, M>, h_s: f64) -> Self
    where
        Const<T>: DimMin<Const<T>, Output = Const<T>>,
    {
        const { assert!(T == N + M, "augmented size must be N + M") };
        let mut aug = SMatrix::<f64, T, T>::zeros();
        aug.fixed_view_mut::<N, N>(0, 0).copy_from(&(a * h_s));
        aug.fixed_view_mut::<N, M>(0, N).copy_from(&(b * h_s));
        let e = aug.exp();
        Self {
            phi: e.fixed_view::<N, N>(0, 0).into_owned(),
            gamma: e.fixed_view::<N, M>(0, N).into_owned(),
        }
    }

    /// One step with input `u` held over it.
    #[inline]
    pub fn step(&self, x: &SVector<f64, N>, u: &SVector<f64, M>) -> SVector<f64, N> {
        self.phi * x + self.gamma * u
    }
}

/// Adds an angle state that integrates output row `c` (a rate): `A' = [[A, 0], [c, 0]]`.
pub fn with_integrator<const N: usize, const N1: usize, const M: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, M>,
    c: &SMatrix<f64, 1, N>,
) -> (SMatrix<f64, N1, N1>, SMatrix<f64, N1, M>) {
    const { assert!(N1 == N + 1, "N1 must be N + 1") };
    let mut a1 = SMatrix::<f64, N1, N1>::zeros();
    a1.fixed_view_mut::<N, N>(0, 0).copy_from(a);
    a1.fixed_view_mut::<1, N>(N, 0).copy_from(c);
    let mut b1 = SMatrix::<f64, N1, M>::zeros();
    b1.fixed_view_mut::<N, M>(0, 0).copy_from(b);
    (a1, b1)
}

/// Removes state `i` from the dynamics (its row and column and its input row set to zero), so it
/// stays at whatever value it holds (set to 0 by the caller) and influences nothing: used for an
/// open motor circuit (current state) and a stuck motor shaft (momentum state).
pub fn freeze_state<const N: usize, const M: usize>(
    a: &mut SMatrix<f64, N, N>,
    b: &mut SMatrix<f64, N, M>,
    i: usize,
) {
    a.row_mut(i).fill(0.0);
    a.column_mut(i).fill(0.0);
    b.row_mut(i).fill(0.0);
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    #[test]
    fn zoh_of_a_damped_oscillator_matches_the_analytic_solution() {
        // x'' + 2 z w x' + w^2 x = w^2 u, constant u = 1 from rest: closed-form step response.
        let (w, z, h) = (300.0_f64, 0.05_f64, 1e-3_f64);
        let a = Matrix2::new(0.0, 1.0, -w * w, -2.0 * z * w);
        let b = SMatrix::<f64, 2, 1>::new(0.0, w * w);
        let d = Zoh::<2, 1>::new::<3>(&a, &b, h);
        let mut x = Vector2::zeros();
        let u = SVector::<f64, 1>::new(1.0);
        let wd = w * (1.0 - z * z).sqrt();
        for k in 1..=50 {
            x = d.step(&x, &u);
            let t = k as f64 * h;
            let exact = 1.0 - (-z * w * t).exp() * ((wd * t).cos() + z * w / wd * (wd * t).sin());
            assert!((x[0] - exact).abs() < 1e-10, "k {k}: {} vs {exact}", x[0]);
        }
    }
}
