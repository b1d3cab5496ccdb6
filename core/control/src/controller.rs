//! The controller: one servo cycle from the newest feature sample to a limited acceleration
//! command, chaining the sample gate and estimator, the velocity generator, the inverse mapping,
//! and the limits. It also runs the collect phase (random exploration plus sample assembly).
//!
//! Lifecycle: [`Controller::new`] allocates (the network's buffers live in the mapping);
//! [`Controller::tick`] does no allocation, no locking and no I/O. Requests from clients are
//! applied between ticks with [`Controller::set_target`], [`Controller::stop`] and
//! [`Controller::start_collect`].
//!
//! This file holds the types, construction, the requests and the cycle itself
//! ([`Controller::tick`]: the dispatch to rest, collect or track, and what every cycle does
//! around it); the steps are in `controller/`: `ingest.rs` (the frame intake), `track.rs` (the
//! track step), `collect.rs` (the collect step and the exploration's dead reckoning),
//! `motion.rs` (the limits and the hand's dead-reckoned velocity), `bandwidth.rs` (the loop's
//! speed-up), `status.rs` (the status snapshot).

use crate::estimator::{EstimatorParams, FeatureFilter, FrameGate, FrameTiming, Gate, Rejection};
use crate::exploration::{CollectParams, Exploration};
use crate::generator::{GeneratorParams, Regime, VelocityGenerator};
use crate::hand::{HandCycle, HandParams, HandSource, LagMeter};
use crate::mapping::InverseMapping;
use handeye_contract::ipc::{
    rest_reason, CommandMode, FeatureSample, HandState, Mode, Status, TrainingSample,
};
use handeye_contract::vec3::{is_finite, norm, scale, sub, V3};

mod bandwidth;
mod collect;
mod ingest;
mod motion;
mod ring;
mod status;
mod track;

/// The controller's parameters (`handeye-config` builds them from the daemon's config).
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerParams {
    /// Generator.
    pub generator: GeneratorParams,
    /// Servo period, s.
    pub period_s: f64,
    /// m/s².
    pub max_accel: f64,
    /// m/s.
    pub max_speed: f64,
    /// Hard cap on the newest frame's age, ns (the derived freshness limit never exceeds it).
    pub max_feature_age_ns: u64,
    /// How long missing frames are bridged on the filter's prediction, ns.
    pub max_dropout_ns: u64,
    /// The loop rests once the predicted feature's standard deviation exceeds this.
    pub max_uncertainty: f64,
    /// Gain of the feed-forward of the estimated disturbance acceleration (0: none, 1: full).
    pub feedforward: f64,
    /// Time constant of the low-pass on the fed-forward disturbance, s.
    pub feedforward_time_s: f64,
    /// The low-pass time constant is at least this many times the filter's 1/ω
    /// (`FeatureFilter::disturbance_time_constant`; the estimate of d itself takes 2.4-2.7
    /// times 1/ω to reach 63 % of a step): docs/method.md §3a.
    pub feedforward_separation: f64,
    /// The feature filter.
    pub estimator: EstimatorParams,
    /// Feature units per normalised image unit (reported in the status).
    pub unit_scale: f64,
    /// Subtract f(s, 0, 0).
    pub cancel_bias: bool,
    /// Sample gate.
    pub max_abs_xy: f64,
    /// Sample gate.
    pub max_z: f64,
    /// Exploration.
    pub collect: CollectParams,
    /// The hand's measured state (contract 6): its gate, freshness and cross-fade.
    pub hand: HandParams,
}

/// What one tick produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput {
    /// Acceleration to command, m/s² (finite, within limits; zero when resting).
    pub accel: V3,
    /// Command mode.
    pub mode: CommandMode,
    /// Sequence of the newest accepted feature (0: none).
    pub feature_seq: u64,
    /// Its capture time.
    pub feature_capture_time_ns: u64,
    /// `seq` of the sample passed to this tick, accepted or not (0: none).
    pub input_seq: u64,
    /// The hand state offered since the previous tick ([`Self::hand_state`]), accepted or not,
    /// as [`handeye_contract::ipc::hand_seq_wire`] of its `seq` (0: none): `Command::hand_seq`.
    pub hand_seq: u32,
    /// Velocity-generator regime of this tick (0 none, 1 approach, 2 slow-down, 3 PI).
    pub regime: u32,
    /// The target in force.
    pub target: Option<V3>,
    /// A training sample completed in this tick (collect only).
    pub sample: Option<TrainingSample>,
    /// The incoming sample was rejected, and why.
    pub rejected: Option<Rejection>,
}

#[derive(Debug, Clone, Copy, Default)]
struct Frame {
    t: u64,
    s: V3,
    accel: V3,
}

