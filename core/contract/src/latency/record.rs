//! The real-time side of the latency histograms: the loop's preallocated histogram sets
//! ([`LoopSet`], [`LoopRecorder`]) and the double buffer ([`Rotor`]) that hands a full set to the
//! reporting thread and takes a spare back, both with `try_send`/`try_recv` only. Nothing here
//! allocates, locks or blocks once constructed.

use super::{loop_slot, new_loop_histogram, LoopHist, LOOP_HISTOGRAMS};
use crossbeam_channel::{bounded, Receiver, Sender};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// What the servo loop records over one interval.
pub struct LoopSet {
    /// In [`super::LOOP_WIRE`] order (`WAKEUP`, `COMPUTE`, `FEATURE_AGE`, `PERIOD`, `LINK`);
    /// [`LoopSet::record`] takes the wire index.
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

    /// Records `value_ns` in histogram `which`, a [`histogram`](crate::ipc::histogram) index
    /// other than `END_TO_END` (clamped to the bounds). Never allocates.
    #[inline]
    pub fn record(&mut self, which: usize, value_ns: u64) {
        self.hist[loop_slot(which)].saturating_record(value_ns);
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
