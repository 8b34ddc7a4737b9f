//! Reading an MCAP recording back (`graspd replay`): a streaming reader of the records
//! [`super::mcap`] writes (and of any unchunked or uncompressed-chunk MCAP file), and the
//! summary of a recording: its duration, per topic the message count and rate, and the
//! task events.
//!
//! The reader checks what it reads: the magic at both ends, record lengths against the
//! file, each chunk's CRC (when not 0), and that every Message Index entry points at a
//! message of its channel with its log time. Compressed chunks (zstd, lz4) are reported,
//! not read: graspd never writes them.
//!
//! A file cut off by a kill (no footer: the recorder never finished it) or damaged is
//! read up to the first record that is cut or fails a check: every intact chunk before it
//! is summarized and [`RecordingSummary::stopped`] names the byte offset and the reason.

use std::collections::BTreeMap;
use std::io::Read;

use super::mcap::{MAGIC, crc32, opcode};

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// Reading the file failed.
    #[error("reading the recording: {0}")]
    Io(#[from] std::io::Error),
    /// Not an MCAP file.
    #[error("not an MCAP file (no MCAP magic at its start)")]
    NotMcap,
    /// A record is cut off or malformed.
    #[error("malformed {what} record at byte {offset}: {why}")]
    Malformed {
        /// The record kind.
        what: &'static str,
        /// Its offset in the file (or in its chunk).
        offset: u64,
        /// What is wrong.
        why: String,
    },
    /// A chunk's CRC does not match its records.
    #[error("chunk at byte {offset}: CRC {found:#010x} ≠ recorded {recorded:#010x}")]
    Crc {
        /// Offset of the chunk.
        offset: u64,
        /// CRC of its records.
        found: u32,
        /// CRC in the record.
        recorded: u32,
    },
    /// A compression this reader does not decode.
    #[error(
        "chunk at byte {offset} is compressed with `{compression}` (graspd writes uncompressed chunks only)"
    )]
    Compressed {
        /// Offset of the chunk.
        offset: u64,
        /// The compression named.
        compression: String,
    },
    /// The file ends without a footer and the trailing magic.
    #[error(
        "the recording ends in or before the record at byte {0}, without its footer (cut off: was graspd killed?)"
    )]
    Truncated(u64),
}

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TopicSummary {
    /// Topic name.
    pub topic: String,
    /// Schema name (e.g. `foxglove.FrameTransforms`); empty without a schema.
    pub schema: String,
    /// Message encoding (`json`).
    pub encoding: String,
    /// Messages.
    pub count: u64,
    /// First log time (ns).
    pub first_ns: u64,
    /// Last log time (ns).
    pub last_ns: u64,
}

impl TopicSummary {
    /// Messages per second between the first and the last message (0 for fewer than two).
    pub fn rate_hz(&self) -> f64 {
        if self.count < 2 || self.last_ns <= self.first_ns {
            return 0.0;
        }
        (self.count - 1) as f64 / ((self.last_ns - self.first_ns) as f64 * 1e-9)
    }
}

/// What `graspd replay` prints.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RecordingSummary {
    /// Per channel id.
    pub topics: BTreeMap<u16, TopicSummary>,
    /// First and last log time of any message (ns).
    pub span_ns: Option<(u64, u64)>,
    /// The messages of the task-event topic: `(log time ns, JSON text)`.
    pub events: Vec<(u64, String)>,
    /// Chunks read.
    pub chunks: u64,
    /// Message Index entries checked.
    pub indexed: u64,
    /// Where reading stopped before the footer (a cut-off or damaged file; `None`: read
    /// to the footer and its trailing magic). The rest of the summary is what came before.
    pub stopped: Option<Stopped>,
}

/// Where and why reading a recording stopped early ([`summarize`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stopped {
    /// Byte offset of the first record that could not be read.
    pub offset: u64,
    /// Why ([`ReadError`]'s message).
    pub reason: String,
}

impl RecordingSummary {
    /// Duration from the first to the last message (s).
    pub fn duration_s(&self) -> f64 {
        self.span_ns
            .map_or(0.0, |(a, b)| b.saturating_sub(a) as f64 * 1e-9)
    }

