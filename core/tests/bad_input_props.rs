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
//!   while collecting).
//!
//! The expected gate outcome comes from an independent model of the contract in `docs/ipc.md`
//! §4.3 (`Model` below), not from the estimator's code. Set `HANDEYE_PROP_CASES` to change the
//! number of proptest cases (default: 2,500 in release builds, 200 in debug builds; each case is
//! 400 to 600 inputs) and `HANDEYE_PROP_SEED` to change the fixed seed (default 5).

use handeye_core::config::daemon::{DaemonConfig, RawDaemonConfig};
use handeye_core::controller::{Controller, ControllerParams, InverseMapping};
use handeye_core::estimator::Rejection;
use handeye_core::ipc::{validity, CommandMode, FeatureSample};
use handeye_core::vec3::{is_finite, norm, V3};
use proptest::prelude::*;
use proptest::test_runner::{Config as PropConfig, RngSeed, TestCaseError, TestRunner};
use std::cell::RefCell;
use std::rc::Rc;

/// Marks features that must never reach the mapping (bad samples, invalid frames). Good
/// features are drawn so that they never have this z.
const POISON_Z: f64 = 0.012_345_678_901_234_5;
/// The gate's tolerance for capture times ahead of the clock (fixed in `Controller::new`).
const FUTURE_TOLERANCE_NS: u64 = 1_000_000;

/// What the adversarial mapping returns, and what it saw.
#[derive(Default)]
struct Shared {
    /// Outputs for the calls of the current cycle (cycled through).
    outputs: [V3; 2],
    calls_this_cycle: usize,
    /// The feature accepted in the current cycle (valid frame), if any.
    accepted_now: Option<V3>,
    max_abs_xy: f64,
    max_z: f64,
    /// First violation seen inside `map` (a panic there would also do; this gives a message).
    violation: Option<String>,
    total_calls: u64,
}

struct Adversary(Rc<RefCell<Shared>>);

impl InverseMapping for Adversary {
    fn map(&mut self, s: V3, v: V3, dv: V3) -> V3 {
        let mut sh = self.0.borrow_mut();
        sh.total_calls += 1;
        let bad = if !is_finite(s) || !is_finite(v) || !is_finite(dv) {
            Some(format!(
                "non-finite mapping input s={s:?} v={v:?} dv={dv:?}"
            ))
        } else if s[2] == POISON_Z {
            Some(format!(
                "a rejected or invalid feature reached the mapping: {s:?}"
            ))
        } else if s[0].abs() > sh.max_abs_xy
            || s[1].abs() > sh.max_abs_xy
            || s[2] <= 0.0
            || s[2] > sh.max_z
        {
            Some(format!("out-of-range feature reached the mapping: {s:?}"))
        } else if sh.accepted_now != Some(s) {
            Some(format!(
                "mapping called with s={s:?} but the frame accepted this cycle is {:?}",
                sh.accepted_now
            ))
        } else {
            None
        };
        if sh.violation.is_none() {
            sh.violation = bad;
        }
        let k = sh.calls_this_cycle % 2;
        sh.calls_this_cycle += 1;
        sh.outputs[k]
    }
}

/// splitmix64: the cheap deterministic source of the mapping's hostile outputs and of the good
/// features' positions, seeded per step (they need no shrinking; generating them as proptest
/// strategies made the run five times slower).
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform number in [0, 1).
fn unit(state: &mut u64) -> f64 {
    (splitmix(state) >> 11) as f64 / (1u64 << 53) as f64
}

/// One mapping output component: mostly hostile.
fn hostile(state: &mut u64) -> f64 {
    let r = splitmix(state);
    match r % 14 {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 1e300,
        4 => -1e300,
        5 => f64::MAX,
        6 => f64::MIN,
        7 => f64::MIN_POSITIVE,
        8 => 0.0,
        // Any bit pattern: NaNs with payloads, subnormals, huge and tiny values.
        9 => f64::from_bits(splitmix(state)),
        10 => (unit(state) - 0.5) * 2e6,
        _ => (unit(state) - 0.5) * 20.0,
    }
}

