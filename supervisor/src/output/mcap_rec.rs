//! `recording.mcap`: every bus sample of the run with its publish and receive stamps, the
//! participants' timing records and the fault events, in the MCAP container (opens in
//! Foxglove; read with the `mcap` crate or `mcap` CLI).
//!
//! One channel per topic, JSON-encoded with a JSON schema (self-describing; Foxglove plots
//! any field). Channels: `/tick`, `/driver`, `/sensors`, `/actuators`, `/truth`,
//! `/timing/driver`, `/timing/plant`, `/timing/ecu` (one message per cycle each) and
//! `/faults` (one per fault event). Every message body carries the raw E2E stamp
//! (`stamp.cycle`, `stamp.sequence`, `stamp.publish_time_ns`, `stamp.source`,
//! `stamp.checksum`, `stamp.checksum_ok`), `receive_time_ns` and the simulated time `t`.
//!
//! Message times: `publish_time` = the sample's publish stamp, `log_time` = the
//! supervisor's receive time. Where a stamp is 0 (the in-process mode reads no clocks) the
//! simulated time `t_k` in ns stands in. `log_time` is kept non-decreasing per channel so
//! players stay ordered; the raw stamps are always in the body.
//!
//! Metadata records: `scenario` (name, mode, seed, period, the scenario TOML as run) at the
//! start, `summary` (summary.json) at the end. Chunks are closed every
//! [`MCAP_FLUSH_CYCLES`](super::MCAP_FLUSH_CYCLES) cycles, so a crash loses at most one.

use super::{FaultEvent, RunMeta};
use crate::record::{CycleRecord, PARTICIPANTS};
use anyhow::Context;
use bus_types::{
    ActuatorCommand, DriverCommand, Payload, PlantTruth, Sample, SensorFrame, Stamp, TimingRecord,
};
use mcap::records::MessageHeader;
use mcap::{Channel, Schema, WriteOptions, Writer};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::Arc;

/// Topic names, in channel order.
pub const TOPICS: [&str; 9] = [
    "/tick",
    "/driver",
    "/sensors",
    "/actuators",
    "/truth",
    "/timing/driver",
    "/timing/plant",
    "/timing/ecu",
    "/faults",
];
const TICK: usize = 0;
const DRIVER_CH: usize = 1;
const SENSORS_CH: usize = 2;
const ACTUATORS_CH: usize = 3;
const TRUTH_CH: usize = 4;
const TIMING_CH0: usize = 5;
const FAULTS_CH: usize = 8;

/// A small JSON builder that appends to one reused buffer (no serde tree per message).
#[derive(Default)]
struct Json {
    s: String,
    first: bool,
}

impl Json {
    fn begin(&mut self) {
        self.s.clear();
        self.s.push('{');
        self.first = true;
    }
    fn key(&mut self, k: &str) {
        if !self.first {
            self.s.push(',');
        }
        self.first = false;
        self.s.push('"');
        self.s.push_str(k);
        self.s.push_str("\":");
    }
    fn f(&mut self, k: &str, v: f64) {
        self.key(k);
        if v.is_finite() {
            let _ = write!(self.s, "{v:?}");
        } else {
            self.s.push_str("null"); // JSON has no NaN/inf
        }
    }
    fn u(&mut self, k: &str, v: u64) {
        self.key(k);
        let _ = write!(self.s, "{v}");
    }
    fn b(&mut self, k: &str, v: bool) {
        self.key(k);
        self.s.push_str(if v { "true" } else { "false" });
    }
    fn str(&mut self, k: &str, v: &str) {
        self.key(k);
        self.s
            .push_str(&serde_json::to_string(v).unwrap_or_else(|_| "\"\"".into()));
    }
    fn open(&mut self, k: &str, bracket: char) {
        self.key(k);
        self.s.push(bracket);
        self.first = true;
    }
    fn open_anon(&mut self) {
        if !self.first {
            self.s.push(',');
        }
        self.s.push('{');
        self.first = true;
    }
    fn close(&mut self, bracket: char) {
        self.s.push(bracket);
        self.first = false;
    }
    fn end(&mut self) -> &[u8] {
        self.s.push('}');
        self.s.as_bytes()
    }
}