    /// Messages read.
    pub fn messages(&self) -> u64 {
        self.topics.values().map(|t| t.count).sum()
    }

    /// The summary of `topic`, if recorded.
    pub fn topic(&self, topic: &str) -> Option<&TopicSummary> {
        self.topics.values().find(|t| t.topic == topic)
    }
}

/// Little-endian field reader over one record's content.
struct Fields<'a> {
    bytes: &'a [u8],
    at: usize,
    what: &'static str,
    offset: u64,
}

impl<'a> Fields<'a> {
    fn new(bytes: &'a [u8], what: &'static str, offset: u64) -> Self {
        Fields {
            bytes,
            at: 0,
            what,
            offset,
        }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], ReadError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(ReadError::Malformed {
                what: self.what,
                offset: self.offset,
                why: format!(
                    "a field of {n} bytes at {} runs past the record's {} bytes",
                    self.at,
                    self.bytes.len()
                ),
            });
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u16(&mut self) -> Result<u16, ReadError> {
        Ok(u16::from_le_bytes(
            self.take(2)?.try_into().unwrap_or_default(),
        ))
    }
    fn u32(&mut self) -> Result<u32, ReadError> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().unwrap_or_default(),
        ))
    }
    fn u64(&mut self) -> Result<u64, ReadError> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().unwrap_or_default(),
        ))
    }
    fn string(&mut self) -> Result<String, ReadError> {
        let n = self.u32()? as usize;
        let b = self.take(n)?;
        Ok(String::from_utf8_lossy(b).into_owned())
    }
    fn rest(&mut self) -> &'a [u8] {
        let s = &self.bytes[self.at..];
        self.at = self.bytes.len();
        s
    }
}

/// Reads `(opcode, content)` records from a slice (a chunk's records).
fn slice_records(bytes: &[u8]) -> impl Iterator<Item = Result<(u64, u8, &[u8]), ReadError>> {
    let mut at = 0usize;
    std::iter::from_fn(move || {
        if at >= bytes.len() {
            return None;
        }
        let start = at;
        if bytes.len() - at < 9 {
            at = bytes.len();
            return Some(Err(ReadError::Malformed {
                what: "chunk",
                offset: start as u64,
                why: "a record header is cut off".into(),
            }));
        }
        let op = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap_or_default());
        let body = at + 9;
        let end = usize::try_from(len)
            .ok()
            .and_then(|l| body.checked_add(l))
            .filter(|&e| e <= bytes.len());
        let Some(end) = end else {
            at = bytes.len();
            return Some(Err(ReadError::Malformed {
                what: "chunk",
                offset: start as u64,
                why: format!("a record of {len} bytes runs past the chunk"),
            }));
        };
        at = end;
        Some(Ok((start as u64, op, &bytes[body..end])))
    })
}

/// A schema record's fields.
fn parse_schema(content: &[u8], offset: u64) -> Result<(u16, String), ReadError> {
    let mut f = Fields::new(content, "schema", offset);
    Ok((f.u16()?, f.string()?))
}

/// A channel record's fields: `(id, schema id, topic, message encoding)`.
fn parse_channel(content: &[u8], offset: u64) -> Result<(u16, u16, String, String), ReadError> {
    let mut f = Fields::new(content, "channel", offset);
    Ok((f.u16()?, f.u16()?, f.string()?, f.string()?))
}

/// A message record's fields: `(channel, log time, data)`.
fn parse_message(content: &[u8], offset: u64) -> Result<(u16, u64, &[u8]), ReadError> {
    let mut f = Fields::new(content, "message", offset);
    let channel = f.u16()?;
    let _sequence = f.u32()?;
    let log_time = f.u64()?;
    let _publish_time = f.u64()?;
    Ok((channel, log_time, f.rest()))
}

/// One record of a chunk, parsed.
enum Inner<'a> {
    Schema(u16, String),
    Channel(u16, u16, String, String),
    /// `(offset in the chunk's records, channel, log time, data)`.
    Message(u64, u16, u64, &'a [u8]),
}

/// The summary is built while reading.
struct Summarizer {
    summary: RecordingSummary,
    schemas: BTreeMap<u16, String>,
    events_topic: String,
}

impl Summarizer {
    fn schema(&mut self, id: u16, name: String) {
        self.schemas.insert(id, name);
    }

