//! `recording.mcap`: every bus sample of the run with its publish and receive stamps, the
//! participants' timing records and the fault events, in the MCAP container (opens in
//! Foxglove; read with the `mcap` crate or `mcap` CLI).
//!
//! One channel per topic, `cdr`-encoded (little-endian XCDR1, as ROS 2) with a `ros2msg`
//! schema: Foxglove decodes it natively and plots any field, and a binary body is a memcpy
//! per field where JSON text formatting was the recorder's largest cost.
//! [`decode_cdr`] turns a message back into JSON for scripts and tests; `decode_sample` and
//! `decode_tick` back into the samples themselves, bit for bit (`sbw replay`), generated from
//! the same field tables as the encoder. The `mcap` and `mcap-ros2-support` Python packages
//! decode every channel (tests/tests/mcap_thirdparty.rs). Channels: `/tick`, `/driver`, `/sensors`, `/actuators`, `/truth`,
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
//! start, `summary` (summary.json) at the end. Chunks are closed every [`MCAP_FLUSH_CYCLES`]
//! cycles in real time ([`MCAP_FLUSH_CYCLES_FAST`] otherwise), so a crash loses at most
//! one. Real-time runs LZ4-compress their chunks (the writer has a millisecond per
//! cycle); the lockstep and in-process modes store them uncompressed: LZ4 at ~400 MB/s took
//! longer than the whole simulation of such a run, for a file about 2.5x smaller. A run
//! longer than [`LONG_RUN_S`] is compressed in every mode: there the disk is what runs out
//! (1.3 MB per simulated second uncompressed). Written
//! with [`McapFile`](super::mcap_write::McapFile), read back by any MCAP reader. The
//! recorder's writer thread drives it through the `Artifact` trait (`artifact.rs`).

use super::artifact::{Artifact, Cycle, FlushPoint};
use super::mcap_write::{ChunkCompression, McapFile};
use super::{RecorderOptions, LONG_RUN_S, MCAP_FLUSH_CYCLES, MCAP_FLUSH_CYCLES_FAST};
use crate::mode::Mode;
use crate::record::{CycleRecord, Received};
use crate::rows::{FaultEvent, RunMeta};
use anyhow::Context;
use bus_types::{
    ActuatorCommand, DriverCommand, Payload, PlantTruth, Sample, SensorFrame, Stamp, Tick,
    TimingRecord,
};
use std::collections::BTreeMap;
use std::fs::File;
use std::path::Path;

/// The channels every run has first, in channel order; then come `/timing/<participant>` in
/// record order, `/<shadow>/actuators` for each shadow ECU, the redundant system's channels
/// ([`REDUNDANT_TOPICS`]) in a redundant run, and `/faults` last ([`topics`]).
pub const SAMPLE_TOPICS: [&str; 5] = ["/tick", "/driver", "/sensors", "/actuators", "/truth"];
const TICK: usize = 0;
const DRIVER_CH: usize = 1;
const SENSORS_CH: usize = 2;
const ACTUATORS_CH: usize = 3;
const TRUTH_CH: usize = 4;
const TIMING_CH0: usize = 5;
/// A redundant run's channels beside the single-channel ones: channel B's frames, each
/// channel's command and cross-link (`/sensors` holds channel A's frame and `/actuators` the
/// arbitrated command).
pub const REDUNDANT_TOPICS: [&str; 5] = [
    "/b/sensors",
    "/ecu_a/actuators",
    "/ecu_b/actuators",
    "/ecu_a/xlink",
    "/ecu_b/xlink",
];

/// Every channel of a run's recording, in channel order (for the built-in participants:
/// `/tick`, `/driver`, `/sensors`, `/actuators`, `/truth`, `/timing/driver`,
/// `/timing/plant`, `/timing/ecu`, `/faults`).
pub fn topics(meta: &RunMeta) -> Vec<String> {
    let mut t: Vec<String> = SAMPLE_TOPICS.iter().map(|s| s.to_string()).collect();
    t.extend(
        meta.timing_layout
            .names
            .iter()
            .map(|n| format!("/timing/{n}")),
    );
    t.extend(
        meta.signal_layout
            .shadows
            .iter()
            .map(|n| format!("/{n}/actuators")),
    );
    if meta.signal_layout.redundant {
        t.extend(REDUNDANT_TOPICS.iter().map(|s| s.to_string()));
    }
    t.push("/faults".into());
    t
}

/// ros2msg names of the nested types, as referenced in the schemas.
const STAMP_TYPE: &str = "sbw/Stamp";
const FAULT_SLOT_TYPE: &str = "sbw/FaultSlot";
/// The separator between nested definitions in a ros2msg schema.
const MSG_SEPARATOR: &str =
    "================================================================================";

