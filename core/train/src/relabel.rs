//! Training labels from a whole recorded collect run, with a smoother that looks ahead.
//!
//! The daemon labels its samples causally while it collects: V and ΔV are the first and second
//! differences of the three newest frames. With a noise-free camera that is exact enough; with
//! a real camera it is not: at 50 Hz and 0.5 px of noise (6e-4 normalised) the noise of a second
//! difference is σ·√6/Δt² ≈ 4 /s², ten times the feature accelerations of the exploration. This
//! module recomputes the labels offline from the recorded frames and commands of the run
//! (`handeyectl collect --out F` keeps them in `F.raw`; `handeyectl samples relabel`).
//!
//! # Method (docs/method.md, "Training labels")
//!
//! * **Features.** At each sample instant t a polynomial of degree [`SmootherParams::order`]
//!   (default 2: Savitzky–Golay's local quadratic) is fitted by least squares to the valid
//!   frames captured within ±[`SmootherParams::half_window_s`] of t, on their own capture
//!   times (jitter and lost frames need no resampling). Its value, slope and twice its
//!   curvature at t are the labels s, V and ΔV.
//! * **Commands.** The fit smooths: ΔV is a weighted average of the feature acceleration over
//!   the window, not its value at t. The hand acceleration it is paired with is smoothed by the
//!   same weights: the commands are integrated twice into the dead-reckoned hand position P(t),
//!   and the fit's curvature weights applied to P at the same frame times give the label ΔT_h.
//!   Where the feature acceleration is a linear function of the hand acceleration over the
//!   window (s̈ = −J·ΔT_h with J nearly constant), the pair keeps that relation exactly,
//!   however fast the commands change; the exploration's sharp braking no longer biases labels.
//!   The weights annihilate constants and slopes, so P's unknown start position and velocity do
//!   not matter.
//! * **Where no label is made.** A window with fewer than [`SmootherParams::min_frames_per_side`]
//!   valid frames before or after t, a gap between frames longer than
//!   [`SmootherParams::max_gap_s`], or a command in it that is not a collect command, or a
//!   missing command (a jump in `Command::seq`) gives no sample: the hand's acceleration is not
//!   known there (a resting arm brakes by itself).
//!
//! Pure functions of their inputs; no I/O.

use handeye_contract::ipc::TrainingSample;
use handeye_contract::vec3::V3;

/// Lowest accepted [`SmootherParams::order`].
pub const MIN_ORDER: usize = 2;
/// Highest accepted [`SmootherParams::order`].
pub const MAX_ORDER: usize = 4;

/// The smoother's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmootherParams {
    /// Half-width of the fitting window, s; (0, 10].
    pub half_window_s: f64,
    /// Degree of the local polynomial; [`MIN_ORDER`] ..= [`MAX_ORDER`].
    pub order: usize,
    /// Fewest valid frames on each side of the sample instant; ≥ 1, and the window must hold at
    /// least order + 2 frames in all.
    pub min_frames_per_side: usize,
    /// Longest interval between two consecutive frames of a window, s (> 0).
    pub max_gap_s: f64,
}

/// Default [`SmootherParams::half_window_s`], s: with the exploration's commands and a 0.5 px
/// camera at 30–100 Hz the labels' residual against the plant's calibrated model is smallest
/// near ±0.3–0.4 s, and without noise it is still 18 times below the causal labels'
/// (docs/method.md, "Training labels"; `sim-plant/examples/label_consistency.rs`).
pub const DEFAULT_HALF_WINDOW_S: f64 = 0.3;
/// Default [`SmootherParams::order`].
pub const DEFAULT_ORDER: usize = 2;
/// Default [`SmootherParams::max_gap_s`], s.
pub const DEFAULT_MAX_GAP_S: f64 = 0.15;

impl Default for SmootherParams {
    fn default() -> Self {
        Self {
            half_window_s: DEFAULT_HALF_WINDOW_S,
            order: DEFAULT_ORDER,
            min_frames_per_side: 3,
            max_gap_s: DEFAULT_MAX_GAP_S,
        }
    }
}

