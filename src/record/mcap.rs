//! An MCAP writer (the ROS 2 bag format; <https://mcap.dev/spec>, major version `0`),
//! written from the public specification.
//!
//! Layout written:
//!
//! ```text
//! <magic> Header
//! Data section:   Schema / Channel (at first use) · Chunk · Message Index per channel · …
//!                 Data End
//! Summary:        Schema* · Channel* · Statistics · Chunk Index*
//! Summary Offset: one per group (schemas, channels, statistics, chunk indexes)
//! Footer <magic>
//! ```
//!
//! Every record is `opcode: u8, length: u64 LE, content`. Integers are little-endian,
//! strings are `u32` byte length + UTF-8, byte arrays `u32` (schema data) or `u64` (chunk
//! records) length + bytes, maps `u32` byte length + key/value pairs. Chunks are not
//! compressed (`compression = ""`): the images inside are JPEG already, and no compression
//! crate is needed. Chunk CRCs are CRC-32 (IEEE, reflected 0xEDB88320) of the uncompressed
//! records; the data-section and summary CRCs are written as 0 ("not available", which
//! the specification allows).

use std::collections::BTreeMap;
use std::io::Write;

/// The 8 magic bytes at both ends of an MCAP file (major version `0`).
pub const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n'];

/// Record opcodes (MCAP specification, "Records").
pub mod opcode {
    /// Header.
    pub const HEADER: u8 = 0x01;
    /// Footer.
    pub const FOOTER: u8 = 0x02;
    /// Schema.
    pub const SCHEMA: u8 = 0x03;
    /// Channel.
    pub const CHANNEL: u8 = 0x04;
    /// Message.
    pub const MESSAGE: u8 = 0x05;
    /// Chunk.
    pub const CHUNK: u8 = 0x06;
    /// Message Index.
    pub const MESSAGE_INDEX: u8 = 0x07;
    /// Chunk Index.
    pub const CHUNK_INDEX: u8 = 0x08;
    /// Statistics.
    pub const STATISTICS: u8 = 0x0B;
    /// Summary Offset.
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    /// Data End.
    pub const DATA_END: u8 = 0x0F;
}

/// A chunk is closed once its records reach this size (bytes).
pub const CHUNK_SIZE: usize = 1 << 20;

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum McapError {
    /// Writing the file failed.
    #[error("writing the recording: {0}")]
    Io(#[from] std::io::Error),
    /// More channels or schemas than the format's 16-bit ids allow.
    #[error("too many {what} for one MCAP file (at most 65535)")]
    TooMany {
        /// `channels` or `schemas`.
        what: &'static str,
    },
    /// A message names a channel that was not added.
    #[error("no channel with id {0}")]
    UnknownChannel(u16),
}

/// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320), as MCAP uses.
pub fn crc32(bytes: &[u8]) -> u32 {
    crc32_update(0, bytes)
}

/// Continues a CRC-32 over more bytes (`crc` = the value so far; 0 to start).
pub fn crc32_update(crc: u32, bytes: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut table = [0u32; 256];
        let mut n = 0;
        while n < 256 {
            let mut c = n as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
                k += 1;
            }
            table[n] = c;
            n += 1;
        }
        table
    };
    let mut c = !crc;
    for &b in bytes {
        c = TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8);
    }
    !c
}

/// Builds one record's content.
#[derive(Default)]
struct Content(Vec<u8>);

impl Content {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32);
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    fn bytes32(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.0.extend_from_slice(b);
        self
    }
    fn raw(&mut self, b: &[u8]) -> &mut Self {
        self.0.extend_from_slice(b);
        self
    }
    /// `Map<string, string>`: byte length, then the pairs.
    fn string_map(&mut self, map: &[(String, String)]) -> &mut Self {
        let mut inner = Content::default();
        for (k, v) in map {
            inner.string(k).string(v);
        }
        self.bytes32(&inner.0)
    }
}

/// Appends `opcode, length, content` to `out`.
fn record(out: &mut Vec<u8>, op: u8, content: &[u8]) {
    out.push(op);
    out.extend_from_slice(&(content.len() as u64).to_le_bytes());
    out.extend_from_slice(content);
}

#[derive(Debug, Clone)]
struct Schema {
    id: u16,
    name: String,
    encoding: String,
    data: Vec<u8>,
}

