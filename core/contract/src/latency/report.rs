//! The reporting side of the latency histograms: the [`Accumulator`] (since start or the last
//! reset, the last interval, the plant's end-to-end reports), percentile summaries for the wire,
//! the JSON report, and HdrHistogram interval logs (writing and parsing). Runs on the reporting
//! thread and in the client; it allocates.

use super::*;
use crate::ipc::{histogram, PlantLatency, ReportScope, HISTOGRAMS};
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use std::collections::VecDeque;
use std::time::{Duration, SystemTime};

/// Counters of a span of time on the reporting side.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Span {
    start_ns: u64,
    end_ns: u64,
    cycles: u64,
    frame_cycles: u64,
    misses: u64,
    late: u64,
}

/// The reporting side: since start (or reset), last interval, and a bounded log of intervals.
pub struct Accumulator {
    since: [Hist; HISTOGRAMS],
    since_span: Span,
    /// The last complete interval, summarised (its histograms went back to the loop).
    last: ReportScope,
    e2e_pending: Hist,
    ring: VecDeque<Vec<u8>>,
    ring_cap: usize,
    dropped: u64,
    mono0_ns: u64,
    wall0: SystemTime,
    reports: u64,
}

fn secs(ns: u64) -> Duration {
    Duration::from_nanos(ns)
}

impl Accumulator {
    /// An empty accumulator keeping at most `log_intervals` intervals for the interval log.
    /// `now_ns` (CLOCK_MONOTONIC) is matched with the wall clock for the log's time stamps.
    pub fn new(log_intervals: usize, now_ns: u64) -> Self {
        Self {
            since: std::array::from_fn(|_| new_histogram()),
            since_span: Span::default(),
            last: ReportScope::default(),
            e2e_pending: new_histogram(),
            ring: VecDeque::new(),
            ring_cap: log_intervals.max(1),
            dropped: 0,
            mono0_ns: now_ns,
            wall0: SystemTime::now(),
            reports: 0,
        }
    }

    /// Takes in a full set from the loop and empties it (ready to go back as a spare).
    pub fn absorb(&mut self, set: &mut LoopSet) {
        if set.discard || (set.end_ns <= set.start_ns && set.cycles == 0) {
            set.clear();
            return;
        }
        for (slot, &wire) in LOOP_WIRE.iter().enumerate() {
            add_loop(&mut self.since[wire], &set.hist[slot]);
        }
        let span = Span {
            start_ns: set.start_ns,
            end_ns: set.end_ns,
            cycles: set.cycles,
            frame_cycles: set.frame_cycles,
            misses: set.deadline_misses,
            late: set.late_wakeups,
        };
        // The interval's histograms: the loop's five and the plant reports since the last one.
        let loop_hist = set.hist.each_ref();
        self.last = Self::scope(loop_hist, &self.e2e_pending, &span);
        let lines = self.lines(loop_hist, &self.e2e_pending, &span);
        self.e2e_pending.reset();
        let s = &mut self.since_span;
        if s.start_ns == 0 {
            s.start_ns = set.start_ns;
        }
        s.end_ns = set.end_ns;
        s.cycles += set.cycles;
        s.frame_cycles += set.frame_cycles;
        s.misses += set.deadline_misses;
        s.late += set.late_wakeups;
        self.log_interval(lines);
        set.clear();
    }

    /// Adds an end-to-end histogram measured by the plant (since start at once; the last
    /// interval at the next rotation).
    pub fn add_plant(&mut self, h: &Hist) {
        add_saturating(&mut self.since[histogram::END_TO_END], h);
        add_saturating(&mut self.e2e_pending, h);
        self.reports += 1;
    }

    /// Decodes and adds a [`PlantLatency`] report.
    pub fn add_plant_report(&mut self, r: &PlantLatency) -> Result<(), HistogramError> {
        let len = r.len as usize;
        if len > BLOB_CAPACITY {
            return Err(HistogramError::TooLong { len });
        }
        let h = decode(&r.data[..len])?;
        self.add_plant(&h);
        Ok(())
    }

    /// Plant reports taken in since start.
    pub fn plant_reports(&self) -> u64 {
        self.reports
    }

