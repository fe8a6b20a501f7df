//! # rows: what a run's files hold, shared by the recorder, the analysis and the report
//!
//! The rows of `signals.csv` and `timing.csv`: one struct field per column, so the column
//! list, the CSV header, the in-memory [`RunData`](crate::recorder::RunData) and the reader can
//! never disagree. Values are printed in the shortest form that parses back to the same bits.
//! Also the two descriptions every file of a run is written from: [`RunMeta`] (what the run
//! is: name, mode, seed, period, the participants' columns) and [`FaultEvent`] (one fault
//! event, for the MCAP `/faults` channel and the report).
//!
//! This module imports nothing of [`recorder`](crate::recorder), [`analysis`](crate::analysis)
//! or [`report`](crate::report), which all read it: it is the bottom of the three.

use crate::record::{CycleRecord, MAX_PARTICIPANTS};
use anyhow::{bail, Context};
use bus_types::TimingFlag;
use serde::Serialize;
use std::path::Path;

/// What the run is, for the files' headers, the summary and the report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunMeta {
    /// Scenario name (the file stem or its `name` key).
    pub scenario_name: String,
    /// The scenario exactly as run (overrides and seed applied), written to `scenario.toml`
    /// and into the MCAP metadata; its `[criteria]` table is evaluated by
    /// [`Recorder::finish`](crate::recorder::Recorder::finish).
    pub scenario_toml: String,
    /// `realtime`, `lockstep` or `inprocess`.
    pub mode: crate::mode::Mode,
    /// Seed of the run.
    pub seed: u64,
    /// Cycle period [us].
    pub period_us: u64,
    /// Planned duration [s] (for the progress line).
    pub duration_s: f64,
    /// The participants' timing columns.
    pub timing_layout: TimingLayout,
    /// The shadow ECUs' signal columns.
    pub signal_layout: SignalLayout,
}

impl RunMeta {
    /// Cycle period [ns].
    pub fn period_ns(&self) -> u64 {
        self.period_us.saturating_mul(1000)
    }
}

/// What happened to a fault, for the MCAP `/faults` channel and the report. Rare (a few per
/// run), so owned strings are fine even on the engine's thread.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FaultEvent {
    /// Cycle of the event.
    pub cycle: u64,
    /// Simulated time of the event [s].
    pub time_s: f64,
    /// `injected`, `cleared`, `detected`, `reaction`, ...
    pub event: String,
    /// Fault kind name (`FaultKind::name()`).
    pub kind: String,
    /// Target name.
    pub target: String,
    /// Free text (ECU state entered, policy taken, ...).
    pub detail: String,
}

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
    /// contract of docs/interface.md, in its order; the rest follow.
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

/// Columns of the user-facing contract (docs/interface.md), in order.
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

/// The columns of each shadow ECU in signals.csv, after the built-in columns:
/// (suffix, unit, meaning); the shadow `<name>` has `<name>_<suffix>`.
pub const SHADOW_SIGNAL_COLUMNS: [(&str, &str, &str); 8] = [
    (
        "v_s",
        "V",
        "steering-wheel motor voltage it commands (not applied)",
    ),
    (
        "v_w",
        "V",
        "front-wheel motor voltage it commands (not applied)",
    ),
    (
        "road_wheel_angle_ref",
        "rad",
        "its road-wheel angle command",
    ),
    (
        "steer_wheel_angle_ref",
        "rad",
        "its steering-wheel reference angle",
    ),
    ("yaw_rate_ref", "rad/s", "its reference yaw rate"),
    ("afs_correction", "rad", "its AFS correction"),
    ("ecu_state", "code", "its EcuState code"),
    ("actuators_cycle", "1", "cycle stamp of its command"),
];

