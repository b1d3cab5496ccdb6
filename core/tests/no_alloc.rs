//! The real-time path allocates nothing: 10,000 controller cycles (tracking, then collecting)
//! under a counting global allocator, with the network's inference in the loop.

use handeye_core::config::daemon::DaemonConfig;
use handeye_core::config::IpcOverrides;
use handeye_core::controller::{Controller, ControllerParams};
use handeye_core::ipc::{validity, CommandMode, FeatureSample};
use handeye_core::network::{Mlp, INPUTS, OUTPUTS};
use nalgebra::{DMatrix, DVector};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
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
    let before = ALLOCS.load(Ordering::SeqCst);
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
            reserved: 0,
        };
        let out = ctl.tick(t, Some(&f));
        assert!(out.accel.iter().all(|a| a.is_finite()));
        if out.mode == CommandMode::Track {
            tracked += 1;
        }
        std::hint::black_box(ctl.status());
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(
        tracked > 5_000,
        "the loop really tracked ({tracked} cycles)"
    );
    assert_eq!(after - before, 0, "allocations inside the cycle");
}