/// A CDR (XCDR1, little endian) message written straight into the open MCAP chunk (no
/// body buffer copied in afterwards). Every primitive is aligned to its own size, counted
/// from the end of the 4-byte encapsulation header, as ROS 2 / Foxglove readers expect.
pub(crate) struct Cdr<'a> {
    b: &'a mut Vec<u8>,
    /// Offset in `b` of the end of the encapsulation header.
    base: usize,
}

impl<'a> Cdr<'a> {
    /// Starts a message at the end of `b` with its encapsulation header (CDR_LE, options 0).
    fn begin(b: &'a mut Vec<u8>) -> Self {
        b.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
        let base = b.len();
        Cdr { b, base }
    }
    #[inline]
    fn align(&mut self, n: usize) {
        let pad = (n - (self.b.len() - self.base) % n) % n;
        // At most 7 bytes: pushes, not a memset call.
        for _ in 0..pad {
            self.b.push(0);
        }
    }
    #[inline]
    fn f(&mut self, v: f64) {
        self.align(8);
        self.b.extend_from_slice(&v.to_le_bytes());
    }
    #[inline]
    fn u64(&mut self, v: u64) {
        self.align(8);
        self.b.extend_from_slice(&v.to_le_bytes());
    }
    #[inline]
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.b.extend_from_slice(&v.to_le_bytes());
    }
    fn bool(&mut self, v: bool) {
        self.b.push(v as u8);
    }
    /// CDR string: length including the terminating NUL, bytes, NUL.
    fn str(&mut self, v: &str) {
        self.u32(v.len() as u32 + 1);
        self.b.extend_from_slice(v.as_bytes());
        self.b.push(0);
    }
}

/// A payload's fields, for the CDR body, the ros2msg schema and the typed reader (one table
/// per payload, so the schema, the encoder and `sbw replay`'s decoder cannot disagree).
pub(crate) trait CdrFields: Sized + Default {
    /// (name, ros2msg type) of every field, in wire order.
    const FIELDS: &'static [(&'static str, &'static str)];
    fn write(&self, c: &mut Cdr<'_>);
    fn read(c: &mut CdrIn<'_>) -> Result<Self, CdrError>;
}

macro_rules! cdr_fields {
    ($ty:ty { $($field:ident : $kind:ident),* $(,)? }) => {
        impl CdrFields for $ty {
            const FIELDS: &'static [(&'static str, &'static str)] =
                &[$((stringify!($field), cdr_fields!(@t $kind))),*];
            fn write(&self, c: &mut Cdr<'_>) {
                $( cdr_fields!(@w c, $kind, self.$field); )*
            }
            fn read(c: &mut CdrIn<'_>) -> Result<Self, CdrError> {
                let mut v = Self::default();
                $( v.$field = c.$kind()?; )*
                Ok(v)
            }
        }
    };
    (@t f) => { "float64" };
    (@t u32) => { "uint32" };
    (@t u64) => { "uint64" };
    (@w $c:ident, f, $v:expr) => { $c.f($v) };
    (@w $c:ident, u32, $v:expr) => { $c.u32($v) };
    (@w $c:ident, u64, $v:expr) => { $c.u64($v) };
}

/// Why a message body of the recording could not be read back.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// Not the encapsulation header the recorder writes (CDR little endian).
    #[error("not a little-endian CDR message")]
    Header,
    /// The body ends before its last field.
    #[error("CDR message too short: {needed} bytes needed at offset {at}, {len} present")]
    Short {
        at: usize,
        needed: usize,
        len: usize,
    },
    /// A sequence longer than the type allows.
    #[error("{what}: {n} entries, at most {max}")]
    TooMany {
        what: &'static str,
        n: usize,
        max: usize,
    },
}

/// Reads the fields of a message the [`Cdr`] writer wrote, in the same order and alignment.
pub(crate) struct CdrIn<'a> {
    d: &'a [u8],
    pos: usize,
}