/// A payload's fields, for the JSON body and the JSON schema.
trait JsonFields {
    /// (name, JSON type) of every field.
    const FIELDS: &'static [(&'static str, &'static str)];
    fn write(&self, j: &mut Json);
}

macro_rules! json_fields {
    ($ty:ty { $($field:ident : $kind:ident),* $(,)? }) => {
        impl JsonFields for $ty {
            const FIELDS: &'static [(&'static str, &'static str)] =
                &[$((stringify!($field), json_fields!(@t $kind))),*];
            fn write(&self, j: &mut Json) {
                $( json_fields!(@w j, $kind, stringify!($field), self.$field); )*
            }
        }
    };
    (@t f) => { "number" };
    (@t u) => { "integer" };
    (@w $j:ident, f, $k:expr, $v:expr) => { $j.f($k, $v) };
    (@w $j:ident, u, $k:expr, $v:expr) => { $j.u($k, $v as u64) };
}

json_fields!(DriverCommand {
    driver_torque_nm: f,
    steer_wheel_angle_target_rad: f,
    speed_target_m_s: f
});
json_fields!(SensorFrame {
    steer_wheel_angle_rad: f,
    steer_wheel_rate_rad_s: f,
    column_torque_nm: f,
    road_wheel_angle_rad: f,
    road_wheel_rate_rad_s: f,
    yaw_rate_rad_s: f,
    lateral_accel_m_s2: f,
    speed_m_s: f,
    aligning_torque_nm: f,
    sw_motor_current_a: f,
    fw_motor_current_a: f,
    valid_mask: u,
    reserved: u,
});
json_fields!(ActuatorCommand {
    sw_motor_voltage_v: f,
    fw_motor_voltage_v: f,
    yaw_rate_ref_rad_s: f,
    steer_wheel_angle_ref_rad: f,
    road_wheel_angle_ref_rad: f,
    afs_correction_rad: f,
    lateral_velocity_est_m_s: f,
    ecu_state: u,
    ecu_mode: u,
    monitor_flags: u,
    reserved: u,
});
json_fields!(PlantTruth {
    time_s: f,
    x_m: f,
    y_m: f,
    psi_rad: f,
    vx_m_s: f,
    vy_m_s: f,
    yaw_rate_rad_s: f,
    ay_m_s2: f,
    roll_rad: f,
    driver_torque_nm: f,
    steer_wheel_angle_rad: f,
    steer_wheel_rate_rad_s: f,
    road_wheel_angle_rad: f,
    sw_motor_torque_nm: f,
    fw_motor_torque_nm: f,
    aligning_torque_nm: f,
    sw_motor_voltage_v: f,
    fw_motor_voltage_v: f,
    status: u,
    bad_state_index: u,
});
json_fields!(TimingRecord {
    cycle: u,
    wake_time_ns: u,
    wake_latency_ns: u,
    exec_ns: u,
    e2e_latency_ns: u,
    participant: u,
    flags: u,
});

/// Fields of the tick body (written by hand: the fault slots are an array).
const TICK_FIELDS: &[(&str, &str)] = &[
    ("cycle", "integer"),
    ("time_s", "number"),
    ("period_ns", "integer"),
    ("release_time_ns", "integer"),
    ("command", "integer"),
    ("active_faults", "integer"),
];
const FAULT_SLOT_FIELDS: &[(&str, &str)] = &[
    ("kind", "integer"),
    ("target", "integer"),
    ("schedule_index", "integer"),
    ("start_cycle", "integer"),
    ("param0", "number"),
    ("param1", "number"),
    ("seed", "integer"),
];
const EVENT_FIELDS: &[(&str, &str)] = &[
    ("cycle", "integer"),
    ("time_s", "number"),
    ("event", "string"),
    ("kind", "string"),
    ("target", "string"),
    ("detail", "string"),
];