/// A parameter out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name}: {reason}")]
pub struct ParamError {
    /// The parameter (its command-line option).
    pub name: &'static str,
    /// Why.
    pub reason: String,
}

impl SmootherParams {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |name, reason: String| Err(ParamError { name, reason });
        if !(self.half_window_s.is_finite()
            && self.half_window_s > 0.0
            && self.half_window_s <= 10.0)
        {
            return bad(
                "--window-ms",
                format!("half window {} s must be in (0, 10] s", self.half_window_s),
            );
        }
        if !(MIN_ORDER..=MAX_ORDER).contains(&self.order) {
            return bad(
                "--order",
                format!("{} must be in [{MIN_ORDER}, {MAX_ORDER}]", self.order),
            );
        }
        if self.min_frames_per_side == 0 || self.min_frames_per_side > 10_000 {
            return bad(
                "--min-frames-per-side",
                format!("{} must be in [1, 10000]", self.min_frames_per_side),
            );
        }
        if !(self.max_gap_s.is_finite() && self.max_gap_s > 0.0 && self.max_gap_s <= 10.0) {
            return bad(
                "--max-gap-ms",
                format!("{} s must be in (0, 10] s", self.max_gap_s),
            );
        }
        Ok(())
    }
}

/// One recorded camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawFrame {
    /// Capture time, ns (the plant's clock).
    pub time_ns: u64,
    /// The measured feature.
    pub s: V3,
    /// Valid measurement (the object was in view).
    pub valid: bool,
}

/// One recorded command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawCommand {
    /// `Command::seq` (one per servo cycle).
    pub seq: u64,
    /// `Command::send_time_ns`: from then on the plant applies it (until the next).
    pub time_ns: u64,
    /// The commanded hand acceleration, m/s².
    pub accel: V3,
    /// A collect command (the arm follows `accel`); any other mode leaves the hand's
    /// acceleration unknown (a resting arm brakes by itself).
    pub collect: bool,
}

/// The fitted value, slope and curvature weights of one window: c_m = Σ_j w_m[j]·y_j for
/// y(τ) ≈ c0 + c1·τ + c2·τ² + …
#[derive(Debug, Clone, PartialEq)]
pub struct FitWeights {
    /// Weights of the value at τ = 0.
    pub value: Vec<f64>,
    /// Weights of the slope at τ = 0.
    pub slope: Vec<f64>,
    /// Weights of the second derivative at τ = 0 (2·c2).
    pub second: Vec<f64>,
}

/// Least-squares polynomial weights of degree `order` for samples at offsets `tau` (s) from
/// the evaluation instant; `scale` (s, > 0) conditions the powers (use the half window). None
/// when the fit is singular (fewer distinct offsets than coefficients).
pub fn fit_weights(tau: &[f64], order: usize, scale: f64) -> Option<FitWeights> {
    let m = order + 1;
    if tau.len() < m || m > MAX_ORDER + 1 {
        return None;
    }
    // Normal equations in u = τ / scale: (AᵀA) c = Aᵀ y, A[j][k] = u_j^k.
    let mut ata = [[0.0f64; MAX_ORDER + 1]; MAX_ORDER + 1];
    let mut pw = [0.0f64; 2 * MAX_ORDER + 1];
    let mut sums = [0.0f64; 2 * MAX_ORDER + 1];
    for &t in tau {
        let u = t / scale;
        pw[0] = 1.0;
        for k in 1..2 * m - 1 {
            pw[k] = pw[k - 1] * u;
        }
        for k in 0..2 * m - 1 {
            sums[k] += pw[k];
        }
    }
    for (r, row) in ata.iter_mut().enumerate().take(m) {
        for (c, x) in row.iter_mut().enumerate().take(m) {
            *x = sums[r + c];
        }
    }
    let inv = invert(&ata, m)?;
    // Row k of (AᵀA)⁻¹Aᵀ, for k = 0, 1, 2.
    let mut value = Vec::with_capacity(tau.len());
    let mut slope = Vec::with_capacity(tau.len());
    let mut second = Vec::with_capacity(tau.len());
    for &t in tau {
        let u = t / scale;
        let mut p = 1.0;
        let (mut w0, mut w1, mut w2) = (0.0, 0.0, 0.0);
        for ((a, b), c) in inv[0].iter().zip(&inv[1]).zip(&inv[2]).take(m) {
            w0 += a * p;
            w1 += b * p;
            w2 += c * p;
            p *= u;
        }
        value.push(w0);
        slope.push(w1 / scale);
        second.push(2.0 * w2 / (scale * scale));
    }
    Some(FitWeights {
        value,
        slope,
        second,
    })
}

