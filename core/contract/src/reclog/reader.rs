//! Reading a recording: [`LogReader`] record by record, with torn-tail detection ([`Ending`]),
//! and [`read_all`].

use super::*;

/// How a recording ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Not known yet (the reader has not reached the end).
    Unread,
    /// The end mark is the last record: the recorder stopped cleanly.
    Clean(EndMark),
    /// The file ends after a whole record but without the end mark (recorder killed, or
    /// still running).
    NoEndMark,
    /// The file ends inside a record: `bytes` bytes from `offset` were skipped.
    TornTail {
        /// Offset of the incomplete record.
        offset: u64,
        /// Its bytes present in the file.
        bytes: u64,
    },
}

impl Ending {
    /// True for [`Ending::Clean`].
    pub fn is_clean(&self) -> bool {
        matches!(self, Ending::Clean(_))
    }

    /// A one-line description.
    pub fn describe(&self) -> String {
        match self {
            Ending::Unread => "not read to the end".into(),
            Ending::Clean(e) => format!(
                "cleanly (end record: {} records, {} dropped by the recorder)",
                e.records, e.dropped
            ),
            Ending::NoEndMark => {
                "without an end record (the recorder was killed or is still running)".into()
            }
            Ending::TornTail { offset, bytes } => format!(
                "with a torn record at offset {offset} ({bytes} bytes skipped; the recorder was killed while writing)"
            ),
        }
    }
}

/// Reads a recording record by record.
pub struct LogReader {
    input: BufReader<File>,
    path: PathBuf,
    header: Header,
    sizes: Vec<(u32, usize)>,
    offset: u64,
    ending: Ending,
    buf: Vec<u8>,
}

/// Reads into `buf` until it is full or the input ends; returns the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

