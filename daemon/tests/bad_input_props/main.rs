//! Property test of the servo cycle against bad input (issue 5, items 4 and 10).
//!
//! Over at least 10^6 random controller inputs (sequences of feature samples, clock steps and
//! client requests, under random valid configurations):
//!
//! - every bad feature sample (NaN, ±inf, huge or out-of-range values, a repeated or reordered
//!   sequence number, a capture time in the future or not after the previous one) is rejected
//!   with the expected reason and counted in `rejected_features`, and never reaches the mapping;
//! - the mapping only ever sees finite inputs, and the `s` it sees is exactly the feature of the
//!   frame accepted in that cycle;
//! - whatever the mapping returns (NaN, ±inf, 1e300, random bit patterns, ...), every command is
//!   finite, zero when resting, and its norm is within `limits.max_accel` (`collect.max_accel`
//!   while collecting);
//! - whatever hand state the plant offers (contract 6: non-finite or huge components, random
//!   validity bits, old, from the future, reordered, faster than the gate allows), the same
//!   holds, the hand velocity in use stays finite, and every state offered is either accepted or
//!   rejected and counted, once; and the command names the state its cycle read
//!   (`hand_seq`, contract 8), 0 when none.
//!
//! A second property (`camera.rs`, issue 11) extends this to the feature estimator: random valid
//! estimator settings and unit scales, and random camera streams (noise, latency and its jitter,
//! drops, bursts, timed dropouts, invalid frames, a moving object, late cycles).
//!
//! The expected gate outcome comes from an independent model of the contract in `docs/ipc.md`
//! §4.3 (`Model` below), not from the estimator's code. Set `HANDEYE_PROP_CASES` to change the
//! number of proptest cases (default: 2,500 in release builds, 200 in debug builds; each case is
//! 400 to 600 inputs) and `HANDEYE_PROP_SEED` to change the fixed seed (default 5).

use handeye_config::daemon::{DaemonConfig, RawDaemonConfig};
use handeye_contract::ipc::{
    hand_seq_wire, hand_source, hand_valid, validity, CommandMode, FeatureSample, HandState,
};
use handeye_contract::vec3::{is_finite, norm, V3};
use handeye_control::controller::{Controller, ControllerParams};
use handeye_control::estimator::Rejection;
use handeye_control::mapping::InverseMapping;
use proptest::prelude::*;
use proptest::test_runner::{Config as PropConfig, RngSeed, TestCaseError, TestRunner};
use std::cell::RefCell;
use std::rc::Rc;

mod adversary;
mod camera;
mod inputs;
mod model;

use adversary::*;
use inputs::*;
use model::*;

/// Marks features that must never reach the mapping (bad samples, invalid frames). Good
/// features are drawn so that they never have this z.
const POISON_Z: f64 = 0.012_345_678_901_234_5;
/// The gate's tolerance for capture times ahead of the clock (fixed in `Controller::new`).
const FUTURE_TOLERANCE_NS: u64 = 1_000_000;

/// What the run covered (checked at the end so that the generator cannot silently stop
/// producing a kind of input).
#[derive(Debug, Default, Clone, Copy)]
struct Coverage {
    inputs: u64,
    /// Rejections by kind: non-finite, out of range, reordered, bad time.
    rejected: [u64; 5],
    mapping_calls: u64,
    track_commands: u64,
    collect_commands: u64,
    clamped: u64,
    /// Hand states offered, accepted, rejected by reason; cycles on the measured velocity.
    hand_offered: u64,
    hand_accepted: u64,
    hand_rejected: [u64; 5],
    hand_measured_cycles: u64,
}