/// Inverts the leading `m`×`m` block of a symmetric positive matrix (Gauss–Jordan with partial
/// pivoting); None when it is singular to working precision.
fn invert(
    a: &[[f64; MAX_ORDER + 1]; MAX_ORDER + 1],
    m: usize,
) -> Option<[[f64; MAX_ORDER + 1]; MAX_ORDER + 1]> {
    let mut a = *a;
    let mut inv = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
    for (i, row) in inv.iter_mut().enumerate().take(m) {
        row[i] = 1.0;
    }
    let norm = (0..m).map(|i| a[i][i].abs()).fold(0.0, f64::max);
    for col in 0..m {
        let piv = (col..m).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[piv][col].abs() <= 1e-13 * norm {
            return None;
        }
        a.swap(col, piv);
        inv.swap(col, piv);
        let d = a[col][col];
        for k in 0..m {
            a[col][k] /= d;
            inv[col][k] /= d;
        }
        for r in 0..m {
            if r != col {
                let f = a[r][col];
                if f != 0.0 {
                    for k in 0..m {
                        a[r][k] -= f * a[col][k];
                        inv[r][k] -= f * inv[col][k];
                    }
                }
            }
        }
    }
    Some(inv)
}

/// The commands integrated twice: the dead-reckoned hand position and velocity at each
/// command's start, from P = 0, V = 0 before the first.
#[derive(Debug, Clone)]
struct Integrated<'a> {
    commands: &'a [RawCommand],
    p: Vec<V3>,
    v: Vec<V3>,
}

impl<'a> Integrated<'a> {
    fn new(commands: &'a [RawCommand]) -> Self {
        let mut p = Vec::with_capacity(commands.len());
        let mut v = Vec::with_capacity(commands.len());
        let (mut pi, mut vi) = ([0.0; 3], [0.0; 3]);
        for (i, c) in commands.iter().enumerate() {
            if i > 0 {
                let prev = &commands[i - 1];
                let dt = (c.time_ns - prev.time_ns) as f64 * 1e-9;
                for k in 0..3 {
                    pi[k] += vi[k] * dt + 0.5 * prev.accel[k] * dt * dt;
                    vi[k] += prev.accel[k] * dt;
                }
            }
            p.push(pi);
            v.push(vi);
        }
        Self { commands, p, v }
    }

    /// Index of the command in force at `t` (the newest with time ≤ t).
    fn in_force(&self, t: u64) -> Option<usize> {
        self.commands
            .partition_point(|c| c.time_ns <= t)
            .checked_sub(1)
    }

    /// P at `t` (which must not precede the first command).
    fn position(&self, i: usize, t: u64) -> V3 {
        let c = &self.commands[i];
        let dt = (t - c.time_ns) as f64 * 1e-9;
        let mut out = [0.0; 3];
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.p[i][k] + self.v[i][k] * dt + 0.5 * c.accel[k] * dt * dt;
        }
        out
    }

    /// True when commands i ..= j are all collect commands with consecutive seq numbers.
    fn collect_run(&self, i: usize, j: usize) -> bool {
        let w = &self.commands[i..=j];
        w.iter().all(|c| c.collect) && w.windows(2).all(|p| p[1].seq == p[0].seq + 1)
    }
}

/// Why a requested sample instant got no label.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Skipped {
    /// Too few valid frames on one side (the run's start or end, or an invalid stretch).
    pub frames: u64,
    /// A gap between frames longer than the limit.
    pub gap: u64,
    /// A non-collect or missing command in the window (or none recorded yet).
    pub commands: u64,
}

impl Skipped {
    /// All skipped instants.
    pub fn total(&self) -> u64 {
        self.frames + self.gap + self.commands
    }
}

