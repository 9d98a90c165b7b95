//! Reading rig logs back: a streaming [`LogReader`] over any file, and [`read_states`] that collects it.
//!
//! The reader walks the file from the start (it never needs the summary), so a log whose daemon was
//! killed, or whose disk filled, reads up to its last complete chunk: chunks are checked against their
//! CRC before any of their messages is yielded, and the first incomplete or damaged record ends the
//! walk with a `truncated` warning instead of an error.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{self, BufReader, Read};
use std::path::{Path, PathBuf};

use controllers::LawKind;
use mcap::records::Record as McapRecord;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use prost::Message;

use super::codec::{self, EVENTS, EXPERIMENT, PARAMS, STATE, TIMING};
use super::proto::{foxglove, rig};
use super::{LogError, RunInfo};
use crate::events::Level;
use crate::record::{Record, Timing};

/// An event read from `/rig/events`.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedEvent {
    /// Cycle (the message sequence, i.e. the cycle index modulo 2^32).
    pub cycle: u64,
    /// Time, ns.
    pub t_ns: u64,
    /// Severity.
    pub level: Level,
    /// The text, e.g. `fail-safe: bad-sample`.
    pub text: String,
}

/// A `/rig/params` message.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedParams {
    /// Cycle at which the law took effect.
    pub cycle: u64,
    /// Time, ns.
    pub t_ns: u64,
    /// The law and its parameters.
    pub law: LawKind,
}

/// What a `/rig/experiment` message marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepPhase {
    /// Step `index` starts at `cycle`.
    Start,
    /// The plan ran to its end at `cycle`.
    End,
    /// The run stopped during step `index - 1` at `cycle`.
    Aborted,
}

/// A `/rig/experiment` message.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedStep {
    /// Cycle.
    pub cycle: u64,
    /// Sample time, ns.
    pub t_ns: u64,
    /// Step index (for `End` / `Aborted`: steps applied).
    pub index: usize,
    /// Steps in the plan.
    pub steps: usize,
    /// Label (empty for `End` / `Aborted`).
    pub label: String,
    /// What it marks.
    pub phase: StepPhase,
}

/// The summary section's statistics, present only in a cleanly closed file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SummaryStats {
    /// Messages in the file.
    pub message_count: u64,
    /// Chunks in the file.
    pub chunk_count: u32,
    /// Messages per topic.
    pub per_topic: BTreeMap<String, u64>,
}

/// One item of a log, in file order.
#[derive(Debug, Clone, PartialEq)]
pub enum LogItem {
    /// A `/rig/state` message.
    State(Record),
    /// A `/rig/timing` message.
    Timing(Timing),
    /// A `/rig/events` message.
    Event(LoggedEvent),
    /// A `/rig/params` message.
    Params(LoggedParams),
    /// A `/rig/experiment` message.
    Step(LoggedStep),
    /// A channel record: a topic the file has (rig's own topics and any other program's).
    Channel {
        /// Topic.
        topic: String,
        /// Schema name (empty without a schema).
        schema: String,
        /// Message encoding.
        encoding: String,
    },
    /// A metadata record ("config", "experiment", "timing_histograms").
    Metadata {
        /// Record name.
        name: String,
        /// Its key-value pairs.
        map: BTreeMap<String, String>,
    },
    /// The summary's statistics (a cleanly closed file).
    Summary(SummaryStats),
    /// The file ends early or is damaged here; nothing follows. The text says where and why.
    Truncated(String),
}

/// Streams the items of a log file.
pub struct LogReader<R = BufReader<File>> {
    path: PathBuf,
    src: R,
    reader: LinearReader,
    topics: HashMap<u16, String>,
    schemas: HashMap<u16, String>,
    timing: bool,
    offset: u64,
    records_seen: u64,
    done: bool,
}

/// A chunk may decompress to at most this much: a damaged length field cannot make the reader allocate
/// more (rig's chunks are 1 MiB).
const RECORD_LIMIT: usize = 1 << 30;

impl LogReader {
    /// Open `path`. An empty file or one without the MCAP magic is an error naming the path.
    pub fn open(path: impl AsRef<Path>) -> Result<LogReader, LogError> {
        let path = path.as_ref().to_path_buf();
        let read_err = |error| LogError::Read { path: path.clone(), error };
        let mut file = File::open(&path).map_err(read_err)?;
        let mut magic = [0u8; 8];
        let n = read_full(&mut file, &mut magic).map_err(read_err)?;
        if n == 0 {
            return Err(LogError::Empty { path });
        }
        if magic[..n] != mcap::MAGIC[..n] {
            return Err(LogError::NotMcap { path });
        }
        drop(file);
        let file = File::open(&path).map_err(read_err)?;
        Ok(LogReader::new(path, BufReader::with_capacity(256 * 1024, file)))
    }
}

