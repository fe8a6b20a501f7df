//! The rows of `signals.csv` and `timing.csv`: one struct field per column, so the column
//! list, the CSV header, the in-memory [`RunData`](super::RunData) and the reader can never
//! disagree. Values are printed in the shortest form that parses back to the same bits.

use crate::record::{CycleRecord, DRIVER, ECU, PLANT};
use anyhow::{bail, Context};
use bus_types::TimingFlag;
use std::path::Path;

/// Declares a row struct of `f64` columns with their names, units and descriptions.
macro_rules! row_struct {
    ($(#[$sm:meta])* $name:ident { $( $field:ident : $unit:literal, $doc:literal; )* }) => {
        $(#[$sm])*
        #[derive(Debug, Clone, Copy, Default, PartialEq)]
        pub struct $name {
            $( #[doc = concat!($doc, " [", $unit, "]")] pub $field: f64, )*
        }

        impl $name {
            /// Column names, in file order.
            pub const COLUMNS: &'static [&'static str] = &[$(stringify!($field)),*];
            /// Units of the columns, in file order.
            pub const UNITS: &'static [&'static str] = &[$($unit),*];
            /// One-line descriptions of the columns, in file order.
            pub const DESCRIPTIONS: &'static [&'static str] = &[$($doc),*];
            /// Number of columns.
            pub const N: usize = Self::COLUMNS.len();

            /// The values in column order.
            pub fn to_array(&self) -> [f64; Self::N] {
                [$(self.$field),*]
            }

            /// A row from values in column order (`v.len()` must be [`Self::N`]).
            pub fn from_slice(v: &[f64]) -> Option<Self> {
                if v.len() != Self::N {
                    return None;
                }
                let mut it = v.iter().copied();
                Some(Self { $($field: it.next()?,)* })
            }

            /// The value of a column by name.
            pub fn get(&self, column: &str) -> Option<f64> {
                match column {
                    $(stringify!($field) => Some(self.$field),)*
                    _ => None,
                }
            }

            /// The CSV header line (with newline).
            pub fn header() -> String {
                let mut s = Self::COLUMNS.join(",");
                s.push('\n');
                s
            }

            /// Appends this row as one CSV line (with newline) to `buf`.
            pub fn write_csv(&self, buf: &mut Vec<u8>) {
                for (i, v) in self.to_array().iter().enumerate() {
                    if i > 0 {
                        buf.push(b',');
                    }
                    write_f64(buf, *v);
                }
                buf.push(b'\n');
            }
        }
    };
}

