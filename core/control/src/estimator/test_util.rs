//! Helpers shared by the estimator's unit tests.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// Standard normal by Box–Muller.
pub(crate) fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
