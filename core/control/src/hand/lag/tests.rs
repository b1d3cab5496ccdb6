use super::*;
use crate::estimator::test_util::gauss;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A simulated arm: the velocity it is asked (the integral of the commands) goes through a
/// pure delay, then a first-order lag, then a gain; its measured velocity has white noise.
struct Arm {
    tau: f64,
    delay: f64,
    gain: f64,
    noise: f64,
    asked: V3,
    hist: Vec<(f64, V3)>,
    v: V3,
}

impl Arm {
    fn new(tau: f64, delay: f64) -> Self {
        Self {
            tau,
            delay,
            gain: 1.0,
            noise: 0.0,
            asked: [0.0; 3],
            hist: vec![(0.0, [0.0; 3])],
            v: [0.0; 3],
        }
    }

    /// The asked velocity `delay` ago.
    fn delayed(&self, t: f64) -> V3 {
        let td = t - self.delay;
        let mut out = [0.0; 3];
        for &(ti, a) in self.hist.iter() {
            if ti <= td + 1e-9 {
                out = a;
            }
        }
        out
    }

    fn step(&mut self, t: f64, a: V3, dt: f64) {
        for i in 0..3 {
            self.asked[i] += a[i] * dt;
        }
        self.hist.push((t, self.asked));
        let r = self.delayed(t);
        let g = if self.tau > 0.0 {
            1.0 - (-dt / self.tau).exp()
        } else {
            1.0
        };
        for i in 0..3 {
            self.v[i] += g * (self.gain * r[i] - self.v[i]);
        }
    }
}

/// Runs `secs` of a loop at 100 Hz whose commands are a few sinusoids between 0.2 and 3 Hz
/// (what a servo loop's accelerations look like) on `arm`; returns the meter.
fn run(arm: &mut Arm, secs: f64, amp: f64, seed: u64) -> LagMeter {
    run_every(arm, secs, amp, seed, 1)
}

/// [`run`] with a hand state every `every` cycles only.
fn run_every(arm: &mut Arm, secs: f64, amp: f64, seed: u64, every: u64) -> LagMeter {
    let dt = 0.01;
    let mut m = LagMeter::new(true, dt, 20_000_000);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let f = [0.2, 0.7, 1.3, 3.0];
    let ph: Vec<f64> = (0..12)
        .map(|_| rng.random::<f64>() * std::f64::consts::TAU)
        .collect();
    let mut a = [0.0; 3];
    let mut t = 0.0;
    let mut k = 0u64;
    while t < secs {
        t += dt;
        k += 1;
        let now = (t * 1e9).round() as u64;
        m.cycle(now, dt, a, false, 2.0);
        arm.step(t, a, dt);
        let n = [gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)];
        if k.is_multiple_of(every) {
            m.measured(
                now,
                [
                    arm.v[0] + arm.noise * n[0],
                    arm.v[1] + arm.noise * n[1],
                    arm.v[2] + arm.noise * n[2],
                ],
            );
        }
        for (k, ak) in a.iter_mut().enumerate() {
            *ak = (0..4)
                .map(|j| amp * (std::f64::consts::TAU * f[j] * t + ph[k * 4 + j]).sin())
                .sum::<f64>();
        }
    }
    m
}

#[test]
fn an_ideal_arm_measures_no_lag() {
    let m = run(&mut Arm::new(0.0, 0.0), 5.0, 0.3, 1);
    let e = m.lag().expect("an ideal arm aligns at once");
    assert!(e.lag_s < 0.003, "{e:?}");
    assert!(e.residual < 1e-3, "{e:?}");
}

#[test]
fn a_first_order_lag_is_measured_near_its_time_constant() {
    for tau in [0.02, 0.05, 0.1, 0.2] {
        let m = run(&mut Arm::new(tau, 0.0), 8.0, 0.3, 2);
        let e = m.lag().expect("a lagging arm is measured");
        eprintln!("tau {tau}: {e:?}");
        assert!(
            (e.lag_s - tau).abs() < 0.1 * tau + 0.006,
            "tau {tau}: {e:?}"
        );
    }
}

#[test]
fn hand_states_slower_than_the_loop_measure_the_same_lag() {
    // 100 Hz cycles, hand states at 25 Hz: both velocities filtered alike, whatever their
    // sampling.
    let m = run_every(&mut Arm::new(0.05, 0.0), 8.0, 0.3, 7, 4);
    let e = m.lag().expect("measured");
    assert!((e.lag_s - 0.05).abs() < 0.006, "{e:?}");
}

#[test]
fn a_pure_delay_is_measured_as_itself() {
    let m = run(&mut Arm::new(0.0, 0.08), 6.0, 0.3, 3);
    let e = m.lag().expect("a delayed arm is measured");
    assert!((e.lag_s - 0.08).abs() < 0.006, "{e:?}");
}

#[test]
fn a_gain_error_does_not_move_the_lag() {
    let mut arm = Arm::new(0.05, 0.0);
    arm.gain = 0.7;
    let m = run(&mut arm, 8.0, 0.3, 4);
    let e = m.lag().expect("measured");
    assert!((e.lag_s - 0.05).abs() < 0.0125 + 0.005, "{e:?}");
}

#[test]
fn a_noisy_arm_that_is_still_gives_no_lag() {
    let mut arm = Arm::new(0.05, 0.0);
    arm.noise = 1e-3;
    let m = run(&mut arm, 10.0, 0.0, 5);
    assert_eq!(m.lag(), None, "{:?}", m.current());
}

#[test]
fn a_noisy_moving_arm_is_still_measured() {
    let mut arm = Arm::new(0.05, 0.0);
    arm.noise = 2e-3;
    let m = run(&mut arm, 10.0, 0.3, 6);
    let e = m.lag().expect("measured through the noise");
    assert!((e.lag_s - 0.05).abs() < 0.0175, "{e:?}");
}

#[test]
fn off_it_measures_nothing() {
    let mut m = LagMeter::new(false, 0.01, 20_000_000);
    for k in 1..500u64 {
        m.cycle(k * 10_000_000, 0.01, [1.0, 0.0, 0.0], false, 2.0);
        m.measured(k * 10_000_000, [0.0; 3]);
    }
    assert_eq!(m.lag(), None);
    assert_eq!(m.current(), None);
}

#[test]
fn samples_within_reach_of_a_braking_rest_are_left_out() {
    let mut m = LagMeter::new(true, 0.01, 20_000_000);
    // Moving at 0.5 m/s, then a rest: the model brakes at 2 m/s², the arm stops at once.
    let mut k = 1u64;
    m.cycle(k * 10_000_000, 0.01, [50.0, 0.0, 0.0], false, 2.0);
    for _ in 0..200 {
        k += 1;
        m.cycle(k * 10_000_000, 0.01, [0.0; 3], true, 2.0);
        m.measured(k * 10_000_000, [0.0; 3]);
    }
    assert_eq!(
        m.current(),
        None,
        "nothing compared while the rest is in reach"
    );
}
