//! Reading `recording.mcap` back for a replay: the ECU's inputs of every cycle (tick, sensor
//! frame, the plant's truth stamp) and the command it answered with, handed over one cycle at
//! a time as the file is read.
//!
//! A small streaming reader of the MCAP records the recorder writes
//! (`recorder/mcap_write.rs`): it walks the data section with one reused buffer per record,
//! opens chunks (stored or LZ4 frames) and decodes only the four channels a replay needs,
//! with the recorder's own typed CDR decoder (`mcap_rec::decode_sample`), so a 60 s recording
//! (77 MB) is read in tens of milliseconds with a few MB of memory: reading it whole into
//! memory first cost more in page faults and copies than the ECU's steps. The samples come
//! back bit for bit as they were on the bus (stamps, checksums, payload).

use super::ReplayError;
use crate::recorder::mcap_rec::{decode_sample, decode_tick, CdrError};
use bus_types::{ActuatorSample, SensorSample, TickSample, TruthSample};
use std::io::{BufReader, Read};
use std::path::Path;

/// File magic, at the start and at the end of an MCAP file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Largest record accepted (a chunk of the fast modes is about 1.3 MB): a bad length field
/// must not make this process allocate gigabytes.
const MAX_RECORD_BYTES: u64 = 1 << 30;

mod op {
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const DATA_END: u8 = 0x0F;
}

/// The channels a replay reads, by topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Wanted {
    Tick,
    Sensors,
    Actuators,
    Truth,
    Other,
}

impl Wanted {
    fn of(topic: &str) -> Self {
        match topic {
            "/tick" => Wanted::Tick,
            "/sensors" => Wanted::Sensors,
            "/actuators" => Wanted::Actuators,
            "/truth" => Wanted::Truth,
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

/// What the reader found besides the cycles.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Cycles handed over.
    pub cycles: u64,
    /// The recording has the redundant system's channels.
    pub redundant: bool,
}

/// Why the walk stopped early.
enum Halt {
    /// The file is not a readable recording.
    Bad(String),
    /// The consumer of the cycles failed.
    Consumer(ReplayError),
    /// A recording of the redundant system (its channels seen before the first cycle).
    Redundant,
}

impl From<String> for Halt {
    fn from(s: String) -> Self {
        Halt::Bad(s)
    }
}

/// The walk's state: channels seen, the cycle being put together.
struct Walk<F> {
    /// Channel id -> what it is (ids are small: the recorder numbers them from 1).
    channels: Vec<Wanted>,
    /// The cycle of the last tick, and which of its samples came.
    pending: Option<Pending>,
    found: Recording,
    on_cycle: F,
}

struct Pending {
    tick: TickSample,
    sensors: Option<SensorSample>,
    actuators: Option<ActuatorSample>,
    truth: Option<TruthSample>,
}

/// Reads `path` (a run's `recording.mcap`) and hands every cycle to `on_cycle`, in order.
pub fn read(
    path: &Path,
    on_cycle: impl FnMut(&RecordedCycle) -> Result<(), ReplayError>,
) -> Result<Recording, ReplayError> {
    let file = std::fs::File::open(path).map_err(|e| ReplayError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    let mut walk = Walk {
        channels: Vec::new(),
        pending: None,
        found: Recording::default(),
        on_cycle,
    };
    match walk.file(&mut BufReader::with_capacity(1 << 16, file)) {
        Ok(()) => Ok(walk.found),
        Err(Halt::Consumer(e)) => Err(e),
        Err(Halt::Redundant) => Err(ReplayError::Redundant(
            path.parent().unwrap_or(path).to_path_buf(),
        )),
        Err(Halt::Bad(why)) => Err(ReplayError::BadRecording {
            path: path.to_path_buf(),
            why,
        }),
    }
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
            .ok_or_else(|| format!("a field of {n} bytes past its record's end"))?;
        self.pos += n;
        Ok(b)
    }
    fn array<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.bytes(N)?);
        Ok(out)
    }
    fn u16(&mut self) -> Result<u16, String> {
        self.array().map(u16::from_le_bytes)
    }
    fn u32(&mut self) -> Result<u32, String> {
        self.array().map(u32::from_le_bytes)
    }
    fn u64(&mut self) -> Result<u64, String> {
        self.array().map(u64::from_le_bytes)
    }
    fn string(&mut self) -> Result<&'a str, String> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.bytes(n)?).map_err(|_| "a string field is not UTF-8".into())
    }
    fn rest(&self) -> &'a [u8] {
        &self.d[self.pos.min(self.d.len())..]
    }
}

