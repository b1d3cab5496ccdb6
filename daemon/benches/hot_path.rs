//! Criterion benchmarks of the real-time path: network inference (9-40-3 and 9-16-3), the
//! velocity generator, one whole in-process controller cycle with a new frame, and the adaptive
//! network's mapping, update and cycle (issue 13).
//!
//! Run: `cargo bench -p handeyed --bench hot_path`. Results and the goal they are held to
//! (inference ≤ 300 ns, compute p99 ≤ 2 µs) are in docs/performance.md. The comparison with
//! tract is `bench/inference.sh` (a crate of its own, so that tract is not built with the
//! project's tests).

use criterion::{criterion_group, criterion_main, Criterion};
use handeye_config::daemon::DaemonConfig;
use handeye_config::IpcOverrides;
use handeye_contract::ipc::{hand_valid, validity, FeatureSample, HandState};
use handeye_control::controller::{Controller, ControllerParams};
use handeye_control::generator::{GeneratorParams, VelocityGenerator};
use handeye_control::network::{Mlp, Simd};
use std::hint::black_box;
use std::path::Path;

fn weights(name: &str) -> Mlp {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../config/weights")
        .join(name);
    Mlp::load(&p).expect("weights")
}

fn random_mlp(hidden: usize) -> Mlp {
    let mut doc = weights("default.json").to_document();
    doc.hidden = hidden;
    doc.w1.truncate(hidden);
    doc.b1.truncate(hidden);
    for row in doc.w2.iter_mut() {
        row.truncate(hidden);
    }
    Mlp::from_document(&doc, "bench").expect("truncated network")
}

fn inference(c: &mut Criterion) {
    let mut g = c.benchmark_group("inference");
    for (name, net) in [
        ("9-40-3", weights("default.json")),
        ("9-16-3", random_mlp(16)),
    ] {
        // `9-40-3` is the path the daemon runs (HANDEYE_SIMD or the widest this CPU has);
        // `9-40-3/<path>` forces each path this CPU runs, e.g. `avx2` on an AVX-512 machine.
        let paths = std::iter::once(None).chain(Simd::all_supported().map(Some));
        for path in paths {
            let mut net = net.clone();
            let id = match path {
                None => name.to_string(),
                Some(p) => {
                    net.set_simd(p).expect("a supported path");
                    format!("{name}/{p}")
                }
            };
            g.bench_function(id, |b| {
                b.iter(|| {
                    net.forward(
                        black_box([0.01, -0.02, 0.1]),
                        black_box([0.001, 0.002, -0.0001]),
                        black_box([0.1, -0.05, 0.01]),
                    )
                })
            });
        }
    }
    g.finish();
    // A plan beyond the box of trained accelerations (`mapping.plan_reach = "ray"`): the
    // network at 0 and at the box's edge, against one plain evaluation inside the box.
    let mut net = weights("default.json");
    let (s, v) = ([0.01, -0.02, 0.1], [0.001, 0.002, -0.0001]);
    c.bench_function("plan/inside-box", |b| {
        b.iter(|| net.evaluate_plan(black_box(s), black_box(v), black_box([0.1, -0.05, 0.01])))
    });
    c.bench_function("plan/beyond-box-ray", |b| {
        b.iter(|| net.evaluate_plan(black_box(s), black_box(v), black_box([6.0, -3.0, 0.5])))
    });
}

fn generator(c: &mut Criterion) {
    let mut gen = VelocityGenerator::new(GeneratorParams::default());
    c.bench_function("generator/pi", |b| {
        b.iter(|| {
            gen.plan(
                black_box([2e-4, -1e-4, 5e-5]),
                black_box([1e-3, 0.0, 0.0]),
                0.01,
                0.01,
            )
        })
    });
    c.bench_function("generator/approach", |b| {
        b.iter(|| {
            gen.plan(
                black_box([0.05, -0.03, 0.01]),
                black_box([1e-2, 0.0, 0.0]),
                0.05,
                0.01,
            )
        })
    });
}

/// The frame of cycle `seq` at `t_ns`: a feature circling slowly about the target.
fn moving_frame(seq: u64, t_ns: u64) -> FeatureSample {
    let ph = seq as f64 * 1e-3;
    FeatureSample {
        seq,
        capture_time_ns: t_ns,
        feature: [1e-3 * ph.sin(), 1e-3 * ph.cos(), 0.1],
        valid: validity::VALID,
        link_latency_ns: 0,
    }
}