/// How the clock advances before a cycle.
#[derive(Debug, Clone, Copy)]
enum Clock {
    /// One period.
    Nominal,
    /// 0.5 to 1.5 periods.
    Jitter(f64),
    /// 2 to 200 periods (an overrun).
    Late(f64),
    /// 1 to 5 feature ages (the plant goes silent).
    Gap(f64),
    /// Not at all, or by 1 ns.
    Stuck(bool),
}

fn clock() -> impl Strategy<Value = Clock> {
    prop_oneof![
        10 => Just(Clock::Nominal),
        6 => (0.5f64..1.5).prop_map(Clock::Jitter),
        2 => (2.0f64..200.0).prop_map(Clock::Late),
        1 => (1.0f64..5.0).prop_map(Clock::Gap),
        1 => any::<bool>().prop_map(Clock::Stuck),
    ]
}

/// The sample fed in a cycle.
#[derive(Debug, Clone, Copy)]
enum Feed {
    /// No new sample this cycle.
    Nothing,
    /// A well-formed valid frame (`lat` = capture latency as a fraction of 1.2 feature ages).
    Good { lat: f64, gap: u8 },
    /// A well-ordered frame flagged invalid (with the given flag value), poisoned feature.
    Invalid { flag: u32, nan: bool },
    /// A valid frame with a non-finite component.
    NonFinite { comp: u8, which: u8 },
    /// A valid frame with an out-of-range component.
    Huge { comp: u8, which: u8 },
    /// The last accepted sequence number again.
    Repeat,
    /// An older sequence number.
    Reorder { back: u64 },
    /// A capture time beyond the future tolerance.
    Future { ahead: u64 },
    /// A capture time not after the previous capture.
    Past { back: u64 },
    /// A new plant instance: sequence numbers from 1 again (its first frame possibly corrupt).
    Restart { seq: u8, nan: bool },
}

fn feed() -> impl Strategy<Value = Feed> {
    prop_oneof![
        8 => Just(Feed::Nothing),
        12 => ((0.0f64..1.0), 0u8..4).prop_map(|(lat, gap)| Feed::Good { lat, gap }),
        1 => (prop_oneof![Just(0u32), Just(2u32), any::<u32>()], any::<bool>())
            .prop_map(|(flag, nan)| Feed::Invalid { flag: if flag == validity::VALID { 0 } else { flag }, nan }),
        2 => (0u8..3, 0u8..3).prop_map(|(comp, which)| Feed::NonFinite { comp, which }),
        2 => (0u8..3, 0u8..6).prop_map(|(comp, which)| Feed::Huge { comp, which }),
        1 => Just(Feed::Repeat),
        1 => (1u64..100).prop_map(|back| Feed::Reorder { back }),
        1 => prop_oneof![1u64..1_000_000_000, Just(u64::MAX / 2)].prop_map(|ahead| Feed::Future { ahead }),
        1 => (0u64..50_000_000).prop_map(|back| Feed::Past { back }),
        1 => (1u8..4, any::<bool>()).prop_map(|(seq, nan)| Feed::Restart { seq, nan }),
    ]
}

/// A client request applied before a cycle (the daemon validates them; these are valid).
#[derive(Debug, Clone, Copy)]
enum Req {
    None,
    Target([f64; 3]),
    Stop,
    Collect(u64, u64),
}

fn req() -> impl Strategy<Value = Req> {
    prop_oneof![
        120 => Just(Req::None),
        2 => [0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0].prop_map(Req::Target),
        1 => Just(Req::Stop),
        1 => (1u64..40, any::<u64>()).prop_map(|(n, s)| Req::Collect(n, s)),
    ]
}

#[derive(Debug, Clone)]
struct Step {
    clock: Clock,
    feed: Feed,
    req: Req,
    /// Feature of a good frame, as fractions of the accepted range.
    frac: [f64; 3],
    /// What the mapping returns in this cycle (first and second call).
    outputs: [V3; 2],
}

