//! The property extended to the feature estimator (issue 11, "Bad input"): under random valid
//! estimator settings (every `[estimator]` key and `features.unit_scale`, anywhere in the ranges
//! the config layer accepts) and random camera streams (frame rate, latency and latency jitter,
//! Gaussian noise from none to far beyond any camera, random drops and drop bursts, timed
//! dropouts longer than any bridge, frames flagged invalid, a moving object, late servo cycles),
//! no command is non-finite or over its limit, a resting command is zero, the mapping sees only
//! finite, in-range inputs, and the status stays finite.
//!
//! Frame interval and latency are drawn relative to `servo.max_feature_age_ms`, mostly within
//! it and sometimes beyond (every frame stale or old), or are a 15 or 50 Hz camera.
//! Frames are delivered as a plant publishes them: in capture order, each once its latency has
//! passed, the newest one per cycle. The object's motion is not closed through the arm (the
//! estimator is then told one thing by its inputs and sees another, the worst case for its
//! disturbance estimate). Half the cases use the hostile mapping outputs of the first property,
//! half a sane mapping (a gain on the planned feature acceleration) so that the loop tracks and
//! bridges on its prediction. `HANDEYE_PROP_CASES` scales the number of cases here too (a
//! fifth of it; 1,000 by default in release builds), `HANDEYE_PROP_SEED` the seed.

use super::*;
use handeye_contract::ipc::rest_reason;

/// Random valid `[estimator]` settings and `features.unit_scale`.
#[derive(Debug, Clone)]
pub(super) struct Est {
    noise_xy: f64,
    noise_z: f64,
    /// Of min(noise_xy, noise_z).
    floor_frac: f64,
    process_noise: f64,
    input_uncertainty: f64,
    feedforward: f64,
    feedforward_time_s: f64,
    max_dropout_ms: f64,
    /// max_uncertainty as a multiple (> 1) of max(noise_xy, noise_z), capped at 10.
    uncertainty_factor: f64,
    adapt_noise: bool,
    noise_window_s: f64,
    unit_scale: f64,
}

fn log_uniform(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    (lo.log10()..hi.log10()).prop_map(|e| 10f64.powf(e))
}

pub(super) fn est() -> impl Strategy<Value = Est> {
    (
        (
            prop_oneof![Just(1e-7), Just(6.25e-4), log_uniform(1e-9, 0.5)],
            prop_oneof![Just(1e-7), Just(6.25e-4), log_uniform(1e-9, 0.5)],
            prop_oneof![Just(0.1), 0.0001f64..1.0],
            prop_oneof![Just(1e-5), log_uniform(1e-12, 1e6)],
            prop_oneof![Just(0.3), 0.0f64..10.0],
            prop_oneof![Just(1.0), 0.0f64..1.0],
        ),
        (
            prop_oneof![Just(0.1), 0.0f64..100.0],
            prop_oneof![Just(200.0), 0.0f64..10_000.0],
            prop_oneof![Just(50.0), log_uniform(1.001, 1e9)],
            any::<bool>(),
            prop_oneof![Just(1.0), 0.05f64..600.0],
            prop_oneof![Just(1.0), Just(800.0), log_uniform(1e-6, 1e6)],
        ),
    )
        .prop_map(|((nxy, nz, ff, q, iu, fw), (ft, dr, uf, ad, w, us))| Est {
            noise_xy: nxy,
            noise_z: nz,
            floor_frac: ff,
            process_noise: q,
            input_uncertainty: iu,
            feedforward: fw,
            feedforward_time_s: ft,
            max_dropout_ms: dr,
            uncertainty_factor: uf,
            adapt_noise: ad,
            noise_window_s: w,
            unit_scale: us,
        })
}

