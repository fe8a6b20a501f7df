//! A minimal MCAP writer (https://mcap.dev/spec), for the recorder's hot path.
//!
//! The `mcap` crate's writer serialises every message through an allocated header buffer,
//! a CRC update per field write and a compressor call per field: more CPU than the CSV rows
//! and the step code of an in-process run together. This one appends each message record to
//! one reused chunk buffer, keeps the message index in preallocated vectors, computes the
//! chunk CRC in one pass and writes a chunk with two `write` calls. The file layout is the
//! one the crate writes (and the tests read back with the crate's strict reader): magic,
//! header, schemas and channels, chunks each followed by its message indexes, metadata
//! records, data end, then a summary section (schemas, channels, chunk indexes, metadata
//! indexes, statistics, summary offsets) and a footer whose CRC covers the summary.
//! Schemas and channels go in the data section ahead of the first chunk, so a file cut
//! short by a crash still names its channels.
//!
//! Why not the crate (which the project otherwise prefers to hand-written code): measured side
//! by side on the 2-vCPU VM, a whole 60 s in-process lane change with its run directory took
//! 0.30-0.36 s with this writer and 0.41-0.57 s with `mcap::Writer` (both uncompressed, five
//! alternating runs each), and issue 2 asks for 0.30 s. The crate stays the reference reader.

use std::fs::File;
use std::io::{self, BufWriter, Seek, Write};

/// File magic, at the start and at the end.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// Bytes of a message record before its data: opcode, length, channel id, sequence,
/// log time, publish time.
const MESSAGE_PREFIX: usize = 1 + 8 + 2 + 4 + 8 + 8;

/// How chunks are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChunkCompression {
    /// Stored as they are (`compression` = "").
    None,
    /// LZ4 frame (`compression` = "lz4").
    Lz4,
}

impl ChunkCompression {
    fn name(self) -> &'static str {
        match self {
            ChunkCompression::None => "",
            ChunkCompression::Lz4 => "lz4",
        }
    }
}

/// Little-endian record fields appended to a byte buffer.
trait Put {
    fn u16(&mut self, v: u16);
    fn u32(&mut self, v: u32);
    fn u64(&mut self, v: u64);
    fn string(&mut self, s: &str);
}

