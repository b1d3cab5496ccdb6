//! A scripted world for the servo-loop tests: one mock time line shared by the clock, the
//! ports, the frame event and the tick source. Frames and ticks arrive on the script; sleeps
//! wake at their deadline plus the lateness scripted for that sleep; every send is recorded.

use crate::ports::{FrameEvent, ServoClock, ServoPorts, TickSource};
use handeye_contract::ipc::{validity, Command, FeatureSample, Tick};
use handeye_contract::lockstep::Backoff;
use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};

pub const MS: u64 = 1_000_000;
pub const T0: u64 = 1_000 * MS;
/// One turn of a busy wait on the mock clock.
pub const SPIN_NS: u64 = 1_000;
/// One lockstep snooze on the mock clock.
pub const SNOOZE_NS: u64 = 20_000;

/// A valid feature sample `seq` captured at `capture_ns`.
pub fn frame(seq: u64, capture_ns: u64) -> FeatureSample {
    FeatureSample {
        seq,
        capture_time_ns: capture_ns,
        feature: [0.01, -0.005, 0.1],
        valid: validity::VALID,
        link_latency_ns: 0,
    }
}

/// The shared script and record.
pub struct World {
    pub now: Cell<u64>,
    /// Lateness by sleep index: the sleep wakes this long after its deadline.
    pub late: Vec<(usize, u64)>,
    /// Sleeps from this index on fail with EINVAL.
    pub sleep_fails_from: Option<usize>,
    pub sleeps: Cell<usize>,
    /// Frames by arrival time (increasing).
    pub frames: RefCell<VecDeque<(u64, FeatureSample)>>,
    /// Ticks by arrival time (increasing), each with the frame the plant published before it.
    pub ticks: RefCell<VecDeque<(u64, Tick, Option<FeatureSample>)>>,
    /// Frames made available by a tick.
    pub ready: RefCell<Option<FeatureSample>>,
    /// The stop flag the loop is given; set when the tick script has run out.
    pub stop: AtomicBool,
    pub sent: RefCell<Vec<Command>>,
    /// Timeouts the frame event was waited with.
    pub event_waits: RefCell<Vec<u64>>,
    /// Lateness by frame-event wait index: the wait ends this long after it should.
    pub event_late: Vec<(usize, u64)>,
    pub spins: Cell<u64>,
    pub snoozes: Cell<u64>,
}

impl World {
    pub fn new() -> Self {
        Self {
            now: Cell::new(T0),
            late: Vec::new(),
            sleep_fails_from: None,
            sleeps: Cell::new(0),
            frames: RefCell::new(VecDeque::new()),
            ticks: RefCell::new(VecDeque::new()),
            ready: RefCell::new(None),
            stop: AtomicBool::new(false),
            sent: RefCell::new(Vec::new()),
            event_waits: RefCell::new(Vec::new()),
            event_late: Vec::new(),
            spins: Cell::new(0),
            snoozes: Cell::new(0),
        }
    }

    /// Send times of the commands sent so far, relative to [`T0`].
    pub fn send_times(&self) -> Vec<u64> {
        self.sent
            .borrow()
            .iter()
            .map(|c| c.send_time_ns - T0)
            .collect()
    }

    fn next_arrival(&self) -> Option<u64> {
        self.frames.borrow().front().map(|f| f.0)
    }
}

/// The world's clock.
pub struct Clock<'w>(pub &'w World);
/// The world's feature and command streams.
pub struct Ports<'w>(pub &'w World);
/// The world's frame event: a wait ends at the next frame's arrival or at its timeout.
pub struct Event<'w>(pub &'w World);
/// The world's tick stream.
pub struct Ticks<'w>(pub &'w World);

impl ServoClock for Clock<'_> {
    fn now_ns(&self) -> u64 {
        self.0.now.get()
    }
    fn sleep_until(&self, deadline_ns: u64) -> io::Result<()> {
        let w = self.0;
        let i = w.sleeps.get();
        w.sleeps.set(i + 1);
        if w.sleep_fails_from.is_some_and(|f| i >= f) {
            return Err(io::Error::from_raw_os_error(libc::EINVAL));
        }
        let late = w.late.iter().find(|l| l.0 == i).map_or(0, |l| l.1);
        w.now.set(w.now.get().max(deadline_ns) + late);
        Ok(())
    }
    fn spin(&self) {
        self.0.spins.set(self.0.spins.get() + 1);
        self.0.now.set(self.0.now.get() + SPIN_NS);
    }
    fn snooze(&self, _backoff: &mut Backoff) {
        self.0.snoozes.set(self.0.snoozes.get() + 1);
        self.0.now.set(self.0.now.get() + SNOOZE_NS);
    }
}

impl ServoPorts for Ports<'_> {
    fn take_feature(&mut self) -> Option<FeatureSample> {
        let w = self.0;
        let mut newest = w.ready.borrow_mut().take();
        let mut frames = w.frames.borrow_mut();
        while frames.front().is_some_and(|f| f.0 <= w.now.get()) {
            newest = frames.pop_front().map(|f| f.1);
        }
        newest
    }
    fn send(&mut self, cmd: &Command) {
        self.0.sent.borrow_mut().push(*cmd);
    }
}

impl FrameEvent for Event<'_> {
    fn wait(&mut self, timeout_ns: u64) -> io::Result<()> {
        let w = self.0;
        let i = w.event_waits.borrow().len();
        w.event_waits.borrow_mut().push(timeout_ns);
        let until = w.now.get() + timeout_ns;
        let wake = w
            .next_arrival()
            .map_or(until, |a| a.clamp(w.now.get(), until));
        let late = w.event_late.iter().find(|l| l.0 == i).map_or(0, |l| l.1);
        w.now.set(wake + late);
        Ok(())
    }
}

impl TickSource for Ticks<'_> {
    fn next_tick(&mut self) -> Option<Tick> {
        let w = self.0;
        let mut ticks = w.ticks.borrow_mut();
        match ticks.front() {
            Some(&(at, t, f)) if at <= w.now.get() => {
                ticks.pop_front();
                if f.is_some() {
                    *w.ready.borrow_mut() = f;
                }
                Some(t)
            }
            Some(_) => None,
            None => {
                w.stop.store(true, Ordering::Relaxed);
                None
            }
        }
    }
}
