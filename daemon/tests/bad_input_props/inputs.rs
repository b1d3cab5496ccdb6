//! The proptest strategies: clock steps, feature feeds, client requests, steps and random valid
//! configurations.

use super::*;

/// How the clock advances before a cycle.
#[derive(Debug, Clone, Copy)]
pub(super) enum Clock {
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

pub(super) fn clock() -> impl Strategy<Value = Clock> {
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
pub(super) enum Feed {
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

pub(super) fn feed() -> impl Strategy<Value = Feed> {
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
pub(super) enum Req {
    None,
    Target([f64; 3]),
    Stop,
    Collect(u64, u64),
}

pub(super) fn req() -> impl Strategy<Value = Req> {
    prop_oneof![
        120 => Just(Req::None),
        2 => [0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0].prop_map(Req::Target),
        1 => Just(Req::Stop),
        1 => (1u64..40, any::<u64>()).prop_map(|(n, s)| Req::Collect(n, s)),
    ]
}

/// The hand state offered in a cycle (contract 6).
#[derive(Debug, Clone, Copy)]
pub(super) enum HandFeed {
    /// None this cycle.
    Nothing,
    /// A plausible state: `age` as a fraction of twice the freshness limit (so some are old),
    /// speed as a fraction of 1.2 × the gate's limit (so some are over it), `bits` its validity.
    Plausible {
        age: f64,
        speed: f64,
        dir: [f64; 3],
        bits: u32,
    },
    /// A state with a non-finite or huge component in `which` field.
    Hostile { which: u8, value: u8 },
    /// Measured ahead of the clock by this many ns.
    Future { ahead: u64 },
    /// The last seq again, or an older one.
    Reorder { back: u64 },
}

pub(super) fn hand() -> impl Strategy<Value = HandFeed> {
    prop_oneof![
        6 => Just(HandFeed::Nothing),
        10 => ((0.0f64..1.0), (0.0f64..1.0), [-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0],
               prop_oneof![Just(3u32), Just(1u32), Just(2u32), Just(0u32), any::<u32>()])
            .prop_map(|(age, speed, dir, bits)| HandFeed::Plausible { age, speed, dir, bits }),
        2 => (0u8..6, 0u8..4).prop_map(|(which, value)| HandFeed::Hostile { which, value }),
        1 => prop_oneof![2_000_000u64..1_000_000_000, Just(u64::MAX / 2)].prop_map(|ahead| HandFeed::Future { ahead }),
        1 => (0u64..5).prop_map(|back| HandFeed::Reorder { back }),
    ]
}

#[derive(Debug, Clone)]
pub(super) struct Step {
    pub(super) clock: Clock,
    pub(super) feed: Feed,
    /// The hand state offered before the cycle.
    pub(super) hand: HandFeed,
    pub(super) req: Req,
    /// Feature of a good frame, as fractions of the accepted range.
    pub(super) frac: [f64; 3],
    /// What the mapping returns in this cycle (first and second call).
    pub(super) outputs: [V3; 2],
}

pub(super) fn step() -> impl Strategy<Value = Step> {
    (clock(), feed(), req(), any::<u64>(), hand()).prop_map(|(clock, feed, req, seed, hand)| {
        let mut st = seed;
        let frac = [unit(&mut st), unit(&mut st), unit(&mut st)];
        let mut v3 = || [hostile(&mut st), hostile(&mut st), hostile(&mut st)];
        let outputs = [v3(), v3()];
        Step {
            clock,
            feed,
            hand,
            req,
            frac,
            outputs,
        }
    })
}

/// A random valid daemon configuration (the ranges the config layer accepts).
#[derive(Debug, Clone)]
pub(super) struct Cfg {
    pub(super) rate_hz: f64,
    pub(super) max_accel: f64,
    pub(super) max_speed: f64,
    pub(super) age_ms: f64,
    pub(super) max_abs_xy: f64,
    pub(super) max_z: f64,
    pub(super) collect_accel: f64,
    pub(super) cancel_bias: bool,
    /// Near the target instead of anywhere in range (so that every regime is visited).
    pub(super) near: bool,
}

pub(super) fn cfg() -> impl Strategy<Value = Cfg> {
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

pub(super) fn daemon_config(c: &Cfg) -> DaemonConfig {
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
    // The hand state's freshness at least two periods (the config refuses less than one).
    raw.hand_state.max_age_ms = raw.hand_state.max_age_ms.max(2e3 / c.rate_hz);
    raw.hand_state.drift_window_ms = raw.hand_state.drift_window_ms.max(2e3 / c.rate_hz);
    raw.validate("<prop>").expect("generated config is valid")
}