#[derive(Debug, Clone)]
struct Collect {
    explore: Exploration,
    target: u64,
    produced: u64,
    ring: [Frame; 3],
    filled: usize,
    next_sample_ns: u64,
}

/// The controller.
pub struct Controller<M: InverseMapping> {
    p: ControllerParams,
    mapping: Option<M>,
    gate: FrameGate,
    filter: FeatureFilter,
    timing: FrameTiming,
    /// The last frame's command came from the mapping's own observe (p-IBVS, exploration): held
    /// until the next frame, and not known to the filter.
    observed: bool,
    /// The planned feature acceleration of this tick, before limiting (0 when not planned).
    planned: V3,
    /// Capture-time spacing of the newest frame from the one before it, ns (0: first).
    frame_gap_ns: u64,
    sigma: f64,
    bridging: bool,
    /// The network's inputs outside its training range at the last plan (`Status::extrapolating`).
    extrapolating: u32,
    rejections: [u64; 5],
    /// The disturbance fed forward: the filter's, low-passed.
    ff: V3,
    gen: VelocityGenerator,
    /// Cuts the loop's bandwidth when it rings (`generator.ring_guard`).
    ring: ring::RingGuard,
    /// Measures the arm's lag from its hand state (`generator.measure_arm_lag`).
    lag: LagMeter,
    target: Option<V3>,
    stopped: bool,
    collect: Option<Collect>,
    collect_produced: u64,
    collect_target: u64,
    collect_done: bool,
    // state exported in status
    mode: Mode,
    reason: u32,
    regime: u32,
    feature: V3,
    feature_ok: bool,
    last_frame_ns: Option<u64>,
    last_valid: bool,
    feature_seq: u64,
    feature_capture_ns: u64,
    held_accel: V3,
    hand_vel: V3,
    history: crate::mapping::history::HandHistory,
    /// Where the hand velocity and position come from (`crate::hand`).
    hand: HandSource,
    last_accel: V3,
    last_mode: CommandMode,
    /// `hand_seq_wire` of the hand state offered since the last tick (0: none).
    hand_offered: u32,
    last_now: u64,
    cycle_dt: f64,
    rejected: u64,
    faults: u64,
}

impl<M: InverseMapping> Controller<M> {
    /// A controller at rest with no target. `mapping` None = collect-only.
    pub fn new(p: ControllerParams, mapping: Option<M>) -> Self {
        let gate = Gate {
            max_abs_xy: p.max_abs_xy,
            max_z: p.max_z,
            future_tolerance_ns: 1_000_000,
        };
        let mut hand = HandSource::new(p.hand.clone());
        // The drift check's regressors are scaled by the collect box; its noise floor is in
        // feature units (docs/method.md, "Drift without hand state").
        let d = crate::hand::FeatureDriftParams::default();
        hand.set_feature_drift(crate::hand::FeatureDriftParams {
            half_extent: p.collect.half_extent,
            speed_scale: p.collect.max_speed,
            accel_scale: p.collect.max_accel,
            noise_floor: d.noise_floor * p.unit_scale,
            ..d
        });
        Self {
            gen: VelocityGenerator::new(p.generator),
            ring: ring::RingGuard::new(p.generator.ring_guard),
            lag: LagMeter::new(
                p.generator.measure_arm_lag && p.hand.enabled,
                p.period_s,
                p.hand.gate.max_age_ns,
            ),
            gate: FrameGate::new(gate),
            filter: FeatureFilter::new(p.estimator),
            timing: FrameTiming::new(p.max_feature_age_ns, p.max_dropout_ns),
            observed: false,
            planned: [0.0; 3],
            frame_gap_ns: 0,
            sigma: 0.0,
            bridging: false,
            extrapolating: 0,
            rejections: [0; 5],
            ff: [0.0; 3],
            p,
            mapping,
            target: None,
            stopped: false,
            collect: None,
            collect_produced: 0,
            collect_target: 0,
            collect_done: false,
            mode: Mode::Rest,
            reason: rest_reason::NO_TARGET,
            regime: 0,
            feature: [0.0; 3],
            feature_ok: false,
            last_frame_ns: None,
            last_valid: false,
            feature_seq: 0,
            feature_capture_ns: 0,
            held_accel: [0.0; 3],
            hand_vel: [0.0; 3],
            history: Default::default(),
            hand,
            last_accel: [0.0; 3],
            last_mode: CommandMode::Rest,
            hand_offered: 0,
            last_now: 0,
            cycle_dt: 0.0,
            rejected: 0,
            faults: 0,
        }
    }

