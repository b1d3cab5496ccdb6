//! The whole servo cycle allocates, frees and reallocates nothing: `handeyed::cycle::Servo`
//! under a counting global allocator (per thread), in each wait mode, with the built-in network
//! in the loop, the real controller, the real request/status/sample channels drained by a
//! control-side thread, and the real histogram recorder rotating its sets to a reporting thread
//! (with one reset). Only clock, feature/command ports, frame event and ticks are mocks, and
//! they allocate nothing themselves. Covered inside the counted calls: the wait (with overruns,
//! late wake-ups, frames, the frame watchdog, lockstep resends), requests (target, collect),
//! tracking and collecting, status and sample hand-offs, set rotation, the shutdown cycles, and
//! the hand state (contract 6: measured, its gaps dead-reckoned, the cross-fade back), and the
//! bridge link's histogram (contract 9: bridged and local frames).

use handeye_config::daemon::DaemonConfig;
use handeye_config::IpcOverrides;
use handeye_contract::ipc::{
    hand_source, hand_valid, validity, Command, CommandMode, FeatureSample, HandState, Tick,
};
use handeye_contract::latency::{Accumulator, LoopRecorder};
use handeye_contract::lockstep::Backoff;
use handeye_control::controller::{Controller, ControllerParams};
use handeyed::cycle::{Parts, RtStatus, Servo, SHUTDOWN_CYCLES};
use handeyed::links::{Links, ServoRequest};
use handeyed::ports::{FrameEvent, ServoClock, ServoPorts, TickSource, WaitMode};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::io;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

const BUILTIN_WEIGHTS: &str = include_str!("../../config/weights/default.json");

/// Allocations, frees and reallocations made by one thread.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Calls {
    allocs: u64,
    frees: u64,
    reallocs: u64,
}

impl std::ops::Sub for Calls {
    type Output = Calls;
    fn sub(self, o: Calls) -> Calls {
        Calls {
            allocs: self.allocs - o.allocs,
            frees: self.frees - o.frees,
            reallocs: self.reallocs - o.reallocs,
        }
    }
}

impl std::ops::AddAssign for Calls {
    fn add_assign(&mut self, o: Calls) {
        self.allocs += o.allocs;
        self.frees += o.frees;
        self.reallocs += o.reallocs;
    }
}

thread_local! {
    /// This thread's calls (tests and helper threads run in parallel).
    static MINE: Cell<Calls> = const {
        Cell::new(Calls { allocs: 0, frees: 0, reallocs: 0 })
    };
}

fn mine() -> Calls {
    MINE.with(|c| c.get())
}

fn count(f: impl FnOnce(&mut Calls)) {
    let _ = MINE.try_with(|c| {
        let mut v = c.get();
        f(&mut v);
        c.set(v);
    });
}

struct Counting;

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count(|c| c.allocs += 1);
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        count(|c| c.allocs += 1);
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        count(|c| c.frees += 1);
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count(|c| c.reallocs += 1);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const MS: u64 = 1_000_000;
const T0: u64 = 1_000 * MS;
/// Camera frame interval of the mock plant (100 Hz).
const FRAME_NS: u64 = 10 * MS;

/// The mock plant and time line, all in `Cell`s: nothing here allocates.
struct Plant {
    now: Cell<u64>,
    sleeps: Cell<u64>,
    /// Next frame's capture (= arrival) time, and its seq.
    next_frame: Cell<u64>,
    frame_seq: Cell<u64>,
    /// Lockstep: the frame published with the last tick (every 10th step).
    ready: Cell<Option<FeatureSample>>,
    /// Lockstep: the step of the last tick issued, and whether it has been repeated.
    step: Cell<u64>,
    repeated: Cell<bool>,
    answered: Cell<u64>,
    sent: Cell<u64>,
    tracked: Cell<u64>,
    collected: Cell<u64>,
    resends: Cell<u64>,
    /// Hand states: the next one's measurement time, and the last seq.
    next_hand: Cell<u64>,
    hand_seq: Cell<u64>,
}