row_struct! {
    /// One row of signals.csv: the state of cycle k at t_k. The first 23 columns are the
    /// contract of interface.md, in its order; the rest follow.
    SignalRow {
        t: "s", "simulated time t_k = k T";
        x: "m", "CG position, global x (true)";
        y: "m", "CG position, global y, left (true)";
        psi: "rad", "heading (true)";
        vx: "m/s", "body longitudinal velocity (true)";
        vy: "m/s", "body lateral velocity (true)";
        yaw_rate: "rad/s", "yaw rate (true)";
        yaw_rate_ref: "rad/s", "ECU reference yaw rate gamma_d";
        ay: "m/s^2", "lateral acceleration at the CG (true)";
        roll: "rad", "roll angle, positive outward in a left turn (true)";
        driver_torque: "N m", "driver torque on the rim commanded in this cycle";
        steer_wheel_angle: "rad", "steering-wheel angle (true)";
        steer_wheel_angle_ref: "rad", "ECU steering-wheel reference angle (feel model)";
        steer_wheel_rate: "rad/s", "steering-wheel rate (true)";
        road_wheel_angle: "rad", "road-wheel steer angle (true)";
        road_wheel_angle_ref: "rad", "ECU road-wheel angle command";
        afs_correction: "rad", "AFS correction delta_c";
        v_s: "V", "steering-wheel motor voltage commanded by the ECU";
        v_w: "V", "front-wheel motor voltage commanded by the ECU";
        sw_motor_torque: "N m", "steering-wheel motor torque (true)";
        fw_motor_torque: "N m", "front-wheel motor torque (true)";
        aligning_torque: "N m", "self-aligning torque, both wheels (true)";
        ecu_state: "code", "EcuState code";
        cycle: "1", "cycle number k";
        ecu_mode: "code", "EcuMode code";
        monitor_flags: "bits", "ECU input-monitoring findings";
        lateral_velocity_est: "m/s", "ECU lateral velocity estimate";
        steer_wheel_angle_target: "rad", "steering-wheel angle the driver aims for";
        speed_target: "m/s", "driver speed target";
        driver_torque_applied: "N m", "driver torque the plant applied over the last step";
        v_s_applied: "V", "steering-wheel motor voltage applied (after actuator faults)";
        v_w_applied: "V", "front-wheel motor voltage applied (after actuator faults)";
        plant_status: "code", "PlantStatus code";
        sensor_valid_mask: "bits", "valid bits of the sensor frame the ECU received";
        steer_wheel_angle_meas: "rad", "steering-wheel angle as the ECU received it";
        road_wheel_angle_meas: "rad", "road-wheel angle as the ECU received it";
        yaw_rate_meas: "rad/s", "yaw rate as the ECU received it";
        ay_meas: "m/s^2", "lateral acceleration as the ECU received it";
        column_torque_meas: "N m", "column torque as the ECU received it";
        sensors_cycle: "1", "cycle stamp of the sensor frame the ECU received";
        actuators_cycle: "1", "cycle stamp of the ECU command";
        active_faults: "1", "faults active in this cycle";
    }
}

/// Columns of the user-facing contract (interface.md), in order.
pub const CONTRACT_SIGNAL_COLUMNS: [&str; 23] = [
    "t",
    "x",
    "y",
    "psi",
    "vx",
    "vy",
    "yaw_rate",
    "yaw_rate_ref",
    "ay",
    "roll",
    "driver_torque",
    "steer_wheel_angle",
    "steer_wheel_angle_ref",
    "steer_wheel_rate",
    "road_wheel_angle",
    "road_wheel_angle_ref",
    "afs_correction",
    "v_s",
    "v_w",
    "sw_motor_torque",
    "fw_motor_torque",
    "aligning_torque",
    "ecu_state",
];

impl SignalRow {
    /// The row of one cycle.
    pub fn from_record(r: &CycleRecord) -> Self {
        let tr = &r.truth.sample.payload;
        let dc = &r.driver.sample.payload;
        let ac = &r.actuators.sample.payload;
        let sf = &r.sensors.sample.payload;
        let tick = &r.tick.payload;
        SignalRow {
            t: tick.time_s,
            x: tr.x_m,
            y: tr.y_m,
            psi: tr.psi_rad,
            vx: tr.vx_m_s,
            vy: tr.vy_m_s,
            yaw_rate: tr.yaw_rate_rad_s,
            yaw_rate_ref: ac.yaw_rate_ref_rad_s,
            ay: tr.ay_m_s2,
            roll: tr.roll_rad,
            driver_torque: dc.driver_torque_nm,
            steer_wheel_angle: tr.steer_wheel_angle_rad,
            steer_wheel_angle_ref: ac.steer_wheel_angle_ref_rad,
            steer_wheel_rate: tr.steer_wheel_rate_rad_s,
            road_wheel_angle: tr.road_wheel_angle_rad,
            road_wheel_angle_ref: ac.road_wheel_angle_ref_rad,
            afs_correction: ac.afs_correction_rad,
            v_s: ac.sw_motor_voltage_v,
            v_w: ac.fw_motor_voltage_v,
            sw_motor_torque: tr.sw_motor_torque_nm,
            fw_motor_torque: tr.fw_motor_torque_nm,
            aligning_torque: tr.aligning_torque_nm,
            ecu_state: ac.ecu_state as f64,
            cycle: tick.cycle as f64,
            ecu_mode: ac.ecu_mode as f64,
            monitor_flags: ac.monitor_flags as f64,
            lateral_velocity_est: ac.lateral_velocity_est_m_s,
            steer_wheel_angle_target: dc.steer_wheel_angle_target_rad,
            speed_target: dc.speed_target_m_s,
            driver_torque_applied: tr.driver_torque_nm,
            v_s_applied: tr.sw_motor_voltage_v,
            v_w_applied: tr.fw_motor_voltage_v,
            plant_status: tr.status as f64,
            sensor_valid_mask: sf.valid_mask as f64,
            steer_wheel_angle_meas: sf.steer_wheel_angle_rad,
            road_wheel_angle_meas: sf.road_wheel_angle_rad,
            yaw_rate_meas: sf.yaw_rate_rad_s,
            ay_meas: sf.lateral_accel_m_s2,
            column_torque_meas: sf.column_torque_nm,
            sensors_cycle: r.sensors.sample.stamp.cycle as f64,
            actuators_cycle: r.actuators.sample.stamp.cycle as f64,
            active_faults: tick.active_faults as f64,
        }
    }
}

