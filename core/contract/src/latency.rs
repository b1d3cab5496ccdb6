//! Latency histograms: recorded in real-time loops without allocating, collected and reported
//! elsewhere.
//!
//! The servo loop (and the plant's loop) records into HdrHistograms created before the loop with
//! fixed bounds ([`new_histogram`]: 1 ns to [`HIGHEST_NS`], 3 significant digits, auto-resize
//! off), so recording is an index computation and an add: no allocation, no lock. Values above
//! the bound are clamped to it (`saturating_record`).
//!
//! Handing the numbers to a reporting thread never blocks the loop: a [`Rotor`] double-buffers
//! them. The loop records into its current set; at the end of an interval it swaps that set for
//! a spare one that the reporting thread handed back, and passes the full one on. Both
//! directions are bounded crossbeam channels used only with `try_send` / `try_recv`; two sets
//! circulate, so neither channel can fill. When no spare is back yet, the loop simply keeps
//! recording into the current set and tries again next cycle; the interval is then longer, and
//! its start and end times say so.
//!
//! The reporting side ([`Accumulator`]) keeps "since start" (or since the last reset) and "last
//! interval", adds the plant's end-to-end reports, summarises percentiles for the wire
//! ([`crate::ipc::ReportScope`]), and writes standard HdrHistogram interval logs (V2 compressed
//! histograms, one tag per histogram), which HdrHistogram's own tools read.
//!
//! Memory: one histogram is about 216 KiB (27 648 `u64` counts for 1 ns to 60 s at 3 digits), and
//! with locked memory every one of them is resident. So the reporting side keeps only the
//! since-start histograms and the one collecting the plant's reports; the last interval is kept
//! as its summary and its interval-log lines, both computed from the loop's full set before it
//! goes back as a spare. The loop's sets use 32-bit counts ([`LoopHist`], 108 KiB each): one
//! interval cannot fill them. The daemon holds 2 loop sets of 4 and 6 full histograms (5 since
//! start, 1 pending end-to-end), 2.1 MiB (`docs/performance.md`, Memory).

use crate::ipc::{histogram, LatencySummary, PlantLatency, ReportScope, BLOB_CAPACITY, HISTOGRAMS};
use crossbeam_channel::{bounded, Receiver, Sender};
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::{Deserializer, Serializer, V2DeflateSerializer};
use hdrhistogram::{Counter, Histogram};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, SystemTime};

/// Highest value a histogram tracks, ns (60 s). Larger values are recorded as this value.
pub const HIGHEST_NS: u64 = 60_000_000_000;
/// Significant decimal digits kept (relative error ≤ 0.1 %).
pub const SIGFIG: u8 = 3;
/// The histograms the servo loop records itself (all but end-to-end).
pub const LOOP_HISTOGRAMS: usize = 4;

/// A latency histogram, ns.
pub type Hist = Histogram<u64>;

/// A histogram of one interval of the servo loop: the same bounds as [`Hist`], 32-bit counts
/// (half the memory). One interval is about a second, so a bucket would need 4·10⁹ values in it
/// to saturate (five days at 10 kHz without a rotation); the reporting side adds it into 64-bit
/// [`Hist`]s.
pub type LoopHist = Histogram<u32>;

/// A histogram with the fixed bounds used everywhere; auto-resize is off, so recording never
/// allocates.
pub fn new_histogram() -> Hist {
    let mut h = Hist::new_with_bounds(1, HIGHEST_NS, SIGFIG).expect("valid fixed bounds");
    h.auto(false);
    h
}

/// A [`LoopHist`] with the fixed bounds of [`new_histogram`]; recording never allocates.
pub fn new_loop_histogram() -> LoopHist {
    let mut h = LoopHist::new_with_bounds(1, HIGHEST_NS, SIGFIG).expect("valid fixed bounds");
    h.auto(false);
    h
}

/// Adds a loop histogram into a 64-bit one (same bounds: each recorded bucket lands in the same
/// bucket).
pub fn add_loop(dst: &mut Hist, src: &LoopHist) {
    for v in src.iter_recorded() {
        dst.saturating_record_n(v.value_iterated_to(), u64::from(v.count_at_value()));
    }
}

/// Adds `src` into `dst`; values beyond `dst`'s range (a foreign encoder's wider bounds) are
/// clamped instead of refused.
pub fn add_saturating(dst: &mut Hist, src: &Hist) {
    if dst.add(src).is_err() {
        for v in src.iter_recorded() {
            dst.saturating_record_n(v.value_iterated_to(), v.count_at_value());
        }
    }
}

