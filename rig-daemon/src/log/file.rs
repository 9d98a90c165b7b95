//! One MCAP log file: the counted, fail-latching OS file under it, the writer, its channels, and what
//! has been written to it since the last flush.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};

use super::codec::SCHEMAS;
use crate::histogram::Histogram;

/// Channel index into [`LogFile::channels`].
#[derive(Debug, Clone, Copy)]
pub enum Chan {
    State = 0,
    Timing = 1,
    Events = 2,
    Params = 3,
    Experiment = 4,
}

/// Disk faults a test injects into the logger's writes.
#[derive(Debug, Default)]
pub struct DiskFault {
    /// While set, every write fails with ENOSPC (a full disk).
    pub full: AtomicBool,
    /// Every write first sleeps this long, microseconds (a slow disk; 0 = none).
    pub write_delay_us: AtomicU64,
}

/// Shared between the writer stack and the logger: the file's position, a fail latch, and an optional
/// injected fault (tests).
#[derive(Default)]
pub struct Latch {
    failed: AtomicBool,
    pos: AtomicU64,
    /// Injected disk faults (tests).
    pub fault: Option<Arc<DiskFault>>,
}

impl Latch {
    /// True once any write failed: nothing more reaches the file after a failure, so a half-written
    /// record is never followed by more data.
    pub fn failed(&self) -> bool {
        self.failed.load(Ordering::Relaxed)
    }
    /// Bytes in the file so far.
    pub fn pos(&self) -> u64 {
        self.pos.load(Ordering::Relaxed)
    }
    fn fail(&self) {
        self.failed.store(true, Ordering::Relaxed);
    }
}

/// The OS file, counting bytes (per file and in total) and refusing every write after the first failure.
pub struct TrackedFile {
    file: File,
    pos: u64,
    latch: Arc<Latch>,
    total: Arc<AtomicU64>,
}

impl Write for TrackedFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.latch.failed() {
            return Err(io::Error::other("an earlier write to this log file failed"));
        }
        if let Some(f) = self.latch.fault.as_ref() {
            let delay = f.write_delay_us.load(Ordering::Relaxed);
            if delay > 0 {
                std::thread::sleep(std::time::Duration::from_micros(delay));
            }
            if f.full.load(Ordering::Relaxed) {
                self.latch.fail();
                return Err(io::Error::from_raw_os_error(libc::ENOSPC));
            }
        }
        match self.file.write(buf) {
            Ok(n) => {
                self.pos += n as u64;
                self.latch.pos.store(self.pos, Ordering::Relaxed);
                self.total.fetch_add(n as u64, Ordering::Relaxed);
                Ok(n)
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => Err(e),
            Err(e) => {
                self.latch.fail();
                Err(e)
            }
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        if self.latch.failed() {
            return Err(io::Error::other("an earlier write to this log file failed"));
        }
        self.file.flush()
    }
}

impl Seek for TrackedFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        // The writer asks for its position at every chunk; answer that without a system call.
        if pos == SeekFrom::Current(0) {
            return Ok(self.pos);
        }
        self.pos = self.file.seek(pos)?;
        Ok(self.pos)
    }
}

/// What the file's "config" metadata record says.
pub struct Header<'a> {
    pub info: &'a super::RunInfo,
    pub index: u64,
    pub reason: &'a str,
    pub previous: Option<&'a Path>,
}

/// An open log file.
pub struct LogFile {
    pub path: PathBuf,
    writer: mcap::Writer<BufWriter<TrackedFile>>,
    handle: File,
    pub latch: Arc<Latch>,
    channels: [u16; 5],
    pub opened: Instant,
    /// MCAP messages and RT messages written since the last successful flush.
    pub pending_mcap: u64,
    pub pending_msgs: u64,
    /// RT messages committed to the file by flushes (lost with it if the file is unlinked).
    pub committed_msgs: u64,
    /// Cycle of the file's first RT message.
    pub first_cycle: Option<u64>,
    /// Cycle of the first RT message since the last successful flush.
    pub first_pending: Option<u64>,
    /// Position after the last successful flush: a failure truncates the file back to it.
    good_pos: u64,
    pub latency: Histogram,
    pub exec: Histogram,
}

/// Writer options: zstd chunks built in memory and written whole (a crash leaves at most one torn
/// chunk at the end, never a chunk header with placeholder lengths), single-threaded compression
/// (the RT thread owns a core), summary and indexes on finish.
fn options(zstd_level: u32, chunk_size: u64) -> WriteOptions {
    WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .compression_level(zstd_level)
        .compression_threads(0)
        .chunk_size(Some(chunk_size))
        .disable_seeking(true)
        .library(format!("rig-daemon {} ({})", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER))
}