row_struct! {
    /// One row of timing.csv: what each participant's [`TimingRecord`](bus_types::TimingRecord)
    /// of the cycle says, in microseconds, plus the host-baseline probe.
    TimingRow {
        cycle: "1", "cycle number k";
        t: "s", "simulated time t_k";
        driver_wake_latency_us: "us", "driver wake minus scheduled release";
        driver_exec_us: "us", "driver wake to output published";
        driver_deadline_miss: "0/1", "driver finished after its deadline";
        driver_input_missing: "0/1", "driver used an older input";
        plant_wake_latency_us: "us", "plant wake minus scheduled release";
        plant_exec_us: "us", "plant wake to output published";
        plant_deadline_miss: "0/1", "plant finished after its deadline";
        plant_input_missing: "0/1", "plant used an older input";
        ecu_wake_latency_us: "us", "ECU wake minus scheduled release";
        ecu_exec_us: "us", "ECU wake to output published";
        ecu_deadline_miss: "0/1", "ECU finished after its deadline";
        ecu_input_missing: "0/1", "ECU used an older input";
        e2e_latency_us: "us", "sensor frame publish to ECU command receipt at the plant";
        host_wake_latency_us: "us", "host-baseline probe wake latency (0 = no probe)";
    }
}

/// Participant names in the order of the timing columns.
pub const TIMING_PARTICIPANTS: [&str; 3] = ["driver", "plant", "ecu"];

impl TimingRow {
    /// The row of one cycle.
    pub fn from_record(r: &CycleRecord) -> Self {
        let us = |ns: u64| ns as f64 / 1000.0; // division: 12345 ns prints as 12.345
        let flag = |i: usize, f: TimingFlag| ((r.timing[i].flags & f.code()) != 0) as u8 as f64;
        let d = &r.timing[DRIVER];
        let p = &r.timing[PLANT];
        let e = &r.timing[ECU];
        TimingRow {
            cycle: r.tick.payload.cycle as f64,
            t: r.tick.payload.time_s,
            driver_wake_latency_us: us(d.wake_latency_ns),
            driver_exec_us: us(d.exec_ns),
            driver_deadline_miss: flag(DRIVER, TimingFlag::DeadlineMiss),
            driver_input_missing: flag(DRIVER, TimingFlag::InputMissing),
            plant_wake_latency_us: us(p.wake_latency_ns),
            plant_exec_us: us(p.exec_ns),
            plant_deadline_miss: flag(PLANT, TimingFlag::DeadlineMiss),
            plant_input_missing: flag(PLANT, TimingFlag::InputMissing),
            ecu_wake_latency_us: us(e.wake_latency_ns),
            ecu_exec_us: us(e.exec_ns),
            ecu_deadline_miss: flag(ECU, TimingFlag::DeadlineMiss),
            ecu_input_missing: flag(ECU, TimingFlag::InputMissing),
            e2e_latency_us: us(p.e2e_latency_ns),
            host_wake_latency_us: us(r.host_wake_latency_ns),
        }
    }