impl<F: FnMut(&RecordedCycle) -> Result<(), ReplayError>> Walk<F> {
    /// The data section, record by record, up to the data end record.
    fn file(&mut self, r: &mut impl Read) -> Result<(), Halt> {
        let mut magic = [0u8; 8];
        if r.read_exact(&mut magic).is_err() || &magic != MAGIC {
            return Err(Halt::Bad(
                "not an MCAP file (no MCAP magic at its start)".into(),
            ));
        }
        let mut at = MAGIC.len() as u64;
        let (mut body, mut unpacked) = (Vec::new(), Vec::new());
        loop {
            let mut head = [0u8; 9];
            r.read_exact(&mut head).map_err(|_| {
                format!("cut short at byte {at}: no data end record (the run did not finish its recording)")
            })?;
            let len = u64::from_le_bytes(head[1..].try_into().unwrap_or([0; 8]));
            if len > MAX_RECORD_BYTES {
                return Err(Halt::Bad(format!(
                    "record at byte {at} claims {len} bytes: not a recording of sbw"
                )));
            }
            body.resize(len as usize, 0);
            r.read_exact(&mut body)
                .map_err(|_| format!("cut short at byte {at} (inside a record of {len} bytes)"))?;
            let mut f = Fields { d: &body, pos: 0 };
            let at_record = |e: String| Halt::Bad(format!("record at byte {at}: {e}"));
            match head[0] {
                op::CHUNK => self.chunk(&mut f, &mut unpacked).map_err(|h| match h {
                    Halt::Bad(e) => at_record(e),
                    c => c,
                })?,
                op::DATA_END => return self.end(),
                op => self.record(op, &mut f).map_err(|h| match h {
                    Halt::Bad(e) => at_record(e),
                    c => c,
                })?,
            }
            at += 9 + len;
        }
    }

    /// The records inside a chunk.
    fn chunk(&mut self, f: &mut Fields<'_>, unpacked: &mut Vec<u8>) -> Result<(), Halt> {
        let _start = f.u64()?;
        let _end = f.u64()?;
        let size = f.u64()?;
        let _crc = f.u32()?;
        let compression = f.string()?;
        let n = f.u64()?;
        let stored = f.bytes(usize::try_from(n).map_err(|_| "chunk too large".to_string())?)?;
        let records = match compression {
            "" => stored,
            "lz4" => {
                unpacked.clear();
                unpacked.reserve(usize::try_from(size.min(MAX_RECORD_BYTES)).unwrap_or(0));
                lz4_flex::frame::FrameDecoder::new(stored)
                    .read_to_end(unpacked)
                    .map_err(|e| format!("an LZ4 chunk does not decompress: {e}"))?;
                &unpacked[..]
            }
            other => {
                return Err(Halt::Bad(format!(
                    "chunk compression {other:?} (the recorder writes none or lz4)"
                )))
            }
        };
        let mut pos = 0usize;
        while pos < records.len() {
            let mut g = Fields {
                d: records,
                pos: pos + 1,
            };
            let op = records[pos];
            let len = usize::try_from(g.u64()?).map_err(|_| "record too large".to_string())?;
            let body = g.bytes(len)?;
            pos = g.pos;
            self.record(op, &mut Fields { d: body, pos: 0 })?;
        }
        Ok(())
    }

    /// One record outside a chunk's framing.
    fn record(&mut self, op: u8, f: &mut Fields<'_>) -> Result<(), Halt> {
        match op {
            op::CHANNEL => self.channel(f).map_err(Halt::Bad),
            op::MESSAGE => self.message(f),
            _ => Ok(()),
        }
    }

