//! The front-wheel motor as two identical windings (each 2 R, 2 L, torque constant K) on one
//! shaft; docs/model.md, "Dual-winding front-wheel motor", derives it.
//!
//! Both connected: the total current i = i_a + i_b is the paper's motor driven by the mean
//! voltage (the plant's own front-wheel [`MotorDrive`], untouched), and the difference current
//! d = i_a - i_b is a decoupled first-order lag, discretised exactly. One connected: a second
//! drive with 2 R and 2 L (its ZOH matrices precomputed like the first's). None: the first
//! drive's open-circuit variant. The mechanical states are the front-wheel drive's `x` in every
//! connection; only the meaning of the flux state changes (L i, 2 L i_x, 0), converted at a
//! change so each winding's current is continuous (an opened winding's drops to 0).

use crate::front_wheel::{self, P18, P22};
use crate::lti;
use crate::motor::{MotorDrive, MotorFaults, MotorOutput};
use crate::params::FrontWheelParams;
use nalgebra::SVector;

/// The front-wheel drive (7 states, augmented size 9).
pub(crate) type FwDrive = MotorDrive<7, 9>;

/// Which windings conduct in a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Connection {
    Both,
    /// Only winding 0 (A) or 1 (B).
    Only(usize),
    None,
}

impl Connection {
    fn of(connected: [bool; 2]) -> Self {
        match connected {
            [true, true] => Connection::Both,
            [true, false] => Connection::Only(0),
            [false, true] => Connection::Only(1),
            [false, false] => Connection::None,
        }
    }
}

/// What the two windings did in a step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct DualOutput {
    /// The motor as a whole: mean applied voltage of the connected windings, total current,
    /// total torque.
    pub total: MotorOutput,
    /// Winding currents \[A\].
    pub current_a: [f64; 2],
    /// Winding voltages applied \[V\] (0 when disconnected).
    pub voltage_v: [f64; 2],
}

/// The second winding set's model and state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DualWinding {
    /// One winding alone: 2 R, 2 L, K.
    one: FwDrive,
    /// exp(-R h / L): decay of d over one step.
    diff_decay: f64,
    /// (1 - exp(-R h / L)) / (2 R): steady gain of d per volt of v_a - v_b, times the step's share.
    diff_gain_a_per_v: f64,
    /// Difference current d = i_a - i_b \[A\] (0 unless both windings conduct).
    pub diff_a: f64,
    connection: Connection,
    r_ohm: f64,
    /// 1 / L of the whole motor [1/H].
    inv_l_per_h: f64,
    l_h: f64,
    supply_limit_v: f64,
    /// K of each winding (and of the motor) [N m/A].
    torque_per_amp: f64,
    current_limit_a: f64,
}

impl DualWinding {
    /// The model for the motor of `p`, step `dt_s`, winding current limit `current_limit_a`.
    pub(crate) fn new(p: &FrontWheelParams, dt_s: f64, current_limit_a: f64) -> Self {
        let half = FrontWheelParams {
            r_wa_ohm: 2.0 * p.r_wa_ohm,
            l_wa_h: 2.0 * p.l_wa_h,
            ..p.clone()
        };
        let (a, b, c) = front_wheel::matrices(&half);
        let (a7, b7) = lti::with_integrator::<6, 7, 2>(&a, &b, &c);
        let one = FwDrive::new(
            a7,
            b7,
            dt_s,
            P18,
            P22,
            1.0 / half.l_wa_h,
            p.k_wb_nm_a,
            p.voltage_limit_v,
        );
        let mut d = Self {
            one,
            diff_decay: 0.0,
            diff_gain_a_per_v: 0.0,
            diff_a: 0.0,
            connection: Connection::Both,
            r_ohm: p.r_wa_ohm,
            inv_l_per_h: 1.0 / p.l_wa_h,
            l_h: p.l_wa_h,
            supply_limit_v: p.voltage_limit_v,
            torque_per_amp: p.k_wb_nm_a,
            current_limit_a,
        };
        d.discretise(dt_s);
        d
    }

    /// (Re)computes the one-winding ZOH matrices and the difference-current exponential.
    pub(crate) fn discretise(&mut self, dt_s: f64) {
        self.one.discretise(dt_s);
        self.diff_decay = (-self.r_ohm * self.inv_l_per_h * dt_s).exp();
        self.diff_gain_a_per_v = (1.0 - self.diff_decay) / (2.0 * self.r_ohm);
    }

    /// The voltage a winding's inverter applies: its own supply clamp, then a whole-motor
    /// `VoltageSaturation` (the same clamps as the single-channel drive, per inverter).
    fn inverter_voltage_v(&self, v: f64, faults: &MotorFaults) -> f64 {
        let mut v = v.clamp(-self.supply_limit_v, self.supply_limit_v);
        if faults.voltage_limit_v.is_finite() {
            let l = faults.voltage_limit_v.abs();
            v = v.clamp(-l, l);
        }
        v
    }