/// The hand state of `h` at `now` (None: none offered), numbered from `seq`.
fn hand_state(
    h: HandFeed,
    now: u64,
    seq: &mut u64,
    max_age_ns: u64,
    max_speed: f64,
) -> Option<HandState> {
    let mut s = HandState {
        seq: *seq + 1,
        vel_time_ns: now,
        pos_time_ns: now,
        vel: [0.0; 3],
        pos: [0.1, -0.2, 0.3],
        valid: hand_valid::VELOCITY | hand_valid::POSITION,
        reserved: 0,
    };
    match h {
        HandFeed::Nothing => return None,
        HandFeed::Plausible {
            age,
            speed,
            dir,
            bits,
        } => {
            let t = now.saturating_sub((age * 2.0 * max_age_ns as f64) as u64);
            s.vel_time_ns = t;
            s.pos_time_ns = t;
            let n = norm(dir).max(1e-9);
            let v = speed * 1.2 * max_speed;
            s.vel = [dir[0] / n * v, dir[1] / n * v, dir[2] / n * v];
            s.valid = bits;
        }
        HandFeed::Hostile { which, value } => {
            let x = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300][value as usize];
            match which {
                0..=2 => s.vel[which as usize] = x,
                _ => s.pos[which as usize - 3] = x,
            }
        }
        HandFeed::Future { ahead } => {
            s.vel_time_ns = now.saturating_add(ahead);
            s.pos_time_ns = s.vel_time_ns;
        }
        HandFeed::Reorder { back } => s.seq = seq.saturating_sub(back),
    }
    *seq = (*seq).max(s.seq);
    Some(s)
}