    fn channel(&mut self, f: &mut Fields<'_>) -> Result<(), String> {
        let id = f.u16()? as usize;
        let _schema = f.u16()?;
        let topic = f.string()?;
        let encoding = f.string()?;
        if crate::recorder::mcap_rec::REDUNDANT_TOPICS.contains(&topic) {
            self.found.redundant = true;
        }
        let wanted = Wanted::of(topic);
        if wanted != Wanted::Other && encoding != "cdr" {
            return Err(format!(
                "channel {topic} has message encoding {encoding:?}, not the recorder's \"cdr\""
            ));
        }
        if self.channels.len() <= id {
            self.channels.resize(id + 1, Wanted::Other);
        }
        self.channels[id] = wanted;
        Ok(())
    }

    fn message(&mut self, f: &mut Fields<'_>) -> Result<(), Halt> {
        let id = f.u16()? as usize;
        let _sequence = f.u32()?;
        let _log_time = f.u64()?;
        let _publish_time = f.u64()?;
        let data = f.rest();
        let what = self.channels.get(id).copied().unwrap_or(Wanted::Other);
        let e = |e: CdrError| Halt::Bad(format!("a message of channel {id}: {e}"));
        if what == Wanted::Tick {
            let tick = decode_tick(data).map_err(e)?;
            return self.next_cycle(tick);
        }
        if what == Wanted::Other {
            return Ok(());
        }
        let Some(p) = self.pending.as_mut() else {
            return Err(Halt::Bad("a sample before the first /tick message".into()));
        };
        let twice = |topic: &str| {
            Halt::Bad(format!(
                "two {topic} messages in cycle {}",
                p.tick.payload.cycle
            ))
        };
        match what {
            Wanted::Sensors if p.sensors.is_none() => {
                p.sensors = Some(decode_sample(data).map_err(e)?.sample);
            }
            Wanted::Actuators if p.actuators.is_none() => {
                p.actuators = Some(decode_sample(data).map_err(e)?.sample);
            }
            Wanted::Truth if p.truth.is_none() => {
                p.truth = Some(decode_sample(data).map_err(e)?.sample);
            }
            Wanted::Sensors => return Err(twice("/sensors")),
            Wanted::Actuators => return Err(twice("/actuators")),
            _ => return Err(twice("/truth")),
        }
        Ok(())
    }

    /// A tick starts the next cycle: the one before must be complete, and is handed over.
    fn next_cycle(&mut self, tick: TickSample) -> Result<(), Halt> {
        if let Some(p) = &self.pending {
            if tick.payload.cycle <= p.tick.payload.cycle {
                return Err(Halt::Bad(format!(
                    "/tick of cycle {} after cycle {}: not in cycle order",
                    tick.payload.cycle, p.tick.payload.cycle
                )));
            }
        }
        if self.found.redundant {
            return Err(Halt::Redundant);
        }
        self.emit()?;
        self.pending = Some(Pending {
            tick,
            sensors: None,
            actuators: None,
            truth: None,
        });
        Ok(())
    }

    /// Hands the pending cycle over, if there is one; it must have all three samples.
    fn emit(&mut self) -> Result<(), Halt> {
        let Some(p) = self.pending.take() else {
            return Ok(());
        };
        let k = p.tick.payload.cycle;
        let (Some(sensors), Some(actuators), Some(truth)) = (p.sensors, p.actuators, p.truth)
        else {
            return Err(Halt::Bad(format!(
                "cycle {k} lacks its /sensors, /actuators or /truth message (one of each per cycle expected)"
            )));
        };
        let c = RecordedCycle {
            tick: p.tick,
            sensors: (!is_empty(&sensors)).then_some(sensors),
            truth,
            actuators,
        };
        (self.on_cycle)(&c).map_err(Halt::Consumer)?;
        self.found.cycles += 1;
        Ok(())
    }

    /// The data end: the last cycle, and at least one.
    fn end(&mut self) -> Result<(), Halt> {
        self.emit()?;
        if self.found.cycles == 0 {
            return Err(Halt::Bad(
                "no /tick messages: not a recording of sbw, or an empty one".into(),
            ));
        }
        Ok(())
    }
}

/// The recorder's empty sample (no frame arrived in the cycle): a stamp of zeros, which no
/// sealed sample has (its source is the plant's code, its checksum a CRC).
fn is_empty(s: &SensorSample) -> bool {
    s.stamp == bus_types::Stamp::default()
}