/// A random camera.
#[derive(Debug, Clone)]
pub(super) struct Cam {
    /// The frame interval as a fraction of `servo.max_feature_age_ms` (above 1: every frame
    /// stale before the next), unless `rate_hz` is given.
    interval_frac: f64,
    rate_hz: Option<f64>,
    /// The latency as a fraction of `servo.max_feature_age_ms` (above 1: every frame old on
    /// arrival).
    latency_frac: f64,
    latency_jitter_ms: f64,
    /// Noise standard deviation, normalised units (times the unit scale on the wire).
    noise: f64,
    drop_probability: f64,
    burst_probability: f64,
    burst_max: u32,
    /// [start, length] of timed dropouts, as fractions of the run.
    dropouts: Vec<[f64; 2]>,
    invalid_probability: f64,
    /// Sinusoidal object motion in the image: amplitude (normalised) and frequency (Hz).
    motion: (f64, f64),
    /// A sane mapping with this gain, or the hostile outputs.
    sane_gain: Option<f64>,
    /// Probability of a late servo cycle (2 to 50 periods).
    late_probability: f64,
}

pub(super) fn cam() -> impl Strategy<Value = Cam> {
    (
        (
            (
                prop_oneof![8 => log_uniform(0.005, 0.5), 1 => log_uniform(0.5, 5.0)],
                prop_oneof![Just(None), Just(Some(50.0)), Just(Some(15.0))],
            ),
            prop_oneof![8 => 0.0f64..0.4, 1 => 0.4f64..1.5],
            prop_oneof![Just(0.0), 0.0f64..60.0],
            prop_oneof![Just(0.0), Just(6.25e-4), log_uniform(1e-9, 0.3)],
            prop_oneof![2 => Just(0.0), 1 => 0.0f64..0.6],
            prop_oneof![3 => Just(0.0), 1 => 0.0f64..0.2],
        ),
        (
            1u32..40,
            prop::collection::vec([0.0f64..1.0, 0.0f64..0.3], 0..3),
            prop_oneof![Just(0.0), 0.0f64..0.3],
            (prop_oneof![Just(0.0), 0.0f64..0.5], 0.0f64..3.0),
            prop_oneof![Just(None), (-1.0f64..4.0).prop_map(|e| Some(10f64.powf(e)))],
            prop_oneof![Just(0.0), 0.0f64..0.05],
        ),
    )
        .prop_map(
            |(
                ((ivf, rate), lat, jit, noise, drop, burst),
                (bmax, dropouts, inv, motion, sane, late),
            )| {
                Cam {
                    interval_frac: ivf,
                    rate_hz: rate,
                    latency_frac: lat,
                    latency_jitter_ms: jit,
                    noise,
                    drop_probability: drop,
                    burst_probability: burst,
                    burst_max: bmax,
                    dropouts,
                    invalid_probability: inv,
                    motion,
                    sane_gain: sane,
                    late_probability: late,
                }
            },
        )
}

/// The daemon config of `c` with the estimator settings `e`.
fn config(c: &Cfg, e: &Est) -> DaemonConfig {
    let mut raw = RawDaemonConfig::default();
    raw.servo.rate_hz = c.rate_hz;
    raw.servo.max_feature_age_ms = c.age_ms;
    raw.generator.pi_step_s = raw.generator.pi_step_s.max(2.0 / c.rate_hz);
    raw.limits.max_accel = c.max_accel;
    raw.limits.max_speed = c.max_speed;
    raw.generator.low_hand_speed = raw.generator.low_hand_speed.min(c.max_speed / 2.0);
    raw.collect.max_accel = c.collect_accel;
    raw.mapping.cancel_bias = c.cancel_bias;
    // powf may round a hair beyond the accepted range's ends.
    raw.features.unit_scale = e.unit_scale.clamp(1e-6, 1e6);
    let r = &mut raw.estimator;
    r.noise_xy = e.noise_xy;
    r.noise_z = e.noise_z;
    r.noise_floor = e.noise_xy.min(e.noise_z) * e.floor_frac;
    r.process_noise = e.process_noise.min(1e6);
    r.input_uncertainty = e.input_uncertainty;
    r.feedforward = e.feedforward;
    r.feedforward_time_s = e.feedforward_time_s;
    r.max_dropout_ms = e.max_dropout_ms;
    r.max_uncertainty = (e.noise_xy.max(e.noise_z) * e.uncertainty_factor).min(10.0);
    r.adapt_noise = e.adapt_noise;
    r.noise_window_s = e.noise_window_s;
    raw.validate("<prop>").expect("generated config is valid")
}