    /// Winding currents held in state `x` under connection `c`.
    fn currents_a(&self, x: &SVector<f64, 7>, c: Connection) -> [f64; 2] {
        match c {
            Connection::Both => {
                let i = x[P18] * self.inv_l_per_h;
                [(i + self.diff_a) * 0.5, (i - self.diff_a) * 0.5]
            }
            Connection::Only(k) => {
                let mut i = [0.0; 2];
                i[k] = x[P18] * (0.5 * self.inv_l_per_h);
                i
            }
            Connection::None => [0.0; 2],
        }
    }

    /// Writes winding currents `i` (of the windings connected in `c`) into the state.
    fn set_currents(&mut self, x: &mut SVector<f64, 7>, c: Connection, i: [f64; 2]) {
        let (flux, d) = match c {
            Connection::Both => ((i[0] + i[1]) * self.l_h, i[0] - i[1]),
            Connection::Only(k) => (i[k] * (2.0 * self.l_h), 0.0),
            Connection::None => (0.0, 0.0),
        };
        x[P18] = flux;
        self.diff_a = d;
    }

    /// Converts the flux state at a change of connection: a winding that stays connected keeps
    /// its current (flux continuous), a disconnected one drops to 0.
    fn reconnect(&mut self, x: &mut SVector<f64, 7>, to: Connection) {
        if to == self.connection {
            return;
        }
        let i = self.currents_a(x, self.connection);
        self.set_currents(x, to, i);
        self.connection = to;
    }

    /// Clamps each winding's current to the limit after a step (a current-limited inverter
    /// per winding); the state is only rewritten when a clamp acts.
    fn limit_currents(&mut self, x: &mut SVector<f64, 7>) {
        let i = self.currents_a(x, self.connection);
        let lim = self.current_limit_a;
        let c = i.map(|v| v.clamp(-lim, lim));
        if c != i {
            self.set_currents(x, self.connection, c);
        }
    }

    /// One step of the motor: `volts` are the voltages each winding's inverter is asked for,
    /// `connected` which windings conduct, `load` the aligning torque, `faults` the whole-motor
    /// faults. `fw` is the plant's front-wheel drive (its state is the motor's).
    pub(crate) fn step(
        &mut self,
        fw: &mut FwDrive,
        volts: [f64; 2],
        connected: [bool; 2],
        load: f64,
        faults: &MotorFaults,
    ) -> DualOutput {
        let v = volts.map(|v| self.inverter_voltage_v(v, faults));
        let c = if faults.open_circuit {
            Connection::None
        } else {
            Connection::of(connected)
        };
        self.reconnect(&mut fw.x, c);
        let mut out = match c {
            Connection::Both => self.step_both(fw, v, load, faults),
            Connection::Only(k) => self.step_one(fw, k, v[k], load, faults),
            Connection::None => Self::step_none(fw, load, faults),
        };
        self.limit_currents(&mut fw.x);
        out.current_a = self.currents_a(&fw.x, c);
        out.total.current_a = out.current_a[0] + out.current_a[1];
        if c == Connection::Both {
            // The paper's motor's own output (so equal voltages give its bits exactly).
            out.total = fw.output(out.total.voltage_v);
        } else {
            out.total.torque_nm = self.torque_per_amp * out.total.current_a;
        }
        out
    }

    fn step_both(
        &mut self,
        fw: &mut FwDrive,
        v: [f64; 2],
        load: f64,
        f: &MotorFaults,
    ) -> DualOutput {
        let mean_v = fw.step((v[0] + v[1]) * 0.5, load, f);
        self.diff_a = self.diff_decay * self.diff_a + self.diff_gain_a_per_v * (v[0] - v[1]);
        DualOutput {
            total: MotorOutput {
                voltage_v: mean_v,
                ..Default::default()
            },
            voltage_v: v,
            ..Default::default()
        }
    }

    fn step_one(
        &mut self,
        fw: &mut FwDrive,
        k: usize,
        v: f64,
        load: f64,
        f: &MotorFaults,
    ) -> DualOutput {
        self.one.x = fw.x;
        let applied = self.one.step(v, load, f);
        fw.x = self.one.x;
        let mut volts = [0.0; 2];
        volts[k] = applied;
        DualOutput {
            total: MotorOutput {
                voltage_v: applied,
                ..Default::default()
            },
            voltage_v: volts,
            ..Default::default()
        }
    }

    fn step_none(fw: &mut FwDrive, load: f64, f: &MotorFaults) -> DualOutput {
        let open = MotorFaults {
            open_circuit: true,
            ..*f
        };
        fw.step(0.0, load, &open);
        DualOutput::default()
    }
}
