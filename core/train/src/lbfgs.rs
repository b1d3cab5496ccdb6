//! The optimiser: full-batch L-BFGS (two-loop recursion over a ring of curvature pairs) with a
//! strong-Wolfe line search (bracketing and zoom with safeguarded cubic interpolation, Nocedal &
//! Wright, algorithms 3.5/3.6), minimising [`objective`] over the training shards.

use super::batch::{objective, weight_penalty, Batch, Sharded};
use super::{
    Progress, TrainError, TrainOptions, GRADIENT_TOLERANCE, LBFGS_HISTORY, STALL_RELATIVE,
    STALL_WINDOW,
};
use nalgebra::DVector;

/// Armijo (sufficient decrease) constant.
const WOLFE_C1: f64 = 1e-4;
/// Curvature constant (0.9 is the usual choice for quasi-Newton methods).
const WOLFE_C2: f64 = 0.9;
/// Most function evaluations in one line search.
const MAX_LINE_EVALS: usize = 30;
/// Step growth factor while bracketing.
const EXPAND: f64 = 4.0;
/// Largest step tried while bracketing.
const MAX_STEP: f64 = 1e20;

/// L-BFGS curvature history: a ring of (s, y, ρ) pairs.
struct Lbfgs {
    s: Vec<DVector<f64>>,
    y: Vec<DVector<f64>>,
    rho: Vec<f64>,
    alpha: Vec<f64>,
    /// Slot of the next pair.
    head: usize,
    len: usize,
}

impl Lbfgs {
    fn new(p: usize, m: usize) -> Self {
        Self {
            s: vec![DVector::zeros(p); m],
            y: vec![DVector::zeros(p); m],
            rho: vec![0.0; m],
            alpha: vec![0.0; m],
            head: 0,
            len: 0,
        }
    }

    fn reset(&mut self) {
        self.len = 0;
        self.head = 0;
    }

    fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Slot `k` steps back from the newest pair (k = 0 is the newest).
    fn slot(&self, k: usize) -> usize {
        let m = self.s.len();
        (self.head + m - 1 - k) % m
    }

    /// d = −H·g by the two-loop recursion (d = −g with an empty history).
    fn direction(&mut self, g: &DVector<f64>, d: &mut DVector<f64>) {
        d.copy_from(g);
        for k in 0..self.len {
            let i = self.slot(k);
            let a = self.rho[i] * self.s[i].dot(d);
            self.alpha[i] = a;
            d.axpy(-a, &self.y[i], 1.0);
        }
        if self.len > 0 {
            let i = self.slot(0);
            let gamma = 1.0 / (self.rho[i] * self.y[i].norm_squared());
            *d *= gamma;
        }
        for k in (0..self.len).rev() {
            let i = self.slot(k);
            let b = self.rho[i] * self.y[i].dot(d);
            d.axpy(self.alpha[i] - b, &self.s[i], 1.0);
        }
        d.neg_mut();
    }

    /// Records s = x₁ − x₀, y = g₁ − g₀ if the curvature sᵀy is safely positive.
    fn push(&mut self, x1: &DVector<f64>, x0: &DVector<f64>, g1: &DVector<f64>, g0: &DVector<f64>) {
        let i = self.head;
        self.s[i].copy_from(x1);
        self.s[i].axpy(-1.0, x0, 1.0);
        self.y[i].copy_from(g1);
        self.y[i].axpy(-1.0, g0, 1.0);
        let sy = self.s[i].dot(&self.y[i]);
        let scale = (self.s[i].norm_squared() * self.y[i].norm_squared()).sqrt();
        if sy > f64::EPSILON * scale && sy.is_finite() {
            self.rho[i] = 1.0 / sy;
            self.head = (self.head + 1) % self.s.len();
            self.len = (self.len + 1).min(self.s.len());
        }
    }
}

/// A point of the line function φ(α) = loss(θ + α·d).
#[derive(Debug, Clone, Copy)]
struct Point {
    alpha: f64,
    f: f64,
    /// φ'(α) = ∇loss(θ + α·d) · d.
    dphi: f64,
}

