//! Reading `recording.mcap` back for a replay: the ECU's inputs of every cycle (tick, sensor
//! frame, the plant's truth stamp) and the command it answered with.
//!
//! A small reader of the MCAP records the recorder writes (`recorder/mcap_write.rs`): it walks
//! the data section, opens chunks (stored or LZ4 frames) and decodes only the four channels
//! a replay needs, with the recorder's own typed CDR decoder (`mcap_rec::decode_sample`), so
//! a 60 s recording is read in a few tens of milliseconds. The samples come back bit for bit
//! as they were on the bus (stamps, checksums, payload).

use super::ReplayError;
use crate::recorder::mcap_rec::{decode_sample, decode_tick, CdrError};
use bus_types::{ActuatorSample, SensorSample, TickSample, TruthSample};
use std::io::Read;
use std::path::Path;

/// File magic, at the start and at the end of an MCAP file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

mod op {
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const METADATA: u8 = 0x0C;
    pub const DATA_END: u8 = 0x0F;
}

/// The channels a replay reads, by topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Wanted {
    Tick,
    Sensors,
    Actuators,
    Truth,
    /// The redundant system's channels: only noticed, to refuse the replay.
    Redundant,
    Other,
}

impl Wanted {
    fn of(topic: &str) -> Self {
        match topic {
            "/tick" => Wanted::Tick,
            "/sensors" => Wanted::Sensors,
            "/actuators" => Wanted::Actuators,
            "/truth" => Wanted::Truth,
            t if crate::recorder::mcap_rec::REDUNDANT_TOPICS.contains(&t) => Wanted::Redundant,
            _ => Wanted::Other,
        }
    }
}

/// What the ECU of cycle k got and what it sent, as recorded.
#[derive(Debug, Clone, Copy)]
pub struct RecordedCycle {
    /// Tick k as released.
    pub tick: TickSample,
    /// The sensor frame the ECU received in cycle k; None when none arrived (the recorder's
    /// empty sample: lost under a communication fault).
    pub sensors: Option<SensorSample>,
    /// The plant's truth recorded for cycle k (the ECU reads its stamp only).
    pub truth: TruthSample,
    /// The command recorded on `/actuators` for cycle k (the one the plant applied).
    pub actuators: ActuatorSample,
}

/// A recording read for replay.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// The cycles in recorded order.
    pub cycles: Vec<RecordedCycle>,
    /// The scenario TOML of the `scenario` metadata record, if present.
    pub scenario_toml: Option<String>,
    /// The recording has the redundant system's channels.
    pub redundant: bool,
}

/// The messages of the wanted channels, in file order.
#[derive(Default)]
struct Messages {
    ticks: Vec<TickSample>,
    sensors: Vec<SensorSample>,
    actuators: Vec<ActuatorSample>,
    truths: Vec<TruthSample>,
    /// Channel id -> what it is (ids are small: the recorder numbers them from 1).
    channels: Vec<Wanted>,
    scenario_toml: Option<String>,
    redundant: bool,
}

/// Reads `path` (a run's `recording.mcap`).
pub fn read(path: &Path) -> Result<Recording, ReplayError> {
    let data = std::fs::read(path).map_err(|e| ReplayError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    let bad = |why: String| ReplayError::BadRecording {
        path: path.to_path_buf(),
        why,
    };
    if data.len() < MAGIC.len() || &data[..MAGIC.len()] != MAGIC {
        return Err(bad("not an MCAP file (no MCAP magic at its start)".into()));
    }
    let mut m = Messages::default();
    records(&data[MAGIC.len()..], MAGIC.len(), &mut m, true).map_err(bad)?;
    assemble(m).map_err(bad)
}

/// Little-endian fields of one record body.
struct Fields<'a> {
    d: &'a [u8],
    pos: usize,
}

impl<'a> Fields<'a> {
    fn bytes(&mut self, n: usize) -> Result<&'a [u8], String> {
        let b = self
            .d
            .get(self.pos..self.pos.saturating_add(n))
            .ok_or_else(|| format!("record field of {n} bytes past its record's end"))?;
        self.pos += n;
        Ok(b)
    }
    fn u16(&mut self) -> Result<u16, String> {
        Ok(u16::from_le_bytes(
            self.bytes(2)?.try_into().unwrap_or([0; 2]),
        ))
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.bytes(4)?.try_into().unwrap_or([0; 4]),
        ))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(
            self.bytes(8)?.try_into().unwrap_or([0; 8]),
        ))
    }
    fn string(&mut self) -> Result<&'a str, String> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.bytes(n)?).map_err(|_| "a string field is not UTF-8".into())
    }
    fn rest(&self) -> &'a [u8] {
        &self.d[self.pos.min(self.d.len())..]
    }
}

/// Walks the records of `d` (the data section, or a chunk's records); `base` is the file
/// offset of `d` for messages. Stops at the data end record.
fn records(d: &[u8], base: usize, m: &mut Messages, top: bool) -> Result<(), String> {
    let mut pos = 0usize;
    while pos < d.len() {
        let at = base + pos;
        let (Some(&opcode), Some(len)) = (d.get(pos), d.get(pos + 1..pos + 9)) else {
            return Err(format!("cut short at byte {at} (inside a record header)"));
        };
        let len = u64::from_le_bytes(len.try_into().unwrap_or([0; 8]));
        let body_at = pos + 9;
        let body = usize::try_from(len)
            .ok()
            .and_then(|n| d.get(body_at..body_at.checked_add(n)?))
            .ok_or_else(|| format!("cut short at byte {at} (a record of {len} bytes)"))?;
        pos = body_at + body.len();
        let mut f = Fields { d: body, pos: 0 };
        let field = |e: String| format!("record at byte {at}: {e}");
        match opcode {
            op::CHANNEL => channel(&mut f, m).map_err(field)?,
            op::MESSAGE => message(&mut f, m).map_err(|e| format!("message at byte {at}: {e}"))?,
            op::CHUNK if top => chunk(&mut f, base + body_at, m).map_err(field)?,
            op::METADATA => metadata(&mut f, m).map_err(field)?,
            op::DATA_END if top => return Ok(()),
            _ => {}
        }
    }
    if top {
        return Err("cut short: no data end record (the run did not finish its recording)".into());
    }
    Ok(())
}