impl Plant {
    /// A plant whose camera runs on the mock wall clock.
    fn new() -> Self {
        Self {
            now: Cell::new(T0),
            sleeps: Cell::new(0),
            next_frame: Cell::new(T0 + FRAME_NS / 2),
            frame_seq: Cell::new(0),
            ready: Cell::new(None),
            step: Cell::new(0),
            repeated: Cell::new(false),
            answered: Cell::new(0),
            sent: Cell::new(0),
            tracked: Cell::new(0),
            collected: Cell::new(0),
            resends: Cell::new(0),
            next_hand: Cell::new(0),
            hand_seq: Cell::new(0),
        }
    }

    /// A lockstep plant: its frames come with its ticks, on the simulated clock.
    fn lockstep() -> Self {
        let p = Self::new();
        p.next_frame.set(u64::MAX);
        p
    }

    fn advance(&self, dt: u64) {
        self.now.set(self.now.get() + dt);
    }

    fn feature(seq: u64, capture: u64) -> FeatureSample {
        let ph = seq as f64 * 0.01;
        FeatureSample {
            seq,
            capture_time_ns: capture,
            // Slowly out of the builtin network's training range and back (z 0.083–0.133,
            // x from −0.19; ph runs 0–10 in 10 s), so that its extrapolation runs too: x to
            // −0.3 for ph in 0–π, z to 0.16 near ph = 2, to 0.04 near ph = 6.
            feature: [
                0.01 * ph.sin() - 0.3 * ph.sin().max(0.0),
                0.005 * ph.cos(),
                0.1 + 0.001 * ph.sin() + 0.06 * (0.8 * ph).sin(),
            ],
            valid: validity::VALID,
            // Every other frame as if it crossed a bridge: the link histogram (contract 9).
            link_latency_ns: if seq.is_multiple_of(2) { 120_000 } else { 0 },
        }
    }
}

struct Clock<'p>(&'p Plant);
struct Ports<'p>(&'p Plant);
struct Event<'p>(&'p Plant);
struct Ticks<'p>(&'p Plant);

impl ServoClock for Clock<'_> {
    fn now_ns(&self) -> u64 {
        // Every reading costs 300 ns, so that compute times are not all zero.
        self.0.advance(300);
        self.0.now.get()
    }
    fn sleep_until(&self, deadline_ns: u64) -> io::Result<()> {
        let p = self.0;
        let i = p.sleeps.get();
        p.sleeps.set(i + 1);
        // An overrun of 3.5 periods every 97th sleep, a small wake-up latency otherwise.
        let late = if i % 97 == 96 {
            3 * MS + MS / 2
        } else {
            20_000
        };
        p.now.set(p.now.get().max(deadline_ns) + late);
        Ok(())
    }
    fn spin(&self) {
        self.0.advance(1_000);
    }
    fn snooze(&self, _backoff: &mut Backoff) {
        self.0.advance(20_000);
    }
}