fn run_case(c: &Cfg, steps: &[Step], cov: &mut Coverage) -> Result<(), TestCaseError> {
    let cfg = daemon_config(c);
    let offered_before = cov.hand_offered;
    let shared = Rc::new(RefCell::new(Shared {
        max_abs_xy: cfg.max_abs_xy,
        max_z: cfg.max_z,
        ..Default::default()
    }));
    let mut ctl = Controller::new(
        ControllerParams::from(&cfg),
        Some(Adversary(shared.clone())),
    );
    let mut m = Model {
        max_age_ns: cfg.max_feature_age_ns,
        max_abs_xy: cfg.max_abs_xy,
        max_z: cfg.max_z,
        ..Default::default()
    };
    let period = cfg.period_ns;
    let mut now: u64 = 1_000_000_000_000;
    let mut target = [0.0, 0.0, 0.1];
    let mut hand_seq = 0u64;
    ctl.set_target(target);
    for (k, st) in steps.iter().enumerate() {
        now += match st.clock {
            Clock::Nominal => period,
            Clock::Jitter(f) | Clock::Late(f) => (period as f64 * f) as u64,
            Clock::Gap(f) => (cfg.max_feature_age_ns as f64 * f) as u64,
            Clock::Stuck(b) => b as u64,
        };
        match st.req {
            Req::None => {}
            Req::Target(fr) => {
                for i in 0..3 {
                    target[i] = cfg.target_min[i] + fr[i] * (cfg.target_max[i] - cfg.target_min[i]);
                }
                prop_assert!(cfg.target_in_range(target));
                ctl.set_target(target);
            }
            Req::Stop => ctl.stop(),
            Req::Collect(n, seed) => ctl.start_collect(n, seed),
        }
        m.max_age_ns = ctl.freshness_limit_ns();
        let f = sample(st, &m, now, target, c.near);
        let expected = f.as_ref().and_then(|f| m.take(f, now));
        {
            let mut sh = shared.borrow_mut();
            sh.outputs = st.outputs;
            sh.calls_this_cycle = 0;
        }
        let gate_speed = cfg.hand.gate.max_speed;
        let offered = hand_state(
            st.hand,
            now,
            &mut hand_seq,
            cfg.hand.gate.max_age_ns,
            gate_speed,
        );
        if let Some(h) = offered {
            cov.hand_offered += 1;
            ctl.hand_state(&h);
        }
        let out = ctl.tick(now, f.as_ref());
        // Contract 8: the command names the hand state this cycle read, accepted or not, and
        // never one of an earlier cycle.
        prop_assert_eq!(
            out.hand_seq,
            offered.map_or(0, |h| hand_seq_wire(h.seq)),
            "step {}: hand_seq for {:?}",
            k,
            offered
        );
        let sh = shared.borrow();
        cov.inputs += 1;
        cov.mapping_calls += sh.calls_this_cycle as u64;
        if let Some(r) = expected {
            cov.rejected[match r {
                Rejection::NonFinite => 0,
                Rejection::OutOfRange => 1,
                Rejection::OutOfOrder => 2,
                Rejection::Future => 3,
                Rejection::Old => 4,
            }] += 1;
        }
        match out.mode {
            CommandMode::Track => cov.track_commands += 1,
            CommandMode::Collect => cov.collect_commands += 1,
            CommandMode::Rest => {}
        }
        if let Some(v) = &sh.violation {
            return Err(TestCaseError::fail(format!("step {k}: {v}; sample {f:?}")));
        }
        prop_assert_eq!(
            out.rejected,
            expected,
            "step {}: gate outcome for {:?} at now={}",
            k,
            f,
            now
        );
        let status = ctl.status();
        if status.hand_source != hand_source::DEAD_RECKONING {
            cov.hand_measured_cycles += 1;
        }
        prop_assert!(
            is_finite(status.hand_vel_estimate) && status.dr_drift.is_finite(),
            "step {}: hand estimate {:?} with hand state {:?}",
            k,
            status.hand_vel_estimate,
            st.hand
        );
        prop_assert!(
            status.hand_source == hand_source::DEAD_RECKONING || cfg.hand.enabled,
            "step {}: measured while disabled",
            k
        );
        prop_assert_eq!(
            status.rejected_features,
            m.rejected,
            "step {}: rejections counted",
            k
        );
        prop_assert!(
            is_finite(out.accel),
            "step {}: non-finite command {:?}",
            k,
            out.accel
        );
        let limit = if out.mode == CommandMode::Collect {
            cfg.collect.max_accel
        } else {
            cfg.max_accel
        };
        if sh.calls_this_cycle > 0 && norm(out.accel) > 0.99 * limit {
            cov.clamped += 1;
        }
        prop_assert!(
            norm(out.accel) <= limit,
            "step {}: |accel| = {:e} > limit {:e} ({:?}, mode {:?}); mapping outputs {:?}",
            k,
            norm(out.accel),
            limit,
            out.accel,
            out.mode,
            st.outputs
        );
        if out.mode == CommandMode::Rest {
            prop_assert_eq!(
                out.accel,
                [0.0; 3],
                "step {}: resting with a non-zero command",
                k
            );
        }
        prop_assert!(
            is_finite(status.last_accel) && is_finite(status.hand_vel_estimate),
            "step {}: status {:?}",
            k,
            status
        );
        if let Some(s) = out.sample {
            prop_assert!(
                is_finite(s.s) && is_finite(s.v) && is_finite(s.dv) && is_finite(s.accel),
                "step {}: training sample {:?}",
                k,
                s
            );
            prop_assert!(s.s[2] != POISON_Z, "step {}: poisoned training sample", k);
        }
    }
    let status = ctl.status();
    cov.hand_accepted += status.hand_states;
    for i in 0..5 {
        cov.hand_rejected[i] += status.hand_rejected_by_reason[i];
    }
    prop_assert_eq!(
        status.hand_states + status.hand_rejected_by_reason.iter().sum::<u64>(),
        cov.hand_offered - offered_before,
        "every hand state offered is accepted or rejected, once"
    );
    Ok(())
}