impl<'a> CdrIn<'a> {
    /// Starts after the encapsulation header, which must be CDR_LE.
    pub(crate) fn begin(d: &'a [u8]) -> Result<Self, CdrError> {
        if d.len() < 4 || d[..2] != [0x00, 0x01] {
            return Err(CdrError::Header);
        }
        Ok(Self { d, pos: 4 })
    }
    #[inline]
    fn take<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        // Alignment counts from the end of the encapsulation header, as the writer's.
        let at = self.pos + (N - (self.pos - 4) % N) % N;
        let b = self.d.get(at..at + N).ok_or(CdrError::Short {
            at,
            needed: N,
            len: self.d.len(),
        })?;
        self.pos = at + N;
        let mut out = [0u8; N];
        out.copy_from_slice(b);
        Ok(out)
    }
    #[inline]
    pub(crate) fn f(&mut self) -> Result<f64, CdrError> {
        self.take::<8>().map(f64::from_le_bytes)
    }
    #[inline]
    pub(crate) fn u64(&mut self) -> Result<u64, CdrError> {
        self.take::<8>().map(u64::from_le_bytes)
    }
    #[inline]
    pub(crate) fn u32(&mut self) -> Result<u32, CdrError> {
        self.take::<4>().map(u32::from_le_bytes)
    }
    #[inline]
    fn bool(&mut self) -> Result<bool, CdrError> {
        self.take::<1>().map(|b| b[0] != 0)
    }
    /// The stamp as [`McapRecorder::stamp_cdr`] writes it, and the recorded `checksum_ok`.
    fn stamp(&mut self) -> Result<(Stamp, bool), CdrError> {
        let s = Stamp {
            cycle: self.u64()?,
            sequence: self.u64()?,
            publish_time_ns: self.u64()?,
            source: self.u32()?,
            checksum: self.u32()?,
        };
        Ok((s, self.bool()?))
    }
}

/// A sample read back from its channel: the sample exactly as recorded (stamp and payload,
/// bit for bit), the simulated time `t` and the supervisor's receive time.
#[derive(Debug, Clone, Copy)]
pub struct DecodedSample<T: Payload> {
    /// The body's `t` \[s\].
    pub t: f64,
    /// The sample as it was on the bus.
    pub sample: Sample<T>,
    /// The recorder's `receive_time_ns` (0 where not measured).
    pub receive_time_ns: u64,
    /// The recorder's `stamp.checksum_ok`.
    pub checksum_ok: bool,
}

/// Decodes a message of `/driver`, `/sensors`, `/actuators`, `/truth` (and the redundant and
/// shadow channels of the same types) back into its sample.
pub(crate) fn decode_sample<T: Payload + CdrFields>(
    data: &[u8],
) -> Result<DecodedSample<T>, CdrError> {
    let mut c = CdrIn::begin(data)?;
    let t = c.f()?;
    let (stamp, checksum_ok) = c.stamp()?;
    let receive_time_ns = c.u64()?;
    let payload = T::read(&mut c)?;
    Ok(DecodedSample {
        t,
        sample: Sample { stamp, payload },
        receive_time_ns,
        checksum_ok,
    })
}

/// Decodes a `/tick` message back into the tick sample (the fault slots after the active
/// ones are zero, as the supervisor fills them).
pub(crate) fn decode_tick(data: &[u8]) -> Result<bus_types::TickSample, CdrError> {
    let mut c = CdrIn::begin(data)?;
    let _t = c.f()?;
    let (stamp, _) = c.stamp()?;
    let mut tick = Tick {
        cycle: c.u64()?,
        time_s: c.f()?,
        period_ns: c.u64()?,
        release_time_ns: c.u64()?,
        command: c.u32()?,
        active_faults: c.u32()?,
        ..Default::default()
    };
    let n = c.u32()? as usize;
    if n > tick.faults.len() {
        return Err(CdrError::TooMany {
            what: "tick fault slots",
            n,
            max: tick.faults.len(),
        });
    }
    for slot in tick.faults.iter_mut().take(n) {
        *slot = bus_types::FaultSlot::read(&mut c)?;
    }
    Ok(Sample {
        stamp,
        payload: tick,
    })
}

cdr_fields!(DriverCommand {
    driver_torque_nm: f,
    steer_wheel_angle_target_rad: f,
    speed_target_m_s: f
});
cdr_fields!(SensorFrame {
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
    valid_mask: u32,
    actuator_status: u32,
});
cdr_fields!(bus_types::CrossLink {
    steer_wheel_angle_rad: f,
    steer_wheel_rate_rad_s: f,
    column_torque_nm: f,
    road_wheel_angle_rad: f,
    road_wheel_rate_rad_s: f,
    yaw_rate_rad_s: f,
    lateral_accel_m_s2: f,
    speed_m_s: f,
    fw_voltage_computed_v: f,
    fw_voltage_applied_v: f,
    sw_voltage_computed_v: f,
    road_wheel_angle_ref_rad: f,
    steer_wheel_angle_ref_rad: f,
    reserved_f: f,
    valid_mask: u32,
    suspect_mask: u32,
    role: u32,
    partner_findings: u32,
});
cdr_fields!(ActuatorCommand {
    sw_motor_voltage_v: f,
    fw_motor_voltage_v: f,
    yaw_rate_ref_rad_s: f,
    steer_wheel_angle_ref_rad: f,
    road_wheel_angle_ref_rad: f,
    afs_correction_rad: f,
    lateral_velocity_est_m_s: f,
    ecu_state: u32,
    ecu_mode: u32,
    monitor_flags: u32,
    channel_status: u32,
});
cdr_fields!(PlantTruth {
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
    status: u32,
    bad_state_index: u32,
});
cdr_fields!(TimingRecord {
    cycle: u64,
    wake_time_ns: u64,
    wake_latency_ns: u64,
    exec_ns: u64,
    e2e_latency_ns: u64,
    input_wait_ns: u64,
    start_latency_ns: u64,
    participant: u32,
    flags: u32,
});
cdr_fields!(bus_types::FaultSlot {
    kind: u32,
    target: u32,
    schedule_index: u32,
    channel: u32,
    start_cycle: u64,
    param0: f,
    param1: f,
    seed: u64,
});