fn read_full(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

impl<R: Read> LogReader<R> {
    /// Read from any source; `path` names it in errors.
    pub fn new(path: PathBuf, src: R) -> LogReader<R> {
        let options =
            LinearReaderOptions::default().with_prevalidate_chunk_crcs(true).with_record_length_limit(RECORD_LIMIT);
        LogReader {
            path,
            src,
            reader: LinearReader::new_with_options(options),
            topics: HashMap::new(),
            schemas: HashMap::new(),
            timing: true,
            offset: 0,
            records_seen: 0,
            done: false,
        }
    }

    /// Skip decoding `/rig/timing` messages (analysis does not need them; it halves the decode work).
    pub fn without_timing(mut self) -> Self {
        self.timing = false;
        self
    }

    /// The walk ends early. Before the first record, only the end of the file (a log cut inside its
    /// header) is a truncation; anything else means the file is not a readable log.
    fn truncated(&mut self, why: String, eof: bool) -> Option<Result<LogItem, LogError>> {
        self.done = true;
        if self.records_seen == 0 && !eof {
            return Some(Err(LogError::Corrupt { path: self.path.clone(), reason: why }));
        }
        Some(Ok(LogItem::Truncated(why)))
    }

    fn decode<M: Message + Default>(
        &self,
        data: &[u8],
        topic: &str,
        seq: u32,
        schema: &'static str,
    ) -> Result<M, LogError> {
        M::decode(data).map_err(|e| self.decode_error(topic, seq, schema, e.to_string()))
    }

    fn decode_error(&self, topic: &str, sequence: u32, schema: &'static str, reason: String) -> LogError {
        LogError::Decode { path: self.path.clone(), topic: topic.into(), sequence, schema, reason }
    }

    /// Turn one MCAP record into an item, if it is one.
    fn item(&mut self, rec: McapRecord<'_>) -> Result<Option<LogItem>, LogError> {
        Ok(match rec {
            McapRecord::Channel(c) => {
                self.topics.insert(c.id, c.topic.clone());
                let schema = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                Some(LogItem::Channel { topic: c.topic, schema, encoding: c.message_encoding })
            }
            McapRecord::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
                None
            }
            McapRecord::Message { header, data } => {
                let seq = header.sequence;
                let Some(topic) = self.topics.get(&header.channel_id) else {
                    return Err(self.decode_error(
                        "?",
                        seq,
                        "a known channel",
                        format!("unknown channel {}", header.channel_id),
                    ));
                };
                match topic.as_str() {
                    t if t == STATE.topic => {
                        let m: rig::State = self.decode(&data, t, seq, STATE.name)?;
                        Some(LogItem::State(
                            codec::record(&m).map_err(|e| self.decode_error(STATE.topic, seq, STATE.name, e))?,
                        ))
                    }
                    t if t == TIMING.topic && !self.timing => None,
                    t if t == EXPERIMENT.topic => {
                        let m: rig::ExperimentStep = self.decode(&data, t, seq, EXPERIMENT.name)?;
                        let phase = match rig::experiment_step::Phase::try_from(m.phase) {
                            Ok(rig::experiment_step::Phase::Start) => StepPhase::Start,
                            Ok(rig::experiment_step::Phase::End) => StepPhase::End,
                            Ok(rig::experiment_step::Phase::Aborted) => StepPhase::Aborted,
                            Err(_) => {
                                let why = format!("unknown phase {}", m.phase);
                                return Err(self.decode_error(t, seq, EXPERIMENT.name, why));
                            }
                        };
                        Some(LogItem::Step(LoggedStep {
                            cycle: m.cycle,
                            t_ns: m.t_ns,
                            index: m.index as usize,
                            steps: m.steps as usize,
                            label: m.label,
                            phase,
                        }))
                    }
                    t if t == TIMING.topic => {
                        let m: rig::Timing = self.decode(&data, t, seq, TIMING.name)?;
                        Some(LogItem::Timing(codec::timing_from(&m)))
                    }
                    t if t == EVENTS.topic => {
                        let m: foxglove::Log = self.decode(&data, t, seq, EVENTS.name)?;
                        let ts = m.timestamp.unwrap_or_default();
                        let t_ns = (ts.seconds.max(0) as u64) * 1_000_000_000 + ts.nanos.max(0) as u64;
                        Some(LogItem::Event(LoggedEvent {
                            cycle: u64::from(seq),
                            t_ns,
                            level: codec::level_from(m.level),
                            text: m.message,
                        }))
                    }
                    t if t == PARAMS.topic => {
                        let m: rig::Params = self.decode(&data, t, seq, PARAMS.name)?;
                        let law =
                            codec::law_from(&m).map_err(|e| self.decode_error(PARAMS.topic, seq, PARAMS.name, e))?;
                        Some(LogItem::Params(LoggedParams { cycle: m.cycle, t_ns: m.t_ns, law }))
                    }
                    _ => None,
                }
            }
            McapRecord::Metadata(m) => Some(LogItem::Metadata { name: m.name, map: m.metadata }),
            McapRecord::Statistics(s) => {
                let per_topic = s
                    .channel_message_counts
                    .iter()
                    .map(|(id, n)| (self.topics.get(id).cloned().unwrap_or_else(|| format!("channel {id}")), *n))
                    .collect();
                Some(LogItem::Summary(SummaryStats {
                    message_count: s.message_count,
                    chunk_count: s.chunk_count,
                    per_topic,
                }))
            }
            _ => None,
        })
    }
}