fn props(fields: &[(&str, &str)]) -> serde_json::Map<String, serde_json::Value> {
    fields
        .iter()
        .map(|(n, t)| (n.to_string(), serde_json::json!({ "type": t })))
        .collect()
}

/// JSON schema of a stamped sample with `fields`.
fn sample_schema(title: &str, fields: &[(&str, &str)], stamped: bool) -> Vec<u8> {
    let mut p = props(fields);
    p.insert(
        "t".into(),
        serde_json::json!({"type": "number", "description": "simulated time [s]"}),
    );
    if stamped {
        p.insert(
            "stamp".into(),
            serde_json::json!({"type": "object", "properties": props(&[
                ("cycle", "integer"), ("sequence", "integer"), ("publish_time_ns", "integer"),
                ("source", "integer"), ("checksum", "integer"), ("checksum_ok", "boolean")])}),
        );
        p.insert(
            "receive_time_ns".into(),
            serde_json::json!({"type": "integer"}),
        );
    }
    serde_json::to_vec(&serde_json::json!({"title": title, "type": "object", "properties": p}))
        .unwrap_or_default()
}

/// The MCAP writer of one run.
pub struct McapRecorder {
    /// None once finished (or given up after an error).
    writer: Option<Writer<'static, BufWriter<File>>>,
    channels: [u16; TOPICS.len()],
    last_log: [u64; TOPICS.len()],
    /// log_time minus simulated time of the newest tick, to place fault events on the
    /// same time axis as the samples.
    clock_offset_ns: i128,
    json: Json,
}

impl McapRecorder {
    /// Creates the file, its channels and the `scenario` metadata.
    pub fn create(path: &Path, meta: &RunMeta) -> anyhow::Result<McapRecorder> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut writer = WriteOptions::new()
            .profile("sbw-cosim")
            .create(BufWriter::with_capacity(1 << 16, file))
            .with_context(|| format!("cannot write {}", path.display()))?;
        let slot_schema = props(FAULT_SLOT_FIELDS);
        let mut tick_props = props(TICK_FIELDS);
        tick_props.insert("t".into(), serde_json::json!({"type": "number"}));
        tick_props.insert(
            "faults".into(),
            serde_json::json!({"type": "array", "items": {"type": "object", "properties": slot_schema}}),
        );
        tick_props.insert("stamp".into(), serde_json::json!({"type": "object"}));
        let tick_schema = serde_json::to_vec(
            &serde_json::json!({"title": "sbw::Tick", "type": "object", "properties": tick_props}),
        )?;
        let schemas: [(String, Vec<u8>); TOPICS.len()] = [
            ("sbw::Tick".into(), tick_schema),
            (
                DriverCommand::TYPE_NAME.into(),
                sample_schema(DriverCommand::TYPE_NAME, DriverCommand::FIELDS, true),
            ),
            (
                SensorFrame::TYPE_NAME.into(),
                sample_schema(SensorFrame::TYPE_NAME, SensorFrame::FIELDS, true),
            ),
            (
                ActuatorCommand::TYPE_NAME.into(),
                sample_schema(ActuatorCommand::TYPE_NAME, ActuatorCommand::FIELDS, true),
            ),
            (
                PlantTruth::TYPE_NAME.into(),
                sample_schema(PlantTruth::TYPE_NAME, PlantTruth::FIELDS, true),
            ),
            (
                TimingRecord::TYPE_NAME.into(),
                sample_schema(TimingRecord::TYPE_NAME, TimingRecord::FIELDS, false),
            ),
            (
                TimingRecord::TYPE_NAME.into(),
                sample_schema(TimingRecord::TYPE_NAME, TimingRecord::FIELDS, false),
            ),
            (
                TimingRecord::TYPE_NAME.into(),
                sample_schema(TimingRecord::TYPE_NAME, TimingRecord::FIELDS, false),
            ),
            (
                "sbw::FaultEvent".into(),
                sample_schema("sbw::FaultEvent", EVENT_FIELDS, false),
            ),
        ];
        let mut channels = [0u16; TOPICS.len()];
        for (i, (topic, (name, data))) in TOPICS.iter().zip(schemas).enumerate() {
            let schema = Arc::new(Schema {
                name,
                encoding: "jsonschema".into(),
                data: Cow::Owned(data),
            });
            channels[i] = writer.add_channel(&Channel {
                topic: topic.to_string(),
                schema: Some(schema),
                message_encoding: "json".into(),
                metadata: BTreeMap::new(),
            })?;
        }
        let mut md = BTreeMap::new();
        md.insert("name".to_string(), meta.scenario_name.clone());
        md.insert("mode".to_string(), meta.mode.clone());
        md.insert("seed".to_string(), meta.seed.to_string());
        md.insert("period_us".to_string(), meta.period_us.to_string());
        md.insert("duration_s".to_string(), meta.duration_s.to_string());
        md.insert("scenario_toml".to_string(), meta.scenario_toml.clone());
        md.insert(
            "sbw_version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        );
        writer.write_metadata(&mcap::records::Metadata {
            name: "scenario".into(),
            metadata: md,
        })?;
        writer.flush()?;
        Ok(McapRecorder {
            writer: Some(writer),
            channels,
            last_log: [0; TOPICS.len()],
            clock_offset_ns: 0,
            json: Json::default(),
        })
    }