impl LogFile {
    /// Write header, schemas, channels and the "config" metadata into the freshly created `file`, and
    /// flush them to the OS. On error the caller removes the file.
    pub fn create(
        path: PathBuf,
        file: File,
        fault: Option<Arc<DiskFault>>,
        total: Arc<AtomicU64>,
        zstd_level: u32,
        chunk_size: u64,
        header: &Header<'_>,
    ) -> Result<LogFile, String> {
        let handle = file.try_clone().map_err(|e| e.to_string())?;
        let latch = Arc::new(Latch { fault, ..Default::default() });
        let tracked = TrackedFile { file, pos: 0, latch: latch.clone(), total };
        let mut writer = options(zstd_level, chunk_size)
            .create(BufWriter::with_capacity(64 * 1024, tracked))
            .map_err(|e| mcap_error(&e))?;
        let mut channels = [0u16; 5];
        for (slot, s) in channels.iter_mut().zip(SCHEMAS) {
            let schema = writer.add_schema(s.name, "protobuf", s.fds).map_err(|e| mcap_error(&e))?;
            *slot = writer.add_channel(schema, s.topic, "protobuf", &BTreeMap::new()).map_err(|e| mcap_error(&e))?;
        }
        let info = header.info;
        let mut meta = BTreeMap::from([
            ("config_toml".to_string(), info.config_toml.clone()),
            ("period_ns".to_string(), info.period_ns.to_string()),
            ("backend".to_string(), info.backend.clone()),
            ("version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
            ("started_unix_ns".to_string(), info.started_unix_ns.to_string()),
            ("file_index".to_string(), header.index.to_string()),
            ("opened_because".to_string(), header.reason.to_string()),
        ]);
        if let Some(p) = header.previous {
            meta.insert("previous_file".into(), p.file_name().unwrap_or_default().to_string_lossy().into_owned());
        }
        writer.write_metadata(&Metadata { name: "config".into(), metadata: meta }).map_err(|e| mcap_error(&e))?;
        if !info.experiment_json.is_empty() {
            let meta = BTreeMap::from([
                ("plan_json".to_string(), info.experiment_json.clone()),
                ("plan_toml".to_string(), info.experiment_toml.clone()),
            ]);
            writer
                .write_metadata(&Metadata { name: "experiment".into(), metadata: meta })
                .map_err(|e| mcap_error(&e))?;
        }
        writer.flush().map_err(|e| mcap_error(&e))?;
        let good_pos = latch.pos();
        Ok(LogFile {
            path,
            writer,
            handle,
            latch,
            channels,
            opened: Instant::now(),
            pending_mcap: 0,
            pending_msgs: 0,
            committed_msgs: 0,
            first_cycle: None,
            first_pending: None,
            good_pos,
            latency: Histogram::new(),
            exec: Histogram::new(),
        })
    }

    /// Append one message to the open chunk.
    #[inline]
    pub fn write(&mut self, chan: Chan, cycle: u64, t_ns: u64, data: &[u8]) -> Result<(), String> {
        let header = MessageHeader {
            channel_id: self.channels[chan as usize],
            sequence: cycle as u32,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.writer.write_to_known_channel(&header, data).map_err(|e| mcap_error(&e))?;
        self.pending_mcap += 1;
        Ok(())
    }

    /// Close the open chunk and hand it to the OS. Returns the MCAP messages it committed.
    pub fn flush(&mut self) -> Result<u64, String> {
        self.writer.flush().map_err(|e| mcap_error(&e))?;
        self.good_pos = self.latch.pos();
        self.committed_msgs += std::mem::take(&mut self.pending_msgs);
        self.first_pending = None;
        Ok(std::mem::take(&mut self.pending_mcap))
    }

    /// True when the file has no name left (it, or its directory, was deleted): writes still succeed
    /// into the orphaned inode and vanish with it, so the logger must notice and open a new file.
    pub fn unlinked(&self) -> bool {
        use std::os::unix::fs::MetadataExt;
        self.handle.metadata().is_ok_and(|m| m.nlink() == 0)
    }

    /// Bytes on disk.
    pub fn bytes(&self) -> u64 {
        self.latch.pos()
    }

    /// Flush, write the "timing_histograms" metadata, the summary and the index, and sync the file.
    /// Returns the MCAP messages committed. On error the file is cut back to its last complete flush
    /// (readable, without a summary) and the error says how many RT messages went with it.
    pub fn close(mut self) -> Result<u64, CloseError> {
        let committed = match self.flush() {
            Ok(n) => n,
            Err(error) => return Err(CloseError { committed: 0, error, lost: self.abandon() }),
        };
        let meta = histogram_metadata(&self.latency, &self.exec);
        let done = self
            .writer
            .write_metadata(&Metadata { name: "timing_histograms".into(), metadata: meta })
            .and_then(|_| self.writer.finish().map(drop));
        if let Err(e) = done {
            return Err(CloseError { committed, error: mcap_error(&e), lost: self.abandon() });
        }
        let LogFile { writer, handle, latch, good_pos, .. } = self;
        // The writer is finished: take the buffered stream out rather than flushing through it.
        let mut stream = writer.into_inner();
        if let Err(e) = stream.flush() {
            latch.fail();
            drop(stream);
            let _ = handle.set_len(good_pos);
            return Err(CloseError { committed, error: e.to_string(), lost: (0, None) });
        }
        // The summary is down; a failed sync only costs durability against a power cut.
        let _ = handle.sync_data();
        Ok(committed)
    }

    /// After a write error: stop writing for good and cut the file back to its last complete flush, so
    /// it reads as a cleanly truncated log (no summary). Returns the RT messages lost with it and the
    /// cycle of the first.
    pub fn abandon(self) -> (u64, Option<u64>) {
        self.latch.fail();
        let lost = (self.pending_msgs, self.first_pending);
        let (handle, good_pos) = (self.handle, self.good_pos);
        drop(self.writer); // its drop tries finish(), which the latch refuses
        let _ = handle.set_len(good_pos);
        lost
    }
}

/// A close that failed.
pub struct CloseError {
    /// MCAP messages that did reach the file.
    pub committed: u64,
    /// What failed.
    pub error: String,
    /// RT messages lost, and the cycle of the first.
    pub lost: (u64, Option<u64>),
}

/// `latency_ns/<bucket lower edge>` and `exec_ns/<edge>` -> count, plus a summary line each.
pub fn histogram_metadata(latency: &Histogram, exec: &Histogram) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    for (name, h) in [("latency_ns", latency), ("exec_ns", exec)] {
        for (edge, count) in h.buckets() {
            m.insert(format!("{name}/{edge}"), count.to_string());
        }
        m.insert(format!("{name}.count"), h.count().to_string());
        m.insert(format!("{name}.below_zero"), h.below_zero().to_string());
        m.insert(format!("{name}.summary"), h.summary_us());
    }
    m
}

/// The writer's error, with the OS error under it when there is one.
fn mcap_error(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::{read_states, synthetic, RunInfo};
    use prost::Message;

    fn state(k: u64) -> Vec<u8> {
        super::super::codec::state(&synthetic::record(k)).encode_to_vec()
    }

    #[test]
    fn a_failing_writer_latches_and_leaves_a_readable_prefix() {
        let dir = synthetic::scratch_dir("file-fault");
        let path = dir.join("f.mcap");
        let file = std::fs::OpenOptions::new().write(true).create_new(true).open(&path).unwrap();
        let fault = Arc::new(DiskFault::default());
        let total = Arc::new(AtomicU64::new(0));
        let info = RunInfo::default();
        let header = Header { info: &info, index: 0, reason: "test", previous: None };
        let mut f = LogFile::create(path.clone(), file, Some(fault.clone()), total.clone(), 1, 4096, &header).unwrap();
        for k in 0..100 {
            f.write(Chan::State, k, k, &state(k)).unwrap();
            f.pending_msgs += 1;
        }
        assert_eq!(f.flush().unwrap(), 100);
        let good = f.bytes();
        assert_eq!(total.load(Ordering::Relaxed), good);
        fault.full.store(true, Ordering::Relaxed);
        let mut failed = false;
        for k in 100..200 {
            // Small chunks: the writer hits the file (and the fault) before the explicit flush.
            failed |= f.write(Chan::State, k, k, &state(k)).is_err();
            f.pending_msgs += u64::from(!failed);
        }
        failed |= f.flush().is_err();
        assert!(failed && f.latch.failed());
        // The fault is gone, but the latch keeps the file closed: nothing is appended after a failure.
        fault.full.store(false, Ordering::Relaxed);
        assert!(f.flush().is_err());
        let pending = f.pending_msgs;
        let (lost, _) = f.abandon();
        assert_eq!(lost, pending);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), good);
        let log = read_states(&path).unwrap();
        assert!(log.truncated);
        assert_eq!(log.records.len(), 100);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
