//! A motor-driven LTI subsystem with its actuator faults.
//!
//! Both steering subsystems are "DC motor + mechanics" state-space models (paper eq 30, 45).
//! This wrapper holds the exact ZOH discretisations (see [`crate::lti`]) of four variants of the
//! model, all computed up front so the step never factorises or allocates:
//! healthy, open circuit (current state removed: no current, no torque, no back-EMF),
//! stuck shaft (motor momentum state removed: the shaft does not turn), and both.
//! Voltage saturation clamps the applied voltage, a torque limit clamps the motor current
//! after each step (a current-limited drive), see `FaultKind` in bus-types.

use crate::lti::{freeze_state, Zoh};
use nalgebra::{Const, DimMin, SMatrix, SVector};

/// Actuator condition for one step, from the fault slots of the tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotorFaults {
    /// `MotorOpenCircuit` active.
    pub open_circuit: bool,
    /// `MotorStuck` active.
    pub stuck: bool,
    /// `VoltageSaturation` limit \[V\] (infinite = none).
    pub voltage_limit_v: f64,
    /// `TorqueLimit` [N m] (infinite = none).
    pub torque_limit_nm: f64,
}

impl MotorFaults {
    /// No fault.
    pub const NONE: MotorFaults = MotorFaults {
        open_circuit: false,
        stuck: false,
        voltage_limit_v: f64::INFINITY,
        torque_limit_nm: f64::INFINITY,
    };
}

/// Motor subsystem with `N` states, 2 inputs `[voltage, load]`; `T = N + 2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorDrive<const N: usize, const T: usize> {
    a: SMatrix<f64, N, N>,
    b: SMatrix<f64, N, 2>,
    variants: [Zoh<N, 2>; 4],
    dt_s: f64,
    /// State vector.
    pub x: SVector<f64, N>,
    current_index: usize,
    momentum_index: usize,
    /// Motor current per unit of the current state (1/L) [A/(V s)].
    current_per_state: f64,
    /// Motor torque per ampere, with the model's sign [N m/A].
    torque_per_amp: f64,
    supply_limit_v: f64,
    was_open: bool,
    was_stuck: bool,
}

/// What the motor did in a step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotorOutput {
    /// Voltage actually applied at the terminals \[V\].
    pub voltage_v: f64,
    /// Current \[A\].
    pub current_a: f64,
    /// Electromagnetic torque on the shaft [N m].
    pub torque_nm: f64,
}

impl<const N: usize, const T: usize> MotorDrive<N, T>
where
    Const<T>: DimMin<Const<T>, Output = Const<T>>,
{
    /// Builds the drive from continuous `(a, b)`; `current_index`/`momentum_index` name the motor
    /// flux-linkage and shaft-momentum states; `current_per_state` = 1/L; `torque_per_amp` =
    /// signed torque constant; `supply_limit_v` = the supply's voltage clamp.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        a: SMatrix<f64, N, N>,
        b: SMatrix<f64, N, 2>,
        dt_s: f64,
        current_index: usize,
        momentum_index: usize,
        current_per_state: f64,
        torque_per_amp: f64,
        supply_limit_v: f64,
    ) -> Self {
        let mut d = Self {
            a,
            b,
            variants: [Zoh {
                phi: SMatrix::zeros(),
                gamma: SMatrix::zeros(),
            }; 4],
            dt_s,
            x: SVector::zeros(),
            current_index,
            momentum_index,
            current_per_state,
            torque_per_amp,
            supply_limit_v,
            was_open: false,
            was_stuck: false,
        };
        d.discretise(dt_s);
        d
    }

    /// (Re)computes the four discretisations for step `dt_s` (no allocation).
    pub fn discretise(&mut self, dt_s: f64) {
        for (k, v) in self.variants.iter_mut().enumerate() {
            let (mut a, mut b) = (self.a, self.b);
            if k & 1 != 0 {
                freeze_state(&mut a, &mut b, self.current_index);
            }
            if k & 2 != 0 {
                freeze_state(&mut a, &mut b, self.momentum_index);
            }
            *v = Zoh::new::<T>(&a, &b, dt_s);
        }
        self.dt_s = dt_s;
    }

    /// The step the discretisation is for \[s\].
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Motor current and torque at the present state.
    pub fn output(&self, voltage_v: f64) -> MotorOutput {
        let current_a = self.x[self.current_index] * self.current_per_state;
        MotorOutput {
            voltage_v,
            current_a,
            torque_nm: self.torque_per_amp * current_a,
        }
    }

    /// Advances one step with commanded `voltage_v` and load input `load` held, under `faults`;
    /// returns the applied voltage.
    pub fn step(&mut self, voltage_v: f64, load: f64, faults: &MotorFaults) -> f64 {
        let mut v = voltage_v.clamp(-self.supply_limit_v, self.supply_limit_v);
        if faults.voltage_limit_v.is_finite() {
            let l = faults.voltage_limit_v.abs();
            v = v.clamp(-l, l);
        }
        if voltage_v.is_nan() {
            v = voltage_v; // let a NaN command reach the state, where it is reported
        }
        if faults.open_circuit {
            v = 0.0;
            if !self.was_open {
                self.x[self.current_index] = 0.0;
            }
        }
        if faults.stuck && !self.was_stuck {
            self.x[self.momentum_index] = 0.0;
        }
        self.was_open = faults.open_circuit;
        self.was_stuck = faults.stuck;
        let k = faults.open_circuit as usize | (faults.stuck as usize) << 1;
        self.x = self.variants[k].step(&self.x, &SVector::<f64, 2>::new(v, load));
        if faults.torque_limit_nm.is_finite() {
            let max_state =
                (faults.torque_limit_nm / (self.torque_per_amp * self.current_per_state)).abs();
            let i = self.current_index;
            self.x[i] = self.x[i].clamp(-max_state, max_state);
        }
        v
    }
}