/// The percentiles of `h` for the wire.
pub fn summarize<C: Counter>(h: &Histogram<C>) -> LatencySummary {
    if h.is_empty() {
        return LatencySummary::default();
    }
    LatencySummary {
        count: h.len(),
        min_ns: h.min(),
        max_ns: h.max(),
        mean_ns: h.mean(),
        p50_ns: h.value_at_quantile(0.5),
        p90_ns: h.value_at_quantile(0.9),
        p99_ns: h.value_at_quantile(0.99),
        p99_9_ns: h.value_at_quantile(0.999),
        p99_99_ns: h.value_at_quantile(0.9999),
    }
}

/// Serializes `h` in the V2 compressed (deflate) encoding.
pub fn encode(h: &Hist) -> Vec<u8> {
    let mut out = Vec::new();
    V2DeflateSerializer::new()
        .serialize(h, &mut out)
        .expect("serializing into a Vec cannot fail");
    out
}

/// Decodes a histogram in any standard HdrHistogram encoding (V2, V2 compressed).
pub fn decode(bytes: &[u8]) -> Result<Hist, String> {
    Deserializer::new()
        .deserialize::<u64, _>(&mut &bytes[..])
        .map_err(|e| format!("{e:?}"))
}

/// What the servo loop records over one interval.
pub struct LoopSet {
    /// Indexed by [`histogram`] (`WAKEUP`, `COMPUTE`, `FEATURE_AGE`, `PERIOD`).
    pub hist: [LoopHist; LOOP_HISTOGRAMS],
    /// Interval start (CLOCK_MONOTONIC ns).
    pub start_ns: u64,
    /// Interval end (set when the loop hands the set over).
    pub end_ns: u64,
    /// Cycles run in the interval.
    pub cycles: u64,
    /// Of those, cycles started by a new frame.
    pub frame_cycles: u64,
    /// Deadlines missed in the interval.
    pub deadline_misses: u64,
    /// Wake-ups more than one period late in the interval (what cyclictest would count as an
    /// overrun at a threshold of one period; each may skip several deadlines).
    pub late_wakeups: u64,
    /// Recorded before a reset: the reporting side drops it.
    pub discard: bool,
}

impl LoopSet {
    /// An empty set (allocates the histograms).
    pub fn new() -> Self {
        Self {
            hist: std::array::from_fn(|_| new_loop_histogram()),
            start_ns: 0,
            end_ns: 0,
            cycles: 0,
            frame_cycles: 0,
            deadline_misses: 0,
            late_wakeups: 0,
            discard: false,
        }
    }

    /// Records `value_ns` in histogram `which` (clamped to the bounds). Never allocates.
    #[inline]
    pub fn record(&mut self, which: usize, value_ns: u64) {
        self.hist[which].saturating_record(value_ns);
    }

    /// Empties the set (keeps its memory).
    pub fn clear(&mut self) {
        for h in &mut self.hist {
            h.reset();
        }
        self.start_ns = 0;
        self.end_ns = 0;
        self.cycles = 0;
        self.frame_cycles = 0;
        self.deadline_misses = 0;
        self.late_wakeups = 0;
        self.discard = false;
    }
}

impl Default for LoopSet {
    fn default() -> Self {
        Self::new()
    }
}

/// The real-time side of a double buffer: record into [`Rotor::current`], hand it over with
/// [`Rotor::rotate`]. Never allocates, frees, locks or blocks.
pub struct Rotor<T> {
    cur: Box<T>,
    spare: Option<Box<T>>,
    full_tx: Sender<Box<T>>,
    spare_rx: Receiver<Box<T>>,
}

/// The other side of a [`Rotor`]: receives full buffers and returns them emptied.
pub struct RotorPeer<T> {
    /// Full buffers from the loop.
    pub full: Receiver<Box<T>>,
    /// Empty buffers back to the loop.
    pub spare: Sender<Box<T>>,
}

/// A double buffer of `first` (current) and `second` (the first spare).
pub fn rotor<T>(first: T, second: T) -> (Rotor<T>, RotorPeer<T>) {
    let (full_tx, full_rx) = bounded(2);
    let (spare_tx, spare_rx) = bounded(2);
    spare_tx
        .try_send(Box::new(second))
        .unwrap_or_else(|_| unreachable!("fresh channel has room"));
    (
        Rotor {
            cur: Box::new(first),
            spare: None,
            full_tx,
            spare_rx,
        },
        RotorPeer {
            full: full_rx,
            spare: spare_tx,
        },
    )
}

impl<T> Rotor<T> {
    /// The buffer being recorded into.
    #[inline]
    pub fn current(&mut self) -> &mut T {
        &mut self.cur
    }