    /// The hand's state source (measured or dead-reckoned) and its drift checks.
    pub fn hand(&self) -> &HandSource {
        &self.hand
    }

    /// The arm's lag measured from its hand state (`generator.measure_arm_lag`).
    pub fn arm_lag(&self) -> &LagMeter {
        &self.lag
    }

    /// True when a mapping is loaded (tracking possible).
    pub fn has_mapping(&self) -> bool {
        self.mapping.is_some()
    }

    /// The newest frame may be this old before the loop rests; frames older on arrival are
    /// rejected as old (derived from the measured camera, capped by the configuration).
    pub fn freshness_limit_ns(&self) -> u64 {
        self.timing.limit_ns()
    }

    /// Parameters.
    pub fn params(&self) -> &ControllerParams {
        &self.p
    }

    /// Sets the desired feature s* and starts tracking (ends any collect run).
    pub fn set_target(&mut self, target: V3) {
        self.hand.clear_collect_stopped();
        self.target = Some(target);
        self.stopped = false;
        self.collect = None;
        self.gen.reset();
    }

    /// Clears the target and any collect run; the arm is brought to rest.
    pub fn stop(&mut self) {
        self.hand.clear_collect_stopped();
        self.target = None;
        self.stopped = true;
        self.collect = None;
    }

    /// Drops the mapping's online correction (`network-adaptive`): back to the trained
    /// network. False when the mapping has none.
    pub fn reset_adaptation(&mut self) -> bool {
        self.mapping.as_mut().is_some_and(|m| m.reset_adaptation())
    }

    /// The mapping's online correction, when it has one.
    pub fn adaptation(&self) -> Option<crate::mapping::adaptive::AdaptiveStatus> {
        self.mapping.as_ref().and_then(|m| m.adaptation())
    }

    /// True while a collect run is in progress.
    pub fn collecting(&self) -> bool {
        self.collect.is_some()
    }

    /// Starts collecting `count` samples with exploration seeded by `seed`. Clears the target.
    pub fn start_collect(&mut self, count: u64, seed: u64) {
        if self.collect.is_some() {
            return; // one run at a time; a second request is ignored
        }
        self.target = None;
        self.stopped = false;
        self.collect_done = false;
        self.collect_produced = 0;
        self.collect_target = count;
        self.hand_vel = [0.0; 3];
        self.hand.collect_started();
        self.collect = Some(Collect {
            explore: Exploration::new(self.p.collect.clone(), seed),
            target: count,
            produced: 0,
            ring: [Frame::default(); 3],
            filled: 0,
            next_sample_ns: 0,
        });
    }

    /// Offers the newest hand state received from the plant (contract 6); the next
    /// [`Self::tick`] gates it and, when fresh, uses it for the hand velocity and position.
    pub fn hand_state(&mut self, h: &HandState) {
        self.hand_offered = handeye_contract::ipc::hand_seq_wire(h.seq);
        self.hand.offer(h);
    }

    fn rest(&mut self, reason: u32) -> V3 {
        self.mode = Mode::Rest;
        self.reason = reason;
        self.regime = 0;
        self.held_accel = [0.0; 3];
        [0.0; 3]
    }