/// The per-channel columns of a redundant run (after the shadow columns): (name with `{c}`
/// for the channel letter, unit, meaning). The contract columns (`v_w`, `ecu_state`, ...) hold
/// the arbitrated command, the one actually applied.
pub const CHANNEL_SIGNAL_COLUMNS: [(&str, &str, &str); 13] = [
    (
        "ecu_{c}_role",
        "code",
        "ChannelRole code (0 init, 1 master, 2 follower, 3 sole, 4 passive)",
    ),
    ("ecu_{c}_state", "code", "EcuState code"),
    ("v_s_{c}", "V", "steering-wheel motor voltage it commands"),
    (
        "v_w_{c}",
        "V",
        "front-wheel voltage it applies to its winding",
    ),
    (
        "v_w_computed_{c}",
        "V",
        "front-wheel voltage its own control law computed",
    ),
    (
        "road_wheel_angle_ref_{c}",
        "rad",
        "its road-wheel angle command",
    ),
    ("channel_status_{c}", "bits", "its channel_status word"),
    ("suspect_mask_{c}", "bits", "own sensors it judged wrong"),
    (
        "partner_findings_{c}",
        "bits",
        "its findings about the other channel",
    ),
    ("winding_{c}_connected", "0/1", "its winding connected"),
    (
        "winding_{c}_current",
        "A",
        "its winding current, as its channel measures it",
    ),
    (
        "steer_wheel_angle_meas_{c}",
        "rad",
        "its steering-wheel angle reading",
    ),
    ("yaw_rate_meas_{c}", "rad/s", "its yaw-rate reading"),
];

/// Columns of a redundant run after the per-channel ones.
pub const REDUNDANT_SIGNAL_COLUMNS: [(&str, &str, &str); 2] = [
    (
        "channel_in_command",
        "0/1",
        "0 = A, 1 = B: whose command is applied",
    ),
    (
        "driver_warning",
        "0/1",
        "degraded operation: the driver is warned",
    ),
];

/// Most columns of a signals.csv row.
pub const SIGNAL_MAX_COLUMNS: usize = SignalRow::N
    + SHADOW_SIGNAL_COLUMNS.len() * crate::record::MAX_SHADOWS
    + 2 * CHANNEL_SIGNAL_COLUMNS.len()
    + REDUNDANT_SIGNAL_COLUMNS.len();

/// The columns of a run's signals.csv: the built-in ones, then those of its shadow ECUs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SignalLayout {
    /// Names of the shadow ECUs, in the order of `CycleRecord::shadows`.
    pub shadows: Vec<String>,
    /// A redundant run: the channel columns follow.
    pub redundant: bool,
}

impl SignalLayout {
    /// The layout of a run of `topology`.
    pub fn of(topology: &crate::topology::Topology) -> Self {
        Self {
            shadows: topology
                .shadows()
                .iter()
                .map(|(i, _)| topology.participants()[*i].name.clone())
                .collect(),
            redundant: topology.is_redundant(),
        }
    }

    /// (column, unit, meaning) of the shadow columns, in file order.
    pub fn shadow_columns(&self) -> Vec<(String, &'static str, String)> {
        let mut c = Vec::new();
        for n in &self.shadows {
            for (suffix, unit, what) in SHADOW_SIGNAL_COLUMNS {
                c.push((format!("{n}_{suffix}"), unit, format!("{n}: {what}")));
            }
        }
        if self.redundant {
            for ch in ["a", "b"] {
                for (name, unit, what) in CHANNEL_SIGNAL_COLUMNS {
                    c.push((
                        name.replace("{c}", ch),
                        unit,
                        format!("channel {}: {what}", ch.to_uppercase()),
                    ));
                }
            }
            for (name, unit, what) in REDUNDANT_SIGNAL_COLUMNS {
                c.push((name.to_string(), unit, what.to_string()));
            }
        }
        c
    }

    /// The CSV header line (with newline).
    pub fn header(&self) -> String {
        let mut s = SignalRow::header();
        s.pop();
        for (c, _, _) in self.shadow_columns() {
            s.push(',');
            s.push_str(&c);
        }
        s.push('\n');
        s
    }