    /// Swaps the current buffer for a spare and hands the full one over. `prepare(outgoing,
    /// incoming)` runs just before the swap. Returns false, and keeps the current buffer, when no
    /// spare is back yet or the peer is gone.
    pub fn rotate(&mut self, prepare: impl FnOnce(&mut T, &mut T)) -> bool {
        if self.spare.is_none() {
            match self.spare_rx.try_recv() {
                Ok(s) => self.spare = Some(s),
                Err(_) => return false,
            }
        }
        let Some(mut incoming) = self.spare.take() else {
            return false;
        };
        prepare(&mut self.cur, &mut incoming);
        std::mem::swap(&mut self.cur, &mut incoming);
        match self.full_tx.try_send(incoming) {
            Ok(()) => true,
            Err(e) => {
                // Cannot happen while two buffers circulate; keep recording into the old one.
                let outgoing = e.into_inner();
                let fresh = std::mem::replace(&mut self.cur, outgoing);
                self.spare = Some(fresh);
                false
            }
        }
    }

    /// Hands the current buffer over one last time (after the loop; may drop it).
    pub fn finish(self, prepare: impl FnOnce(&mut T)) {
        let mut cur = self.cur;
        prepare(&mut cur);
        let _ = self.full_tx.try_send(cur);
    }
}

/// The servo loop's recorder: a [`Rotor`] of [`LoopSet`]s rotated every `interval_ns`, and
/// early when the reporting side asked for a reset.
pub struct LoopRecorder {
    rotor: Rotor<LoopSet>,
    interval_ns: u64,
    reset: Arc<AtomicBool>,
}

/// The reporting side of a [`LoopRecorder`].
pub struct LoopPeer {
    /// Full sets in, spares out.
    pub rotor: RotorPeer<LoopSet>,
    reset: Arc<AtomicBool>,
}

impl LoopPeer {
    /// Asks the loop to hand over its current set early, marked [`LoopSet::discard`].
    pub fn request_reset(&self) {
        self.reset.store(true, Ordering::Release);
    }
}

impl LoopRecorder {
    /// A recorder whose first interval starts at `start_ns` (allocates both sets).
    pub fn new(interval_ns: u64, start_ns: u64) -> (Self, LoopPeer) {
        let mut first = LoopSet::new();
        first.start_ns = start_ns;
        let (rotor, peer) = rotor(first, LoopSet::new());
        let reset = Arc::new(AtomicBool::new(false));
        (
            Self {
                rotor,
                interval_ns: interval_ns.max(1),
                reset: reset.clone(),
            },
            LoopPeer { rotor: peer, reset },
        )
    }

    /// The set being recorded into.
    #[inline]
    pub fn set(&mut self) -> &mut LoopSet {
        self.rotor.current()
    }

    /// Call once per cycle: rotates when the interval is over or a reset was asked for. Never
    /// allocates or blocks.
    #[inline]
    pub fn end_cycle(&mut self, now_ns: u64) {
        let reset = self.reset.load(Ordering::Acquire);
        let start = self.rotor.current().start_ns;
        if !reset && now_ns.saturating_sub(start) < self.interval_ns {
            return;
        }
        let rotated = self.rotor.rotate(|out, inc| {
            out.end_ns = now_ns;
            out.discard = reset;
            inc.start_ns = now_ns;
            inc.end_ns = now_ns;
        });
        if rotated && reset {
            let _ = self
                .reset
                .compare_exchange(true, false, Ordering::AcqRel, Ordering::Relaxed);
        }
    }

    /// After the loop: hands the last, partial interval over.
    pub fn finish(self, now_ns: u64) {
        self.rotor.finish(|s| s.end_ns = now_ns);
    }
}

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
        for i in 0..LOOP_HISTOGRAMS {
            add_loop(&mut self.since[i], &set.hist[i]);
        }
        let span = Span {
            start_ns: set.start_ns,
            end_ns: set.end_ns,
            cycles: set.cycles,
            frame_cycles: set.frame_cycles,
            misses: set.deadline_misses,
            late: set.late_wakeups,
        };
        // The interval's histograms: the loop's four and the plant reports since the last one.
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
    pub fn add_plant_report(&mut self, r: &PlantLatency) -> Result<(), String> {
        let len = r.len as usize;
        if len > BLOB_CAPACITY {
            return Err(format!("length {len} exceeds {BLOB_CAPACITY}"));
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
                if i < LOOP_HISTOGRAMS {
                    summarize(loop_hist[i])
                } else {
                    summarize(e2e)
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
            std::array::from_fn(|i| &self.since[i]),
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
            for (i, h) in loop_hist.iter().enumerate() {
                w.write_histogram(h, start, length, Tag::new(histogram::NAMES[i]))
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
pub fn parse_log(bytes: &[u8]) -> Result<Vec<LogInterval>, String> {
    use base64::Engine as _;
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
    let mut out = Vec::new();
    for e in IntervalLogIterator::new(bytes) {
        if let LogEntry::Interval(i) = e.map_err(|e| format!("interval log: {e:?}"))? {
            let raw = base64::engine::general_purpose::STANDARD
                .decode(i.encoded_histogram())
                .map_err(|e| format!("interval log: base64: {e}"))?;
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

#[cfg(test)]
mod tests;