impl Put for Vec<u8> {
    #[inline]
    fn u16(&mut self, v: u16) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    #[inline]
    fn u32(&mut self, v: u32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    #[inline]
    fn u64(&mut self, v: u64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.extend_from_slice(s.as_bytes());
    }
}

/// Appends `op`, a length placeholder and the content `f` writes; fixes the length.
fn record(buf: &mut Vec<u8>, op: u8, f: impl FnOnce(&mut Vec<u8>)) {
    buf.push(op);
    let len_at = buf.len();
    buf.u64(0);
    f(buf);
    let len = (buf.len() - len_at - 8) as u64;
    buf[len_at..len_at + 8].copy_from_slice(&len.to_le_bytes());
}

/// A map field: byte length, then the entries `f` writes.
fn map(buf: &mut Vec<u8>, f: impl FnOnce(&mut Vec<u8>)) {
    let len_at = buf.len();
    buf.u32(0);
    f(buf);
    let len = (buf.len() - len_at - 4) as u32;
    buf[len_at..len_at + 4].copy_from_slice(&len.to_le_bytes());
}

/// A string-to-string map, keys in the order given (the crate writes them sorted).
fn string_map(buf: &mut Vec<u8>, entries: &[(String, String)]) {
    map(buf, |b| {
        for (k, v) in entries {
            b.string(k);
            b.string(v);
        }
    });
}

struct SchemaRec {
    id: u16,
    name: String,
    encoding: String,
    data: Vec<u8>,
}

struct ChannelRec {
    id: u16,
    schema_id: u16,
    topic: String,
    message_encoding: String,
}

struct ChunkIndexRec {
    start_time: u64,
    end_time: u64,
    offset: u64,
    length: u64,
    /// (channel id, offset of its message index record).
    message_index_offsets: Vec<(u16, u64)>,
    message_index_length: u64,
    compressed_size: u64,
    uncompressed_size: u64,
}

/// One MCAP file being written. Call [`McapFile::finish`] to write the summary and footer;
/// a file dropped without it ends after its last closed chunk (readable by a lenient
/// reader, as any MCAP writer's file cut short).
pub struct McapFile {
    out: BufWriter<File>,
    /// Bytes written to `out` so far (the offset of the next record).
    pos: u64,
    compression: ChunkCompression,
    schemas: Vec<SchemaRec>,
    channels: Vec<ChannelRec>,
    /// Uncompressed records of the open chunk.
    chunk: Vec<u8>,
    /// Log-time bounds of the open chunk.
    chunk_times: Option<(u64, u64)>,
    /// Message index of the open chunk, per channel id: (log time, offset in `chunk`).
    index: Vec<Vec<(u64, u64)>>,
    /// Serialised chunk header / message indexes / compressed records (reused).
    scratch: Vec<u8>,
    compressed: Vec<u8>,
    chunk_indexes: Vec<ChunkIndexRec>,
    /// (offset, length, name) of each metadata record.
    metadata_indexes: Vec<(u64, u64, String)>,
    message_counts: Vec<u64>,
    times: Option<(u64, u64)>,
}

impl McapFile {
    /// Writes the magic and the header record.
    pub fn create(
        file: File,
        profile: &str,
        compression: ChunkCompression,
    ) -> io::Result<McapFile> {
        let mut f = McapFile {
            out: BufWriter::with_capacity(1 << 16, file),
            pos: 0,
            compression,
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk: Vec::new(),
            chunk_times: None,
            index: Vec::new(),
            scratch: Vec::new(),
            compressed: Vec::new(),
            chunk_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            message_counts: Vec::new(),
            times: None,
        };
        let mut b = MAGIC.to_vec();
        record(&mut b, op::HEADER, |b| {
            b.string(profile);
            b.string(concat!("sbw-", env!("CARGO_PKG_VERSION")));
        });
        f.put(&b)?;
        Ok(f)
    }

    fn put(&mut self, b: &[u8]) -> io::Result<()> {
        self.out.write_all(b)?;
        self.pos += b.len() as u64;
        Ok(())
    }

    /// Reserves room for about `bytes` of records per chunk (avoids regrowing).
    pub fn reserve_chunk(&mut self, bytes: usize) {
        self.chunk.reserve(bytes);
    }

    /// Adds a schema; returns its id (from 1).
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let id = self.schemas.len() as u16 + 1;
        self.schemas.push(SchemaRec {
            id,
            name: name.into(),
            encoding: encoding.into(),
            data: data.into(),
        });
        let mut b = Vec::new();
        schema_record(&mut b, self.schemas.last().expect("just pushed"));
        self.close_chunk()?;
        self.put(&b)?;
        Ok(id)
    }