impl<R: Read> Iterator for LogReader<R> {
    type Item = Result<LogItem, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        loop {
            let event = match self.reader.next_event() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(e)) => {
                    let eof = matches!(e, mcap::McapError::UnexpectedEof);
                    let why = match eof {
                        true => format!("the file ends inside a record at byte {}", self.offset),
                        false => format!("damaged record before byte {}: {e}", self.offset),
                    };
                    return self.truncated(why, eof);
                }
                Some(Ok(ev)) => ev,
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    let n = loop {
                        match self.src.read(self.reader.insert(need)) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                            Err(source) => {
                                self.done = true;
                                return Some(Err(LogError::Read { path: self.path.clone(), error: source }));
                            }
                        }
                    };
                    self.offset += n as u64;
                    self.reader.notify_read(n);
                }
                LinearReadEvent::Record { data, opcode } => {
                    let rec = match mcap::parse_record(opcode, data) {
                        Ok(r) => r.into_owned(),
                        Err(e) => {
                            let why = format!("record {opcode:#04x} before byte {} does not parse: {e}", self.offset);
                            return self.truncated(why, false);
                        }
                    };
                    if self.records_seen == 0 && !matches!(rec, McapRecord::Header(_)) {
                        self.done = true;
                        let reason = "the first record is not a header".to_string();
                        return Some(Err(LogError::Corrupt { path: self.path.clone(), reason }));
                    }
                    self.records_seen += 1;
                    match self.item(rec) {
                        Ok(Some(item)) => return Some(Ok(item)),
                        Ok(None) => {}
                        Err(e) => {
                            self.done = true;
                            return Some(Err(e));
                        }
                    }
                }
            }
        }
    }
}

/// A whole log, decoded.
#[derive(Debug, Clone, Default)]
pub struct ReadLog {
    /// The file.
    pub path: PathBuf,
    /// `/rig/state`, in file order.
    pub records: Vec<Record>,
    /// `/rig/timing`, in file order.
    pub timings: Vec<Timing>,
    /// `/rig/events`.
    pub events: Vec<LoggedEvent>,
    /// `/rig/params`.
    pub params: Vec<LoggedParams>,
    /// The "config" metadata record of the file.
    pub config: Option<RunInfo>,
    /// `/rig/experiment` messages (step starts and the plan's end).
    pub steps: Vec<LoggedStep>,
    /// Every metadata record (name, key-value pairs), "config" and "timing_histograms" included.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// The summary's statistics; None when the file was not closed cleanly.
    pub summary: Option<SummaryStats>,
    /// True when the file ends early (killed daemon, full disk) or is damaged: what is here is
    /// everything up to the last complete chunk.
    pub truncated: bool,
    /// Where and why it ends, when truncated.
    pub truncation: Option<String>,
}

impl ReadLog {
    /// The configuration TOML text the run used.
    pub fn config_toml(&self) -> Option<&str> {
        self.config.as_ref().map(|c| c.config_toml.as_str())
    }

    /// A metadata record by name (the first, if several).
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata.iter().find(|(n, _)| n == name).map(|(_, m)| m)
    }
}

/// Read a whole log: every record, event, law change and metadata record, and whether it was cut short.
/// A truncated file is read up to its last complete chunk (`truncated` is set); empty, non-MCAP or
/// corrupt files are errors naming the path.
pub fn read_states(path: impl AsRef<Path>) -> Result<ReadLog, LogError> {
    let path = path.as_ref();
    let mut log = ReadLog { path: path.to_path_buf(), ..Default::default() };
    for item in LogReader::open(path)? {
        match item? {
            LogItem::State(r) => log.records.push(r),
            LogItem::Timing(t) => log.timings.push(t),
            LogItem::Event(e) => log.events.push(e),
            LogItem::Params(p) => log.params.push(p),
            LogItem::Metadata { name, map } => {
                if name == "config" && log.config.is_none() {
                    log.config = Some(RunInfo {
                        config_toml: map.get("config_toml").cloned().unwrap_or_default(),
                        period_ns: map.get("period_ns").and_then(|v| v.parse().ok()).unwrap_or(0),
                        backend: map.get("backend").cloned().unwrap_or_default(),
                        started_unix_ns: map.get("started_unix_ns").and_then(|v| v.parse().ok()).unwrap_or(0),
                        ..Default::default()
                    });
                }
                log.metadata.push((name, map));
            }
            LogItem::Summary(s) => log.summary = Some(s),
            LogItem::Step(s) => log.steps.push(s),
            LogItem::Channel { .. } => {}
            LogItem::Truncated(why) => {
                log.truncated = true;
                log.truncation = Some(why);
            }
        }
    }
    Ok(log)
}