    /// The values of one cycle in column order; the first `len` of the array are the row.
    pub fn values(&self, row: &SignalRow, r: &CycleRecord) -> ([f64; SIGNAL_MAX_COLUMNS], usize) {
        let mut v = [0.0; SIGNAL_MAX_COLUMNS];
        v[..SignalRow::N].copy_from_slice(&row.to_array());
        let mut i = SignalRow::N;
        for s in r.shadows.iter().take(self.shadows.len()) {
            let a = &s.sample.payload;
            let cols = [
                a.sw_motor_voltage_v,
                a.fw_motor_voltage_v,
                a.road_wheel_angle_ref_rad,
                a.steer_wheel_angle_ref_rad,
                a.yaw_rate_ref_rad_s,
                a.afs_correction_rad,
                a.ecu_state as f64,
                s.sample.stamp.cycle as f64,
            ];
            v[i..i + cols.len()].copy_from_slice(&cols);
            i += cols.len();
        }
        if self.redundant {
            i = channel_values(r, &mut v, i);
        }
        (v, i)
    }
}

/// Writes the redundant columns of `r` from `v[i..]`; returns the end.
fn channel_values(r: &CycleRecord, v: &mut [f64; SIGNAL_MAX_COLUMNS], mut i: usize) -> usize {
    use bus_types::channel_status::{DEGRADED, ROLE_MASK};
    let red = &r.redundancy;
    let frames = [&r.sensors.sample.payload, &red.sensors_b.sample.payload];
    for (c, frame) in frames.iter().enumerate() {
        let a = &red.commands[c].sample.payload;
        let x = &red.cross_links[c].sample.payload;
        let connected = frame.actuator_status & bus_types::actuator_status::WINDING_CONNECTED;
        let cols = [
            (a.channel_status & ROLE_MASK) as f64,
            a.ecu_state as f64,
            a.sw_motor_voltage_v,
            a.fw_motor_voltage_v,
            x.fw_voltage_computed_v,
            a.road_wheel_angle_ref_rad,
            a.channel_status as f64,
            x.suspect_mask as f64,
            x.partner_findings as f64,
            f64::from(u8::from(connected != 0)),
            frame.fw_motor_current_a,
            frame.steer_wheel_angle_rad,
            frame.yaw_rate_rad_s,
        ];
        v[i..i + cols.len()].copy_from_slice(&cols);
        i += cols.len();
    }
    let cmd = &r.actuators.sample.payload;
    v[i] = f64::from(red.in_command);
    v[i + 1] = f64::from(u8::from(cmd.channel_status & DEGRADED != 0));
    i + 2
}

/// The per-participant columns of timing.csv: (suffix, unit, meaning); each participant
/// `<name>` has `<name>_<suffix>`, in this order.
pub const PARTICIPANT_TIMING_COLUMNS: [(&str, &str, &str); 4] = [
    (
        "wake_latency_us",
        "us",
        "wake minus scheduled release (a timer wake-up where <name>_timer_wake is 1)",
    ),
    ("exec_us", "us", "start of the step to output published"),
    ("deadline_miss", "0/1", "finished after its deadline"),
    ("input_missing", "0/1", "used an older input"),
];

/// The per-participant phase columns of timing.csv, after the host probe's column (added
/// later than the first block, so that the columns before them keep their positions).
pub const PARTICIPANT_PHASE_COLUMNS: [(&str, &str, &str); 3] = [
    (
        "input_wait_us",
        "us",
        "scheduled release to the step's input available (realtime)",
    ),
    (
        "start_latency_us",
        "us",
        "scheduled release to the start of the step (realtime)",
    ),
    (
        "timer_wake",
        "0/1",
        "woke on its own timer (the release was still ahead when it slept)",
    ),
];

/// Most host probes of a run (one per CPU it uses).
pub use crate::record::MAX_HOST_PROBES;

/// Most columns of a timing.csv row.
pub const TIMING_MAX_COLUMNS: usize = 4 + 7 * MAX_PARTICIPANTS + MAX_HOST_PROBES;

/// What one participant's timing record of a cycle says, in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ParticipantTimingRow {
    /// Wake minus scheduled release \[us\].
    pub wake_latency_us: f64,
    /// Start of the step to output published \[us\].
    pub exec_us: f64,
    /// 1 when it finished after its deadline.
    pub deadline_miss: f64,
    /// 1 when it used an older input.
    pub input_missing: f64,
    /// Scheduled release to the step's input available \[us\].
    pub input_wait_us: f64,
    /// Scheduled release to the start of the step \[us\].
    pub start_latency_us: f64,
    /// 1 when the wake was on its own timer.
    pub timer_wake: f64,
}