const STAMP_FIELDS: &[(&str, &str)] = &[
    ("cycle", "uint64"),
    ("sequence", "uint64"),
    ("publish_time_ns", "uint64"),
    ("source", "uint32"),
    ("checksum", "uint32"),
    ("checksum_ok", "bool"),
];
/// Fields of the tick body after `t` and `stamp` (the fault slots are a sequence).
const TICK_FIELDS: &[(&str, &str)] = &[
    ("cycle", "uint64"),
    ("time_s", "float64"),
    ("period_ns", "uint64"),
    ("release_time_ns", "uint64"),
    ("command", "uint32"),
    ("active_faults", "uint32"),
];
const EVENT_FIELDS: &[(&str, &str)] = &[
    ("cycle", "uint64"),
    ("time_s", "float64"),
    ("event", "string"),
    ("kind", "string"),
    ("target", "string"),
    ("detail", "string"),
];

fn push_fields(s: &mut String, fields: &[(&str, &str)]) {
    for (name, ty) in fields {
        s.push_str(ty);
        s.push(' ');
        s.push_str(name);
        s.push('\n');
    }
}

fn push_nested(s: &mut String, name: &str, fields: &[(&str, &str)]) {
    s.push_str(MSG_SEPARATOR);
    s.push_str("\nMSG: ");
    s.push_str(name);
    s.push('\n');
    push_fields(s, fields);
}

/// ros2msg schema of a message: `float64 t`, for stamped samples the stamp and
/// `receive_time_ns`, then `fields`; nested definitions follow.
fn sample_schema(fields: &[(&str, &str)], stamped: bool) -> Vec<u8> {
    let mut s = String::from("# simulated time [s]\nfloat64 t\n");
    if stamped {
        s.push_str(STAMP_TYPE);
        s.push_str(" stamp\nuint64 receive_time_ns\n");
    }
    push_fields(&mut s, fields);
    if stamped {
        push_nested(&mut s, STAMP_TYPE, STAMP_FIELDS);
    }
    s.into_bytes()
}

fn tick_schema() -> Vec<u8> {
    let mut s = format!("# simulated time [s]\nfloat64 t\n{STAMP_TYPE} stamp\n");
    push_fields(&mut s, TICK_FIELDS);
    s.push_str(FAULT_SLOT_TYPE);
    s.push_str("[] faults\n");
    push_nested(&mut s, STAMP_TYPE, STAMP_FIELDS);
    push_nested(&mut s, FAULT_SLOT_TYPE, bus_types::FaultSlot::FIELDS);
    s.into_bytes()
}

/// ros2msg schema name of a payload type (`sbw::PlantTruth` -> `sbw/PlantTruth`).
fn schema_name(type_name: &str) -> String {
    type_name.replace("::", "/")
}

/// The MCAP writer of one run.
pub struct McapRecorder {
    /// None once finished (or given up after an error).
    writer: Option<McapFile>,
    channels: Vec<u16>,
    last_log: Vec<u64>,
    /// First `/timing/<participant>` channel.
    timing_ch0: usize,
    /// First shadow ECU channel.
    shadow_ch0: usize,
    /// The `/faults` channel.
    faults_ch: usize,
    n_timing: usize,
    n_shadows: usize,
    /// First of the [`REDUNDANT_TOPICS`] channels, in a redundant run.
    redundant_ch0: Option<usize>,
    /// log_time minus simulated time of the newest tick, to place fault events on the
    /// same time axis as the samples.
    clock_offset_ns: i128,
    /// Cycles written since the chunk was last closed.
    since_flush: u64,
    /// The chunk is closed every this many cycles ([`MCAP_FLUSH_CYCLES`] in real time,
    /// [`MCAP_FLUSH_CYCLES_FAST`] otherwise).
    flush_cycles: u64,
}