    /// Wake latency of participant `i` (index into [`TIMING_PARTICIPANTS`]) [us].
    pub fn wake_latency_us(&self, i: usize) -> f64 {
        [
            self.driver_wake_latency_us,
            self.plant_wake_latency_us,
            self.ecu_wake_latency_us,
        ][i]
    }

    /// Execution time of participant `i` [us].
    pub fn exec_us(&self, i: usize) -> f64 {
        [self.driver_exec_us, self.plant_exec_us, self.ecu_exec_us][i]
    }
}

/// Writes `v` in the shortest text that parses back to the same bits: integers without a
/// fraction (codes and counters read naturally), everything else exactly as Rust's `{:?}`
/// prints it (`0.1`, `1e-7`, `-0.0`, `NaN`, `inf`), which Python, pandas and Rust all parse.
///
/// `itoa`/`zmij` instead of `write!`: float formatting was the largest cost of a recorded
/// in-process run (zmij takes about 35 ns a value here, ryu 60, the std formatter more).
/// zmij and the std formatter both print the shortest digits that round-trip, the closest
/// of them to the exact value, so their digits agree except when the value lies exactly
/// halfway between two shortest candidates (zmij rounds such a tie to even, `{:?}` up);
/// [`tie_possible`] finds the rare values for which that can happen and leaves them to the
/// std formatter, as it does the huge ones (>= 1e16, where zmij writes `1e+16`). The
/// notations differ otherwise only between 1e-5 and 1e-4, where zmij writes `0.0000123` and
/// `{:?}` `1.23e-5`: that case is rewritten in place. The test
/// `write_f64_prints_what_debug_prints` compares the two on a million values.
#[inline]
pub fn write_f64(buf: &mut Vec<u8>, v: f64) {
    let mut text = [0u8; FIELD_MAX];
    let n = format_f64(v, &mut text);
    buf.extend_from_slice(&text[..n]);
}

/// Longest text [`format_f64`] writes, with room to spare (`{:?}` of an f64 is at most 24
/// bytes, an integer below 1e15 at most 16).
const FIELD_MAX: usize = 32;

/// Writes the text of [`write_f64`] to the start of `out`; returns its length.
#[inline]
fn format_f64(v: f64, out: &mut [u8; FIELD_MAX]) -> usize {
    let a = v.abs();
    // `as i64` saturates and maps NaN to 0: the comparison is false for every non-integer.
    if a < 1e15 && (v as i64) as f64 == v && !(v == 0.0 && v.is_sign_negative()) {
        return copy_short(out, itoa::Buffer::new().format(v as i64).as_bytes());
    }
    // `{:?}` prints NaN and inf as `NaN`, `inf`, `-inf`.
    if !v.is_finite() || a >= 1e16 || tie_possible(v) {
        return format_debug(v, out);
    }
    let n = copy_short(out, zmij::Buffer::new().format_finite(v).as_bytes());
    if (1e-5..1e-4).contains(&a) {
        to_exponent_5(out, usize::from(v < 0.0), n)
    } else {
        n
    }
}

/// Copies `src` (at most [`FIELD_MAX`] bytes) to the start of `dst` with two overlapping
/// fixed-size moves instead of a `memcpy` call, which cost more than the copy of a 17-byte
/// number; returns `src.len()`.
#[inline(always)]
fn copy_short(dst: &mut [u8; FIELD_MAX], src: &[u8]) -> usize {
    let n = src.len();
    if n >= 16 {
        dst[..16].copy_from_slice(&src[..16]);
        dst[n - 16..n].copy_from_slice(&src[n - 16..]);
    } else if n >= 8 {
        dst[..8].copy_from_slice(&src[..8]);
        dst[n - 8..n].copy_from_slice(&src[n - 8..]);
    } else if n >= 4 {
        dst[..4].copy_from_slice(&src[..4]);
        dst[n - 4..n].copy_from_slice(&src[n - 4..]);
    } else {
        for (d, s) in dst.iter_mut().zip(src) {
            *d = *s;
        }
    }
    n
}

