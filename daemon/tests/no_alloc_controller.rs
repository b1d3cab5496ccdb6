//! The real-time path of the core allocates, frees and reallocates nothing: 10,000 controller
//! cycles (tracking, then collecting) under a counting global allocator, with the network's
//! inference in the loop; every baseline controller; and 10,000 cycles of latency recording with
//! histogram sets rotated to a reporting thread. The whole servo cycle around them (waits,
//! channels, ports) is counted in `daemon/tests/no_alloc.rs`.

use handeye_config::daemon::DaemonConfig;
use handeye_config::IpcOverrides;
use handeye_contract::ipc::{validity, CommandMode, FeatureSample};
use handeye_control::controller::{Controller, ControllerParams};
use handeye_control::network::{Mlp, INPUTS, OUTPUTS};
use nalgebra::{DMatrix, DVector};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::Ordering;

struct Counting;

/// Allocations, frees and reallocations made by one thread.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Calls {
    allocs: usize,
    frees: usize,
    reallocs: usize,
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

/// No call at all.
const NONE: Calls = Calls {
    allocs: 0,
    frees: 0,
    reallocs: 0,
};

thread_local! {
    /// Allocator calls made by this thread (tests run in parallel threads).
    static MINE: std::cell::Cell<Calls> = const { std::cell::Cell::new(NONE) };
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

fn network(hidden: usize) -> Mlp {
    // Deterministic, non-trivial weights.
    let w1 = DMatrix::from_fn(hidden, INPUTS, |r, c| {
        ((r * 7 + c * 3) % 11) as f64 * 0.01 - 0.05
    });
    let w2 = DMatrix::from_fn(OUTPUTS, hidden, |r, c| {
        ((r * 5 + c) % 7) as f64 * 0.01 - 0.03
    });
    Mlp::from_parts(
        DVector::zeros(INPUTS),
        DVector::from_element(INPUTS, 1.0),
        DVector::zeros(OUTPUTS),
        DVector::from_element(OUTPUTS, 1.0),
        w1,
        DVector::from_element(hidden, 0.01),
        w2,
        DVector::zeros(OUTPUTS),
    )
}

#[test]
fn ten_thousand_cycles_allocate_nothing() {
    let cfg = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    let mut ctl = Controller::new(ControllerParams::from(&cfg), Some(network(40)));
    ctl.set_target([0.0, 0.0, 0.1]);
    let period = cfg.period_ns;
    let mut t = 1_000_000_000u64;
    let mut seq = 0u64;
    let mut tracked = 0;
    let before = mine();
    for k in 0..10_000u64 {
        if k == 6_000 {
            ctl.start_collect(1_000_000, 1);
        }
        t += period;
        // A 100 Hz camera: a new frame every 10 cycles, otherwise the same newest sample again.
        if k % 10 == 0 {
            seq += 1;
        }
        let ph = seq as f64 * 0.01;
        let f = FeatureSample {
            seq,
            capture_time_ns: t - (k % 10) * period,
            feature: [0.01 * ph.sin(), 0.005 * ph.cos(), 0.1 + 0.001 * ph.sin()],
            valid: validity::VALID,
            link_latency_ns: 0,
        };
        let out = ctl.tick(t, Some(&f));
        assert!(out.accel.iter().all(|a| a.is_finite()));
        if out.mode == CommandMode::Track {
            tracked += 1;
        }
        std::hint::black_box(ctl.status());
    }
    let after = mine();
    assert!(
        tracked > 5_000,
        "the loop really tracked ({tracked} cycles)"
    );
    assert_eq!(after - before, NONE, "allocator calls inside the cycle");
}

#[test]
fn every_baseline_controller_allocates_nothing() {
    use handeye_config::plant::PlantConfig;
    use handeye_control::mapping::{ControllerKind, Mapping, MappingSettings};
    let cfg = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    let plant = PlantConfig::from_file(None, &IpcOverrides::default()).unwrap();
    for kind in ControllerKind::ALL
        .into_iter()
        .filter(|k| !k.uses_network())
    {
        let settings = MappingSettings {
            controller: kind,
            ..cfg.mapping.clone()
        };
        let mapping = Mapping::baseline(&settings, Some(plant.oracle())).unwrap();
        let mut ctl = Controller::new(ControllerParams::from(&cfg), Some(mapping));
        ctl.set_target([0.0, 0.0, 0.1]);
        let period = cfg.period_ns;
        let mut t = 1_000_000_000u64;
        let mut seq = 0u64;
        let mut tracked = 0;
        let before = mine();
        // Long enough for the Broyden estimators to finish exploring (1.2 s) and update.
        for k in 0..5_000u64 {
            t += period;
            if k % 10 == 0 {
                seq += 1;
            }
            let ph = seq as f64 * 0.01;
            let f = FeatureSample {
                seq,
                capture_time_ns: t - (k % 10) * period,
                feature: [0.01 * ph.sin(), 0.005 * ph.cos(), 0.1 + 0.001 * ph.sin()],
                valid: validity::VALID,
                link_latency_ns: 0,
            };
            let out = ctl.tick(t, Some(&f));
            assert!(out.accel.iter().all(|a| a.is_finite()));
            if out.mode == CommandMode::Track {
                tracked += 1;
            }
            std::hint::black_box(ctl.status());
        }
        let after = mine();
        assert!(tracked > 4_000, "{}: tracked {tracked} cycles", kind.name());
        assert_eq!(
            after - before,
            NONE,
            "{}: allocator calls inside the cycle",
            kind.name()
        );
    }
}

/// The adaptive network (issue 13): the trained network plus its online correction, tracking
/// a moving feature long enough for the correction to update many times (counted), its
/// status read every cycle, and a reset in the middle.
#[test]
fn the_adaptive_network_allocates_nothing() {
    use handeye_control::mapping::adaptive::AdaptiveNetwork;
    use handeye_control::mapping::Mapping;
    let cfg = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    let net = Mlp::from_json(
        include_str!("../../config/weights/default.json"),
        "default.json",
    )
    .unwrap();
    let m = Mapping::NetworkAdaptive(AdaptiveNetwork::new(net, cfg.mapping.adaptive));
    let mut ctl = Controller::new(ControllerParams::from(&cfg), Some(m));
    ctl.set_target([0.0, 0.0, 0.1]);
    let period = cfg.period_ns;
    let mut t = 1_000_000_000u64;
    let mut seq = 0u64;
    let mut tracked = 0;
    let mut updates = 0;
    let before = mine();
    for k in 0..10_000u64 {
        t += period;
        if k % 10 == 0 {
            seq += 1;
        }
        // A feature that swings well off target, so that the hand moves and the correction
        // learns.
        let ph = seq as f64 * 0.05;
        let f = FeatureSample {
            seq,
            capture_time_ns: t - (k % 10) * period,
            feature: [0.03 * ph.sin(), 0.02 * ph.cos(), 0.1 + 0.005 * ph.sin()],
            valid: validity::VALID,
            link_latency_ns: 0,
        };
        let out = ctl.tick(t, Some(&f));
        assert!(out.accel.iter().all(|a| a.is_finite()));
        if out.mode == CommandMode::Track {
            tracked += 1;
        }
        let st = std::hint::black_box(ctl.status());
        if k == 5_000 {
            updates = st.adapt_updates;
            assert!(ctl.reset_adaptation());
        }
    }
    let after = mine();
    let last = ctl.status().adapt_updates;
    assert!(tracked > 8_000, "tracked {tracked} cycles");
    assert!(
        updates >= 3 && last >= 3,
        "the correction really updated ({updates} before the reset, {last} after)"
    );
    assert_eq!(after - before, NONE, "allocator calls inside the cycle");
}

#[test]
fn latency_recording_and_set_rotation_allocate_nothing() {
    use handeye_contract::ipc::histogram;
    use handeye_contract::latency::{Accumulator, LoopRecorder};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    let cfg = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    let mut ctl = Controller::new(ControllerParams::from(&cfg), Some(network(40)));
    ctl.set_target([0.0, 0.0, 0.1]);
    let period = cfg.period_ns;
    let t0 = 1_000_000_000u64;
    // Rotate every 100 cycles: 100 hand-overs in the run.
    let (mut rec, peer) = LoopRecorder::new(100 * period, t0);
    let done = Arc::new(AtomicBool::new(false));
    let stop = done.clone();
    // The reporting side, as in handeyed: absorb each full set, hand it back as a spare; ask for
    // one reset half way through.
    let reporter = std::thread::spawn(move || {
        let mut acc = Accumulator::new(16, t0);
        let (mut sets, mut reset_sent) = (0u64, false);
        loop {
            match peer
                .rotor
                .full
                .recv_timeout(std::time::Duration::from_millis(5))
            {
                Ok(mut s) => {
                    acc.absorb(&mut s);
                    sets += 1;
                    let _ = peer.rotor.spare.try_send(s);
                    if sets == 5 && !reset_sent {
                        acc.reset();
                        peer.request_reset();
                        reset_sent = true;
                    }
                }
                Err(crossbeam_channel::RecvTimeoutError::Timeout)
                    if stop.load(Ordering::SeqCst) =>
                {
                    break
                }
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
                Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
            }
        }
        (sets, acc.since_start().cycles)
    });
    let mut t = t0;
    let mut seq = 0;
    let mut prev_feature = 0;
    let before = mine();
    {
        for k in 0..10_000u64 {
            t += period;
            let woke = t + 20_000 + (k % 7) * 1_000;
            let set = rec.set();
            set.record(histogram::WAKEUP, woke - t);
            set.record(histogram::PERIOD, period + (k % 5) * 100);
            if k % 10 == 0 {
                seq += 1;
            }
            let f = FeatureSample {
                seq,
                capture_time_ns: woke - (k % 10) * period,
                feature: [0.01, -0.005, 0.1],
                valid: validity::VALID,
                // As if bridged: the link's histogram (contract 9) is recorded too.
                link_latency_ns: 150_000 + (k % 7) as u32,
            };
            let out = ctl.tick(woke, Some(&f));
            let set = rec.set();
            set.record(histogram::COMPUTE, 2_000 + k % 13);
            if out.feature_seq != prev_feature {
                set.record(histogram::FEATURE_AGE, woke - out.feature_capture_time_ns);
                set.record(histogram::LINK, u64::from(f.link_latency_ns));
                prev_feature = out.feature_seq;
            }
            set.cycles += 1;
            rec.end_cycle(woke + 3_000);
            // Give the reporting thread time to hand spares back now and then.
            if k % 100 == 50 {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
        }
    }
    let allocs = mine() - before;
    done.store(true, Ordering::SeqCst);
    drop(rec);
    let (sets, cycles_since_reset) = reporter.join().unwrap();
    assert_eq!(allocs, NONE, "allocator calls while recording and rotating");
    assert!(sets >= 10, "the sets really rotated ({sets} hand-overs)");
    assert!(
        cycles_since_reset > 0 && cycles_since_reset < 10_000,
        "the reset dropped the earlier intervals ({cycles_since_reset} cycles kept)"
    );
}