#[test]
fn bad_features_and_hostile_mappings_never_make_a_bad_command() {
    let cases: u32 = std::env::var("HANDEYE_PROP_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if cfg!(debug_assertions) { 200 } else { 2_500 });
    // A fixed seed keeps CI reproducible; set HANDEYE_PROP_SEED to explore other sequences.
    let seed: u64 = std::env::var("HANDEYE_PROP_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let mut runner = TestRunner::new(PropConfig {
        cases,
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(seed),
        ..PropConfig::default()
    });
    let total = std::cell::Cell::new(Coverage::default());
    let strategy = (cfg(), prop::collection::vec(step(), 400..=600));
    let result = runner.run(&strategy, |(c, steps)| {
        let mut cov = total.get();
        let r = run_case(&c, &steps, &mut cov);
        total.set(cov);
        r
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let cov = total.get();
    eprintln!("{cases} cases (seed {seed}): {cov:?}");
    assert!(
        cov.rejected.iter().all(|&n| n > 0) && cov.mapping_calls > 0 && cov.clamped > 0,
        "every kind of bad input and the clamp were exercised: {cov:?}"
    );
    assert!(
        cov.track_commands > 0 && cov.collect_commands > 0,
        "{cov:?}"
    );
    assert!(
        cov.hand_accepted > 0
            && cov.hand_rejected.iter().all(|&n| n > 0)
            && cov.hand_measured_cycles > 0,
        "every kind of hand state was seen, and the measured velocity used: {cov:?}"
    );
    if cases >= 2_500 {
        assert!(cov.inputs >= 1_000_000, "{cov:?}");
    }
}

#[test]
fn noisy_late_dropping_cameras_and_any_estimator_settings_never_make_a_bad_command() {
    let cases: u32 = std::env::var("HANDEYE_PROP_CASES")
        .ok()
        .and_then(|s| s.parse::<u32>().ok())
        .map(|n| (n / 5).max(1))
        .unwrap_or(if cfg!(debug_assertions) { 40 } else { 1_000 });
    let seed: u64 = std::env::var("HANDEYE_PROP_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let mut runner = TestRunner::new(PropConfig {
        cases,
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(seed),
        ..PropConfig::default()
    });
    let total = std::cell::Cell::new(camera::CamCoverage::default());
    let strategy = (cfg(), camera::est(), camera::cam(), any::<u64>());
    let result = runner.run(&strategy, |(c, e, k, s)| {
        let mut cov = total.get();
        let r = camera::run_camera_case(&c, &e, &k, s, &mut cov);
        total.set(cov);
        r
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let cov = total.get();
    eprintln!("{cases} camera cases (seed {seed}): {cov:?}");
    cov.assert_covered();
}

// Regression tests for the bugs this property test found, one per bug, named after it.

fn plain_controller() -> (DaemonConfig, Controller<Adversary>, Rc<RefCell<Shared>>) {
    let cfg = daemon_config(&Cfg {
        rate_hz: 1000.0,
        max_accel: 2.0,
        max_speed: 0.2,
        age_ms: 50.0,
        max_abs_xy: 10.0,
        max_z: 10.0,
        collect_accel: 1.5,
        cancel_bias: false,
        near: true,
    });
    let shared = Rc::new(RefCell::new(Shared {
        max_abs_xy: cfg.max_abs_xy,
        max_z: cfg.max_z,
        outputs: [[0.1, 0.0, 0.0]; 2],
        ..Default::default()
    }));
    let ctl = Controller::new(
        ControllerParams::from(&cfg),
        Some(Adversary(shared.clone())),
    );
    (cfg, ctl, shared)
}

fn frame(seq: u64, t: u64, feature: V3) -> FeatureSample {
    FeatureSample {
        seq,
        capture_time_ns: t,
        feature,
        valid: validity::VALID,
        link_latency_ns: 0,
    }
}

/// Bug: a sample with the same `seq` as the last one taken was silently ignored and not
/// counted, so a plant sending a frame twice (with other content) went unnoticed.
#[test]
fn regression_repeated_seq_is_rejected_and_counted() {
    let (_, mut ctl, _) = plain_controller();
    let t0 = 1_000_000_000_000u64;
    let out = ctl.tick(t0, Some(&frame(7, t0, [0.0, 0.0, 0.1])));
    assert_eq!(out.rejected, None);
    let t1 = t0 + 1_000_000;
    let out = ctl.tick(t1, Some(&frame(7, t1, [0.3, 0.0, 0.1])));
    assert_eq!(out.rejected, Some(Rejection::OutOfOrder));
    assert_eq!(ctl.status().rejected_features, 1);
    assert_eq!(ctl.status().rejected_by_reason, [0, 0, 0, 0, 1]);
}

/// Bug: a valid frame that passed the gate but was already older than the maximum age did not
/// advance the capture-time guard, so a later frame captured before it was accepted. Since
/// contract 5 such a frame is rejected as old, and so is anything captured before it; a frame
/// captured before the last one taken is out of order.
#[test]
fn regression_stale_frame_advances_the_capture_time_guard() {
    let (cfg, mut ctl, _) = plain_controller();
    let now = 1_000_000_000_000u64;
    let old = now - 2 * cfg.max_feature_age_ns;
    let out = ctl.tick(now, Some(&frame(3, old, [0.0, 0.0, 0.1])));
    assert_eq!(out.rejected, Some(Rejection::Old));
    let out = ctl.tick(now + 1_000_000, Some(&frame(4, old - 1, [0.0, 0.0, 0.1])));
    assert_eq!(out.rejected, Some(Rejection::Old));
    let out = ctl.tick(now + 2_000_000, Some(&frame(5, now, [0.0, 0.0, 0.1])));
    assert_eq!(out.rejected, None);
    let out = ctl.tick(now + 3_000_000, Some(&frame(6, now - 1, [0.0, 0.0, 0.1])));
    assert_eq!(out.rejected, Some(Rejection::OutOfOrder));
    assert_eq!(ctl.status().rejected_features, 3);
    assert_eq!(ctl.status().rejected_by_reason, [0, 0, 2, 0, 1]);
}

/// Bug: with the dead-reckoned hand speed above `limits.max_speed` (for instance right after a
/// collect run, whose speed limit is higher), a Rest command carried a non-zero braking
/// acceleration; the contract says Rest is sent with zero acceleration.
#[test]
fn regression_rest_command_is_zero_above_the_speed_limit() {
    let (cfg, mut ctl, _) = plain_controller();
    let period = cfg.period_ns;
    let mut now = 1_000_000_000_000u64;
    let mut seq = 0;
    ctl.start_collect(1_000_000, 1);
    // Explore until the dead-reckoned speed exceeds the tracking limit.
    let mut fast = false;
    for k in 0..200_000u64 {
        now += period;
        let f = (k % 10 == 0).then(|| {
            seq += 1;
            frame(seq, now, [0.0, 0.0, 0.1])
        });
        ctl.tick(now, f.as_ref());
        if norm(ctl.status().hand_vel_estimate) > cfg.max_speed * 1.05 {
            fast = true;
            break;
        }
    }
    assert!(fast, "exploration never exceeded limits.max_speed");
    ctl.stop();
    let out = ctl.tick(now + period, None);
    assert_eq!(out.mode, CommandMode::Rest);
    assert_eq!(out.accel, [0.0; 3]);
}

/// Bug: `clamp_norm` scaled by `limit / n`, and rounding could leave the norm one ulp above
/// the limit (|accel| = 1.5000000000000002 with a limit of 1.5).
#[test]
fn regression_clamped_norm_never_exceeds_the_limit_by_rounding() {
    use handeye_contract::vec3::clamp_norm;
    let mut st = 11u64;
    for _ in 0..1_000_000 {
        let a = [
            (unit(&mut st) - 0.5) * 1e3,
            (unit(&mut st) - 0.5) * 1e3,
            (unit(&mut st) - 0.5) * 1e3,
        ];
        let limit = 10f64.powf(unit(&mut st) * 6.0 - 3.0);
        let r = clamp_norm(a, limit);
        assert!(
            norm(r) <= limit,
            "{a:?} limit {limit}: {r:?} has norm {}",
            norm(r)
        );
    }
    assert!(
        norm(clamp_norm(
            [-0.6027983536072161, 0.5593143259944484, 1.2545125067634064],
            1.5
        )) <= 1.5
    );
}