/// One strong-Wolfe line search along `d` from `theta`. Every evaluation writes its point and
/// gradient into `trial`/`grad`; on success they hold the accepted point.
struct LineSearch<'a> {
    batch: &'a mut Sharded,
    theta: &'a DVector<f64>,
    d: &'a DVector<f64>,
    trial: &'a mut DVector<f64>,
    grad: &'a mut DVector<f64>,
    /// [`TrainOptions::weight_decay`].
    lambda: f64,
    f0: f64,
    dphi0: f64,
    evals: usize,
    /// α of the point currently in `trial`.
    last: f64,
}

impl LineSearch<'_> {
    fn eval(&mut self, alpha: f64) -> Point {
        self.trial.copy_from(self.theta);
        self.trial.axpy(alpha, self.d, 1.0);
        let f = objective(
            self.batch,
            self.trial.as_slice(),
            self.grad.as_mut_slice(),
            self.lambda,
        );
        self.evals += 1;
        self.last = alpha;
        let dphi = if f.is_finite() {
            self.grad.dot(self.d)
        } else {
            f64::NAN
        };
        Point { alpha, f, dphi }
    }

    fn armijo(&self, p: &Point) -> bool {
        p.f.is_finite() && p.f <= self.f0 + WOLFE_C1 * p.alpha * self.dphi0
    }

    fn curvature(&self, p: &Point) -> bool {
        p.dphi.abs() <= -WOLFE_C2 * self.dphi0
    }

    /// Makes `trial`/`grad` hold point `p` (re-evaluating if needed) and returns it.
    fn settle(&mut self, p: Point) -> Option<Point> {
        if self.last == p.alpha {
            Some(p)
        } else {
            let q = self.eval(p.alpha);
            q.f.is_finite().then_some(q)
        }
    }

    /// Nocedal & Wright algorithm 3.5. Returns the accepted point, or `None` if no step with
    /// sufficient decrease was found.
    fn run(&mut self, alpha0: f64) -> Option<Point> {
        let mut prev = Point {
            alpha: 0.0,
            f: self.f0,
            dphi: self.dphi0,
        };
        let mut alpha = alpha0;
        while self.evals < MAX_LINE_EVALS {
            let cur = self.eval(alpha);
            if !self.armijo(&cur) || (prev.alpha > 0.0 && cur.f >= prev.f) {
                return self.zoom(prev, cur);
            }
            if self.curvature(&cur) {
                return Some(cur);
            }
            if cur.dphi >= 0.0 {
                return self.zoom(cur, prev);
            }
            prev = cur;
            alpha = (alpha * EXPAND).min(MAX_STEP);
            if prev.alpha >= MAX_STEP {
                break;
            }
        }
        // Out of evaluations while still descending: take the last sufficient-decrease point.
        if prev.alpha > 0.0 {
            self.settle(prev)
        } else {
            None
        }
    }

    /// Nocedal & Wright algorithm 3.6: `lo` satisfies sufficient decrease and has the lowest
    /// loss seen; the bracket [lo, hi] contains a strong-Wolfe point.
    fn zoom(&mut self, mut lo: Point, mut hi: Point) -> Option<Point> {
        while self.evals < MAX_LINE_EVALS {
            let width = hi.alpha - lo.alpha;
            if width.abs() <= f64::EPSILON * lo.alpha.abs().max(hi.alpha.abs()) {
                break;
            }
            let alpha = lo.alpha + width * interpolate(&lo, &hi);
            let cur = self.eval(alpha);
            if !self.armijo(&cur) || cur.f >= lo.f {
                hi = cur;
            } else {
                if self.curvature(&cur) {
                    return Some(cur);
                }
                if cur.dphi * (hi.alpha - lo.alpha) >= 0.0 {
                    hi = lo;
                }
                lo = cur;
            }
        }
        if lo.alpha > 0.0 {
            self.settle(lo)
        } else {
            None
        }
    }
}