#[derive(Debug, Clone)]
struct Channel {
    id: u16,
    schema_id: u16,
    topic: String,
    message_encoding: String,
    metadata: Vec<(String, String)>,
}

fn schema_record(s: &Schema) -> Vec<u8> {
    let mut c = Content::default();
    c.u16(s.id)
        .string(&s.name)
        .string(&s.encoding)
        .bytes32(&s.data);
    let mut out = Vec::new();
    record(&mut out, opcode::SCHEMA, &c.0);
    out
}

fn channel_record(ch: &Channel) -> Vec<u8> {
    let mut c = Content::default();
    c.u16(ch.id)
        .u16(ch.schema_id)
        .string(&ch.topic)
        .string(&ch.message_encoding)
        .string_map(&ch.metadata);
    let mut out = Vec::new();
    record(&mut out, opcode::CHANNEL, &c.0);
    out
}

/// The open chunk: its records and, per channel, `(log_time, offset in the records)`.
#[derive(Default)]
struct OpenChunk {
    records: Vec<u8>,
    start: u64,
    end: u64,
    index: BTreeMap<u16, Vec<(u64, u64)>>,
}

/// One closed chunk's Chunk Index fields.
struct ChunkIndex {
    start: u64,
    end: u64,
    chunk_offset: u64,
    chunk_length: u64,
    message_index_offsets: Vec<(u16, u64)>,
    message_index_length: u64,
    size: u64,
}

/// Writes an MCAP file to `W` (a `BufWriter<File>`, or a `Vec<u8>` in tests).
///
/// Add schemas and channels, then messages in any time order; [`finish`](Self::finish)
/// writes the summary and the footer (a writer dropped without it leaves a file that
/// readers can still read linearly up to the last closed chunk).
pub struct McapWriter<W: Write> {
    out: W,
    position: u64,
    schemas: Vec<Schema>,
    channels: Vec<Channel>,
    written_schemas: Vec<bool>,
    written_channels: Vec<bool>,
    chunk: OpenChunk,
    chunk_indexes: Vec<ChunkIndex>,
    counts: BTreeMap<u16, u64>,
    sequences: Vec<u32>,
    message_count: u64,
    message_start: u64,
    message_end: u64,
}

impl<W: Write> McapWriter<W> {
    /// Starts a file: magic and Header (`profile` = "" for no ROS profile, `library` names us).
    pub fn new(mut out: W, library: &str) -> Result<Self, McapError> {
        let mut head = MAGIC.to_vec();
        let mut c = Content::default();
        c.string("").string(library);
        record(&mut head, opcode::HEADER, &c.0);
        out.write_all(&head)?;
        Ok(McapWriter {
            out,
            position: head.len() as u64,
            schemas: Vec::new(),
            channels: Vec::new(),
            written_schemas: Vec::new(),
            written_channels: Vec::new(),
            chunk: OpenChunk::default(),
            chunk_indexes: Vec::new(),
            counts: BTreeMap::new(),
            sequences: Vec::new(),
            message_count: 0,
            message_start: u64::MAX,
            message_end: 0,
        })
    }

    /// Adds a schema (`encoding` e.g. `jsonschema`); returns its id (from 1).
    pub fn add_schema(
        &mut self,
        name: &str,
        encoding: &str,
        data: &[u8],
    ) -> Result<u16, McapError> {
        let id = u16::try_from(self.schemas.len() + 1)
            .map_err(|_| McapError::TooMany { what: "schemas" })?;
        self.schemas.push(Schema {
            id,
            name: name.into(),
            encoding: encoding.into(),
            data: data.to_vec(),
        });
        self.written_schemas.push(false);
        Ok(id)
    }