    /// Forgets everything recorded so far (the loop's current set is dropped separately, see
    /// [`LoopPeer::request_reset`]).
    pub fn reset(&mut self) {
        for h in &mut self.since {
            h.reset();
        }
        self.e2e_pending.reset();
        self.since_span = Span::default();
        self.last = ReportScope::default();
        self.ring.clear();
        self.dropped = 0;
    }

    fn scope<C: Counter>(
        loop_hist: [&Histogram<C>; LOOP_HISTOGRAMS],
        e2e: &Hist,
        s: &Span,
    ) -> ReportScope {
        ReportScope {
            start_time_ns: s.start_ns,
            end_time_ns: s.end_ns,
            cycles: s.cycles,
            frame_cycles: s.frame_cycles,
            deadline_misses: s.misses,
            late_wakeups: s.late,
            histograms: std::array::from_fn(|i| {
                if i == histogram::END_TO_END {
                    summarize(e2e)
                } else {
                    summarize(loop_hist[loop_slot(i)])
                }
            }),
        }
    }

    /// Since start (or the last reset).
    pub fn since_start(&self) -> ReportScope {
        let (loop_hist, e2e) = self.since_parts();
        Self::scope(loop_hist, e2e, &self.since_span)
    }

    /// The last complete interval.
    pub fn last_interval(&self) -> ReportScope {
        self.last
    }

    /// The since-start histogram `which` (for tests and tools).
    pub fn since_histogram(&self, which: usize) -> &Hist {
        &self.since[which]
    }

    /// The since-start histograms split as [`Accumulator::scope`] and [`Accumulator::lines`]
    /// take them.
    fn since_parts(&self) -> ([&Hist; LOOP_HISTOGRAMS], &Hist) {
        (
            std::array::from_fn(|slot| &self.since[LOOP_WIRE[slot]]),
            &self.since[histogram::END_TO_END],
        )
    }

    fn offset(&self, t_ns: u64) -> Duration {
        secs(t_ns.saturating_sub(self.mono0_ns))
    }

    /// The interval-log lines (no header) of the histograms `hist` over `span`.
    fn lines<C: Counter>(
        &self,
        loop_hist: [&Histogram<C>; LOOP_HISTOGRAMS],
        e2e: &Hist,
        span: &Span,
    ) -> Vec<u8> {
        let mut buf = Vec::new();
        let mut ser = V2DeflateSerializer::new();
        {
            let mut w = IntervalLogWriterBuilder::new()
                .with_max_value_divisor(1e6)
                .begin_log_with(&mut buf, &mut ser)
                .expect("writing into a Vec cannot fail");
            let start = self.offset(span.start_ns);
            let length = secs(span.end_ns.saturating_sub(span.start_ns));
            for (slot, h) in loop_hist.iter().enumerate() {
                let tag = Tag::new(histogram::NAMES[LOOP_WIRE[slot]]);
                w.write_histogram(h, start, length, tag)
                    .expect("writing into a Vec cannot fail");
            }
            let tag = Tag::new(histogram::NAMES[histogram::END_TO_END]);
            w.write_histogram(e2e, start, length, tag)
                .expect("writing into a Vec cannot fail");
        }
        // The builder repeats its max-value-divisor comment; the header carries it once.
        match buf.iter().position(|&b| b == b'\n') {
            Some(p) if buf.starts_with(b"#[MaxValueDivisor") => buf.split_off(p + 1),
            _ => buf,
        }
    }

    fn log_interval(&mut self, lines: Vec<u8>) {
        if self.ring.len() == self.ring_cap {
            self.ring.pop_front();
            self.dropped += 1;
        }
        self.ring.push_back(lines);
    }

    fn header(&self, what: &str) -> Vec<u8> {
        let mut buf = Vec::new();
        let mut ser = V2DeflateSerializer::new();
        let start = self.wall0 + self.offset(self.since_span.start_ns.max(self.mono0_ns));
        let mut b = IntervalLogWriterBuilder::new();
        b.add_comment(&format!(
            "handeyed latency histograms ({what}); values in ns; tags: {}",
            histogram::NAMES.join(", ")
        ));
        if self.dropped > 0 {
            b.add_comment(&format!(
                "{} earlier intervals were dropped (report.log_intervals)",
                self.dropped
            ));
        }
        b.with_start_time(start)
            .with_base_time(self.wall0)
            .with_max_value_divisor(1e6);
        b.begin_log_with(&mut buf, &mut ser)
            .expect("writing into a Vec cannot fail");
        buf.extend_from_slice(
            b"\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\"\n",
        );
        buf
    }