fn step() -> impl Strategy<Value = Step> {
    (clock(), feed(), req(), any::<u64>()).prop_map(|(clock, feed, req, seed)| {
        let mut st = seed;
        let frac = [unit(&mut st), unit(&mut st), unit(&mut st)];
        let mut v3 = || [hostile(&mut st), hostile(&mut st), hostile(&mut st)];
        let outputs = [v3(), v3()];
        Step {
            clock,
            feed,
            req,
            frac,
            outputs,
        }
    })
}

/// A random valid daemon configuration (the ranges the config layer accepts).
#[derive(Debug, Clone)]
struct Cfg {
    rate_hz: f64,
    max_accel: f64,
    max_speed: f64,
    age_ms: f64,
    max_abs_xy: f64,
    max_z: f64,
    collect_accel: f64,
    cancel_bias: bool,
    /// Near the target instead of anywhere in range (so that every regime is visited).
    near: bool,
}

fn cfg() -> impl Strategy<Value = Cfg> {
    (
        prop_oneof![Just(1000.0), Just(100.0), Just(5000.0), 1.0f64..10_000.0],
        prop_oneof![Just(2.0), (-3.0f64..3.0).prop_map(|e| 10f64.powf(e))],
        prop_oneof![Just(0.2), (-1.5f64..2.0).prop_map(|e| 10f64.powf(e))],
        prop_oneof![Just(50.0), 1.0f64..1000.0],
        prop_oneof![Just(10.0), (-1.0f64..6.0).prop_map(|e| 10f64.powf(e))],
        prop_oneof![Just(10.0), (-0.5f64..6.0).prop_map(|e| 10f64.powf(e))],
        prop_oneof![Just(1.5), (-3.0f64..3.0).prop_map(|e| 10f64.powf(e))],
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(
            |(
                rate_hz,
                max_accel,
                max_speed,
                age_ms,
                max_abs_xy,
                max_z,
                collect_accel,
                cb,
                near,
            )| {
                Cfg {
                    rate_hz,
                    max_accel,
                    max_speed,
                    // The validator refuses an age below one servo period.
                    age_ms: age_ms.max(1000.0 / rate_hz),
                    max_abs_xy,
                    max_z,
                    collect_accel,
                    cancel_bias: cb,
                    near,
                }
            },
        )
}

fn daemon_config(c: &Cfg) -> DaemonConfig {
    let mut raw = RawDaemonConfig::default();
    raw.servo.rate_hz = c.rate_hz;
    raw.servo.max_feature_age_ms = c.age_ms;
    raw.generator.pi_step_s = raw.generator.pi_step_s.max(2.0 / c.rate_hz);
    raw.limits.max_accel = c.max_accel;
    raw.limits.max_speed = c.max_speed;
    raw.generator.low_hand_speed = raw.generator.low_hand_speed.min(c.max_speed / 2.0);
    raw.features.max_abs_xy = c.max_abs_xy;
    raw.features.max_z = c.max_z;
    raw.collect.max_accel = c.collect_accel;
    raw.mapping.cancel_bias = c.cancel_bias;
    raw.validate("<prop>").expect("generated config is valid")
}

/// The gate as `docs/ipc.md` §4.3 states it, tracked from the outside.
#[derive(Debug, Default)]
struct Model {
    last_seq: u64,
    last_time: u64,
    /// Capture time of the newest frame taken (valid or invalid).
    last_frame: Option<u64>,
    rejected: u64,
    max_age_ns: u64,
    max_abs_xy: f64,
    max_z: f64,
}

impl Model {
    fn stale(&self, now: u64) -> bool {
        self.last_frame
            .is_none_or(|t| now.saturating_sub(t) > self.max_age_ns)
    }

    /// The outcome the contract requires for `f` at `now`, and the model updated with it.
    fn take(&mut self, f: &FeatureSample, now: u64) -> Option<Rejection> {
        if f.seq <= self.last_seq && self.stale(now) {
            // A restarted plant counts from 1 again: once the old stream is stale, its sequence
            // and time guard are forgotten (even if this sample is then rejected otherwise).
            (self.last_seq, self.last_time) = (0, 0);
        }
        let (last_seq, last_time) = (self.last_seq, self.last_time);
        let outcome = if f.seq <= last_seq {
            Some(Rejection::Reordered)
        } else if f.capture_time_ns > now.saturating_add(FUTURE_TOLERANCE_NS)
            || (last_time != 0 && f.capture_time_ns <= last_time)
        {
            Some(Rejection::BadTime)
        } else if f.valid == validity::VALID && !is_finite(f.feature) {
            Some(Rejection::NonFinite)
        } else if f.valid == validity::VALID
            && (f.feature[0].abs() > self.max_abs_xy
                || f.feature[1].abs() > self.max_abs_xy
                || f.feature[2] <= 0.0
                || f.feature[2] > self.max_z)
        {
            Some(Rejection::OutOfRange)
        } else {
            None
        };
        match outcome {
            Some(_) => self.rejected += 1,
            None => {
                self.last_seq = f.seq;
                self.last_time = f.capture_time_ns;
                self.last_frame = Some(f.capture_time_ns);
            }
        }
        outcome
    }
}

/// Builds the sample for `step` at `now`, or None when nothing is fed (or a good frame is
/// impossible because the previous capture time is ahead of the clock).
fn sample(step: &Step, m: &Model, now: u64, target: V3, near: bool) -> Option<FeatureSample> {
    let good_feature = || -> V3 {
        let [a, b, c] = step.frac;
        let z = if near {
            target[2] + (c - 0.5) * 0.02
        } else {
            1e-9 + c * (m.max_z - 1e-9)
        };
        let f = if near {
            [
                target[0] + (a - 0.5) * 0.02,
                target[1] + (b - 0.5) * 0.02,
                z,
            ]
        } else {
            [
                (2.0 * a - 1.0) * m.max_abs_xy,
                (2.0 * b - 1.0) * m.max_abs_xy,
                z,
            ]
        };
        let z = if f[2] == POISON_Z || f[2] <= 0.0 {
            m.max_z.min(0.1)
        } else {
            f[2].min(m.max_z)
        };
        [
            f[0].clamp(-m.max_abs_xy, m.max_abs_xy),
            f[1].clamp(-m.max_abs_xy, m.max_abs_xy),
            z,
        ]
    };
    let poison = [0.0, 0.0, POISON_Z];
    // A capture time after the previous one and not in the future, at about `lat` latency.
    let fresh_time = |lat: f64| -> Option<u64> {
        let latency = (lat * 1.2 * m.max_age_ns as f64) as u64;
        let t = now.saturating_sub(latency).max(m.last_time + 1);
        (t <= now + FUTURE_TOLERANCE_NS).then_some(t)
    };
    let mk = |seq: u64, t: u64, feature: V3, valid: u32| FeatureSample {
        seq,
        capture_time_ns: t,
        feature,
        valid,
        reserved: 0,
    };
    let next_seq = m.last_seq + 1;
    match step.feed {
        Feed::Nothing => None,
        Feed::Good { lat, gap } => {
            let t = fresh_time(lat)?;
            Some(mk(
                next_seq + gap as u64,
                t,
                good_feature(),
                validity::VALID,
            ))
        }
        Feed::Invalid { flag, nan } => {
            let t = fresh_time(0.1)?;
            let f = if nan {
                [f64::NAN, 0.0, POISON_Z]
            } else {
                poison
            };
            Some(mk(next_seq, t, f, flag))
        }
        Feed::NonFinite { comp, which } => {
            let t = fresh_time(0.1)?;
            let mut f = good_feature();
            f[comp as usize] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][which as usize];
            Some(mk(next_seq, t, f, validity::VALID))
        }
        Feed::Huge { comp, which } => {
            let t = fresh_time(0.1)?;
            let mut f = good_feature();
            let bound = if comp == 2 { m.max_z } else { m.max_abs_xy };
            f[comp as usize] = match which {
                0 => 1e300,
                1 => -1e300,
                2 => f64::MAX,
                3 => bound * (1.0 + 1e-12) + f64::MIN_POSITIVE,
                4 if comp == 2 => 0.0,
                4 => -bound * 2.0,
                _ if comp == 2 => -f64::MIN_POSITIVE,
                _ => f64::MIN,
            };
            f[2] = if f[2] == POISON_Z { 0.1 } else { f[2] };
            Some(mk(next_seq, t, f, validity::VALID))
        }
        // A repeated or older sequence number is a restarted plant once the old stream is stale
        // (then the frame is well-formed and accepted); before that it is poisoned and rejected.
        Feed::Repeat | Feed::Reorder { .. } => {
            let t = fresh_time(0.1)?;
            let back = match step.feed {
                Feed::Reorder { back } => back,
                _ => 0,
            };
            let f = if m.stale(now) { good_feature() } else { poison };
            Some(mk(m.last_seq.saturating_sub(back), t, f, validity::VALID))
        }
        Feed::Future { ahead } => Some(mk(
            next_seq,
            now.saturating_add(FUTURE_TOLERANCE_NS)
                .saturating_add(ahead),
            poison,
            validity::VALID,
        )),
        Feed::Past { back } => {
            if m.last_time == 0 {
                return None;
            }
            Some(mk(
                next_seq,
                m.last_time.saturating_sub(back),
                poison,
                validity::VALID,
            ))
        }
        Feed::Restart { seq, nan } => {
            let t = fresh_time(0.1)?;
            // Accepted if the old stream is stale (a good frame then), else rejected (poisoned).
            let mut f = if m.stale(now) || (seq as u64) > m.last_seq {
                good_feature()
            } else {
                poison
            };
            if nan {
                f[0] = f64::NAN;
            }
            Some(mk(seq as u64, t, f, validity::VALID))
        }
    }
}