/// `{:?}` of `v` into `out` (the rare values left to the std formatter).
#[cold]
fn format_debug(v: f64, out: &mut [u8; FIELD_MAX]) -> usize {
    let mut cur = std::io::Cursor::new(&mut out[..]);
    let _ = std::io::Write::write_fmt(&mut cur, format_args!("{v:?}"));
    cur.position() as usize
}

/// Formats CSV rows of `N` columns. Each column keeps the text of its last value: a value
/// with the same bits as that column's previous one (codes, flags, constant targets, a
/// heading that holds still) is copied instead of formatted again. Rows are assembled in a
/// scratch line with fixed-size moves and appended to the output with one copy.
pub struct RowFormatter<const N: usize> {
    bits: [u64; N],
    len: [u8; N],
    text: [[u8; FIELD_MAX]; N],
    line: Vec<u8>,
}

impl<const N: usize> Default for RowFormatter<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> RowFormatter<N> {
    /// A formatter with no remembered values.
    pub fn new() -> Self {
        let mut f = RowFormatter {
            bits: [0; N],
            len: [0; N],
            text: [[0; FIELD_MAX]; N],
            line: vec![0; N * (FIELD_MAX + 1) + FIELD_MAX],
        };
        // Start from what the first row would remember for +0.0, so it is never wrong.
        for i in 0..N {
            f.len[i] = format_f64(0.0, &mut f.text[i]) as u8;
        }
        f
    }

    /// Appends `values` as one CSV line (with newline) to `buf`: the same bytes as
    /// [`write_f64`] of each value, comma-separated.
    #[inline]
    pub fn write(&mut self, values: &[f64; N], buf: &mut Vec<u8>) {
        let mut pos = 0usize;
        for (i, v) in values.iter().enumerate() {
            let b = v.to_bits();
            if b != self.bits[i] {
                self.bits[i] = b;
                self.len[i] = format_f64(*v, &mut self.text[i]) as u8;
            }
            let n = self.len[i] as usize;
            self.line[pos..pos + FIELD_MAX].copy_from_slice(&self.text[i]);
            pos += n;
            self.line[pos] = b',';
            pos += 1;
        }
        if N == 0 {
            buf.push(b'\n');
            return;
        }
        self.line[pos - 1] = b'\n';
        buf.extend_from_slice(&self.line[..pos]);
    }
}

/// True if `v` (finite) could lie exactly halfway between two shortest decimal candidates.
/// Such a tie needs the exact decimal expansion of `v` to be one digit longer than the
/// shortest text, so at most 18 significant digits. With `v = m 2^-k` (m odd) the expansion
/// has the significant digits of the integer `m 5^k`; integers (k <= 0) are never halfway
/// between two shortest candidates. Almost every measured value has a long mantissa and
/// fails the first test.
#[inline]
fn tie_possible(v: f64) -> bool {
    let bits = v.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1u64 << 52) - 1);
    let (m, q) = if biased == 0 {
        (frac, -1074)
    } else {
        (frac | (1u64 << 52), biased - 1075)
    };
    if m == 0 {
        return false;
    }
    let tz = m.trailing_zeros();
    let k = -(q + tz as i32);
    // 5^26 > 10^18: no odd m makes that short enough.
    if !(1..=25).contains(&k) {
        return false;
    }
    u128::from(m >> tz) * 5u128.pow(k as u32) < 1_000_000_000_000_000_000
}

/// Rewrites zmij's `0.0000DDD` (the digits of a value in [1e-5, 1e-4)), which starts at
/// `out[at]` and ends at `out[end]`, into `{:?}`'s `D.DDe-5` (`De-5` for one digit);
/// returns the new end.
#[cold]
fn to_exponent_5(out: &mut [u8; FIELD_MAX], at: usize, end: usize) -> usize {
    debug_assert!(out[at..end].starts_with(b"0.0000"));
    let digits = at + 6;
    let n = end - digits;
    out[at] = out[digits];
    let mut e = at + 1;
    if n > 1 {
        out[e] = b'.';
        out.copy_within(digits + 1..end, e + 1);
        e += n;
    }
    out[e..e + 3].copy_from_slice(b"e-5");
    e + 3
}