/// Position in [0.1, 0.9] (as a fraction of hi − lo, from lo) of the minimiser of the cubic
/// Hermite interpolant of φ on the bracket; bisection-like fallbacks when it is undefined.
fn interpolate(lo: &Point, hi: &Point) -> f64 {
    if !(hi.f.is_finite() && hi.dphi.is_finite()) {
        // The far end overflowed: shrink hard towards lo.
        return 0.1;
    }
    let (a0, a1) = (lo.alpha, hi.alpha);
    let d1 = lo.dphi + hi.dphi - 3.0 * (lo.f - hi.f) / (a0 - a1);
    let disc = d1 * d1 - lo.dphi * hi.dphi;
    let t = if disc >= 0.0 {
        let d2 = (a1 - a0).signum() * disc.sqrt();
        let a = a1 - (a1 - a0) * (hi.dphi + d2 - d1) / (hi.dphi - lo.dphi + 2.0 * d2);
        (a - a0) / (a1 - a0)
    } else {
        0.5
    };
    if t.is_finite() {
        t.clamp(0.1, 0.9)
    } else {
        0.5
    }
}

/// Runs L-BFGS on `train` from `theta` (updated in place). Returns the iterations run and the
/// final training MSE.
pub(super) fn minimise(
    train: &mut Sharded,
    validation: &mut Batch,
    theta: &mut DVector<f64>,
    opts: &TrainOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(usize, f64), TrainError> {
    let p = theta.len();
    let total = opts.iterations;
    let every = (total / 100).max(1);
    let mut g = DVector::zeros(p);
    let mut d = DVector::zeros(p);
    let mut trial = DVector::zeros(p);
    let mut trial_g = DVector::zeros(p);
    let mut history = Lbfgs::new(p, LBFGS_HISTORY);

    let lambda = opts.weight_decay;
    let h = train.hidden;
    // `f` is the objective (MSE + weight penalty); the training MSE is f minus the penalty.
    let mut f = objective(train, theta.as_slice(), g.as_mut_slice(), lambda);
    if !f.is_finite() {
        return Err(TrainError::NonFiniteLoss { iteration: 0 });
    }
    let mse = |f: f64, theta: &DVector<f64>| f - weight_penalty(theta.as_slice(), h, lambda);
    let mut report = |it: usize, f: f64, theta: &DVector<f64>, validation: &mut Batch| {
        progress(Progress {
            iteration: it,
            total,
            train_mse: mse(f, theta),
            validation_mse: validation.forward(theta.as_slice()),
        });
    };

    let mut run = 0;
    let mut last_report = None;
    let (mut stall_f, mut stall_it) = (f, 0);
    for it in 1..=total {
        if g.norm() < GRADIENT_TOLERANCE {
            break;
        }
        let mut accepted = None;
        // First with the L-BFGS direction, then (if that fails) plain steepest descent.
        for _attempt in 0..2 {
            history.direction(&g, &mut d);
            let mut dphi0 = g.dot(&d);
            if !(dphi0 < 0.0 && dphi0.is_finite()) {
                history.reset();
                history.direction(&g, &mut d);
                dphi0 = g.dot(&d);
            }
            let alpha0 = if history.is_empty() {
                (1.0 / d.norm()).min(1.0)
            } else {
                1.0
            };
            let mut search = LineSearch {
                batch: train,
                theta,
                d: &d,
                trial: &mut trial,
                grad: &mut trial_g,
                lambda,
                f0: f,
                dphi0,
                evals: 0,
                last: f64::NAN,
            };
            accepted = search.run(alpha0);
            if accepted.is_some() || history.is_empty() {
                break;
            }
            history.reset();
        }
        let Some(point) = accepted else {
            // Not even steepest descent decreases the loss: converged to rounding level.
            break;
        };
        if !point.f.is_finite() {
            return Err(TrainError::NonFiniteLoss { iteration: it });
        }
        std::mem::swap(theta, &mut trial);
        std::mem::swap(&mut g, &mut trial_g);
        history.push(theta, &trial, &g, &trial_g);
        f = point.f;
        run = it;

        if it % every == 0 || it == total {
            report(it, f, theta, validation);
            last_report = Some(it);
        }
        if stall_f - f > STALL_RELATIVE * stall_f {
            (stall_f, stall_it) = (f, it);
        } else if it - stall_it >= STALL_WINDOW {
            break;
        }
    }
    if last_report != Some(run) {
        report(run, f, theta, validation);
    }
    Ok((run, mse(f, theta)))
}