    /// Adds a channel; returns its id (from 0, dense).
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
    ) -> io::Result<u16> {
        let id = self.channels.len() as u16;
        self.channels.push(ChannelRec {
            id,
            schema_id,
            topic: topic.into(),
            message_encoding: message_encoding.into(),
        });
        self.index.push(Vec::new());
        self.message_counts.push(0);
        let mut b = Vec::new();
        channel_record(&mut b, self.channels.last().expect("just pushed"));
        self.close_chunk()?;
        self.put(&b)?;
        Ok(id)
    }

    /// Appends one message to the open chunk; `body` appends its data to the buffer it is
    /// given (the chunk itself: no copy). `channel` must come from
    /// [`McapFile::add_channel`].
    #[inline]
    pub fn message_with(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        body: impl FnOnce(&mut Vec<u8>),
    ) {
        let ch = channel as usize;
        let offset = self.chunk.len() as u64;
        self.index[ch].push((log_time, offset));
        self.message_counts[ch] += 1;
        self.chunk_times = Some(match self.chunk_times {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        let c = &mut self.chunk;
        c.reserve(MESSAGE_PREFIX + 512);
        c.push(op::MESSAGE);
        let len_at = c.len();
        c.u64(0);
        c.u16(channel);
        c.u32(sequence);
        c.u64(log_time);
        c.u64(publish_time);
        body(c);
        let len = (c.len() - len_at - 8) as u64;
        c[len_at..len_at + 8].copy_from_slice(&len.to_le_bytes());
    }

    /// Writes the open chunk (if any) and its message indexes.
    fn close_chunk(&mut self) -> io::Result<()> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let (start_time, end_time) = self.chunk_times.take().unwrap_or((0, 0));
        self.times = Some(match self.times {
            None => (start_time, end_time),
            Some((a, b)) => (a.min(start_time), b.max(end_time)),
        });
        let uncompressed_size = self.chunk.len() as u64;
        let crc = crc32fast::hash(&self.chunk);
        let compression = self.compression;
        if compression == ChunkCompression::Lz4 {
            let mut buf = std::mem::take(&mut self.compressed);
            buf.clear();
            let mut enc = lz4_flex::frame::FrameEncoder::new(buf);
            enc.write_all(&self.chunk)?;
            self.compressed = enc.finish().map_err(io::Error::other)?;
        }
        let stored_len = match compression {
            ChunkCompression::None => self.chunk.len(),
            ChunkCompression::Lz4 => self.compressed.len(),
        } as u64;
        let name = compression.name();
        let chunk_start = self.pos;
        let mut head = std::mem::take(&mut self.scratch);
        head.clear();
        head.push(op::CHUNK);
        let content_len = 8 + 8 + 8 + 4 + 4 + name.len() as u64 + 8 + stored_len;
        head.u64(content_len);
        head.u64(start_time);
        head.u64(end_time);
        head.u64(uncompressed_size);
        head.u32(crc);
        head.string(name);
        head.u64(stored_len);
        let r = self.put(&head).and_then(|_| {
            let body = std::mem::take(match compression {
                ChunkCompression::None => &mut self.chunk,
                ChunkCompression::Lz4 => &mut self.compressed,
            });
            let r = self.put(&body);
            match compression {
                ChunkCompression::None => self.chunk = body,
                ChunkCompression::Lz4 => self.compressed = body,
            }
            r
        });
        self.chunk.clear();
        let chunk_length = self.pos - chunk_start;
        // Message indexes, one record per channel with messages in this chunk.
        head.clear();
        let mut offsets = Vec::new();
        let index_start = self.pos;
        for (ch, entries) in self.index.iter_mut().enumerate() {
            if entries.is_empty() {
                continue;
            }
            offsets.push((ch as u16, index_start + head.len() as u64));
            record(&mut head, op::MESSAGE_INDEX, |b| {
                b.u16(ch as u16);
                b.u32((entries.len() * 16) as u32);
                for (t, o) in entries.iter() {
                    b.u64(*t);
                    b.u64(*o);
                }
            });
            entries.clear();
        }
        let r = r.and_then(|_| self.put(&head));
        self.scratch = head;
        r?;
        self.chunk_indexes.push(ChunkIndexRec {
            start_time,
            end_time,
            offset: chunk_start,
            length: chunk_length,
            message_index_offsets: offsets,
            message_index_length: self.pos - index_start,
            compressed_size: stored_len,
            uncompressed_size,
        });
        Ok(())
    }

    /// Closes the open chunk and flushes everything to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.close_chunk()?;
        self.out.flush()
    }

    /// Writes a metadata record (outside chunks), entries in the order given.
    pub fn metadata(&mut self, name: &str, entries: &[(String, String)]) -> io::Result<()> {
        self.close_chunk()?;
        let mut b = Vec::new();
        record(&mut b, op::METADATA, |b| {
            b.string(name);
            string_map(b, entries);
        });
        let offset = self.pos;
        self.put(&b)?;
        self.metadata_indexes
            .push((offset, b.len() as u64, name.to_string()));
        Ok(())
    }

    /// Writes the data end, the summary section, the footer and the closing magic.
    pub fn finish(&mut self) -> io::Result<()> {
        self.close_chunk()?;
        let mut b = Vec::new();
        record(&mut b, op::DATA_END, |b| b.u32(0));
        self.put(&b)?;
        let summary_start = self.pos;
        let mut s = Vec::new();
        let mut groups: Vec<(u8, u64, u64)> = Vec::new();
        let mut group = |s: &mut Vec<u8>, opcode: u8, from: usize| {
            if s.len() > from {
                groups.push((opcode, summary_start + from as u64, (s.len() - from) as u64));
            }
        };
        let from = s.len();
        for r in &self.schemas {
            schema_record(&mut s, r);
        }
        group(&mut s, op::SCHEMA, from);
        let from = s.len();
        for r in &self.channels {
            channel_record(&mut s, r);
        }
        group(&mut s, op::CHANNEL, from);
        let from = s.len();
        for c in &self.chunk_indexes {
            record(&mut s, op::CHUNK_INDEX, |b| {
                b.u64(c.start_time);
                b.u64(c.end_time);
                b.u64(c.offset);
                b.u64(c.length);
                map(b, |b| {
                    for (ch, o) in &c.message_index_offsets {
                        b.u16(*ch);
                        b.u64(*o);
                    }
                });
                b.u64(c.message_index_length);
                b.string(self.compression.name());
                b.u64(c.compressed_size);
                b.u64(c.uncompressed_size);
            });
        }
        group(&mut s, op::CHUNK_INDEX, from);
        let from = s.len();
        for (offset, length, name) in &self.metadata_indexes {
            record(&mut s, op::METADATA_INDEX, |b| {
                b.u64(*offset);
                b.u64(*length);
                b.string(name);
            });
        }
        group(&mut s, op::METADATA_INDEX, from);
        let from = s.len();
        let (t0, t1) = self.times.unwrap_or((0, 0));
        record(&mut s, op::STATISTICS, |b| {
            b.u64(self.message_counts.iter().sum());
            b.u16(self.schemas.len() as u16);
            b.u32(self.channels.len() as u32);
            b.u32(0); // attachments
            b.u32(self.metadata_indexes.len() as u32);
            b.u32(self.chunk_indexes.len() as u32);
            b.u64(t0);
            b.u64(t1);
            map(b, |b| {
                for (ch, n) in self.message_counts.iter().enumerate() {
                    if *n > 0 {
                        b.u16(ch as u16);
                        b.u64(*n);
                    }
                }
            });
        });
        group(&mut s, op::STATISTICS, from);
        let summary_offset_start = summary_start + s.len() as u64;
        for (opcode, start, len) in &groups {
            record(&mut s, op::SUMMARY_OFFSET, |b| {
                b.push(*opcode);
                b.u64(*start);
                b.u64(*len);
            });
        }
        // The footer's CRC covers the summary section and the footer up to the CRC itself.
        s.push(op::FOOTER);
        s.u64(8 + 8 + 4);
        s.u64(summary_start);
        s.u64(summary_offset_start);
        let crc = crc32fast::hash(&s);
        s.u32(crc);
        s.extend_from_slice(MAGIC);
        self.put(&s)?;
        self.out.flush()?;
        debug_assert_eq!(
            self.out.get_mut().stream_position().ok(),
            Some(self.pos),
            "offsets out of step with the file"
        );
        Ok(())
    }
}

fn schema_record(b: &mut Vec<u8>, r: &SchemaRec) {
    record(b, op::SCHEMA, |b| {
        b.u16(r.id);
        b.string(&r.name);
        b.string(&r.encoding);
        b.u32(r.data.len() as u32);
        b.extend_from_slice(&r.data);
    });
}

fn channel_record(b: &mut Vec<u8>, r: &ChannelRec) {
    record(b, op::CHANNEL, |b| {
        b.u16(r.id);
        b.u16(r.schema_id);
        b.string(&r.topic);
        b.string(&r.message_encoding);
        map(b, |_| {}); // no channel metadata
    });
}