/// Reads a CSV written by this module. A last line that is incomplete (a crash while
/// writing) is ignored; any other malformed line is an error naming file and line.
fn for_each_row<R>(
    path: &Path,
    columns: &[&str],
    make: impl Fn(&[f64]) -> Option<R>,
    mut each: impl FnMut(R),
) -> anyhow::Result<()> {
    use std::io::BufRead;
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut reader = std::io::BufReader::with_capacity(1 << 16, file);
    let mut line = String::new();
    let read = |r: &mut std::io::BufReader<std::fs::File>, l: &mut String| {
        l.clear();
        r.read_line(l)
            .with_context(|| format!("cannot read {}", path.display()))
    };
    read(&mut reader, &mut line)?;
    let header = line.trim_end().to_string();
    let names: Vec<&str> = header.split(',').collect();
    if names.len() < columns.len() || names[..columns.len()] != *columns {
        bail!(
            "{}: unexpected header (expected the columns {}...)",
            path.display(),
            columns[..columns.len().min(4)].join(",")
        );
    }
    let mut values = Vec::with_capacity(names.len());
    let mut i = 0usize;
    while read(&mut reader, &mut line)? > 0 {
        i += 1;
        let complete = line.ends_with('\n');
        values.clear();
        let mut fields = 0usize;
        let mut ok = true;
        for f in line.trim_end().split(',') {
            fields += 1;
            if fields <= columns.len() {
                match f.parse::<f64>() {
                    Ok(v) => values.push(v),
                    Err(_) => ok = false,
                }
            }
        }
        ok &= fields == names.len();
        match (ok, complete) {
            (true, true) => each(make(&values[..columns.len()]).context("row length")?),
            (_, false) => break, // torn last line
            (false, true) => bail!("{}: line {}: malformed row", path.display(), i + 1),
        }
    }
    Ok(())
}

fn read_rows<R>(
    path: &Path,
    columns: &[&str],
    make: impl Fn(&[f64]) -> Option<R>,
    stride: usize,
) -> anyhow::Result<Vec<R>> {
    let mut rows = Vec::new();
    let mut k = 0usize;
    for_each_row(path, columns, make, |r| {
        if k.is_multiple_of(stride.max(1)) {
            rows.push(r);
        }
        k += 1;
    })?;
    Ok(rows)
}

/// Reads `signals.csv` of a run directory.
pub fn read_signals_csv(path: &Path) -> anyhow::Result<Vec<SignalRow>> {
    read_rows(path, SignalRow::COLUMNS, SignalRow::from_slice, 1)
}

/// Reads every `stride`-th row of `signals.csv` (rows 0, stride, 2 stride, ...).
pub fn read_signals_csv_every(path: &Path, stride: usize) -> anyhow::Result<Vec<SignalRow>> {
    read_rows(path, SignalRow::COLUMNS, SignalRow::from_slice, stride)
}

/// Calls `each` for every row of `signals.csv`, in constant memory.
pub fn for_each_signal_row(path: &Path, each: impl FnMut(SignalRow)) -> anyhow::Result<()> {
    for_each_row(path, SignalRow::COLUMNS, SignalRow::from_slice, each)
}

/// Reads `timing.csv` of a run directory.
pub fn read_timing_csv(path: &Path) -> anyhow::Result<Vec<TimingRow>> {
    read_rows(path, TimingRow::COLUMNS, TimingRow::from_slice, 1)
}

/// Reads every `stride`-th row of `timing.csv`.
pub fn read_timing_csv_every(path: &Path, stride: usize) -> anyhow::Result<Vec<TimingRow>> {
    read_rows(path, TimingRow::COLUMNS, TimingRow::from_slice, stride)
}