    /// One servo cycle. `newest` is the newest feature sample received (if any).
    pub fn tick(&mut self, now_ns: u64, newest: Option<&FeatureSample>) -> TickOutput {
        // The previous command was in force from the previous tick until now: dead reckoning and
        // exploration integrate over the real interval, so a late cycle does not make them drift.
        let nominal = self.p.period_s;
        self.cycle_dt = if self.last_now == 0 || now_ns <= self.last_now {
            nominal
        } else {
            ((now_ns - self.last_now) as f64 * 1e-9).clamp(0.1 * nominal, 100.0 * nominal)
        };
        let prev_now = self.last_now;
        self.last_now = now_ns;
        let (new_frame, rejected) = match newest {
            Some(f) => self.ingest(f, now_ns),
            None => (false, None),
        };
        let (prev_a, prev_m) = (self.last_accel, self.last_mode);
        let before = self.hand_vel;
        self.dead_reckon(prev_a, prev_m);
        // The measured hand state when fresh, else dead reckoning (docs/ipc.md §4.6).
        let est = self.hand.update(&HandCycle {
            now_ns,
            prev_ns: prev_now,
            before,
            dr_vel: self.hand_vel,
            pos_now: self.history.now(),
            resting: prev_m == CommandMode::Rest,
            dt: self.cycle_dt,
        });
        self.hand_vel = est.vel;
        // The arm's lag: the hand's measured velocity against what the commands asked.
        self.lag.cycle(
            now_ns,
            self.cycle_dt,
            prev_a,
            prev_m == CommandMode::Rest,
            self.p.max_accel,
        );
        if let Some((t, v)) = self.hand.newest_velocity() {
            self.lag.measured(t, v);
        }
        if let Some(e) = self.lag.lag() {
            self.gen.set_measured_lag(e.lag_s);
        }
        match est.pos {
            Some(q) => self.history.advance_to(now_ns, q),
            None => self.history.advance(now_ns, self.hand_vel, self.cycle_dt),
        }
        self.advance_exploration(prev_a, prev_m);
        let stale = self.is_stale(now_ns);
        let mut sample = None;
        self.planned = [0.0; 3];
        self.bridging = false;
        let accel = if stale || !self.last_valid {
            self.filter.reset();
            self.ff = [0.0; 3];
            self.gen.reset();
            self.feature_ok = false;
            self.observed = false;
            if let Some(c) = self.collect.as_mut() {
                c.filled = 0;
                self.hand.collect_gap();
            }
            self.rest(if stale {
                rest_reason::FEATURE_STALE
            } else {
                rest_reason::FEATURE_INVALID
            })
        } else {
            let frame = match (new_frame, newest) {
                (true, Some(f)) => {
                    let dt = if self.filter.frames() == 0 {
                        0.0
                    } else {
                        f.capture_time_ns.saturating_sub(self.filter.time_ns()) as f64 * 1e-9
                    };
                    self.frame_gap_ns = if self.filter.frames() == 0 {
                        0
                    } else {
                        f.capture_time_ns.saturating_sub(self.filter.time_ns())
                    };
                    self.filter.update(f.capture_time_ns, f.feature);
                    self.feature = f.feature;
                    self.feature_ok = true;
                    Some((f.feature, dt))
                }
                _ => None,
            };
            if self.collect.is_some() {
                self.collect_step(now_ns, frame, &mut sample)
            } else if let (Some(target), true) = (self.target, self.mapping.is_some()) {
                if self.filter.frames() < 3 {
                    self.ff = [0.0; 3];
                    self.rest(rest_reason::WARMING_UP)
                } else {
                    self.track(target, now_ns, frame.is_some())
                }
            } else {
                self.rest(if self.stopped {
                    rest_reason::STOPPED
                } else if self.hand.collect_stopped() {
                    rest_reason::DRIFT
                } else if self.collect_done {
                    rest_reason::COLLECT_DONE
                } else {
                    rest_reason::NO_TARGET
                })
            }
        };
        let raw = accel;
        let accel = self.limit(accel);
        let tracked = if self.mode == Mode::Track {
            accel
        } else {
            [0.0; 3]
        };
        self.ring
            .observe(self.cycle_dt, tracked, self.gen.speedup(), self.p.max_accel);
        // The filter learns what feature acceleration was asked for: the plan, scaled as the
        // command was by the limits (0 at rest, and when the mapping commanded by itself).
        let u = if self.mode == Mode::Track && !self.observed {
            let (n_raw, n_cmd) = (norm(raw), norm(accel));
            if n_raw > n_cmd && n_raw > 0.0 {
                scale(self.planned, n_cmd / n_raw)
            } else {
                self.planned
            }
        } else {
            [0.0; 3]
        };
        self.filter
            .command(now_ns, if is_finite(u) { u } else { [0.0; 3] });
        let moving = self.hand_vel.iter().any(|v| *v != 0.0);
        if self.observed || self.mode == Mode::Collect || (self.mode == Mode::Rest && moving) {
            // The hand moves (explores, collects, brakes to rest) by what the filter is not
            // told, until the next command at the earliest: no noise sample spans it.
            let period_ns = (self.p.period_s * 1e9) as u64;
            self.filter.inputs_unknown(now_ns.saturating_add(period_ns));
        }
        let mode = match self.mode {
            Mode::Rest => CommandMode::Rest,
            Mode::Track => CommandMode::Track,
            Mode::Collect => CommandMode::Collect,
        };
        self.last_accel = accel;
        self.last_mode = mode;
        TickOutput {
            accel,
            mode,
            feature_seq: self.feature_seq,
            feature_capture_time_ns: self.feature_capture_ns,
            input_seq: newest.map_or(0, |f| f.seq),
            hand_seq: std::mem::take(&mut self.hand_offered),
            regime: self.regime,
            target: self.target,
            sample,
            rejected,
        }
    }

    /// The regime in force (0 when not tracking).
    pub fn regime(&self) -> Option<Regime> {
        match self.regime {
            1 => Some(Regime::Approach),
            2 => Some(Regime::SlowDown),
            3 => Some(Regime::Pi),
            _ => None,
        }
    }
}