/// What the run covered (checked at the end so that the generator cannot silently stop
/// producing a kind of input).
#[derive(Debug, Default, Clone, Copy)]
struct Coverage {
    inputs: u64,
    /// Rejections by kind: non-finite, out of range, reordered, bad time.
    rejected: [u64; 4],
    mapping_calls: u64,
    track_commands: u64,
    collect_commands: u64,
    clamped: u64,
}

fn run_case(c: &Cfg, steps: &[Step], cov: &mut Coverage) -> Result<(), TestCaseError> {
    let cfg = daemon_config(c);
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
        let f = sample(st, &m, now, target, c.near);
        let expected = f.as_ref().and_then(|f| m.take(f, now));
        {
            let mut sh = shared.borrow_mut();
            sh.outputs = st.outputs;
            sh.calls_this_cycle = 0;
            sh.accepted_now = match &f {
                Some(f) if expected.is_none() && f.valid == validity::VALID => Some(f.feature),
                _ => None,
            };
        }
        let out = ctl.tick(now, f.as_ref());
        let sh = shared.borrow();
        cov.inputs += 1;
        cov.mapping_calls += sh.calls_this_cycle as u64;
        if let Some(r) = expected {
            cov.rejected[match r {
                Rejection::NonFinite => 0,
                Rejection::OutOfRange => 1,
                Rejection::Reordered => 2,
                Rejection::BadTime => 3,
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
    if cases >= 2_500 {
        assert!(cov.inputs >= 1_000_000, "{cov:?}");
    }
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
        reserved: 0,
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
    assert_eq!(out.rejected, Some(Rejection::Reordered));
    assert_eq!(ctl.status().rejected_features, 1);
}

/// Bug: a valid frame that passed the gate but was already older than the maximum age did not
/// advance the capture-time guard, so a later frame captured before it was accepted.
#[test]
fn regression_stale_frame_advances_the_capture_time_guard() {
    let (cfg, mut ctl, _) = plain_controller();
    let now = 1_000_000_000_000u64;
    let old = now - 2 * cfg.max_feature_age_ns;
    let out = ctl.tick(now, Some(&frame(3, old, [0.0, 0.0, 0.1])));
    assert_eq!(out.rejected, None);
    // A newer seq captured before the accepted frame: bad time.
    let out = ctl.tick(now + 1_000_000, Some(&frame(4, old - 1, [0.0, 0.0, 0.1])));
    assert_eq!(out.rejected, Some(Rejection::BadTime));
    assert_eq!(ctl.status().rejected_features, 1);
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
    use handeye_core::vec3::clamp_norm;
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