/// One row of timing.csv: cycle, time, each participant's timing (in record order), the
/// end-to-end latency and the host-baseline probes.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TimingRow {
    /// Cycle number k.
    pub cycle: f64,
    /// Simulated time t_k \[s\].
    pub t: f64,
    /// Per participant, in the run's record order; the first `count` are used.
    pub participants: [ParticipantTimingRow; MAX_PARTICIPANTS],
    /// Participants in the row.
    pub count: usize,
    /// Sensor frame publish to command receipt at the plant \[us\].
    pub e2e_latency_us: f64,
    /// Host-baseline probe wake latency \[us\]: the largest of the probes' newest samples
    /// (0 = no probe).
    pub host_wake_latency_us: f64,
    /// Per probe (the layout's `probe_cpus` order), its newest wake latency \[us\].
    pub host_cpu_wake_latency_us: [f64; MAX_HOST_PROBES],
    /// Probes in the row.
    pub probes: usize,
    /// The row has the phase columns (false only for a timing.csv of an older sbw).
    pub phases: bool,
}

/// The columns of a run's timing.csv: its participants' names in record order, which one's
/// records carry the end-to-end latency (the plant), and the CPUs with a host probe.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingLayout {
    /// Participant names, in record order.
    pub names: Vec<String>,
    /// Record index of the plant.
    pub e2e_from: Option<usize>,
    /// CPUs with a host probe, in column order (empty without probes).
    pub probe_cpus: Vec<usize>,
    /// The phase columns are there (false only when reading a timing.csv of an older sbw).
    pub phases: bool,
}

impl Default for TimingLayout {
    fn default() -> Self {
        Self::of(&crate::topology::Topology::default())
    }
}

impl TimingLayout {
    /// The layout of a run of `topology` without host probes.
    pub fn of(topology: &crate::topology::Topology) -> Self {
        Self {
            names: topology.names(),
            e2e_from: topology.index_of_role(crate::topology::Role::Plant),
            probe_cpus: Vec::new(),
            phases: true,
        }
    }

    /// This layout with a host probe on each of `cpus` (at most [`MAX_HOST_PROBES`]).
    pub fn with_probes(mut self, cpus: &[usize]) -> Self {
        self.probe_cpus = cpus.iter().copied().take(MAX_HOST_PROBES).collect();
        self
    }

    /// (column, unit, meaning) in file order.
    pub fn columns(&self) -> Vec<(String, &'static str, String)> {
        let mut c = vec![
            ("cycle".to_string(), "1", "cycle number k".to_string()),
            ("t".to_string(), "s", "simulated time t_k".to_string()),
        ];
        for n in &self.names {
            for (suffix, unit, what) in PARTICIPANT_TIMING_COLUMNS {
                c.push((format!("{n}_{suffix}"), unit, format!("{n}: {what}")));
            }
        }
        c.push((
            "e2e_latency_us".into(),
            "us",
            "sensor frame publish to ECU command receipt at the plant".into(),
        ));
        c.push((
            "host_wake_latency_us".into(),
            "us",
            "host-baseline probes: the largest newest wake latency (0 = no probe)".into(),
        ));
        if self.phases {
            for n in &self.names {
                for (suffix, unit, what) in PARTICIPANT_PHASE_COLUMNS {
                    c.push((format!("{n}_{suffix}"), unit, format!("{n}: {what}")));
                }
            }
        }
        for cpu in &self.probe_cpus {
            c.push((
                format!("host_cpu{cpu}_wake_latency_us"),
                "us",
                format!("host-baseline probe on CPU {cpu}: newest wake latency"),
            ));
        }
        c
    }

    /// Number of columns.
    pub fn len(&self) -> usize {
        let phases = if self.phases { 3 } else { 0 };
        4 + (4 + phases) * self.names.len() + self.probe_cpus.len()
    }

    /// Never true (cycle, t, e2e and host are always there).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The CSV header line (with newline).
    pub fn header(&self) -> String {
        let names: Vec<String> = self.columns().into_iter().map(|c| c.0).collect();
        let mut s = names.join(",");
        s.push('\n');
        s
    }

