//! The arm's lag, measured from its hand state (`generator.measure_arm_lag`, `docs/method.md`
//! §3, "An arm that lags"): how long the hand's measured velocity trails the velocity the
//! daemon's own commands asked for.
//!
//! The daemon commands accelerations; the velocity they ask for, w(t), is their integral (the
//! braking model while resting). An arm that follows with a first-order lag τ, a pure delay d
//! (a command path, a servo's own cycle) or both realises w late; at the loop's frequencies
//! either costs the phase ω·τ, which is what [`crate::generator::VelocityGenerator::lag_cap`]
//! keeps in bounds. So the lag measured is the time shift that best aligns the two: the d
//! minimising Σ |y(t) − k·x(t − d)|² over a grid of shifts (0 to [`MAX_LAG_S`] in steps of
//! [`STEP_S`]), with the best gain k > 0 for each shift (a gain error of the arm does not move
//! the shift), refined by a parabola through the three best. y and x are the measured and the
//! asked velocities band-passed alike (high-pass [`HIGHPASS_S`]: a constant offset, from a
//! rest whose braking the model did not know, does not count; low-pass [`LOWPASS_S`]: the
//! measurement's noise does not), and the sums forget exponentially ([`WINDOW_S`]).
//!
//! The measurement is believed only when the aligned velocities explain most of the measured
//! velocity's variation (the residual at most [`MAX_RESIDUAL`] of it, over at least
//! [`MIN_SPAN_S`] of hand states), and when the data pin it down (the grid points that fit
//! about as well lie within 10 % of it, [`LagEstimate::believable`]): a still arm's noisy
//! velocity does not align with anything, and gives no lag; a noisy one is believed once
//! enough of its motion has been seen. Believable fits must then agree for [`CONFIRM_NS`]: an
//! arm that for a moment does not do what the commands asked (its own acceleration limit
//! below the daemon's, a contact) fits a lag that grows and goes again, not a steady one. The
//! last believed value is held. Samples from within the reach of a rest that braked (the asked
//! velocity then follows a model, not the commands) are left out.
//!
//! [`LagMeter::new`] allocates the ring of asked velocities; nothing else does.

use handeye_contract::vec3::{add, dot, scale, sub, V3};

/// The grid's step, s.
pub const STEP_S: f64 = 0.005;
/// The longest lag measured, s.
pub const MAX_LAG_S: f64 = 0.3;
/// Shifts on the grid (0 to [`MAX_LAG_S`]).
pub const SHIFTS: usize = 61;
/// The high-pass's time constant, s.
pub const HIGHPASS_S: f64 = 1.0;
/// The low-pass on both velocities, s: it takes the measured velocity's noise out (a 1 kHz
/// arm's white noise by a factor of 40 in variance) and, applied alike, moves no shift.
pub const LOWPASS_S: f64 = 0.02;
/// The sums' memory, s.
pub const WINDOW_S: f64 = 10.0;
/// A measurement is believed when the best alignment leaves at most this share of the
/// measured velocity's (high-passed) variation unexplained.
pub const MAX_RESIDUAL: f64 = 0.1;
/// ... over at least this much of hand states, s (forgotten like the sums).
pub const MIN_SPAN_S: f64 = 1.0;

/// Believable fits must agree this long before one is believed, ns of hand-state time.
pub const CONFIRM_NS: u64 = 500_000_000;
/// The fit is evaluated at most this often, ns of hand-state time.
const FIT_EVERY_NS: u64 = 10_000_000;

/// The measurement as it stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagEstimate {
    /// The lag, s.
    pub lag_s: f64,
    /// The share of the measured velocity's variation the alignment left unexplained.
    pub residual: f64,
    /// The better model: a first-order lag of time constant `lag_s` (true) or a pure delay
    /// `lag_s` (false).
    pub first_order: bool,
    /// How far from `lag_s` the data still allow the lag to be (the half-width of the grid
    /// points that fit about as well), s.
    pub spread_s: f64,
}

impl LagEstimate {
    /// Believed: it explains the measured velocity ([`MAX_RESIDUAL`]) and pins the lag down
    /// to 10 % (or two grid steps, for a short lag).
    pub fn believable(&self) -> bool {
        self.residual <= MAX_RESIDUAL && self.spread_s <= (0.1 * self.lag_s).max(2.0 * STEP_S)
    }
}

