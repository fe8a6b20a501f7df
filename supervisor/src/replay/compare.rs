//! Comparing the replayed actuator commands with the recorded ones, cycle by cycle and field
//! by field: the first divergent cycle, and per field the largest and the rms difference.
//!
//! With tolerance 0 (the default) a float field must be bit-identical (`to_bits`: -0 and +0
//! differ, a NaN equals only the same NaN); with a tolerance `tol` it may differ by at most
//! `tol` in absolute value (and NaN only matches NaN). Integer fields (states, modes, flags)
//! must always be equal.

use bus_types::ActuatorCommand;

/// One field of the command.
#[derive(Debug, Clone, Copy)]
enum Value {
    F(f64),
    U(u32),
}

type Getter = fn(&ActuatorCommand) -> Value;

/// Every field of [`ActuatorCommand`], by its name on the bus and in `/actuators`.
const FIELDS: [(&str, Getter); 11] = [
    ("sw_motor_voltage_v", |a| Value::F(a.sw_motor_voltage_v)),
    ("fw_motor_voltage_v", |a| Value::F(a.fw_motor_voltage_v)),
    ("yaw_rate_ref_rad_s", |a| Value::F(a.yaw_rate_ref_rad_s)),
    ("steer_wheel_angle_ref_rad", |a| {
        Value::F(a.steer_wheel_angle_ref_rad)
    }),
    ("road_wheel_angle_ref_rad", |a| {
        Value::F(a.road_wheel_angle_ref_rad)
    }),
    ("afs_correction_rad", |a| Value::F(a.afs_correction_rad)),
    ("lateral_velocity_est_m_s", |a| {
        Value::F(a.lateral_velocity_est_m_s)
    }),
    ("ecu_state", |a| Value::U(a.ecu_state)),
    ("ecu_mode", |a| Value::U(a.ecu_mode)),
    ("monitor_flags", |a| Value::U(a.monitor_flags)),
    ("channel_status", |a| Value::U(a.channel_status)),
];

/// How far a replayed field may be from the recorded one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Largest absolute difference of a float field; 0 = bit-identical.
    pub abs: f64,
}

impl Tolerance {
    fn diverges(self, recorded: Value, replayed: Value) -> bool {
        match (recorded, replayed) {
            (Value::F(a), Value::F(b)) if self.abs == 0.0 => a.to_bits() != b.to_bits(),
            (Value::F(a), Value::F(b)) if a.is_nan() || b.is_nan() => a.is_nan() != b.is_nan(),
            (Value::F(a), Value::F(b)) => (b - a).abs() > self.abs,
            (Value::U(a), Value::U(b)) => a != b,
            _ => true,
        }
    }
}

/// The first cycle in which a field diverged, with both values.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    /// Cycle number (the tick's).
    pub cycle: u64,
    /// Simulated time of the cycle \[s\].
    pub time_s: f64,
    /// The field's name.
    pub field: &'static str,
    /// The recorded value, as text.
    pub recorded: String,
    /// The replayed value, as text.
    pub replayed: String,
}

/// The comparison of one field over all cycles.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldStats {
    /// The field's name.
    pub field: &'static str,
    /// Largest |replayed - recorded| (NaN where one of them was NaN).
    pub max_abs_diff: f64,
    /// Root mean square of replayed - recorded over the cycles.
    pub rms_diff: f64,
    /// Cycles in which the field diverged.
    pub divergent_cycles: u64,
    /// The first of them.
    pub first_divergent_cycle: Option<u64>,
}

/// The comparison of a whole replay.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Cycles compared.
    pub cycles: u64,
    /// The tolerance applied.
    pub tolerance: Tolerance,
    /// Per field, in [`FIELDS`] order.
    pub fields: Vec<FieldStats>,
    /// The first divergent cycle and field (the first field in order within that cycle).
    pub first: Option<Divergence>,
}

impl Comparison {
    /// True when every field of every cycle is within the tolerance.
    pub fn within(&self) -> bool {
        self.first.is_none()
    }
}

fn text(v: Value) -> String {
    match v {
        Value::F(x) => format!("{x:?}"),
        Value::U(x) => x.to_string(),
    }
}

/// A difference for the table: `0` when there is none, else 7 significant digits.
fn number(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else {
        format!("{x:.6e}")
    }
}

fn as_f64(v: Value) -> f64 {
    match v {
        Value::F(x) => x,
        Value::U(x) => f64::from(x),
    }
}

/// The comparison as it goes, one cycle at a time.
#[derive(Debug, Clone)]
pub struct Comparator {
    tolerance: Tolerance,
    fields: Vec<FieldStats>,
    /// Per field, the sum of the squared finite differences.
    sum_sq: [f64; FIELDS.len()],
    first: Option<Divergence>,
    cycles: u64,
}

impl Comparator {
    /// Nothing compared yet.
    pub fn new(tolerance: Tolerance) -> Self {
        Self {
            tolerance,
            fields: FIELDS
                .iter()
                .map(|(name, _)| FieldStats {
                    field: name,
                    max_abs_diff: 0.0,
                    rms_diff: 0.0,
                    divergent_cycles: 0,
                    first_divergent_cycle: None,
                })
                .collect(),
            sum_sq: [0.0; FIELDS.len()],
            first: None,
            cycles: 0,
        }
    }