/// The relabelled samples and what could not be labelled.
#[derive(Debug, Clone, PartialEq)]
pub struct Relabelled {
    /// One sample per labelled instant, in time order, `index` from 1.
    pub samples: Vec<TrainingSample>,
    /// The instants without a label, by reason.
    pub skipped: Skipped,
}

/// Labels the sample instants `times_ns` (increasing) from the frames (in capture order) and
/// commands (in seq order) of a recording. `p` must be valid ([`SmootherParams::validate`]).
pub fn relabel(
    frames: &[RawFrame],
    commands: &[RawCommand],
    times_ns: &[u64],
    p: &SmootherParams,
) -> Relabelled {
    let valid: Vec<&RawFrame> = frames.iter().filter(|f| f.valid).collect();
    let integ = Integrated::new(commands);
    let w_ns = (p.half_window_s * 1e9).round() as u64;
    let gap_ns = (p.max_gap_s * 1e9).round() as u64;
    let mut out = Relabelled {
        samples: Vec::new(),
        skipped: Skipped::default(),
    };
    for &t in times_ns {
        let lo = valid.partition_point(|f| f.time_ns + w_ns < t);
        let hi = valid.partition_point(|f| f.time_ns <= t + w_ns);
        let win = &valid[lo..hi];
        let before = win.iter().filter(|f| f.time_ns < t).count();
        let after = win.iter().filter(|f| f.time_ns > t).count();
        if before < p.min_frames_per_side
            || after < p.min_frames_per_side
            || win.len() < p.order + 2
        {
            out.skipped.frames += 1;
            continue;
        }
        if win.windows(2).any(|x| x[1].time_ns - x[0].time_ns > gap_ns) {
            out.skipped.gap += 1;
            continue;
        }
        let (first, last) = (win[0].time_ns, win[win.len() - 1].time_ns);
        let (Some(i), Some(j)) = (integ.in_force(first), integ.in_force(last)) else {
            out.skipped.commands += 1;
            continue;
        };
        if !integ.collect_run(i, j) {
            out.skipped.commands += 1;
            continue;
        }
        let tau: Vec<f64> = win
            .iter()
            .map(|f| (f.time_ns as f64 - t as f64) * 1e-9)
            .collect();
        let Some(w) = fit_weights(&tau, p.order, p.half_window_s) else {
            out.skipped.frames += 1;
            continue;
        };
        // Any reference point will do (the weights annihilate constants); a near one keeps
        // the sums small.
        let p0 = integ.position(i, first);
        let (mut s, mut v, mut dv, mut a) = ([0.0; 3], [0.0; 3], [0.0; 3], [0.0; 3]);
        for (n, f) in win.iter().enumerate() {
            let ci = integ.in_force(f.time_ns).unwrap_or(i);
            let pos = integ.position(ci, f.time_ns);
            for k in 0..3 {
                s[k] += w.value[n] * f.s[k];
                v[k] += w.slope[n] * f.s[k];
                dv[k] += w.second[n] * f.s[k];
                a[k] += w.second[n] * (pos[k] - p0[k]);
            }
        }
        out.samples.push(TrainingSample {
            index: out.samples.len() as u64 + 1,
            time_ns: t,
            s,
            v,
            dv,
            accel: a,
        });
    }
    out
}

/// Sample instants every `interval_s` or more: the capture time of the first valid frame under
/// a collect command, then of each next such frame at least `interval_s` later (the daemon's
/// own spacing rule; `interval_s` = 0 picks every such frame).
pub fn pick_times(frames: &[RawFrame], commands: &[RawCommand], interval_s: f64) -> Vec<u64> {
    let integ = Integrated::new(commands);
    let step = (interval_s.max(0.0) * 1e9).round() as u64;
    let mut out: Vec<u64> = Vec::new();
    for f in frames.iter().filter(|f| f.valid) {
        let collecting = integ
            .in_force(f.time_ns)
            .is_some_and(|i| commands[i].collect);
        if collecting && out.last().is_none_or(|&l| f.time_ns >= l + step) {
            out.push(f.time_ns);
        }
    }
    out
}

#[cfg(test)]
mod tests;