    fn emit(
        &mut self,
        ch: usize,
        sequence: u64,
        log_time: u64,
        publish_time: u64,
    ) -> anyhow::Result<()> {
        let log_time = log_time.max(self.last_log[ch]);
        self.last_log[ch] = log_time;
        let header = MessageHeader {
            channel_id: self.channels[ch],
            sequence: sequence as u32,
            log_time,
            publish_time,
        };
        let body = self.json.end();
        let w = self.writer.as_mut().context("recording already closed")?;
        w.write_to_known_channel(&header, body)?;
        Ok(())
    }

    fn stamp_json(j: &mut Json, s: &Stamp, checksum_ok: bool) {
        j.open("stamp", '{');
        j.u("cycle", s.cycle);
        j.u("sequence", s.sequence);
        j.u("publish_time_ns", s.publish_time_ns);
        j.u("source", s.source as u64);
        j.u("checksum", s.checksum as u64);
        j.b("checksum_ok", checksum_ok);
        j.close('}');
    }

    fn write_sample<T: Payload + JsonFields>(
        &mut self,
        ch: usize,
        s: &Sample<T>,
        receive_time_ns: u64,
        t: f64,
        sim_ns: u64,
    ) -> anyhow::Result<()> {
        let publish = nonzero_or(s.stamp.publish_time_ns, sim_ns);
        let log = nonzero_or(receive_time_ns, publish);
        let j = &mut self.json;
        j.begin();
        j.f("t", t);
        Self::stamp_json(j, &s.stamp, s.checksum_ok());
        j.u("receive_time_ns", receive_time_ns);
        s.payload.write(j);
        self.emit(ch, s.stamp.sequence, log, publish)
    }