/// The lag meter's state.
#[derive(Debug, Clone)]
pub struct LagMeter {
    enabled: bool,
    /// The velocity the commands asked for, m/s (their integral).
    asked: V3,
    /// The asked velocity's high-pass ([`HIGHPASS_S`]) and low-pass ([`LOWPASS_S`]).
    asked_slow: Lowpass,
    asked_smooth: Lowpass,
    /// The high-passed asked velocity, by cycle time: a ring.
    ring_t: Box<[u64]>,
    ring_x: Box<[V3]>,
    head: usize,
    len: usize,
    last_cycle_ns: u64,
    /// The measured velocity's high-pass and low-pass, and the time of the last measurement.
    measured_slow: Lowpass,
    /// The high-passed measured velocity, low-passed alike.
    measured_smooth: Lowpass,
    last_vel_ns: u64,
    last_sum_ns: u64,
    /// The high-passed asked velocity through a first-order lag of each time constant on the
    /// grid (index i: i·STEP_S; 0 is the velocity itself), as of the last cycle.
    lagged: [V3; SHIFTS],
    /// The high-passed asked velocity at the last cycle.
    x_now: V3,
    /// The first-order bank's coefficients (exp(−dt/τ), and the weight of the cycle's start)
    /// for the cycle length `coef_dt` (recomputed when a cycle is 0.1 % longer or shorter).
    coef: [(f64, f64); SHIFTS],
    coef_dt: f64,
    last_fit_ns: u64,
    /// Per model (0: delay, 1: first-order lag) and grid point: Σ x·x and Σ x·y.
    sxx: [[f64; SHIFTS]; 2],
    sxy: [[f64; SHIFTS]; 2],
    syy: f64,
    span_s: f64,
    blocked_until_ns: u64,
    current: Option<LagEstimate>,
    held: Option<LagEstimate>,
    /// The believable fit the next ones are compared with, and since when they have agreed.
    candidate: Option<(LagEstimate, u64)>,
}

/// One step of a first-order lag `out`, exact for an input going linearly from `x0` to `x1`
/// over the step: `e` = exp(−dt/τ), `ramp` = (1 − e)·τ/dt.
fn first_order_step(out: &mut V3, x0: V3, x1: V3, e: f64, ramp: f64) {
    for k in 0..3 {
        out[k] = e * out[k] + x1[k] * (1.0 - e) - (x1[k] - x0[k]) * (ramp - e);
    }
}

/// A first-order low-pass of time constant `tc`, exact for an input linear between its
/// samples (whatever their spacing: the asked velocity at the cycles', the measured one at the
/// hand states' own times, filtered alike). Starts at its first input.
#[derive(Debug, Clone, Copy)]
struct Lowpass {
    out: V3,
    last_in: V3,
    started: bool,
    tc: f64,
}

impl Lowpass {
    fn new(tc: f64) -> Self {
        Self {
            out: [0.0; 3],
            last_in: [0.0; 3],
            started: false,
            tc,
        }
    }

    /// The input `x`, `dt` after the last one; the output.
    fn step(&mut self, x: V3, dt: f64) -> V3 {
        if !self.started || dt <= 0.0 {
            self.started = true;
            self.out = x;
        } else {
            let e = (-dt / self.tc).exp();
            first_order_step(&mut self.out, self.last_in, x, e, (1.0 - e) * self.tc / dt);
        }
        self.last_in = x;
        self.out
    }

    /// Its input minus its output: the high-pass.
    fn high(&mut self, x: V3, dt: f64) -> V3 {
        sub(x, self.step(x, dt))
    }
}

impl LagMeter {
    /// A meter for a loop of `period_s`, whose hand states may be up to `max_age_ns` old when
    /// used. Off (`enabled` false): it measures nothing.
    pub fn new(enabled: bool, period_s: f64, max_age_ns: u64) -> Self {
        let reach = MAX_LAG_S + max_age_ns as f64 * 1e-9 + 0.05;
        let n = if period_s > 0.0 && enabled {
            ((reach / period_s).ceil() as usize + 4).min(100_000)
        } else {
            2
        };
        Self {
            enabled,
            asked: [0.0; 3],
            asked_slow: Lowpass::new(HIGHPASS_S),
            asked_smooth: Lowpass::new(LOWPASS_S),
            ring_t: vec![0; n].into_boxed_slice(),
            ring_x: vec![[0.0; 3]; n].into_boxed_slice(),
            head: 0,
            len: 0,
            last_cycle_ns: 0,
            measured_slow: Lowpass::new(HIGHPASS_S),
            measured_smooth: Lowpass::new(LOWPASS_S),
            last_vel_ns: 0,
            last_sum_ns: 0,
            lagged: [[0.0; 3]; SHIFTS],
            x_now: [0.0; 3],
            coef: [(0.0, 0.0); SHIFTS],
            coef_dt: 0.0,
            last_fit_ns: 0,
            sxx: [[0.0; SHIFTS]; 2],
            sxy: [[0.0; SHIFTS]; 2],
            syy: 0.0,
            span_s: 0.0,
            blocked_until_ns: 0,
            current: None,
            held: None,
            candidate: None,
        }
    }

