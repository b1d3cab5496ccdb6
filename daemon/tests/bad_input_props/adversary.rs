//! The adversarial inverse mapping (hostile outputs, a record of what it was given) and its
//! deterministic source of randomness.

use super::*;

/// What the adversarial mapping returns, and what it saw.
#[derive(Default)]
pub(super) struct Shared {
    /// Outputs for the calls of the current cycle (cycled through).
    pub(super) outputs: [V3; 2],
    pub(super) calls_this_cycle: usize,
    pub(super) max_abs_xy: f64,
    pub(super) max_z: f64,
    /// First violation seen inside `map` (a panic there would also do; this gives a message).
    pub(super) violation: Option<String>,
    pub(super) total_calls: u64,
    /// A sane mapping instead of the hostile outputs: the hand acceleration is this gain times
    /// the planned feature acceleration (the camera property, `camera.rs`).
    pub(super) sane_gain: Option<f64>,
}

pub(super) struct Adversary(pub(super) Rc<RefCell<Shared>>);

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
        } else {
            None
        };
        if sh.violation.is_none() {
            sh.violation = bad;
        }
        let k = sh.calls_this_cycle % 2;
        sh.calls_this_cycle += 1;
        match sh.sane_gain {
            Some(g) => [g * dv[0], g * dv[1], g * dv[2]],
            None => sh.outputs[k],
        }
    }
}

/// splitmix64: the cheap deterministic source of the mapping's hostile outputs and of the good
/// features' positions, seeded per step (they need no shrinking; generating them as proptest
/// strategies made the run five times slower).
pub(super) fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform number in [0, 1).
pub(super) fn unit(state: &mut u64) -> f64 {
    (splitmix(state) >> 11) as f64 / (1u64 << 53) as f64
}

/// One mapping output component: mostly hostile.
pub(super) fn hostile(state: &mut u64) -> f64 {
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