    fn channel(&mut self, id: u16, schema_id: u16, topic: String, encoding: String) {
        let schema = self.schemas.get(&schema_id).cloned().unwrap_or_default();
        let entry = self.summary.topics.entry(id).or_default();
        entry.topic = topic;
        entry.schema = schema;
        entry.encoding = encoding;
    }

    fn message(&mut self, channel: u16, log_time: u64, data: &[u8]) {
        let t = self.summary.topics.entry(channel).or_default();
        if t.count == 0 {
            t.first_ns = log_time;
            t.last_ns = log_time;
        }
        t.count += 1;
        t.first_ns = t.first_ns.min(log_time);
        t.last_ns = t.last_ns.max(log_time);
        if t.topic == self.events_topic {
            self.summary
                .events
                .push((log_time, String::from_utf8_lossy(data).into_owned()));
        }
        self.summary.span_ns = Some(match self.summary.span_ns {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
    }

    /// A chunk: checked and parsed whole first, then counted (a damaged chunk counts
    /// nothing). Returns `offset in the records → (channel, log time)`.
    fn chunk(
        &mut self,
        content: &[u8],
        offset: u64,
    ) -> Result<BTreeMap<u64, (u16, u64)>, ReadError> {
        let mut f = Fields::new(content, "chunk", offset);
        let _start = f.u64()?;
        let _end = f.u64()?;
        let uncompressed_size = f.u64()?;
        let crc = f.u32()?;
        let compression = f.string()?;
        let size = f.u64()?;
        let records = f.take(usize::try_from(size).unwrap_or(usize::MAX))?;
        if !compression.is_empty() {
            return Err(ReadError::Compressed {
                offset,
                compression,
            });
        }
        if records.len() as u64 != uncompressed_size {
            return Err(ReadError::Malformed {
                what: "chunk",
                offset,
                why: format!(
                    "{} bytes of records, {uncompressed_size} recorded",
                    records.len()
                ),
            });
        }
        if crc != 0 {
            let found = crc32(records);
            if found != crc {
                return Err(ReadError::Crc {
                    offset,
                    found,
                    recorded: crc,
                });
            }
        }
        let mut parsed = Vec::new();
        for r in slice_records(records) {
            let (at, op, body) = r?;
            parsed.push(match op {
                opcode::SCHEMA => {
                    let (id, name) = parse_schema(body, offset)?;
                    Inner::Schema(id, name)
                }
                opcode::CHANNEL => {
                    let (id, schema, topic, encoding) = parse_channel(body, offset)?;
                    Inner::Channel(id, schema, topic, encoding)
                }
                opcode::MESSAGE => {
                    let (channel, t, data) = parse_message(body, offset)?;
                    Inner::Message(at, channel, t, data)
                }
                _ => continue,
            });
        }
        self.summary.chunks += 1;
        let mut messages = BTreeMap::new();
        for record in parsed {
            match record {
                Inner::Schema(id, name) => self.schema(id, name),
                Inner::Channel(id, schema, topic, encoding) => {
                    self.channel(id, schema, topic, encoding)
                }
                Inner::Message(at, channel, t, data) => {
                    self.message(channel, t, data);
                    messages.insert(at, (channel, t));
                }
            }
        }
        Ok(messages)
    }

    /// Checks a Message Index record against the previous chunk's messages.
    fn message_index(
        &mut self,
        content: &[u8],
        offset: u64,
        chunk: &BTreeMap<u64, (u16, u64)>,
    ) -> Result<(), ReadError> {
        let mut f = Fields::new(content, "message index", offset);
        let channel = f.u16()?;
        let n = f.u32()? as usize;
        let list = f.take(n)?;
        let mut entries = Fields::new(list, "message index", offset);
        for _ in 0..n / 16 {
            let t = entries.u64()?;
            let at = entries.u64()?;
            if chunk.get(&at) != Some(&(channel, t)) {
                return Err(ReadError::Malformed {
                    what: "message index",
                    offset,
                    why: format!(
                        "entry (time {t}, offset {at}) of channel {channel} points at no such message"
                    ),
                });
            }
            self.summary.indexed += 1;
        }
        Ok(())
    }

    /// One record of the file at `offset`; `Ok(true)` at the footer.
    fn record(
        &mut self,
        op: u8,
        content: &[u8],
        offset: u64,
        state: &mut ReadState,
    ) -> Result<bool, ReadError> {
        match op {
            // The summary repeats schemas and channels; the data section's are enough.
            opcode::SCHEMA if !state.in_summary => {
                let (id, name) = parse_schema(content, offset)?;
                self.schema(id, name);
            }
            opcode::CHANNEL if !state.in_summary => {
                let (id, schema, topic, encoding) = parse_channel(content, offset)?;
                self.channel(id, schema, topic, encoding);
            }
            opcode::MESSAGE => {
                let (channel, t, data) = parse_message(content, offset)?;
                self.message(channel, t, data);
            }
            opcode::CHUNK => state.last_chunk = self.chunk(content, offset)?,
            opcode::MESSAGE_INDEX => self.message_index(content, offset, &state.last_chunk)?,
            opcode::DATA_END => state.in_summary = true,
            opcode::FOOTER => return Ok(true),
            _ => {}
        }
        Ok(false)
    }
}

/// Where the reader is between records.
#[derive(Default)]
struct ReadState {
    last_chunk: BTreeMap<u64, (u16, u64)>,
    in_summary: bool,
}

/// Reads a whole recording from `input` (streaming: one chunk in memory at a time) and
/// summarizes it; messages on `events_topic` are kept as text.
///
/// A file that is cut off (graspd killed: no footer) or damaged is summarized up to the
/// first record that cannot be read: every intact chunk and record before it counts, a
/// damaged chunk counts nothing, and [`RecordingSummary::stopped`] says where and why
/// reading stopped. Only a file that is not MCAP at all (or cannot be read from its
/// start) is an error.
pub fn summarize(input: impl Read, events_topic: &str) -> Result<RecordingSummary, ReadError> {
    let mut input = std::io::BufReader::new(input);
    let mut magic = [0u8; 8];
    input
        .read_exact(&mut magic)
        .map_err(|_| ReadError::NotMcap)?;
    if magic != MAGIC {
        return Err(ReadError::NotMcap);
    }
    let mut s = Summarizer {
        summary: RecordingSummary::default(),
        schemas: BTreeMap::new(),
        events_topic: events_topic.to_string(),
    };
    let mut state = ReadState::default();
    let mut position = 8u64;
    let mut content = Vec::new();
    let stop = |s: Summarizer, offset: u64, e: ReadError| {
        let mut summary = s.summary;
        summary.stopped = Some(Stopped {
            offset,
            reason: e.to_string(),
        });
        Ok(summary)
    };
    loop {
        let offset = position;
        let mut head = [0u8; 9];
        if input.read_exact(&mut head).is_err() {
            return stop(s, offset, ReadError::Truncated(offset));
        }
        let op = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
        content.clear();
        match (&mut input).take(len).read_to_end(&mut content) {
            Ok(got) if got as u64 == len => {}
            Ok(_) => return stop(s, offset, ReadError::Truncated(offset)),
            Err(e) => return stop(s, offset, ReadError::Io(e)),
        }
        position += 9 + len;
        match s.record(op, &content, offset, &mut state) {
            Ok(false) => {}
            Ok(true) => {
                let mut tail = [0u8; 8];
                if input.read_exact(&mut tail).is_err() {
                    return stop(s, position, ReadError::Truncated(position));
                }
                if tail != MAGIC {
                    let why = "no MCAP magic after the footer".into();
                    let e = ReadError::Malformed {
                        what: "footer",
                        offset,
                        why,
                    };
                    return stop(s, position, e);
                }
                return Ok(s.summary);
            }
            Err(e) => return stop(s, offset, e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::mcap::McapWriter;
    use super::*;

    fn two_topics(messages: u64) -> Vec<u8> {
        let mut w = McapWriter::new(Vec::new(), "test").expect("header");
        let s = w.add_schema("a.B", "jsonschema", b"{}").expect("schema");
        let a = w.add_channel(s, "/a", "json").expect("channel");
        let e = w.add_channel(s, "/events", "json").expect("channel");
        let big = vec![b'x'; 40_000];
        for k in 0..messages {
            w.write(a, 1_000_000_000 + k * 10_000_000, &big).expect("a");
            if k % 50 == 0 {
                let text = format!("{{\"k\":{k}}}");
                w.write(e, 1_000_000_000 + k * 10_000_000, text.as_bytes())
                    .expect("e");
            }
        }
        w.finish().expect("finish")
    }

    #[test]
    fn reads_back_counts_rates_events_and_checks_every_index_entry() {
        // 40 kB messages: several 1 MiB chunks.
        let bytes = two_topics(101);
        let s = summarize(bytes.as_slice(), "/events").expect("read");
        assert!(s.chunks >= 3, "{} chunks", s.chunks);
        let a = s.topic("/a").expect("/a");
        assert_eq!(
            (a.count, a.schema.as_str(), a.encoding.as_str()),
            (101, "a.B", "json")
        );
        assert!((a.rate_hz() - 100.0).abs() < 1e-9, "{}", a.rate_hz());
        assert!((s.duration_s() - 1.0).abs() < 1e-9);
        assert_eq!(s.events.len(), 3);
        assert_eq!(s.events[2].1, "{\"k\":100}");
        assert_eq!(s.indexed, 104);
    }

    #[test]
    fn a_cut_off_file_is_read_up_to_the_cut_at_any_offset_never_a_panic() {
        // 40 kB messages: 30 of them in several 1 MiB chunks.
        let bytes = two_topics(30);
        let full = summarize(bytes.as_slice(), "/events").expect("read");
        assert_eq!(full.stopped, None);
        assert!(full.chunks >= 2, "{} chunks", full.chunks);
        // Where each chunk record ends and where Data End starts, from the file's records.
        let (mut ends, mut data_end) = (Vec::new(), 0);
        let mut at = 8usize;
        while at + 9 <= bytes.len() {
            let op = bytes[at];
            let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8")) as usize;
            match op {
                opcode::CHUNK => ends.push(at + 9 + len),
                opcode::DATA_END => data_end = at,
                _ => {}
            }
            at += 9 + len;
        }
        let mut cuts: Vec<usize> = (8..bytes.len()).step_by(9973).collect();
        cuts.extend(ends.iter().flat_map(|&e| [e - 1, e, e + 1, e + 9, e + 100]));
        cuts.extend([data_end, data_end + 1]);
        cuts.extend([8, 9, 17, bytes.len() - 1, bytes.len() - 8, bytes.len() - 9]);
        let mut last = (0, 0);
        cuts.sort_unstable();
        for cut in cuts {
            let s = summarize(&bytes[..cut], "/events").expect("MCAP magic is there");
            let stopped = s.stopped.as_ref().unwrap_or_else(|| panic!("cut at {cut}"));
            assert!(stopped.offset <= cut as u64, "cut at {cut}: {stopped:?}");
            assert!(stopped.reason.contains("without its footer"), "{stopped:?}");
            // Exactly the chunks that end before the cut, whole, with their events.
            let whole = ends.iter().filter(|&&e| e <= cut).count() as u64;
            assert_eq!(s.chunks, whole, "cut at {cut}");
            let a = s.topic("/a").map_or(0, |t| t.count);
            assert!(
                a <= 30 && (a, s.chunks) >= last,
                "cut at {cut}: {a} messages"
            );
            if cut >= data_end {
                assert_eq!((a, s.events.len()), (30, 1), "cut at {cut}");
            }
            last = (a, s.chunks);
        }
        assert_eq!(last.0, 30);
    }

    #[test]
    fn a_damaged_chunk_counts_nothing_and_not_mcap_is_an_error() {
        let bytes = two_topics(30);
        let mut flipped = bytes.clone();
        let k = flipped.len() / 3;
        flipped[k] ^= 0x55;
        let s = summarize(flipped.as_slice(), "/events").expect("magic");
        let stopped = s.stopped.clone().expect("stopped at the damage");
        assert!(stopped.offset <= k as u64, "{stopped:?}");
        assert!(s.topic("/a").map_or(0, |t| t.count) < 30);
        for short in [&b""[..], b"\x89MCA", b"not an mcap file"] {
            assert!(matches!(
                summarize(short, "/events"),
                Err(ReadError::NotMcap)
            ));
        }
    }
}