impl McapRecorder {
    /// Creates the file, its channels and the `scenario` metadata.
    fn open(path: &Path, meta: &RunMeta) -> anyhow::Result<McapRecorder> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        // LZ4 where there is time for it (see the module doc); zstd, the crate's default,
        // cost more CPU than all the step code of a run on a 2-core machine.
        let compression = if meta.mode == Mode::Realtime || meta.duration_s > LONG_RUN_S {
            ChunkCompression::Lz4
        } else {
            ChunkCompression::None
        };
        let mut writer = McapFile::create(file, "sbw-cosim", compression)
            .with_context(|| format!("cannot write {}", path.display()))?;
        // One chunk of the fast modes: about 1.1 kB of records per cycle.
        writer.reserve_chunk(MCAP_FLUSH_CYCLES_FAST as usize * 1280);
        let timing = || {
            (
                schema_name(TimingRecord::TYPE_NAME),
                sample_schema(TimingRecord::FIELDS, false),
            )
        };
        let topics = topics(meta);
        let n_timing = meta.timing_layout.names.len();
        let n_shadows = meta.signal_layout.shadows.len();
        let mut schemas: Vec<(String, Vec<u8>)> = vec![
            (schema_name(Tick::TYPE_NAME), tick_schema()),
            (
                schema_name(DriverCommand::TYPE_NAME),
                sample_schema(DriverCommand::FIELDS, true),
            ),
            (
                schema_name(SensorFrame::TYPE_NAME),
                sample_schema(SensorFrame::FIELDS, true),
            ),
            (
                schema_name(ActuatorCommand::TYPE_NAME),
                sample_schema(ActuatorCommand::FIELDS, true),
            ),
            (
                schema_name(PlantTruth::TYPE_NAME),
                sample_schema(PlantTruth::FIELDS, true),
            ),
        ];
        schemas.extend((0..n_timing).map(|_| timing()));
        schemas.extend((0..n_shadows).map(|_| {
            (
                schema_name(ActuatorCommand::TYPE_NAME),
                sample_schema(ActuatorCommand::FIELDS, true),
            )
        }));
        let redundant = meta.signal_layout.redundant;
        if redundant {
            let act = || {
                (
                    schema_name(ActuatorCommand::TYPE_NAME),
                    sample_schema(ActuatorCommand::FIELDS, true),
                )
            };
            let link = || {
                (
                    schema_name(bus_types::CrossLink::TYPE_NAME),
                    sample_schema(bus_types::CrossLink::FIELDS, true),
                )
            };
            schemas.push((
                schema_name(SensorFrame::TYPE_NAME),
                sample_schema(SensorFrame::FIELDS, true),
            ));
            schemas.extend([act(), act(), link(), link()]);
        }
        let n_redundant = if redundant { REDUNDANT_TOPICS.len() } else { 0 };
        schemas.push(("sbw/FaultEvent".into(), sample_schema(EVENT_FIELDS, false)));
        let mut channels = vec![0u16; topics.len()];
        // One schema per distinct type (the timing channels share theirs).
        let mut schema_ids: Vec<(String, u16)> = Vec::new();
        for (i, (topic, (name, data))) in topics.iter().zip(schemas).enumerate() {
            let id = match schema_ids.iter().find(|(n, _)| *n == name) {
                Some((_, id)) => *id,
                None => {
                    let id = writer.add_schema(&name, "ros2msg", &data)?;
                    schema_ids.push((name, id));
                    id
                }
            };
            channels[i] = writer.add_channel(id, topic, "cdr")?;
        }
        let mut md = BTreeMap::new();
        md.insert("name".to_string(), meta.scenario_name.clone());
        md.insert("mode".to_string(), meta.mode.name().to_string());
        md.insert("seed".to_string(), meta.seed.to_string());
        md.insert("period_us".to_string(), meta.period_us.to_string());
        md.insert("duration_s".to_string(), meta.duration_s.to_string());
        md.insert("scenario_toml".to_string(), meta.scenario_toml.clone());
        md.insert(
            "sbw_version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        );
        let md: Vec<(String, String)> = md.into_iter().collect();
        writer.metadata("scenario", &md)?;
        writer.flush()?;
        Ok(McapRecorder {
            writer: Some(writer),
            last_log: vec![0; channels.len()],
            timing_ch0: TIMING_CH0,
            shadow_ch0: TIMING_CH0 + n_timing,
            faults_ch: TIMING_CH0 + n_timing + n_shadows + n_redundant,
            n_timing,
            n_shadows,
            redundant_ch0: redundant.then_some(TIMING_CH0 + n_timing + n_shadows),
            channels,
            clock_offset_ns: 0,
            since_flush: 0,
            flush_cycles: if meta.mode == Mode::Realtime {
                MCAP_FLUSH_CYCLES
            } else {
                MCAP_FLUSH_CYCLES_FAST
            },
        })
    }

