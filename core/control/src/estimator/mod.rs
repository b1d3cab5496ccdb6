//! The feature estimator: the gate that rejects corrupt frames, the measurement of the camera's
//! frame interval and latency, and a Kalman filter of the feature position, velocity and
//! disturbance acceleration that predicts the feature to the instant of each command.
//!
//! - [`gate`]: rejects a frame that is non-finite, out of range, from the future, out of order,
//!   or already too old to use, and says why.
//! - [`timing`]: the camera's frame interval and latency as measured from the frames, and the
//!   freshness limit that follows from them.
//! - [`inputs`]: the planned feature accelerations the controller has commanded, kept so that
//!   the filter can replay them between a frame's capture and now.
//! - [`kalman`]: the per-axis filter, state [s, v, d] with s'' = u + d.
//! - `noise`: the online measurement of the camera's noise (`estimator.adapt_noise`).
//! - [`process_noise`]: the filter's process noise, following the object's motion from the
//!   innovations (`estimator.adapt_process_noise`).
//! - `test_util` (tests only): the helpers the unit tests share (`gauss`; also used by
//!   `mapping/adaptive/frame_noise.rs`).
//!
//! `docs/method.md` §3 gives the model, the reasons and how to choose the settings. Pure
//! arithmetic: [`kalman::FeatureFilter::new`] allocates the input ring; nothing else does.

pub mod gate;
pub mod inputs;
pub mod kalman;
mod noise;
pub mod process_noise;
#[cfg(test)]
pub(crate) mod test_util;
pub mod timing;

pub use gate::{FrameGate, Gate, Rejection};

/// The weights of the third divided difference on four sample times (s): w_k = 1/∏_{j≠k}(t_k −
/// t_j), so that Σ w_k s_k is exact for any cubic-free signal at unequal intervals, with the
/// variance σ²·Σw² on white noise. Used by the filter's noise measurement (`kalman`) and by the
/// adaptive network's frame noise (`mapping/adaptive/frame_noise.rs`).
pub fn third_difference_weights(ts: [f64; 4]) -> [f64; 4] {
    let mut w = [0.0; 4];
    for k in 0..4 {
        let mut prod = 1.0;
        for j in 0..4 {
            if j != k {
                prod *= ts[k] - ts[j];
            }
        }
        w[k] = 1.0 / prod;
    }
    w
}
pub use kalman::{EstimatorParams, FeatureFilter, Prediction};
pub use timing::FrameTiming;