    /// Writes the samples and timing records of one cycle.
    pub fn write_cycle(&mut self, r: &CycleRecord, meta: &RunMeta) -> anyhow::Result<()> {
        let tick = &r.tick.payload;
        let t = tick.time_s;
        let sim_ns = tick.cycle.saturating_mul(meta.period_ns());
        // The tick: published by the supervisor at (about) its release time.
        let tick_pub = nonzero_or(
            r.tick.stamp.publish_time_ns,
            nonzero_or(tick.release_time_ns, sim_ns),
        );
        self.clock_offset_ns = tick_pub as i128 - sim_ns as i128;
        {
            let j = &mut self.json;
            j.begin();
            j.f("t", t);
            Self::stamp_json(j, &r.tick.stamp, r.tick.checksum_ok());
            j.u("cycle", tick.cycle);
            j.f("time_s", tick.time_s);
            j.u("period_ns", tick.period_ns);
            j.u("release_time_ns", tick.release_time_ns);
            j.u("command", tick.command as u64);
            j.u("active_faults", tick.active_faults as u64);
            j.open("faults", '[');
            for f in tick.faults() {
                j.open_anon();
                j.u("kind", f.kind as u64);
                j.u("target", f.target as u64);
                j.u("schedule_index", f.schedule_index as u64);
                j.u("start_cycle", f.start_cycle);
                j.f("param0", f.param0);
                j.f("param1", f.param1);
                j.u("seed", f.seed);
                j.close('}');
            }
            j.close(']');
        }
        self.emit(TICK, r.tick.stamp.sequence, tick_pub, tick_pub)?;
        self.write_sample(
            DRIVER_CH,
            &r.driver.sample,
            r.driver.receive_time_ns,
            t,
            sim_ns,
        )?;
        self.write_sample(
            SENSORS_CH,
            &r.sensors.sample,
            r.sensors.receive_time_ns,
            t,
            sim_ns,
        )?;
        self.write_sample(
            ACTUATORS_CH,
            &r.actuators.sample,
            r.actuators.receive_time_ns,
            t,
            sim_ns,
        )?;
        self.write_sample(
            TRUTH_CH,
            &r.truth.sample,
            r.truth.receive_time_ns,
            t,
            sim_ns,
        )?;
        for (i, _) in PARTICIPANTS.iter().enumerate() {
            let rec = &r.timing[i];
            let done = if rec.wake_time_ns != 0 {
                rec.wake_time_ns.saturating_add(rec.exec_ns)
            } else {
                sim_ns
            };
            let j = &mut self.json;
            j.begin();
            j.f("t", t);
            rec.write(j);
            self.emit(TIMING_CH0 + i, tick.cycle, done, done)?;
        }
        Ok(())
    }

    /// Writes one fault event.
    pub fn write_event(&mut self, ev: &FaultEvent, meta: &RunMeta) -> anyhow::Result<()> {
        let sim_ns = ev.cycle.saturating_mul(meta.period_ns()) as i128;
        let log = (sim_ns + self.clock_offset_ns).clamp(0, u64::MAX as i128) as u64;
        let j = &mut self.json;
        j.begin();
        j.f("t", ev.time_s);
        j.u("cycle", ev.cycle);
        j.f("time_s", ev.time_s);
        j.str("event", &ev.event);
        j.str("kind", &ev.kind);
        j.str("target", &ev.target);
        j.str("detail", &ev.detail);
        self.emit(FAULTS_CH, ev.cycle, log, log)
    }

    /// Closes the current chunk and flushes it to the file.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.writer
            .as_mut()
            .context("recording already closed")?
            .flush()?;
        Ok(())
    }

    /// Adds the `summary` metadata and writes the summary section and footer.
    pub fn finish(&mut self, summary: &serde_json::Value) -> anyhow::Result<()> {
        let mut md = BTreeMap::new();
        md.insert("summary_json".to_string(), serde_json::to_string(summary)?);
        let w = self.writer.as_mut().context("recording already closed")?;
        w.write_metadata(&mcap::records::Metadata {
            name: "summary".into(),
            metadata: md,
        })?;
        w.finish()?;
        self.writer = None;
        Ok(())
    }
}

impl Drop for McapRecorder {
    fn drop(&mut self) {
        // Not finished (the run ended without a summary): close the file properly. The mcap
        // writer's own Drop unwraps its I/O result, so a writer whose finish failed (disk
        // full) is leaked instead of allowed to panic.
        if let Some(mut w) = self.writer.take() {
            if w.finish().is_err() {
                std::mem::forget(w);
            }
        }
    }
}

fn nonzero_or(v: u64, fallback: u64) -> u64 {
    if v != 0 {
        v
    } else {
        fallback
    }
}