    /// The layout a header line describes (participants from the `<name>_wake_latency_us`
    /// columns, probes from `host_cpu<N>_wake_latency_us`); None if it is not a timing.csv
    /// header. A timing.csv of an older sbw (no phase columns) still reads.
    pub fn from_header(header: &str) -> Option<Self> {
        let cols: Vec<&str> = header.trim_end().split(',').collect();
        let probe_cpu = |c: &str| {
            c.strip_prefix("host_cpu")
                .and_then(|r| r.strip_suffix("_wake_latency_us"))
                .and_then(|n| n.parse::<usize>().ok())
        };
        let names: Vec<String> = cols
            .iter()
            .filter(|c| probe_cpu(c).is_none())
            .filter_map(|c| c.strip_suffix("_wake_latency_us"))
            .filter(|n| *n != "host")
            .map(str::to_string)
            .collect();
        let probe_cpus: Vec<usize> = cols.iter().filter_map(|c| probe_cpu(c)).collect();
        let phases = cols.iter().any(|c| c.ends_with("_start_latency_us"));
        let layout = Self {
            e2e_from: names.iter().position(|n| n == "plant"),
            names,
            probe_cpus,
            phases,
        };
        let expected = layout.columns();
        (cols.len() >= expected.len()
            && cols.iter().zip(&expected).all(|(a, b)| *a == b.0)
            && layout.names.len() <= MAX_PARTICIPANTS
            && layout.probe_cpus.len() <= MAX_HOST_PROBES)
            .then_some(layout)
    }

    /// Index of participant `name` in the rows.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
}

impl TimingRow {
    /// The row of one cycle.
    pub fn from_record(r: &CycleRecord, layout: &TimingLayout) -> Self {
        let us = |ns: u64| ns as f64 / 1000.0; // division: 12345 ns prints as 12.345
        let flag =
            |t: &bus_types::TimingRecord, f: TimingFlag| ((t.flags & f.code()) != 0) as u8 as f64;
        let count = layout.names.len();
        let mut participants = [ParticipantTimingRow::default(); MAX_PARTICIPANTS];
        for (p, t) in participants.iter_mut().zip(&r.timing).take(count) {
            *p = ParticipantTimingRow {
                wake_latency_us: us(t.wake_latency_ns),
                exec_us: us(t.exec_ns),
                deadline_miss: flag(t, TimingFlag::DeadlineMiss),
                input_missing: flag(t, TimingFlag::InputMissing),
                input_wait_us: us(t.input_wait_ns),
                start_latency_us: us(t.start_latency_ns),
                timer_wake: flag(t, TimingFlag::TimerWake),
            };
        }
        let probes = layout.probe_cpus.len();
        let mut host_cpu_wake_latency_us = [0.0; MAX_HOST_PROBES];
        for (h, ns) in host_cpu_wake_latency_us
            .iter_mut()
            .zip(&r.host_cpu_wake_latency_ns)
            .take(probes)
        {
            *h = us(*ns);
        }
        TimingRow {
            cycle: r.tick.payload.cycle as f64,
            t: r.tick.payload.time_s,
            participants,
            count,
            e2e_latency_us: layout
                .e2e_from
                .map_or(0.0, |i| us(r.timing[i].e2e_latency_ns)),
            host_wake_latency_us: us(r.host_wake_latency_ns),
            host_cpu_wake_latency_us,
            probes,
            phases: layout.phases,
        }
    }

    /// The values in column order; the first `len` of the array are the row.
    pub fn to_array(&self) -> ([f64; TIMING_MAX_COLUMNS], usize) {
        let mut v = [0.0; TIMING_MAX_COLUMNS];
        v[0] = self.cycle;
        v[1] = self.t;
        let mut i = 2;
        for p in &self.participants[..self.count] {
            v[i..i + 4].copy_from_slice(&[
                p.wake_latency_us,
                p.exec_us,
                p.deadline_miss,
                p.input_missing,
            ]);
            i += 4;
        }
        v[i] = self.e2e_latency_us;
        v[i + 1] = self.host_wake_latency_us;
        i += 2;
        if self.phases {
            for p in &self.participants[..self.count] {
                v[i..i + 3].copy_from_slice(&[p.input_wait_us, p.start_latency_us, p.timer_wake]);
                i += 3;
            }
        }
        v[i..i + self.probes].copy_from_slice(&self.host_cpu_wake_latency_us[..self.probes]);
        (v, i + self.probes)
    }