    /// Appends one message of channel `ch` whose CDR body `body` writes.
    #[inline]
    fn emit(
        &mut self,
        ch: usize,
        sequence: u64,
        log_time: u64,
        publish_time: u64,
        body: impl FnOnce(&mut Cdr<'_>),
    ) -> anyhow::Result<()> {
        let log_time = log_time.max(self.last_log[ch]);
        self.last_log[ch] = log_time;
        let w = self.writer.as_mut().context("recording already closed")?;
        w.message_with(
            self.channels[ch],
            sequence as u32,
            log_time,
            publish_time,
            |b| body(&mut Cdr::begin(b)),
        );
        Ok(())
    }

    fn stamp_cdr(c: &mut Cdr<'_>, s: &Stamp, checksum_ok: bool) {
        c.u64(s.cycle);
        c.u64(s.sequence);
        c.u64(s.publish_time_ns);
        c.u32(s.source);
        c.u32(s.checksum);
        c.bool(checksum_ok);
    }

    fn write_sample<T: Payload + CdrFields>(
        &mut self,
        ch: usize,
        r: &Received<Sample<T>>,
        t: f64,
        sim_ns: u64,
    ) -> anyhow::Result<()> {
        let (s, receive_time_ns) = (&r.sample, r.receive_time_ns);
        let publish = nonzero_or(s.stamp.publish_time_ns, sim_ns);
        let log = nonzero_or(receive_time_ns, publish);
        self.emit(ch, s.stamp.sequence, log, publish, |c| {
            Self::sample_body(c, t, r);
        })
    }

    /// The body of a sample's message: `t`, the stamp, `receive_time_ns`, the payload.
    #[inline]
    fn sample_body<T: Payload + CdrFields>(c: &mut Cdr<'_>, t: f64, r: &Received<Sample<T>>) {
        c.f(t);
        Self::stamp_cdr(c, &r.sample.stamp, r.checksum_ok);
        c.u64(r.receive_time_ns);
        r.sample.payload.write(c);
    }

    /// The body of a tick's message: `t`, the stamp, the tick's fields, its active faults.
    #[inline]
    fn tick_body(c: &mut Cdr<'_>, t: f64, s: &bus_types::TickSample) {
        let tick = &s.payload;
        c.f(t);
        // The supervisor's own tick, sealed where it was recorded.
        Self::stamp_cdr(c, &s.stamp, true);
        c.u64(tick.cycle);
        c.f(tick.time_s);
        c.u64(tick.period_ns);
        c.u64(tick.release_time_ns);
        c.u32(tick.command);
        c.u32(tick.active_faults);
        let faults = tick.faults();
        c.u32(faults.len() as u32);
        for f in faults {
            f.write(c);
        }
    }

    /// Writes the samples and timing records of one cycle.
    fn cycle(&mut self, r: &CycleRecord, meta: &RunMeta) -> anyhow::Result<()> {
        let tick = &r.tick.payload;
        let t = tick.time_s;
        let sim_ns = tick.cycle.saturating_mul(meta.period_ns());
        // The tick: published by the supervisor at (about) its release time.
        let tick_pub = nonzero_or(
            r.tick.stamp.publish_time_ns,
            nonzero_or(tick.release_time_ns, sim_ns),
        );
        self.clock_offset_ns = tick_pub as i128 - sim_ns as i128;
        self.emit(TICK, r.tick.stamp.sequence, tick_pub, tick_pub, |c| {
            Self::tick_body(c, t, &r.tick);
        })?;
        self.write_sample(DRIVER_CH, &r.driver, t, sim_ns)?;
        self.write_sample(SENSORS_CH, &r.sensors, t, sim_ns)?;
        self.write_sample(ACTUATORS_CH, &r.actuators, t, sim_ns)?;
        self.write_sample(TRUTH_CH, &r.truth, t, sim_ns)?;
        for i in 0..self.n_shadows {
            self.write_sample(self.shadow_ch0 + i, &r.shadows[i], t, sim_ns)?;
        }
        if let Some(ch) = self.redundant_ch0 {
            let red = &r.redundancy;
            self.write_sample(ch, &red.sensors_b, t, sim_ns)?;
            self.write_sample(ch + 1, &red.commands[0], t, sim_ns)?;
            self.write_sample(ch + 2, &red.commands[1], t, sim_ns)?;
            self.write_sample(ch + 3, &red.cross_links[0], t, sim_ns)?;
            self.write_sample(ch + 4, &red.cross_links[1], t, sim_ns)?;
        }
        for i in 0..self.n_timing {
            let rec = &r.timing[i];
            let done = if rec.wake_time_ns != 0 {
                rec.wake_time_ns.saturating_add(rec.exec_ns)
            } else {
                sim_ns
            };
            self.emit(self.timing_ch0 + i, tick.cycle, done, done, |c| {
                c.f(t);
                rec.write(c);
            })?;
        }
        Ok(())
    }

    /// Writes one fault event.
    fn event(&mut self, ev: &FaultEvent, meta: &RunMeta) -> anyhow::Result<()> {
        let sim_ns = ev.cycle.saturating_mul(meta.period_ns()) as i128;
        let log = (sim_ns + self.clock_offset_ns).clamp(0, u64::MAX as i128) as u64;
        self.emit(self.faults_ch, ev.cycle, log, log, |c| {
            c.f(ev.time_s);
            c.u64(ev.cycle);
            c.f(ev.time_s);
            c.str(&ev.event);
            c.str(&ev.kind);
            c.str(&ev.target);
            c.str(&ev.detail);
        })
    }

    /// Closes the current chunk and flushes it to the file.
    fn close_chunk(&mut self) -> anyhow::Result<()> {
        self.writer
            .as_mut()
            .context("recording already closed")?
            .flush()?;
        Ok(())
    }

    /// Adds the `summary` metadata and writes the summary section and footer.
    fn close(&mut self, summary: &serde_json::Value) -> anyhow::Result<()> {
        let md = [("summary_json".to_string(), serde_json::to_string(summary)?)];
        let w = self.writer.as_mut().context("recording already closed")?;
        w.metadata("summary", &md)?;
        let r = w.finish();
        self.writer = None;
        Ok(r?)
    }
}

impl Artifact for McapRecorder {
    const FILES: &'static [&'static str] = &["recording.mcap"];