impl ServoPorts for Ports<'_> {
    /// A 500 Hz arm's state, 3 ms old on arrival, on the loop's own time line (the simulated
    /// one in lockstep); silent for 200 ms of every 700 ms, so that the loop falls back to dead
    /// reckoning and cross-fades back in.
    fn take_hand_state(&mut self) -> Option<HandState> {
        let p = self.0;
        let now = if p.next_frame.get() == u64::MAX {
            handeye_contract::lockstep::step_time_ns(p.step.get(), MS)
        } else {
            p.now.get()
        };
        if p.next_hand.get() == 0 {
            p.next_hand.set(now);
        }
        let mut newest = None;
        while p.next_hand.get() + 3 * MS <= now {
            let t = p.next_hand.get();
            p.next_hand.set(t + 2 * MS);
            if (t / MS) % 700 >= 500 {
                continue;
            }
            p.hand_seq.set(p.hand_seq.get() + 1);
            newest = Some(HandState {
                seq: p.hand_seq.get(),
                vel_time_ns: t,
                pos_time_ns: t,
                vel: [0.01, 0.0, 0.0],
                pos: [0.001 * (t / MS) as f64, 0.0, 0.0],
                valid: hand_valid::VELOCITY | hand_valid::POSITION,
                reserved: 0,
            });
        }
        newest
    }
    fn take_feature(&mut self) -> Option<FeatureSample> {
        let p = self.0;
        let mut newest = p.ready.take();
        while p.next_frame.get() <= p.now.get() {
            p.frame_seq.set(p.frame_seq.get() + 1);
            newest = Some(Plant::feature(p.frame_seq.get(), p.next_frame.get()));
            p.next_frame.set(p.next_frame.get() + FRAME_NS);
        }
        newest
    }
    fn send(&mut self, cmd: &Command) {
        let p = self.0;
        p.sent.set(p.sent.get() + 1);
        if cmd.send_time_ns == handeye_contract::lockstep::step_time_ns(p.step.get(), MS) {
            if p.answered.get() == p.step.get() && p.step.get() != 0 {
                p.resends.set(p.resends.get() + 1);
            }
            p.answered.set(p.step.get());
        }
        match CommandMode::from_u32(cmd.mode) {
            Some(CommandMode::Track) => p.tracked.set(p.tracked.get() + 1),
            Some(CommandMode::Collect) => p.collected.set(p.collected.get() + 1),
            _ => {}
        }
    }
}

impl FrameEvent for Event<'_> {
    fn wait(&mut self, timeout_ns: u64) -> io::Result<()> {
        let p = self.0;
        // Woken 30 µs after the frame's notification, or at the timeout.
        let until = p.now.get() + timeout_ns;
        p.now.set((p.next_frame.get() + 30_000).min(until));
        Ok(())
    }
}

impl TickSource for Ticks<'_> {
    fn next_tick(&mut self) -> Option<Tick> {
        let p = self.0;
        let step = p.step.get();
        let tick = |step| Tick {
            step,
            time_ns: handeye_contract::lockstep::step_time_ns(step, MS),
        };
        if step != 0 && p.answered.get() != step {
            return None; // the loop has not answered yet (cannot happen between cycles)
        }
        // Every 50th step the plant "misses" the answer once and repeats the tick.
        if step % 50 == 49 && !p.repeated.get() {
            p.repeated.set(true);
            return Some(tick(step));
        }
        p.repeated.set(false);
        p.step.set(step + 1);
        // The plant takes 200 µs of wall time per step.
        p.advance(200_000);
        let t = tick(step + 1);
        // A 100 Hz camera under the 1 kHz simulation: a frame with every 10th tick.
        if (step + 1).is_multiple_of(10) {
            p.frame_seq.set(p.frame_seq.get() + 1);
            p.ready
                .set(Some(Plant::feature(p.frame_seq.get(), t.time_ns)));
        }
        Some(t)
    }
}

type Mode<'p> = WaitMode<Event<'p>, Ticks<'p>>;

/// What one run measured.
struct Run {
    calls: Calls,
    cycles: u64,
    misses: u64,
    frame_cycles: u64,
    sets_rotated: u64,
    samples_out: u64,
    /// Status snapshots with the hand measured (or blending), and with dead reckoning.
    measured: u64,
    dead_reckoned: u64,
    /// Status snapshots of an adaptive mapping (`network-adaptive`), and the most updates of
    /// its correction any showed.
    adaptive: u64,
    adapt_updates: u64,
}