    /// A row from values in column order for the participants and probes of `layout`.
    pub fn from_slice(v: &[f64], layout: &TimingLayout) -> Option<Self> {
        let count = layout.names.len();
        let probes = layout.probe_cpus.len();
        if v.len() != layout.len() || count > MAX_PARTICIPANTS || probes > MAX_HOST_PROBES {
            return None;
        }
        let mut participants = [ParticipantTimingRow::default(); MAX_PARTICIPANTS];
        let phase_at = 4 + 4 * count;
        for (i, p) in participants.iter_mut().take(count).enumerate() {
            let c = &v[2 + 4 * i..6 + 4 * i];
            *p = ParticipantTimingRow {
                wake_latency_us: c[0],
                exec_us: c[1],
                deadline_miss: c[2],
                input_missing: c[3],
                ..Default::default()
            };
            if layout.phases {
                let f = &v[phase_at + 3 * i..phase_at + 3 * i + 3];
                p.input_wait_us = f[0];
                p.start_latency_us = f[1];
                p.timer_wake = f[2];
            }
        }
        let probe_at = v.len() - probes;
        let mut host_cpu_wake_latency_us = [0.0; MAX_HOST_PROBES];
        host_cpu_wake_latency_us[..probes].copy_from_slice(&v[probe_at..]);
        Some(TimingRow {
            cycle: v[0],
            t: v[1],
            participants,
            count,
            e2e_latency_us: v[2 + 4 * count],
            host_wake_latency_us: v[3 + 4 * count],
            host_cpu_wake_latency_us,
            probes,
            phases: layout.phases,
        })
    }

    /// Wake latency of participant `i` (record order) \[us\].
    pub fn wake_latency_us(&self, i: usize) -> f64 {
        self.participants[i].wake_latency_us
    }

    /// True when participant `i` woke on its own timer in this cycle (its wake latency is a
    /// timer latency); rows of an older sbw count every wake.
    pub fn timer_wake(&self, i: usize) -> bool {
        !self.phases || self.participants[i].timer_wake > 0.0
    }

    /// Execution time of participant `i` \[us\].
    pub fn exec_us(&self, i: usize) -> f64 {
        self.participants[i].exec_us
    }
}

/// timing.csv in memory: the layout and the rows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TimingTable {
    /// The columns.
    pub layout: TimingLayout,
    /// The rows, in cycle order.
    pub rows: Vec<TimingRow>,
}

impl std::ops::Deref for TimingTable {
    type Target = [TimingRow];
    fn deref(&self) -> &[TimingRow] {
        &self.rows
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
        self.write_slice(values, buf);
    }

    /// As [`RowFormatter::write`] for the first `values.len()` (at most N) columns.
    #[inline]
    pub fn write_slice(&mut self, values: &[f64], buf: &mut Vec<u8>) {
        debug_assert!(values.len() <= N);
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
        if pos == 0 {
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
pub fn read_timing_csv(path: &Path) -> anyhow::Result<TimingTable> {
    read_timing_csv_every(path, 1)
}

/// Reads every `stride`-th row of `timing.csv`.
pub fn read_timing_csv_every(path: &Path, stride: usize) -> anyhow::Result<TimingTable> {
    use std::io::BufRead;
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut header = String::new();
    std::io::BufReader::new(file)
        .read_line(&mut header)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let layout = TimingLayout::from_header(&header)
        .with_context(|| format!("{}: not a timing.csv header", path.display()))?;
    let columns = layout.columns();
    let names: Vec<&str> = columns.iter().map(|c| c.0.as_str()).collect();
    let rows = read_rows(path, &names, |v| TimingRow::from_slice(v, &layout), stride)?;
    Ok(TimingTable { layout, rows })
}

#[cfg(test)]
mod tests;