impl LogReader {
    /// Opens `path` and reads and checks its header.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let file = File::open(path).map_err(|source| LogError::Io {
            file: path.to_path_buf(),
            what: "open the recording",
            source,
        })?;
        let mut input = BufReader::with_capacity(1 << 16, file);
        let p = || path.to_path_buf();
        let io = |source| LogError::Io {
            file: path.to_path_buf(),
            what: "read the recording",
            source,
        };
        let mut fixed = [0u8; HEADER_FIXED];
        let n = read_full(&mut input, &mut fixed).map_err(io)?;
        if n >= 8 && fixed[0..8] != MAGIC || n < 8 && fixed[..n] != MAGIC[..n] {
            return Err(LogError::NotARecording { file: p() });
        }
        if n < HEADER_FIXED {
            return Err(LogError::Truncated {
                file: p(),
                offset: n as u64,
                reason: format!(
                    "the file ends inside the header ({n} of {HEADER_FIXED} bytes of its fixed part)"
                ),
            });
        }
        let format_version = u32::get(&fixed[8..]);
        if format_version != FORMAT_VERSION {
            return Err(LogError::UnsupportedFormat {
                file: p(),
                found: format_version,
            });
        }
        let contract_version = u32::get(&fixed[12..]);
        if !READABLE_CONTRACTS.contains(&contract_version) {
            return Err(LogError::ContractMismatch {
                file: p(),
                found: contract_version,
                expected: CONTRACT_VERSION,
            });
        }
        let header_len = u32::get(&fixed[16..]) as usize;
        let kind_count = u32::get(&fixed[20..]) as usize;
        let prefix_len = u32::get(&fixed[40..]) as usize;
        let corrupt = |offset: u64, reason: String| LogError::Corrupt {
            file: p(),
            offset,
            reason,
        };
        if kind_count > MAX_KINDS {
            return Err(corrupt(
                20,
                format!("{kind_count} record kinds declared (at most {MAX_KINDS})"),
            ));
        }
        if prefix_len > MAX_PREFIX {
            return Err(corrupt(
                40,
                format!("service prefix of {prefix_len} bytes (at most {MAX_PREFIX})"),
            ));
        }
        let expect = HEADER_FIXED + KIND_ENTRY * kind_count + prefix_len.next_multiple_of(8);
        if header_len != expect {
            return Err(corrupt(
                16,
                format!(
                    "header length {header_len} does not match its {kind_count} kinds and \
                     {prefix_len}-byte prefix ({expect} expected)"
                ),
            ));
        }
        let mut rest = vec![0u8; header_len - HEADER_FIXED];
        let m = read_full(&mut input, &mut rest).map_err(io)?;
        if m < rest.len() {
            return Err(LogError::Truncated {
                file: p(),
                offset: (HEADER_FIXED + m) as u64,
                reason: format!(
                    "the file ends inside the header ({} of {header_len} bytes)",
                    HEADER_FIXED + m
                ),
            });
        }
        let mut kinds = Vec::with_capacity(kind_count);
        let mut sizes = Vec::with_capacity(kind_count);
        for i in 0..kind_count {
            let e = &rest[KIND_ENTRY * i..KIND_ENTRY * (i + 1)];
            let off = (HEADER_FIXED + KIND_ENTRY * i) as u64;
            let k = u32::get(e);
            let size = u32::get(&e[4..]);
            let name_bytes = &e[8..8 + TYPE_NAME_LEN];
            // The writer stores at most TYPE_NAME_LEN - 1 bytes of UTF-8 and a NUL after them.
            let Some(name_end) = name_bytes.iter().position(|&c| c == 0) else {
                return Err(corrupt(
                    off,
                    format!("record kind {k}: the type name has no terminating NUL"),
                ));
            };
            let Ok(type_name) = std::str::from_utf8(&name_bytes[..name_end]).map(str::to_owned)
            else {
                return Err(corrupt(
                    off,
                    format!("record kind {k}: the type name is not UTF-8"),
                ));
            };
            if let Some(ours) = known_kinds().into_iter().find(|x| x.kind == k) {
                if ours.type_name != type_name {
                    return Err(corrupt(
                        off,
                        format!(
                            "record kind {k} declared as {type_name:?}; this build's kind {k} is \
                             {:?}",
                            ours.type_name
                        ),
                    ));
                }
            }
            if let Some(ours) = payload_size(k) {
                let older_status = k == kind::STATUS
                    && contract_version < CONTRACT_VERSION
                    && size as usize == super::status_size(contract_version);
                if size as usize != ours && !older_status {
                    return Err(corrupt(
                        off,
                        format!(
                            "record kind {k} ({type_name}) declared with {size}-byte payloads; \
                             this build's layout has {ours} bytes"
                        ),
                    ));
                }
            }
            if size == 0 || size % 8 != 0 || size > 1 << 20 {
                return Err(corrupt(
                    off,
                    format!("record kind {k} ({type_name}) has an invalid payload size {size}"),
                ));
            }
            if sizes.iter().any(|&(kk, _)| kk == k) {
                return Err(corrupt(off, format!("record kind {k} declared twice")));
            }
            sizes.push((k, size as usize));
            kinds.push(KindInfo {
                kind: k,
                size,
                type_name,
            });
        }
        let pstart = KIND_ENTRY * kind_count;
        let service_prefix = String::from_utf8(rest[pstart..pstart + prefix_len].to_vec())
            .map_err(|_| {
                corrupt(
                    (HEADER_FIXED + pstart) as u64,
                    "the service prefix is not UTF-8".into(),
                )
            })?;
        let header = Header {
            format_version,
            contract_version,
            start_time_ns: u64::get(&fixed[24..]),
            start_unix_ns: u64::get(&fixed[32..]),
            service_prefix,
            kinds,
        };
        Ok(Self {
            input,
            path: path.to_path_buf(),
            header,
            sizes,
            offset: header_len as u64,
            ending: Ending::Unread,
            buf: Vec::with_capacity(256),
        })
    }

    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// How the file ended; [`Ending::Unread`] until [`Self::next_record`] returned `None`.
    pub fn ending(&self) -> Ending {
        self.ending
    }

    /// Offset of the next record.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// The next record with its offset, or `None` at the end of the file (see
    /// [`Self::ending`]). Records of kinds declared in the header but unknown to this build
    /// are skipped.
    pub fn next_record(&mut self) -> Result<Option<(u64, Record)>, LogError> {
        loop {
            if self.ending != Ending::Unread {
                return Ok(None);
            }
            let at = self.offset;
            let io = |source| LogError::Io {
                file: self.path.clone(),
                what: "read the recording",
                source,
            };
            let mut head = [0u8; RECORD_HEADER];
            let n = read_full(&mut self.input, &mut head).map_err(io)?;
            if n == 0 {
                self.ending = Ending::NoEndMark;
                return Ok(None);
            }
            if n < RECORD_HEADER {
                self.ending = Ending::TornTail {
                    offset: at,
                    bytes: n as u64,
                };
                return Ok(None);
            }
            let k = u32::get(&head);
            let Some(&(_, size)) = self.sizes.iter().find(|&&(kk, _)| kk == k) else {
                return Err(LogError::Corrupt {
                    file: self.path.clone(),
                    offset: at,
                    reason: format!("record of kind {k}, which the header does not declare"),
                });
            };
            self.buf.clear();
            self.buf.extend_from_slice(&head);
            self.buf.resize(RECORD_HEADER + size, 0);
            let m = read_full(&mut self.input, &mut self.buf[RECORD_HEADER..]).map_err(io)?;
            if m < size {
                self.ending = Ending::TornTail {
                    offset: at,
                    bytes: (RECORD_HEADER + m) as u64,
                };
                return Ok(None);
            }
            let stored = u32::get(&head[4..]);
            let computed = record_crc(&self.buf);
            if stored != computed {
                return Err(LogError::Corrupt {
                    file: self.path.clone(),
                    offset: at,
                    reason: format!(
                        "checksum mismatch in a {} record (stored {stored:#010x}, computed \
                         {computed:#010x})",
                        kind::name(k)
                    ),
                });
            }
            self.offset += (RECORD_HEADER + size) as u64;
            let recv_time_ns = u64::get(&head[8..]);
            let Some(item) = Item::decode(k, &self.buf[RECORD_HEADER..]) else {
                continue; // a kind this build does not know: skipped
            };
            if let Item::End(e) = item {
                // The end mark must be the last record.
                let mut probe = [0u8; 1];
                let extra =
                    read_full(&mut self.input, &mut probe).map_err(|source| LogError::Io {
                        file: self.path.clone(),
                        what: "read the recording",
                        source,
                    })?;
                if extra != 0 {
                    return Err(LogError::Corrupt {
                        file: self.path.clone(),
                        offset: self.offset,
                        reason: "data after the end record".into(),
                    });
                }
                self.ending = Ending::Clean(e);
            }
            return Ok(Some((at, Record { recv_time_ns, item })));
        }
    }
}

/// A whole recording in memory.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The header.
    pub header: Header,
    /// Every record, in file order (the end mark included when present).
    pub records: Vec<Record>,
    /// How the file ended.
    pub ending: Ending,
}

/// Reads a whole recording.
pub fn read_all(path: &Path) -> Result<Recording, LogError> {
    let mut r = LogReader::open(path)?;
    let mut records = Vec::new();
    while let Some((_, rec)) = r.next_record()? {
        records.push(rec);
    }
    Ok(Recording {
        header: r.header().clone(),
        records,
        ending: r.ending(),
    })
}