    /// The cycle at `now_ns`: the previous command (`accel`, or a rest when `resting`, braked
    /// at `brake_accel`) was in force for `dt` seconds.
    pub fn cycle(&mut self, now_ns: u64, dt: f64, accel: V3, resting: bool, brake_accel: f64) {
        if !self.enabled || now_ns <= self.last_cycle_ns {
            return;
        }
        if resting {
            if self.asked != [0.0; 3] {
                // The arm brakes by its own rate, not the model's: until that has passed out of
                // every shift and the high-pass, the two velocities do not compare.
                let reach = MAX_LAG_S + 3.0 * HIGHPASS_S;
                self.blocked_until_ns = now_ns.saturating_add((reach * 1e9) as u64);
            }
            self.asked = super::source::brake(self.asked, brake_accel * dt);
        } else {
            self.asked = [
                self.asked[0] + accel[0] * dt,
                self.asked[1] + accel[1] * dt,
                self.asked[2] + accel[2] * dt,
            ];
        }
        let hp = self.asked_slow.high(self.asked, dt);
        let x = self.asked_smooth.step(hp, dt);
        self.last_cycle_ns = now_ns;
        // The first-order bank, exact for an input linear over the cycle.
        if (dt - self.coef_dt).abs() > 1e-3 * dt {
            self.coef_dt = dt;
            for (i, c) in self.coef.iter_mut().enumerate().skip(1) {
                let tau = i as f64 * STEP_S;
                let e = (-dt / tau).exp();
                *c = (e, (1.0 - e) * tau / dt);
            }
        }
        for (i, l) in self.lagged.iter_mut().enumerate() {
            if i == 0 {
                *l = x;
                continue;
            }
            let (e, ramp) = self.coef[i];
            first_order_step(l, self.x_now, x, e, ramp);
        }
        self.x_now = x;
        self.head = if self.head + 1 == self.ring_t.len() {
            0
        } else {
            self.head + 1
        };
        self.ring_t[self.head] = now_ns;
        self.ring_x[self.head] = x;
        self.len = (self.len + 1).min(self.ring_t.len());
    }

    /// The high-passed asked velocity at `t_ns` (linear between cycles), None outside the ring.
    /// `from` is where the walk back from the head starts (steps back), and is left at the
    /// entry found: the shifts are asked in increasing order, so the walks add up to one pass.
    fn asked_at(&self, t_ns: u64, from: &mut usize) -> Option<V3> {
        let n = self.ring_t.len();
        let back = |k: usize| {
            if k <= self.head {
                self.head - k
            } else {
                self.head + n - k
            }
        };
        let mut k = *from;
        while k < self.len {
            let i = back(k);
            if self.ring_t[i] <= t_ns {
                *from = k;
                if k == 0 {
                    return (self.ring_t[i] == t_ns).then_some(self.ring_x[i]);
                }
                let j = back(k - 1);
                let (t0, t1) = (self.ring_t[i], self.ring_t[j]);
                let f = (t_ns - t0) as f64 / (t1 - t0) as f64;
                let (a, b) = (self.ring_x[i], self.ring_x[j]);
                return Some(add(a, scale(sub(b, a), f)));
            }
            k += 1;
        }
        None
    }