    /// Adds a channel on `topic` with messages of `schema_id` in `message_encoding`
    /// (e.g. `json`); returns its id (from 0).
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
    ) -> Result<u16, McapError> {
        let id = u16::try_from(self.channels.len())
            .ok()
            .filter(|&id| id < u16::MAX)
            .ok_or(McapError::TooMany { what: "channels" })?;
        self.channels.push(Channel {
            id,
            schema_id,
            topic: topic.into(),
            message_encoding: message_encoding.into(),
            metadata: Vec::new(),
        });
        self.written_channels.push(false);
        self.sequences.push(0);
        Ok(id)
    }

    /// Writes one message on `channel` logged at `log_time_ns` (ns since the UNIX epoch).
    pub fn write(&mut self, channel: u16, log_time_ns: u64, data: &[u8]) -> Result<(), McapError> {
        let index = channel as usize;
        let schema_id = self
            .channels
            .get(index)
            .ok_or(McapError::UnknownChannel(channel))?
            .schema_id;
        // Schema and channel records go into the chunk before their first message, so that
        // a linear reader (and a reader of a cut-off file) knows them.
        if let Some(k) = (schema_id as usize).checked_sub(1)
            && !self.written_schemas[k]
        {
            let r = schema_record(&self.schemas[k]);
            self.chunk.records.extend_from_slice(&r);
            self.written_schemas[k] = true;
        }
        if !self.written_channels[index] {
            let r = channel_record(&self.channels[index]);
            self.chunk.records.extend_from_slice(&r);
            self.written_channels[index] = true;
        }
        let sequence = self.sequences[index];
        self.sequences[index] = sequence.wrapping_add(1);
        let offset = self.chunk.records.len() as u64;
        let mut c = Content::default();
        c.u16(channel)
            .u32(sequence)
            .u64(log_time_ns)
            .u64(log_time_ns)
            .raw(data);
        record(&mut self.chunk.records, opcode::MESSAGE, &c.0);
        if self.chunk.index.is_empty() {
            self.chunk.start = log_time_ns;
            self.chunk.end = log_time_ns;
        }
        self.chunk.start = self.chunk.start.min(log_time_ns);
        self.chunk.end = self.chunk.end.max(log_time_ns);
        self.chunk
            .index
            .entry(channel)
            .or_default()
            .push((log_time_ns, offset));
        *self.counts.entry(channel).or_default() += 1;
        self.message_count += 1;
        self.message_start = self.message_start.min(log_time_ns);
        self.message_end = self.message_end.max(log_time_ns);
        if self.chunk.records.len() >= CHUNK_SIZE {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.message_count
    }

    fn emit(&mut self, bytes: &[u8]) -> Result<(), McapError> {
        self.out.write_all(bytes)?;
        self.position += bytes.len() as u64;
        Ok(())
    }

    /// Writes the open chunk and its message indexes (nothing when it holds no message;
    /// schema/channel records of a chunk without messages are written bare).
    fn close_chunk(&mut self) -> Result<(), McapError> {
        let chunk = std::mem::take(&mut self.chunk);
        if chunk.index.is_empty() {
            if !chunk.records.is_empty() {
                self.emit(&chunk.records)?;
            }
            return Ok(());
        }
        let size = chunk.records.len() as u64;
        let mut c = Content::default();
        c.u64(chunk.start)
            .u64(chunk.end)
            .u64(size)
            .u32(crc32(&chunk.records))
            .string("")
            .u64(size)
            .raw(&chunk.records);
        let mut bytes = Vec::with_capacity(c.0.len() + 9);
        record(&mut bytes, opcode::CHUNK, &c.0);
        let chunk_offset = self.position;
        let chunk_length = bytes.len() as u64;
        self.emit(&bytes)?;
        let index_start = self.position;
        let mut offsets = Vec::with_capacity(chunk.index.len());
        for (channel, entries) in &chunk.index {
            let mut list = Content::default();
            for (t, o) in entries {
                list.u64(*t).u64(*o);
            }
            let mut c = Content::default();
            c.u16(*channel).bytes32(&list.0);
            let mut r = Vec::with_capacity(c.0.len() + 9);
            record(&mut r, opcode::MESSAGE_INDEX, &c.0);
            offsets.push((*channel, self.position));
            self.emit(&r)?;
        }
        self.chunk_indexes.push(ChunkIndex {
            start: chunk.start,
            end: chunk.end,
            chunk_offset,
            chunk_length,
            message_index_offsets: offsets,
            message_index_length: self.position - index_start,
            size,
        });
        Ok(())
    }

    /// Closes the last chunk, writes Data End, the summary, the summary offsets and the
    /// footer, flushes, and returns the output.
    pub fn finish(mut self) -> Result<W, McapError> {
        self.close_chunk()?;
        let mut end = Vec::new();
        record(&mut end, opcode::DATA_END, &0u32.to_le_bytes());
        self.emit(&end)?;

        let summary_start = self.position;
        let mut summary = Vec::new();
        let mut groups: Vec<(u8, u64, u64)> = Vec::new();
        let mut group = |summary: &mut Vec<u8>, op: u8, records: Vec<Vec<u8>>| {
            if records.is_empty() {
                return;
            }
            let start = summary_start + summary.len() as u64;
            for r in records {
                summary.extend_from_slice(&r);
            }
            groups.push((op, start, summary_start + summary.len() as u64 - start));
        };
        group(
            &mut summary,
            opcode::SCHEMA,
            self.schemas.iter().map(schema_record).collect(),
        );
        group(
            &mut summary,
            opcode::CHANNEL,
            self.channels.iter().map(channel_record).collect(),
        );
        let mut stats = Content::default();
        let mut counts = Content::default();
        for (channel, n) in &self.counts {
            counts.u16(*channel).u64(*n);
        }
        let (start, end) = if self.message_count == 0 {
            (0, 0)
        } else {
            (self.message_start, self.message_end)
        };
        stats
            .u64(self.message_count)
            .u16(self.schemas.len() as u16)
            .u32(self.channels.len() as u32)
            .u32(0)
            .u32(0)
            .u32(self.chunk_indexes.len() as u32)
            .u64(start)
            .u64(end)
            .bytes32(&counts.0);
        let mut r = Vec::new();
        record(&mut r, opcode::STATISTICS, &stats.0);
        group(&mut summary, opcode::STATISTICS, vec![r]);
        let chunk_records = self
            .chunk_indexes
            .iter()
            .map(|ci| {
                let mut offsets = Content::default();
                for (channel, o) in &ci.message_index_offsets {
                    offsets.u16(*channel).u64(*o);
                }
                let mut c = Content::default();
                c.u64(ci.start)
                    .u64(ci.end)
                    .u64(ci.chunk_offset)
                    .u64(ci.chunk_length)
                    .bytes32(&offsets.0)
                    .u64(ci.message_index_length)
                    .string("")
                    .u64(ci.size)
                    .u64(ci.size);
                let mut r = Vec::new();
                record(&mut r, opcode::CHUNK_INDEX, &c.0);
                r
            })
            .collect();
        group(&mut summary, opcode::CHUNK_INDEX, chunk_records);
        self.emit(&summary)?;

        let summary_offset_start = self.position;
        let mut offsets = Vec::new();
        for (op, start, length) in &groups {
            let mut c = Content::default();
            c.u8(*op).u64(*start).u64(*length);
            record(&mut offsets, opcode::SUMMARY_OFFSET, &c.0);
        }
        self.emit(&offsets)?;
        let mut c = Content::default();
        c.u64(summary_start).u64(summary_offset_start).u32(0);
        let mut tail = Vec::new();
        record(&mut tail, opcode::FOOTER, &c.0);
        tail.extend_from_slice(&MAGIC);
        self.emit(&tail)?;
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_matches_the_standard_check_value() {
        // The CRC-32/ISO-HDLC check value of "123456789".
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32_update(crc32(b"1234"), b"56789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn a_file_starts_and_ends_with_the_magic_and_its_footer_points_at_the_summary() {
        let mut w = McapWriter::new(Vec::new(), "test").expect("header");
        let s = w.add_schema("s", "jsonschema", b"{}").expect("schema");
        let c = w.add_channel(s, "/a", "json").expect("channel");
        w.write(c, 5, b"{\"x\":1}").expect("message");
        let bytes = w.finish().expect("finish");
        assert_eq!(&bytes[..8], &MAGIC);
        assert_eq!(&bytes[bytes.len() - 8..], &MAGIC);
        let footer = &bytes[bytes.len() - 8 - 29..bytes.len() - 8];
        assert_eq!(footer[0], opcode::FOOTER);
        assert_eq!(u64::from_le_bytes(footer[1..9].try_into().expect("8")), 20);
        let summary_start = u64::from_le_bytes(footer[9..17].try_into().expect("8")) as usize;
        assert_eq!(bytes[summary_start], opcode::SCHEMA);
    }

    #[test]
    fn unknown_channels_are_errors() {
        let mut w = McapWriter::new(Vec::new(), "test").expect("header");
        assert!(matches!(
            w.write(3, 0, b""),
            Err(McapError::UnknownChannel(3))
        ));
    }
}