    /// A standard HdrHistogram interval log of every retained interval, one line per histogram
    /// per interval, tagged with the histogram's name. Time stamps are seconds since the
    /// daemon's start (`#[BaseTime]`).
    pub fn intervals_log(&self) -> Vec<u8> {
        let mut out = self.header("every interval");
        for l in &self.ring {
            out.extend_from_slice(l);
        }
        out
    }

    /// A standard HdrHistogram interval log with one interval per histogram: the whole time
    /// since start (or reset).
    pub fn totals_log(&self) -> Vec<u8> {
        let mut out = self.header("since start");
        let (loop_hist, e2e) = self.since_parts();
        out.extend_from_slice(&self.lines(loop_hist, e2e, &self.since_span));
        out
    }
}

/// One interval histogram read back from an interval log.
#[derive(Debug, Clone)]
pub struct LogInterval {
    /// Its tag (empty when untagged).
    pub tag: String,
    /// Start, relative to the log's base time.
    pub start: Duration,
    /// Length.
    pub duration: Duration,
    /// The histogram.
    pub hist: Hist,
}

/// Reads every interval of an HdrHistogram interval log.
pub fn parse_log(bytes: &[u8]) -> Result<Vec<LogInterval>, HistogramError> {
    use base64::Engine as _;
    use hdrhistogram::serialization::interval_log::{
        IntervalLogIterator, LogEntry, LogIteratorError,
    };
    let mut out = Vec::new();
    for e in IntervalLogIterator::new(bytes) {
        // hdrhistogram's LogIteratorError is no std error; its one variant is kept as a field.
        let e = e.map_err(
            |LogIteratorError::ParseError { offset }| HistogramError::LogEntry { offset },
        )?;
        if let LogEntry::Interval(i) = e {
            let raw = base64::engine::general_purpose::STANDARD
                .decode(i.encoded_histogram())
                .map_err(HistogramError::Base64)?;
            out.push(LogInterval {
                tag: i.tag().map(|t| t.as_str().to_string()).unwrap_or_default(),
                start: i.start_timestamp(),
                duration: i.duration(),
                hist: decode(&raw)?,
            });
        }
    }
    Ok(out)
}

/// JSON of one summary (values in ns).
pub fn summary_json(s: &LatencySummary) -> serde_json::Value {
    serde_json::json!({
        "count": s.count,
        "min": s.min_ns,
        "max": s.max_ns,
        "mean": s.mean_ns,
        "p50": s.p50_ns,
        "p90": s.p90_ns,
        "p99": s.p99_ns,
        "p99_9": s.p99_9_ns,
        "p99_99": s.p99_99_ns,
    })
}

/// JSON of one scope: counters and one object per histogram, keyed by name.
pub fn scope_json(s: &ReportScope) -> serde_json::Value {
    let mut hist = serde_json::Map::new();
    for (i, name) in histogram::NAMES.iter().enumerate() {
        hist.insert((*name).into(), summary_json(&s.histograms[i]));
    }
    serde_json::json!({
        "start_time_ns": s.start_time_ns,
        "end_time_ns": s.end_time_ns,
        "duration_s": s.end_time_ns.saturating_sub(s.start_time_ns) as f64 * 1e-9,
        "cycles": s.cycles,
        "frame_cycles": s.frame_cycles,
        "deadline_misses": s.deadline_misses,
        "late_wakeups": s.late_wakeups,
        "histograms": serde_json::Value::Object(hist),
    })
}

/// The report as JSON, as printed by `handeyectl report --json` and written by `handeyed` at
/// shutdown (`report.final_path`).
pub fn report_json(since_start: &ReportScope, last_interval: &ReportScope) -> serde_json::Value {
    serde_json::json!({
        "unit": "ns",
        "since_start": scope_json(since_start),
        "last_interval": scope_json(last_interval),
    })
}