    /// A measured hand velocity `vel` at `t_ns` (a new one: repeats are ignored).
    pub fn measured(&mut self, t_ns: u64, vel: V3) {
        if !self.enabled || t_ns <= self.last_vel_ns || self.len < 2 {
            return;
        }
        let dt = if self.last_vel_ns == 0 {
            0.0
        } else {
            (t_ns - self.last_vel_ns) as f64 * 1e-9
        };
        let hp = self.measured_slow.high(vel, dt);
        let y = self.measured_smooth.step(hp, dt);
        self.last_vel_ns = t_ns;
        if t_ns < self.blocked_until_ns || dt <= 0.0 {
            return;
        }
        // The first-order bank is as of the last cycle; a measurement older than that is
        // compared with it brought back along its slope (dl/dt = (x − l)/τ), for the time
        // constants at least twice its age (the rest count as not fitting).
        let age = self.last_cycle_ns.saturating_sub(t_ns) as f64 * 1e-9;
        let mut lagged = [[0.0; 3]; SHIFTS];
        let mut usable = [true; SHIFTS];
        for (i, l) in lagged.iter_mut().enumerate() {
            let tau = i as f64 * STEP_S;
            if age == 0.0 {
                *l = self.lagged[i];
            } else if i > 0 && tau >= 2.0 * age {
                let back = age / tau;
                for k in 0..3 {
                    l[k] = self.lagged[i][k] - back * (self.x_now[k] - self.lagged[i][k]);
                }
            } else {
                usable[i] = false;
            }
        }
        let mut x = [[0.0; 3]; SHIFTS];
        let mut from = 0;
        for (i, xi) in x.iter_mut().enumerate() {
            let shift_ns = (i as f64 * STEP_S * 1e9) as u64;
            match t_ns
                .checked_sub(shift_ns)
                .and_then(|t| self.asked_at(t, &mut from))
            {
                Some(v) => *xi = v,
                None => return,
            }
        }
        let since = if self.last_sum_ns == 0 {
            0.0
        } else {
            (t_ns.saturating_sub(self.last_sum_ns)) as f64 * 1e-9
        };
        let keep = (-since / WINDOW_S).exp();
        self.last_sum_ns = t_ns;
        self.syy = keep * self.syy + dot(y, y);
        for (i, xi) in x.iter().enumerate() {
            self.sxx[0][i] = keep * self.sxx[0][i] + dot(*xi, *xi);
            self.sxy[0][i] = keep * self.sxy[0][i] + dot(*xi, y);
        }
        for (i, li) in lagged.iter().enumerate() {
            // A time constant the measurement's age rules out keeps no correlation.
            let (xx, xy) = if usable[i] {
                (dot(*li, *li), dot(*li, y))
            } else {
                (dot(y, y), 0.0)
            };
            self.sxx[1][i] = keep * self.sxx[1][i] + xx;
            self.sxy[1][i] = keep * self.sxy[1][i] + xy;
        }
        self.span_s = keep * self.span_s + dt.min(0.1);
        // The fit itself at most every FIT_EVERY_NS of hand states.
        if t_ns.saturating_sub(self.last_fit_ns) < FIT_EVERY_NS {
            return;
        }
        self.last_fit_ns = t_ns;
        self.current = self.fit();
        // A lag is the arm's: believed once believable fits have agreed (within 10 %, or a
        // grid step) for CONFIRM_NS. What the commands asked and the arm did not do for a
        // moment (an acceleration limit of its own, a contact) looks like a lag that grows
        // and goes again, and is not taken for one.
        match self.current {
            Some(e) if e.believable() && self.span_s >= MIN_SPAN_S => {
                let agrees =
                    |c: &LagEstimate| (e.lag_s - c.lag_s).abs() <= (0.1 * c.lag_s).max(STEP_S);
                match self.candidate {
                    Some((c, since)) if agrees(&c) => {
                        if t_ns.saturating_sub(since) >= CONFIRM_NS {
                            self.held = Some(e);
                        }
                    }
                    _ => self.candidate = Some((e, t_ns)),
                }
            }
            _ => self.candidate = None,
        }
    }

    /// The best alignment: of either model, the grid point leaving the least residual share.
    fn fit(&self) -> Option<LagEstimate> {
        if !(self.syy > 0.0 && self.syy.is_finite()) {
            return None;
        }
        let r = |m: usize, i: usize| {
            let (xx, xy) = (self.sxx[m][i], self.sxy[m][i]);
            if xy > 0.0 && xx > 0.0 {
                (self.syy - xy * xy / xx).max(0.0) / self.syy
            } else {
                1.0
            }
        };
        let (mut bm, mut bi, mut rb) = (0, 0, r(0, 0));
        for m in 0..2 {
            for i in 0..SHIFTS {
                let ri = r(m, i);
                if ri < rb {
                    (bm, bi, rb) = (m, i, ri);
                }
            }
        }
        if rb >= 1.0 {
            return None;
        }
        let mut at = bi as f64;
        if bi > 0 && bi + 1 < SHIFTS {
            let (a, c) = (r(bm, bi - 1), r(bm, bi + 1));
            let den = a - 2.0 * rb + c;
            if den > 0.0 {
                at += (0.5 * (a - c) / den).clamp(-0.5, 0.5);
            }
        }
        // How well the data pin the lag down: the grid points of the same model whose residual
        // is within about two standard deviations of the best's (an F-test over the
        // independent samples the sums hold: one per 2·LOWPASS_S of low-passed noise).
        let n_eff = (self.span_s / (2.0 * LOWPASS_S)).max(1.0);
        let within = rb + 4.0 * rb / n_eff;
        let (mut lo, mut hi) = (bi, bi);
        while lo > 0 && r(bm, lo - 1) <= within {
            lo -= 1;
        }
        while hi + 1 < SHIFTS && r(bm, hi + 1) <= within {
            hi += 1;
        }
        Some(LagEstimate {
            lag_s: (at * STEP_S).max(0.0),
            residual: rb,
            first_order: bm == 1,
            spread_s: (hi - bi).max(bi - lo) as f64 * STEP_S,
        })
    }

    /// The lag believed (the last measurement that was [`LagEstimate::believable`] over
    /// [`MIN_SPAN_S`] and agreed with the believable ones before it for [`CONFIRM_NS`]), None
    /// until then.
    pub fn lag(&self) -> Option<LagEstimate> {
        self.held
    }

    /// The measurement as it stands, believed or not.
    pub fn current(&self) -> Option<LagEstimate> {
        self.current
    }
}

#[cfg(test)]
mod tests;