/// A standard normal draw (Box–Muller) from the case's stream.
fn gauss(st: &mut u64) -> f64 {
    let u = unit(st).max(1e-300);
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * unit(st)).cos()
}

/// What the camera runs covered.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct CamCoverage {
    cycles: u64,
    frames: u64,
    track_commands: u64,
    bridging_cycles: u64,
    stale_rests: u64,
    uncertain_rests: u64,
    clamped: u64,
}

impl CamCoverage {
    /// Every situation the property is about was reached: frames, tracking commands, clamped
    /// commands, bridging on the prediction, and both estimator rests.
    pub(super) fn assert_covered(&self) {
        assert!(
            self.frames > 0
                && self.track_commands > 0
                && self.clamped > 0
                && self.bridging_cycles > 0
                && self.stale_rests > 0
                && self.uncertain_rests > 0,
            "{self:?}"
        );
    }
}

/// The cycles of one case.
const CYCLES: u64 = 2000;

pub(super) fn run_camera_case(
    c: &Cfg,
    e: &Est,
    k: &Cam,
    seed: u64,
    cov: &mut CamCoverage,
) -> Result<(), TestCaseError> {
    let cfg = config(c, e);
    let scale = cfg.unit_scale;
    let shared = Rc::new(RefCell::new(Shared {
        max_abs_xy: cfg.max_abs_xy,
        max_z: cfg.max_z,
        sane_gain: k.sane_gain,
        ..Default::default()
    }));
    let mut ctl = Controller::new(
        ControllerParams::from(&cfg),
        Some(Adversary(shared.clone())),
    );
    let mut st = seed;
    let period = cfg.period_ns;
    let start: u64 = 1_000_000_000_000;
    let mut now = start;
    // The target, in normalised units inside the default range, scaled.
    let target = [
        0.05 * (unit(&mut st) - 0.5),
        0.05 * (unit(&mut st) - 0.5),
        0.1,
    ];
    ctl.set_target(target.map(|x| x * scale));
    // A camera more than 20 times faster than the loop only adds frames nobody sees.
    let rate = k
        .rate_hz
        .unwrap_or(1e3 / (k.interval_frac * c.age_ms))
        .clamp(1.0, 20.0 * c.rate_hz);
    let interval_ns = (1e9 / rate) as u64;
    let latency_ms = k.latency_frac * c.age_ms;
    let mut next_capture = start;
    let mut seq = 0u64;
    let mut burst_left = 0u32;
    let mut last_publish = 0u64;
    // Frames captured, not yet published: (publish time, sample).
    let mut pending: std::collections::VecDeque<(u64, FeatureSample)> = Default::default();
    let phase = unit(&mut st) * std::f64::consts::TAU;
    for cycle in 0..CYCLES {
        now += if unit(&mut st) < k.late_probability {
            period * (2 + (splitmix(&mut st) % 49))
        } else {
            period
        };
        // The camera, up to now.
        while next_capture <= now {
            let t = next_capture;
            next_capture += interval_ns.max(1);
            seq += 1; // a lost frame's number is skipped, as a camera's counter does
            let ts = (t - start) as f64 * 1e-9;
            let run_s = (CYCLES * period) as f64 * 1e-9;
            let lost_by_timer = k
                .dropouts
                .iter()
                .any(|d| ts >= d[0] * run_s && ts < (d[0] + d[1]) * run_s);
            if burst_left == 0 && unit(&mut st) < k.burst_probability {
                burst_left = 1 + (splitmix(&mut st) % k.burst_max as u64) as u32;
            }
            let lost_by_burst = burst_left > 0;
            burst_left = burst_left.saturating_sub(1);
            if lost_by_timer || lost_by_burst || unit(&mut st) < k.drop_probability {
                continue;
            }
            let (a, f) = k.motion;
            let w = std::f64::consts::TAU * f * ts + phase;
            let truth = [
                target[0] + a * w.sin(),
                target[1] + a * w.cos(),
                target[2] * (1.0 + 0.2 * a * w.sin()),
            ];
            let invalid = unit(&mut st) < k.invalid_probability;
            let feature = if invalid {
                [0.0, 0.0, POISON_Z]
            } else {
                [
                    (truth[0] + k.noise * gauss(&mut st)) * scale,
                    (truth[1] + k.noise * gauss(&mut st)) * scale,
                    (truth[2] + k.noise * gauss(&mut st)) * scale,
                ]
            };
            let latency = latency_ms + k.latency_jitter_ms * unit(&mut st);
            // Published in capture order.
            let publish = (t + (latency * 1e6) as u64).max(last_publish);
            last_publish = publish;
            pending.push_back((
                publish,
                FeatureSample {
                    seq,
                    capture_time_ns: t,
                    feature,
                    valid: if invalid {
                        validity::INVALID
                    } else {
                        validity::VALID
                    },
                    link_latency_ns: 0,
                },
            ));
        }
        // The newest published frame, as the daemon's subscriber hands it over.
        let mut newest = None;
        while pending.front().is_some_and(|(p, _)| *p <= now) {
            newest = pending.pop_front().map(|(_, f)| f);
        }
        if newest.is_some() {
            cov.frames += 1;
        }
        // Rarely a new target or a stop and restart, as a client would.
        let r = unit(&mut st);
        if r < 0.002 {
            let t = [
                cfg.target_min[0] + unit(&mut st) * (cfg.target_max[0] - cfg.target_min[0]),
                cfg.target_min[1] + unit(&mut st) * (cfg.target_max[1] - cfg.target_min[1]),
                cfg.target_min[2] + unit(&mut st) * (cfg.target_max[2] - cfg.target_min[2]),
            ];
            ctl.set_target(t);
        } else if r < 0.003 {
            ctl.stop();
            ctl.set_target(target.map(|x| x * scale));
        }
        {
            let mut sh = shared.borrow_mut();
            let mut v3 = || [hostile(&mut st), hostile(&mut st), hostile(&mut st)];
            sh.outputs = [v3(), v3()];
            sh.calls_this_cycle = 0;
        }
        let out = ctl.tick(now, newest.as_ref());
        let sh = shared.borrow();
        let status = ctl.status();
        cov.cycles += 1;
        if let Some(v) = &sh.violation {
            return Err(TestCaseError::fail(format!(
                "cycle {cycle}: {v}; frame {newest:?}; config {cfg:?}"
            )));
        }
        prop_assert!(
            is_finite(out.accel),
            "cycle {}: non-finite command {:?}",
            cycle,
            out.accel
        );
        let limit = if out.mode == CommandMode::Collect {
            cfg.collect.max_accel
        } else {
            cfg.max_accel
        };
        prop_assert!(
            norm(out.accel) <= limit,
            "cycle {}: |accel| = {:e} > limit {:e}",
            cycle,
            norm(out.accel),
            limit
        );
        if sh.calls_this_cycle > 0 && norm(out.accel) > 0.99 * limit {
            cov.clamped += 1;
        }
        match out.mode {
            CommandMode::Rest => {
                prop_assert_eq!(out.accel, [0.0; 3], "cycle {}: resting, non-zero", cycle);
                match status.rest_reason {
                    rest_reason::FEATURE_STALE => cov.stale_rests += 1,
                    rest_reason::UNCERTAIN => cov.uncertain_rests += 1,
                    _ => {}
                }
            }
            CommandMode::Track => cov.track_commands += 1,
            CommandMode::Collect => {}
        }
        if status.bridging != 0 {
            cov.bridging_cycles += 1;
        }
        prop_assert!(
            is_finite(status.last_accel)
                && is_finite(status.hand_vel_estimate)
                && !status.prediction_sigma.is_nan()
                && !status.error.is_nan()
                && status.feature_noise.iter().all(|x| !x.is_nan()),
            "cycle {}: status {:?}",
            cycle,
            status
        );
        if out.mode == CommandMode::Track {
            prop_assert!(
                is_finite(status.feature) && status.error.is_finite(),
                "cycle {}: tracking on a non-finite estimate: {:?}",
                cycle,
                status
            );
        }
    }
    Ok(())
}