    fn wanted(options: &RecorderOptions) -> bool {
        options.mcap
    }

    fn create(dir: &Path, meta: &RunMeta) -> anyhow::Result<Self> {
        Self::open(&dir.join("recording.mcap"), meta)
    }

    #[inline]
    fn write_cycle(&mut self, cycle: &Cycle<'_>, meta: &RunMeta) -> anyhow::Result<()> {
        self.cycle(cycle.record, meta).context("recording.mcap")?;
        self.since_flush += 1;
        Ok(())
    }

    fn write_event(&mut self, event: &FaultEvent, meta: &RunMeta) -> anyhow::Result<()> {
        self.event(event, meta).context("recording.mcap")
    }

    /// Closes the chunk every `flush_cycles` cycles, on an idle wake when cycles are
    /// waiting in it, and at the end.
    fn flush(&mut self, at: FlushPoint) -> anyhow::Result<bool> {
        let due = match at {
            FlushPoint::Batch => self.since_flush >= self.flush_cycles,
            FlushPoint::Idle => self.since_flush > 0,
            FlushPoint::End => true,
        };
        if !due {
            return Ok(false);
        }
        self.since_flush = 0;
        self.close_chunk().context("recording.mcap")?;
        Ok(true)
    }

    fn finish(mut self, summary: &serde_json::Value) -> anyhow::Result<()> {
        self.close(summary).context("recording.mcap")
    }
}

impl Drop for McapRecorder {
    fn drop(&mut self) {
        // Not finished (the run ended without a summary): close the file properly.
        if let Some(mut w) = self.writer.take() {
            let _ = w.finish();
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

/// Decodes a `cdr` message of this recording into JSON, walking its `ros2msg` schema text
/// (the `data` of the channel's schema). Supports the types the recorder writes:
/// `float64`, `float32`, `uint64`/`int64`, `uint32`/`int32`, `uint8`/`bool`, `string`,
/// nested `pkg/Type` and unbounded sequences `T[]`.
pub fn decode_cdr(schema: &str, data: &[u8]) -> anyhow::Result<serde_json::Value> {
    let mut defs: BTreeMap<String, Vec<(String, String)>> = BTreeMap::new();
    let mut current = String::new();
    for line in schema.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        if line.starts_with("===") {
            continue;
        }
        if let Some(name) = line.strip_prefix("MSG:") {
            current = name.trim().to_string();
            continue;
        }
        let mut it = line.split_whitespace();
        let (Some(ty), Some(name)) = (it.next(), it.next()) else {
            anyhow::bail!("bad schema line {line:?}");
        };
        defs.entry(current.clone())
            .or_default()
            .push((ty.to_string(), name.to_string()));
    }
    anyhow::ensure!(
        data.len() >= 4 && data[..2] == [0x00, 0x01],
        "not a little-endian CDR message"
    );
    let mut r = CdrReader { d: data, pos: 4 };
    let v = r.message(&defs, "")?;
    Ok(v)
}

struct CdrReader<'a> {
    d: &'a [u8],
    pos: usize,
}

impl CdrReader<'_> {
    fn take<const N: usize>(&mut self) -> anyhow::Result<[u8; N]> {
        // Alignment counts from the end of the encapsulation header.
        self.pos += (N - (self.pos - 4) % N) % N;
        let b = self
            .d
            .get(self.pos..self.pos + N)
            .context("CDR message too short")?;
        self.pos += N;
        Ok(b.try_into().expect("N bytes"))
    }