fn cycle(c: &mut Criterion) {
    let cfg = DaemonConfig::load(None, &IpcOverrides::default()).expect("defaults");
    let mut ctl = Controller::new(ControllerParams::from(&cfg), Some(weights("default.json")));
    ctl.set_target([0.0, 0.0, 0.1]);
    let mut t = 1_000_000_000u64;
    let mut seq = 0u64;
    c.bench_function("cycle/new-frame", |b| {
        b.iter(|| {
            t += 1_000_000;
            seq += 1;
            black_box(ctl.tick(t, Some(&moving_frame(seq, t))))
        })
    });
    // The same with a hand state every cycle (the plant's measured velocity, moving), with
    // the lag meter (its fit over the grid of shifts and time constants runs on each one) and
    // without it.
    for (id, measure) in [
        ("cycle/new-frame-hand-state", true),
        ("cycle/new-frame-hand-state-no-lag-meter", false),
    ] {
        let mut p = ControllerParams::from(&cfg);
        p.generator.measure_arm_lag = measure;
        let mut ctl = Controller::new(p, Some(weights("default.json")));
        ctl.set_target([0.0, 0.0, 0.1]);
        c.bench_function(id, |b| {
            b.iter(|| {
                t += 1_000_000;
                seq += 1;
                let ph = seq as f64 * 1e-3;
                ctl.hand_state(&HandState {
                    seq,
                    vel_time_ns: t,
                    pos_time_ns: t,
                    vel: [0.01 * ph.sin(), 0.01 * ph.cos(), 0.0],
                    pos: [1e-2 * ph.cos(), 0.0, 0.0],
                    valid: hand_valid::VELOCITY | hand_valid::POSITION,
                    reserved: 0,
                });
                black_box(ctl.tick(t, Some(&moving_frame(seq, t))))
            })
        });
    }
}

/// The adaptive network (issue 13): its mapping (G times the network), one observation that
/// closes a baseline and runs the full Kalman update (the worst frame: the network's Jacobian,
/// a 12-state update and G's inverse), with the first-difference model (`adaptive/update`) and
/// with the default second-difference identification (`adaptive/update-second-difference`: a
/// pair of baselines, the hand accelerating), and a whole controller cycle with a new frame.
fn adaptive(c: &mut Criterion) {
    use handeye_control::mapping::adaptive::{AdaptiveNetwork, AdaptiveParams};
    use handeye_control::mapping::{Mapping, Observation};
    let first = AdaptiveParams {
        object_accel: 0.0,
        ..AdaptiveParams::default()
    };
    let mut a = AdaptiveNetwork::new(weights("default.json"), first);
    c.bench_function("adaptive/map", |b| {
        b.iter(|| {
            a.map(
                black_box([0.01, -0.02, 0.1]),
                black_box([0.001, 0.002, -0.0001]),
                black_box([0.1, -0.05, 0.01]),
            )
        })
    });
    let mut k = 0u64;
    c.bench_function("adaptive/update", |b| {
        b.iter(|| {
            k += 1;
            let ph = k as f64 * 0.1;
            // Every call moves the hand 3 mm (above adapt_min_motion_m): every call updates.
            let o = Observation {
                time_ns: k * 20_000_000,
                s: [0.01 * ph.sin(), 0.01 * ph.cos(), 0.1 + 0.001 * ph.sin()],
                hand_pos: [0.003 * k as f64, 0.0, 0.0],
                noise: [1e-4; 3],
                ..Default::default()
            };
            a.observe(black_box(&o));
        })
    });
    let mut a = AdaptiveNetwork::new(weights("default.json"), AdaptiveParams::default());
    let mut k = 0u64;
    c.bench_function("adaptive/update-second-difference", |b| {
        b.iter(|| {
            k += 1;
            let ph = k as f64 * 0.1;
            // Frames every 10 ms, the hand accelerating back and forth at about 2 m/s²: every
            // frame closes a baseline and forms a pair that passes the excitation gate.
            let x = 0.05 * (k % 40) as f64 * ((k % 40) as f64) * 1e-3;
            let o = Observation {
                time_ns: k * 10_000_000,
                s: [0.01 * ph.sin(), 0.01 * ph.cos(), 0.1 + 0.001 * ph.sin()],
                hand_pos: [x, 0.0, 0.0],
                noise: [1e-7; 3],
                ..Default::default()
            };
            a.observe(black_box(&o));
        })
    });
    let cfg = DaemonConfig::load(None, &IpcOverrides::default()).expect("defaults");
    let m = Mapping::NetworkAdaptive(AdaptiveNetwork::new(
        weights("default.json"),
        AdaptiveParams::default(),
    ));
    let mut ctl = Controller::new(ControllerParams::from(&cfg), Some(m));
    ctl.set_target([0.0, 0.0, 0.1]);
    let mut t = 1_000_000_000u64;
    let mut seq = 0u64;
    c.bench_function("cycle/new-frame-adaptive", |b| {
        b.iter(|| {
            t += 1_000_000;
            seq += 1;
            black_box(ctl.tick(t, Some(&moving_frame(seq, t))))
        })
    });
}

criterion_group!(benches, inference, generator, cycle, adaptive);
criterion_main!(benches);