    /// Compares the command of `cycle` (at `time_s`).
    pub fn push(
        &mut self,
        cycle: u64,
        time_s: f64,
        recorded: &ActuatorCommand,
        replayed: &ActuatorCommand,
    ) {
        self.cycles += 1;
        for (j, (name, get)) in FIELDS.iter().enumerate() {
            let (a, b) = (get(recorded), get(replayed));
            let d = as_f64(b) - as_f64(a);
            let st = &mut self.fields[j];
            if self.tolerance.diverges(a, b) {
                st.divergent_cycles += 1;
                st.first_divergent_cycle.get_or_insert(cycle);
                if self.first.is_none() {
                    self.first = Some(Divergence {
                        cycle,
                        time_s,
                        field: name,
                        recorded: text(a),
                        replayed: text(b),
                    });
                }
                // NaN - NaN is NaN: only a divergence makes it count.
                if d.is_nan() {
                    st.max_abs_diff = f64::NAN;
                }
            }
            if d.is_finite() {
                if !st.max_abs_diff.is_nan() {
                    st.max_abs_diff = st.max_abs_diff.max(d.abs());
                }
                self.sum_sq[j] += d * d;
            }
        }
    }

    /// The comparison of every cycle pushed.
    pub fn finish(mut self) -> Comparison {
        let n = self.cycles;
        for (st, s) in self.fields.iter_mut().zip(self.sum_sq) {
            st.rms_diff = if n > 0 { (s / n as f64).sqrt() } else { 0.0 };
        }
        Comparison {
            cycles: n,
            tolerance: self.tolerance,
            fields: self.fields,
            first: self.first,
        }
    }
}

/// Compares `replayed[i]` with `recorded[i]` for every i; `cycle_of(i)` names cycle i and its
/// simulated time.
pub fn compare(
    recorded: &[ActuatorCommand],
    replayed: &[ActuatorCommand],
    tolerance: Tolerance,
    cycle_of: impl Fn(usize) -> (u64, f64),
) -> Comparison {
    let mut c = Comparator::new(tolerance);
    for (i, (rec, rep)) in recorded.iter().zip(replayed).enumerate() {
        let (cycle, time_s) = cycle_of(i);
        c.push(cycle, time_s, rec, rep);
    }
    c.finish()
}

impl Comparison {
    /// The per-field table and the verdict, as printed by `sbw replay`.
    pub fn render(&self) -> String {
        let mut s = format!(
            "  {:<28} {:>14} {:>14} {:>17} {:>22}\n",
            "field", "max_abs_diff", "rms_diff", "divergent_cycles", "first_divergent_cycle"
        );
        for f in &self.fields {
            let first = f
                .first_divergent_cycle
                .map_or("-".to_string(), |c| c.to_string());
            s.push_str(&format!(
                "  {:<28} {:>14} {:>14} {:>17} {:>22}\n",
                f.field,
                number(f.max_abs_diff),
                number(f.rms_diff),
                f.divergent_cycles,
                first
            ));
        }
        let tol = if self.tolerance.abs == 0.0 {
            "bit-identical".to_string()
        } else {
            format!("within {:e}", self.tolerance.abs)
        };
        match &self.first {
            None => s.push_str(&format!(
                "identical: all {} cycles' actuator commands {tol} to the recorded ones\n",
                self.cycles
            )),
            Some(d) => s.push_str(&format!(
                "diverged: first divergent cycle {} (t = {:.3} s), field {}: recorded {}, replayed {} (tolerance: {tol})\n",
                d.cycle, d.time_s, d.field, d.recorded, d.replayed
            )),
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(v: f64, state: u32) -> ActuatorCommand {
        ActuatorCommand {
            fw_motor_voltage_v: v,
            ecu_state: state,
            ..Default::default()
        }
    }

    #[test]
    fn bit_identical_by_default_and_first_divergence_named() {
        let rec = [cmd(1.0, 1), cmd(2.0, 1), cmd(3.0, 1)];
        let same = compare(&rec, &rec, Tolerance { abs: 0.0 }, |i| (i as u64, 0.0));
        assert!(same.within());
        let rep = [cmd(1.0, 1), cmd(2.0 + 1e-15, 1), cmd(3.5, 2)];
        let c = compare(&rec, &rep, Tolerance { abs: 0.0 }, |i| (i as u64 + 10, 0.0));
        let d = c.first.as_ref().expect("diverges");
        assert_eq!((d.cycle, d.field), (11, "fw_motor_voltage_v"));
        let fw = &c.fields[1];
        assert_eq!(fw.divergent_cycles, 2);
        assert_eq!(fw.max_abs_diff, 0.5);
        assert_eq!(c.fields[7].first_divergent_cycle, Some(12));
        assert!(c.render().contains("first divergent cycle 11"));
    }

    #[test]
    fn tolerance_applies_to_floats_and_signed_zero_is_a_difference_at_zero() {
        let rec = [cmd(0.0, 1)];
        let rep = [cmd(-0.0, 1)];
        assert!(!compare(&rec, &rep, Tolerance { abs: 0.0 }, |_| (0, 0.0)).within());
        assert!(compare(&rec, &rep, Tolerance { abs: 1e-12 }, |_| (0, 0.0)).within());
        let nan = [cmd(f64::NAN, 1)];
        assert!(!compare(&rec, &nan, Tolerance { abs: 1.0 }, |_| (0, 0.0)).within());
        assert!(compare(&nan, &nan, Tolerance { abs: 1.0 }, |_| (0, 0.0)).within());
    }
}