fn channel(f: &mut Fields<'_>, m: &mut Messages) -> Result<(), String> {
    let id = f.u16()? as usize;
    let _schema = f.u16()?;
    let topic = f.string()?;
    let encoding = f.string()?;
    let wanted = Wanted::of(topic);
    if wanted == Wanted::Redundant {
        m.redundant = true;
    }
    if wanted != Wanted::Other && wanted != Wanted::Redundant && encoding != "cdr" {
        return Err(format!(
            "channel {topic} has message encoding {encoding:?}, not the recorder's \"cdr\""
        ));
    }
    if m.channels.len() <= id {
        m.channels.resize(id + 1, Wanted::Other);
    }
    m.channels[id] = wanted;
    Ok(())
}

fn message(f: &mut Fields<'_>, m: &mut Messages) -> Result<(), String> {
    let id = f.u16()? as usize;
    let _sequence = f.u32()?;
    let _log_time = f.u64()?;
    let _publish_time = f.u64()?;
    let data = f.rest();
    let what = m.channels.get(id).copied().unwrap_or(Wanted::Other);
    let e = |e: CdrError| e.to_string();
    match what {
        Wanted::Tick => m.ticks.push(decode_tick(data).map_err(e)?),
        Wanted::Sensors => m.sensors.push(decode_sample(data).map_err(e)?.sample),
        Wanted::Actuators => m.actuators.push(decode_sample(data).map_err(e)?.sample),
        Wanted::Truth => m.truths.push(decode_sample(data).map_err(e)?.sample),
        Wanted::Redundant | Wanted::Other => {}
    }
    Ok(())
}

fn chunk(f: &mut Fields<'_>, file_at: usize, m: &mut Messages) -> Result<(), String> {
    let _start = f.u64()?;
    let _end = f.u64()?;
    let size = f.u64()?;
    let _crc = f.u32()?;
    let compression = f.string()?;
    let n = f.u64()?;
    let records_at = file_at + f.pos;
    let stored = f.bytes(usize::try_from(n).map_err(|_| "chunk too large")?)?;
    match compression {
        "" => records(stored, records_at, m, false),
        "lz4" => {
            let mut out = Vec::with_capacity(usize::try_from(size).unwrap_or(0).min(1 << 30));
            lz4_flex::frame::FrameDecoder::new(stored)
                .read_to_end(&mut out)
                .map_err(|e| format!("LZ4 chunk does not decompress: {e}"))?;
            records(&out, records_at, m, false)
        }
        other => Err(format!(
            "chunk compression {other:?} (the recorder writes none or lz4)"
        )),
    }
}

fn metadata(f: &mut Fields<'_>, m: &mut Messages) -> Result<(), String> {
    if f.string()? != "scenario" {
        return Ok(());
    }
    let len = f.u32()? as usize;
    let mut entries = Fields {
        d: f.bytes(len)?,
        pos: 0,
    };
    while entries.pos < entries.d.len() {
        let (k, v) = (entries.string()?, entries.string()?);
        if k == "scenario_toml" {
            m.scenario_toml = Some(v.to_string());
        }
    }
    Ok(())
}

/// The cycles from the per-channel messages: the i-th message of each channel belongs to the
/// i-th tick (the recorder writes one of each per cycle, in cycle order).
fn assemble(m: Messages) -> Result<Recording, String> {
    let n = m.ticks.len();
    if n == 0 && !m.redundant {
        return Err("no /tick messages: not a recording of sbw, or an empty one".into());
    }
    for (topic, len) in [
        ("/sensors", m.sensors.len()),
        ("/actuators", m.actuators.len()),
        ("/truth", m.truths.len()),
    ] {
        if len != n && !m.redundant {
            return Err(format!(
                "{n} /tick messages but {len} {topic} messages (one of each per cycle expected)"
            ));
        }
    }
    let mut cycles = Vec::with_capacity(n);
    for (i, tick) in m.ticks.iter().enumerate() {
        if i > 0 && tick.payload.cycle <= m.ticks[i - 1].payload.cycle {
            return Err(format!(
                "/tick message {i} has cycle {} after cycle {}: not in cycle order",
                tick.payload.cycle,
                m.ticks[i - 1].payload.cycle
            ));
        }
        let (Some(s), Some(a), Some(t)) = (m.sensors.get(i), m.actuators.get(i), m.truths.get(i))
        else {
            break;
        };
        cycles.push(RecordedCycle {
            tick: *tick,
            sensors: (!is_empty(s)).then_some(*s),
            truth: *t,
            actuators: *a,
        });
    }
    Ok(Recording {
        cycles,
        scenario_toml: m.scenario_toml,
        redundant: m.redundant,
    })
}

/// The recorder's empty sample (no frame arrived in the cycle): a stamp of zeros, which no
/// sealed sample has (its source is the plant's code, its checksum a CRC).
fn is_empty(s: &SensorSample) -> bool {
    s.stamp == bus_types::Stamp::default()
}