    fn message(
        &mut self,
        defs: &BTreeMap<String, Vec<(String, String)>>,
        name: &str,
    ) -> anyhow::Result<serde_json::Value> {
        let fields = defs
            .get(name)
            .with_context(|| format!("schema lacks the definition of {name:?}"))?;
        let mut obj = serde_json::Map::new();
        for (ty, field) in fields {
            let v = if let Some(elem) = ty.strip_suffix("[]") {
                let n = u32::from_le_bytes(self.take::<4>()?) as usize;
                let mut a = Vec::with_capacity(n.min(1024));
                for _ in 0..n {
                    a.push(self.value(defs, elem)?);
                }
                serde_json::Value::Array(a)
            } else {
                self.value(defs, ty)?
            };
            obj.insert(field.clone(), v);
        }
        Ok(serde_json::Value::Object(obj))
    }

    fn value(
        &mut self,
        defs: &BTreeMap<String, Vec<(String, String)>>,
        ty: &str,
    ) -> anyhow::Result<serde_json::Value> {
        use serde_json::Value;
        Ok(match ty {
            "float64" => {
                let v = f64::from_le_bytes(self.take::<8>()?);
                serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
            }
            "float32" => {
                let v = f32::from_le_bytes(self.take::<4>()?) as f64;
                serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
            }
            "uint64" => u64::from_le_bytes(self.take::<8>()?).into(),
            "int64" => i64::from_le_bytes(self.take::<8>()?).into(),
            "uint32" => u32::from_le_bytes(self.take::<4>()?).into(),
            "int32" => i32::from_le_bytes(self.take::<4>()?).into(),
            "uint8" => self.take::<1>()?[0].into(),
            "bool" => (self.take::<1>()?[0] != 0).into(),
            "string" => {
                let n = u32::from_le_bytes(self.take::<4>()?) as usize;
                let b = self
                    .d
                    .get(self.pos..self.pos + n)
                    .context("CDR string too short")?;
                self.pos += n;
                let text = b.strip_suffix(&[0]).unwrap_or(b);
                String::from_utf8_lossy(text).into_owned().into()
            }
            nested => self.message(defs, nested)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the recorder writes of a sample, read back by the typed decoder: the same bits.
    #[test]
    fn typed_decoder_reads_back_what_the_encoder_wrote() {
        let mut s = Sample::new(SensorFrame {
            steer_wheel_angle_rad: -0.0,
            yaw_rate_rad_s: 0.1 + 0.2,
            speed_m_s: f64::MIN_POSITIVE,
            valid_mask: 0x7ff,
            actuator_status: 3,
            ..Default::default()
        });
        s.seal(2u32, 41, 40, 123_456);
        let mut b = Vec::new();
        McapRecorder::sample_body(
            &mut Cdr::begin(&mut b),
            0.041,
            &Received {
                sample: s,
                receive_time_ns: 999,
                checksum_ok: true,
            },
        );
        let d = decode_sample::<SensorFrame>(&b).unwrap();
        assert_eq!(d.sample.stamp, s.stamp);
        assert_eq!(d.receive_time_ns, 999);
        assert!(d.checksum_ok && d.sample.checksum_ok());
        let bits = |f: &SensorFrame| {
            [f.steer_wheel_angle_rad, f.yaw_rate_rad_s, f.speed_m_s].map(f64::to_bits)
        };
        assert_eq!(bits(&d.sample.payload), bits(&s.payload));
        assert_eq!(d.sample.payload, s.payload);
        // Cut anywhere, it is an error, not a panic.
        for n in 0..b.len() {
            assert!(decode_sample::<SensorFrame>(&b[..n]).is_err(), "cut at {n}");
        }
    }

    #[test]
    fn a_tick_with_faults_reads_back() {
        let mut tick = Tick::step(7, 1_000_000);
        tick.active_faults = 1;
        tick.faults[0] = bus_types::FaultSlot {
            kind: 5,
            target: 2,
            param0: 0.5,
            ..Default::default()
        };
        let mut s = Sample::new(tick);
        s.seal(0u32, 7, 7, 0);
        let mut b = Vec::new();
        McapRecorder::tick_body(&mut Cdr::begin(&mut b), tick.time_s, &s);
        let d = decode_tick(&b).unwrap();
        assert_eq!(d, s);
        assert!(d.checksum_ok());
    }
}
