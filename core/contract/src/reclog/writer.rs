//! Writing a recording: [`LogWriter`] (whole-record batches) and the background writer thread
//! behind a bounded channel ([`spawn_writer`]).

use super::*;

/// Writes a recording. Records are encoded into a buffer by [`LogWriter::push`] and written,
/// whole, by [`LogWriter::flush`]; the file therefore only ever grows by whole records.
pub struct LogWriter {
    file: File,
    path: PathBuf,
    buf: Vec<u8>,
    records: u64,
    bytes: u64,
}

impl LogWriter {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: &Path, header: &Header) -> Result<Self, LogError> {
        let io = |what| {
            let file = path.to_path_buf();
            move |source| LogError::Io { file, what, source }
        };
        let mut file = File::create(path).map_err(io("create the recording"))?;
        // Records are written in this build's layouts, so the header declares this build's
        // contract and kinds whatever header it was given (a copy of an older recording).
        let mut ours = header.clone();
        ours.contract_version = CONTRACT_VERSION;
        ours.kinds = known_kinds();
        let h = ours.encode();
        file.write_all(&h).map_err(io("write the header"))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
            buf: Vec::with_capacity(1 << 16),
            records: 0,
            bytes: h.len() as u64,
        })
    }

    /// Appends one record to the buffer (nothing reaches the file before [`Self::flush`]).
    pub fn push(&mut self, rec: &Record) {
        let start = self.buf.len();
        self.buf.extend_from_slice(&rec.item.kind().to_le_bytes());
        self.buf.extend_from_slice(&[0; 4]);
        self.buf.extend_from_slice(&rec.recv_time_ns.to_le_bytes());
        rec.item.encode(&mut self.buf);
        let crc = record_crc(&self.buf[start..]);
        self.buf[start + 4..start + 8].copy_from_slice(&crc.to_le_bytes());
        self.records += 1;
    }

    /// Bytes buffered but not yet written.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Records pushed so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Writes the buffered records to the file (one `write_all` of whole records).
    pub fn flush(&mut self) -> Result<(), LogError> {
        if self.buf.is_empty() {
            return Ok(());
        }
        self.file
            .write_all(&self.buf)
            .map_err(|source| LogError::Io {
                file: self.path.clone(),
                what: "write records",
                source,
            })?;
        self.bytes += self.buf.len() as u64;
        self.buf.clear();
        Ok(())
    }

    /// Writes the end mark, flushes and syncs the file to disk. Returns the end mark and the
    /// file's length.
    pub fn finish(mut self, end_time_ns: u64, dropped: u64) -> Result<(EndMark, u64), LogError> {
        let end = EndMark {
            end_time_ns,
            records: self.records,
            dropped,
            reserved: 0,
        };
        self.push(&Record {
            recv_time_ns: end_time_ns,
            item: Item::End(end),
        });
        self.flush()?;
        self.file.sync_all().map_err(|source| LogError::Io {
            file: self.path.clone(),
            what: "sync the recording to disk",
            source,
        })?;
        Ok((end, self.bytes))
    }
}

/// What the background writer did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterStats {
    /// Records written, the end mark not counted.
    pub records: u64,
    /// Records dropped because the queue was full.
    pub dropped: u64,
    /// File length, bytes.
    pub bytes: u64,
    /// True when the end mark was written (a [`RecordSender::finish`]).
    pub clean: bool,
}

// Records travel by value: boxing them would allocate once per sample.
#[allow(clippy::large_enum_variant)]
enum Msg {
    Record(Record),
    Finish(u64),
}

/// The receiving side's handle on a background writer thread ([`spawn_writer`]).
pub struct RecordSender {
    tx: Option<Sender<Msg>>,
    dropped: u64,
    handle: Option<std::thread::JoinHandle<Result<WriterStats, LogError>>>,
}

/// Starts a thread that writes records handed to it through a bounded channel of `capacity`
/// records, flushing every `flush_every` (and whenever 1 MiB is pending). The caller never
/// blocks: a record offered to a full channel is dropped and counted.
pub fn spawn_writer(
    mut writer: LogWriter,
    capacity: usize,
    flush_every: Duration,
) -> std::io::Result<RecordSender> {
    let (tx, rx) = bounded::<Msg>(capacity);
    let handle = std::thread::Builder::new()
        .name("reclog-writer".into())
        .spawn(move || -> Result<WriterStats, LogError> {
            let mut next_flush = Instant::now() + flush_every;
            loop {
                let msg = rx.recv_deadline(next_flush);
                match msg {
                    Ok(Msg::Record(r)) => {
                        writer.push(&r);
                        if writer.pending() >= 1 << 20 {
                            writer.flush()?;
                        }
                    }
                    Ok(Msg::Finish(dropped)) => {
                        let records = writer.records();
                        let end_ns = crate::clock::monotonic_ns();
                        let (_, bytes) = writer.finish(end_ns, dropped)?;
                        return Ok(WriterStats {
                            records,
                            dropped,
                            bytes,
                            clean: true,
                        });
                    }
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => {
                        writer.flush()?;
                        return Ok(WriterStats {
                            records: writer.records(),
                            dropped: 0,
                            bytes: writer.bytes,
                            clean: false,
                        });
                    }
                }
                let now = Instant::now();
                if now >= next_flush {
                    writer.flush()?;
                    next_flush = now + flush_every;
                }
            }
        })?;
    Ok(RecordSender {
        tx: Some(tx),
        dropped: 0,
        handle: Some(handle),
    })
}

impl RecordSender {
    /// Hands a record to the writer without waiting. Returns false when the writer has
    /// stopped (a write failed: [`Self::finish`] returns the error); a full queue drops the
    /// record, counts it and returns true.
    pub fn offer(&mut self, rec: Record) -> bool {
        let Some(tx) = &self.tx else { return false };
        match tx.try_send(Msg::Record(rec)) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                self.dropped += 1;
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Waits for the writer to write everything queued and the end mark, flush and sync.
    pub fn finish(mut self) -> Result<WriterStats, LogError> {
        if let Some(tx) = self.tx.take() {
            // Blocking: the writer is draining the queue, so there is room soon.
            let _ = tx.send(Msg::Finish(self.dropped));
        }
        let h = self.handle.take().expect("joined once");
        match h.join() {
            Ok(r) => r.map(|mut s| {
                s.dropped = self.dropped;
                s
            }),
            Err(_) => panic!("the recording writer thread panicked"),
        }
    }
}

impl Drop for RecordSender {
    fn drop(&mut self) {
        // Without finish(): let the writer flush what it has and stop, without an end mark.
        self.tx.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