/// Runs `cycles` cycles of the loop in `mode` (then the shutdown cycles), counting this thread's
/// allocator calls inside each `Servo::cycle` call only.
fn run(cfg: &DaemonConfig, plant: &Plant, mode: Mode<'_>, cycles: u64) -> Run {
    let net = handeye_config::daemon::load_mapping(cfg, BUILTIN_WEIGHTS).unwrap();
    assert!(net.is_some(), "the built-in network is in the loop");
    let links = Links::new();
    let stop = AtomicBool::new(false);
    // Rotate every 100 periods: about 100 hand-overs per run.
    let (recorder, peer) = LoopRecorder::new(100 * cfg.period_ns, T0);
    let done = Arc::new(AtomicBool::new(false));
    // Lets the loop wait (between counted calls) until the reporting side has taken every full
    // set and handed it back, so that each rotation finds a spare however loaded the machine.
    let (full_probe, busy) = (peer.rotor.full.clone(), Arc::new(AtomicBool::new(false)));
    // The reporting side, as in handeyed (polling): absorb each set, hand it back, one reset.
    let reporter = {
        let (done, busy) = (done.clone(), busy.clone());
        std::thread::spawn(move || {
            let mut acc = Accumulator::new(16, T0);
            let (mut sets, mut frame_cycles) = (0u64, 0u64);
            loop {
                busy.store(true, Ordering::SeqCst);
                while let Ok(mut s) = peer.rotor.full.try_recv() {
                    frame_cycles += s.frame_cycles;
                    acc.absorb(&mut s);
                    sets += 1;
                    let _ = peer.rotor.spare.try_send(s);
                    if sets == 5 {
                        acc.reset();
                        peer.request_reset();
                    }
                }
                busy.store(false, Ordering::SeqCst);
                if done.load(Ordering::SeqCst) {
                    return (sets, frame_cycles);
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    let reporter_idle = || {
        let t = std::time::Instant::now();
        while !full_probe.is_empty() || busy.load(Ordering::SeqCst) {
            assert!(
                t.elapsed() < Duration::from_secs(30),
                "the reporting thread hangs"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    // The control side: drains status snapshots and samples.
    let samples_out = Arc::new(AtomicU64::new(0));
    let sources = Arc::new([
        AtomicU64::new(0),
        AtomicU64::new(0),
        AtomicU64::new(0),
        AtomicU64::new(0),
    ]);
    let control = {
        let (status_rx, sample_rx) = (links.status_rx.clone(), links.sample_rx.clone());
        let (done, out, sources) = (done.clone(), samples_out.clone(), sources.clone());
        std::thread::spawn(move || loop {
            while let Ok(s) = status_rx.try_recv() {
                let i = usize::from(s.hand_source == hand_source::DEAD_RECKONING);
                sources[i].fetch_add(1, Ordering::Relaxed);
                if s.adapt_state != 0 {
                    sources[2].fetch_add(1, Ordering::Relaxed);
                    sources[3].fetch_max(s.adapt_updates, Ordering::Relaxed);
                }
            }
            while sample_rx.try_recv().is_ok() {
                out.fetch_add(1, Ordering::Relaxed);
            }
            if done.load(Ordering::SeqCst) {
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        })
    };
    let mut servo = Servo::new(Parts {
        clock: Clock(plant),
        ports: Ports(plant),
        wait: mode,
        controller: Controller::new(ControllerParams::from(cfg), net),
        side: links.servo_side(),
        recorder,
        stop: &stop,
        period_ns: cfg.period_ns,
        rt: RtStatus::default(),
    });
    links
        .req_tx
        .try_send(ServoRequest::SetTarget([0.0, 0.0, 0.1]))
        .unwrap();
    let mut calls = Calls::default();
    let mut k = 0u64;
    loop {
        if k == cycles * 3 / 10 {
            // Ignored by a mapping that does not adapt.
            links
                .req_tx
                .try_send(ServoRequest::ResetAdaptation)
                .unwrap();
        }
        if k == cycles * 6 / 10 {
            links
                .req_tx
                .try_send(ServoRequest::Collect {
                    count: 1_000_000,
                    seed: 1,
                })
                .unwrap();
        }
        if k == cycles {
            stop.store(true, Ordering::Relaxed);
        }
        if k.is_multiple_of(25) {
            reporter_idle();
        }
        let before = mine();
        let go = servo.cycle();
        calls += mine() - before;
        k += 1;
        if !go {
            break;
        }
    }
    let counts = servo.counts();
    // finish() hands the last, partial set over, so the reporter sees every frame cycle.
    servo.finish().unwrap();
    std::thread::sleep(Duration::from_millis(20));
    done.store(true, Ordering::SeqCst);
    let (sets_rotated, frame_cycles) = reporter.join().unwrap();
    control.join().unwrap();
    Run {
        calls,
        cycles: counts.cycles,
        misses: counts.deadline_misses,
        frame_cycles,
        sets_rotated,
        samples_out: samples_out.load(Ordering::Relaxed),
        measured: sources[0].load(Ordering::Relaxed),
        dead_reckoned: sources[1].load(Ordering::Relaxed),
        adaptive: sources[2].load(Ordering::Relaxed),
        adapt_updates: sources[3].load(Ordering::Relaxed),
    }
}

fn config(servo: &str) -> DaemonConfig {
    DaemonConfig::from_toml_str(servo, "t.toml", &IpcOverrides::default()).unwrap()
}

fn check(name: &str, plant: &Plant, r: &Run, cycles: u64, shutdown: u64) {
    assert_eq!(
        r.calls,
        Calls::default(),
        "{name}: allocator calls in the cycle"
    );
    assert_eq!(r.cycles, cycles + shutdown, "{name}: cycles run");
    assert!(
        plant.tracked.get() > cycles / 2,
        "{name}: the loop really tracked ({} cycles)",
        plant.tracked.get()
    );
    assert!(
        plant.collected.get() > cycles / 5,
        "{name}: and collected ({} cycles)",
        plant.collected.get()
    );
    assert!(r.samples_out > 0, "{name}: samples handed off");
    assert!(
        r.measured > 0 && r.dead_reckoned > 0,
        "{name}: the hand state was used, and dead reckoning in its gaps ({} / {} snapshots)",
        r.measured,
        r.dead_reckoned
    );
    assert!(
        r.sets_rotated >= 10,
        "{name}: the sets really rotated ({} hand-overs)",
        r.sets_rotated
    );
}

#[test]
fn fixed_rate_cycles_with_overruns_allocate_nothing() {
    let plant = Plant::new();
    let r = run(&config(""), &plant, WaitMode::FixedRate, 10_000);
    check("fixed-rate", &plant, &r, 10_000, u64::from(SHUTDOWN_CYCLES));
    assert!(r.misses >= 3 * 100, "overruns skipped slots ({})", r.misses);
}

/// The adaptive network (issue 13) in the whole cycle: its correction learning, a reset request
/// through the servo channel, the status it adds.
#[test]
fn adaptive_network_cycles_allocate_nothing() {
    let plant = Plant::new();
    let cfg = config("[mapping]\ncontroller = \"network-adaptive\"\n");
    let r = run(&cfg, &plant, WaitMode::FixedRate, 10_000);
    check("adaptive", &plant, &r, 10_000, u64::from(SHUTDOWN_CYCLES));
    assert!(
        r.adaptive > 0,
        "the adaptive mapping ran ({} snapshots, at most {} updates shown)",
        r.adaptive,
        r.adapt_updates
    );
}

#[test]
fn frame_event_cycles_with_the_watchdog_allocate_nothing() {
    let plant = Plant::new();
    // 50 Hz watchdog under a 100 Hz camera.
    let cfg = config("[servo]\nrate_hz = 50.0\ntrigger = \"frame\"\n");
    let r = run(&cfg, &plant, WaitMode::FrameEvent(Event(&plant)), 3_000);
    check("frame-event", &plant, &r, 3_000, u64::from(SHUTDOWN_CYCLES));
    assert!(r.frame_cycles > 0, "frames started cycles");
}

#[test]
fn frame_poll_cycles_allocate_nothing() {
    let plant = Plant::new();
    let cfg = config("[servo]\nrate_hz = 50.0\ntrigger = \"frame\"\nframe_wait = \"poll\"\n");
    let r = run(&cfg, &plant, WaitMode::FramePoll, 3_000);
    check("frame-poll", &plant, &r, 3_000, u64::from(SHUTDOWN_CYCLES));
    assert!(r.frame_cycles > 0, "frames started cycles");
}

#[test]
fn lockstep_cycles_with_resends_allocate_nothing() {
    let plant = Plant::lockstep();
    let cfg = config("[servo]\ntrigger = \"lockstep\"\n");
    let r = run(&cfg, &plant, WaitMode::Lockstep(Ticks(&plant)), 10_000);
    check("lockstep", &plant, &r, 10_000, 1);
    assert!(
        plant.resends.get() >= 100,
        "repeated ticks were answered again ({})",
        plant.resends.get()
    );
}

/// The loop on the daemon's own iceoryx2 ports (`handeyed::iox`), with a plant side in this
/// process publishing a frame every 10 cycles and taking the commands (not counted).
///
/// Measured, and pinned here so that an iceoryx2 upgrade that changes it is noticed: iceoryx2
/// 0.10's `Publisher::send_copy` allocates and frees one 48-byte `Rc` per sample
/// (`loan_uninit` → `ChunkMutSharedState::new`), so each command sent costs one allocation and
/// one free; the subscriber's drain allocates nothing. The first cycle is not counted: the
/// first receive and send on new ports set up iceoryx2's connections, which allocates.
#[test]
fn on_the_iceoryx2_ports_only_the_publishers_loan_allocates() {
    use handeye_contract::ipc::{self, qos, service};
    let dir = std::env::temp_dir().join(format!("handeyed-no-alloc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = config(&format!(
        "[ipc]\nservice_prefix = \"noalloc{}/\"\niceoryx2_root = \"{}/\"\n",
        std::process::id(),
        dir.display()
    ));
    let node = cfg.ipc.node("no_alloc").unwrap();
    let (ports, wait) = handeyed::iox::open(&node, &cfg).unwrap();
    assert!(matches!(wait, WaitMode::FixedRate));
    let features =
        ipc::open_stream::<FeatureSample>(&node, &cfg.ipc, service::FEATURES, qos::LATEST_BUFFER)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
    let commands =
        ipc::open_stream::<Command>(&node, &cfg.ipc, service::COMMANDS, qos::LATEST_BUFFER)
            .unwrap()
            .subscriber_builder()
            .buffer_size(qos::LATEST_BUFFER)
            .create()
            .unwrap();
    let plant = Plant::new();
    let links = Links::new();
    let stop = AtomicBool::new(false);
    let (recorder, _peer) = LoopRecorder::new(3_600_000 * MS, T0);
    let mut servo = Servo::new(Parts {
        clock: Clock(&plant),
        ports,
        wait: WaitMode::<Event<'_>, Ticks<'_>>::FixedRate,
        controller: Controller::new(
            ControllerParams::from(&cfg),
            handeye_config::daemon::load_mapping(&cfg, BUILTIN_WEIGHTS).unwrap(),
        ),
        side: links.servo_side(),
        recorder,
        stop: &stop,
        period_ns: cfg.period_ns,
        rt: RtStatus::default(),
    });
    links
        .req_tx
        .try_send(ServoRequest::SetTarget([0.0, 0.0, 0.1]))
        .unwrap();
    const CYCLES: u64 = 3_000;
    let (mut calls, mut tracked, mut received) = (Calls::default(), 0u64, 0u64);
    for k in 0..=CYCLES {
        if k.is_multiple_of(10) {
            let f = Plant::feature(k / 10 + 1, plant.now.get());
            features.send_copy(f).unwrap();
        }
        while links.status_rx.try_recv().is_ok() {}
        let before = mine();
        assert!(servo.cycle());
        if k > 0 {
            calls += mine() - before;
        }
        while let Ok(Some(c)) = commands.receive() {
            received += 1;
            tracked += u64::from(c.mode == CommandMode::Track as u32);
        }
    }
    drop((servo, features, commands, node));
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(received, CYCLES + 1, "every command arrived over iceoryx2");
    assert!(
        tracked > 2_000,
        "the loop really tracked ({tracked} cycles)"
    );
    let per_send = Calls {
        allocs: CYCLES,
        frees: CYCLES,
        reallocs: 0,
    };
    assert_eq!(
        calls, per_send,
        "allocator calls in {CYCLES} cycles on iceoryx2 ports: expected exactly iceoryx2's one \
         Rc per sent sample (if this is now lower, iceoryx2 stopped allocating: tighten this \
         test and docs/architecture.md)"
    );
}
