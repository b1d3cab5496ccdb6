//! Unit tests of the adaptive network: it identifies a mount and a stick change from a plant
//! that differs from the network's by a known G, and it stays safe where Broyden is not.

use super::*;
use crate::geometry::mount_rotation;
use handeye_contract::vec3::{add, sub};

fn builtin() -> Mlp {
    Mlp::from_json(
        include_str!("../../../../../config/weights/default.json"),
        "default.json",
    )
    .unwrap()
}

/// A plant whose true inverse Jacobian is G·N(s): the network's own Jacobian with the
/// correction `g` (what a mount or stick change is, `mod.rs`). The object moves at `w`
/// (feature motion b = −J w).
struct Plant {
    net: Mlp,
    g: Mat3,
    s: V3,
    q: V3,
    w: V3,
}

impl Plant {
    fn step(&mut self, dq: V3, dt: f64) {
        let n = self.net.dv_jacobian(self.s, [0.0; 3]);
        let j = mat3::inverse(&mat3::mat_mul(&self.g, &n)).unwrap();
        let rel = sub(dq, [self.w[0] * dt, self.w[1] * dt, self.w[2] * dt]);
        self.s = add(self.s, mat3::mul_vec(&j, rel));
        self.q = add(self.q, dq);
    }
}

fn obs(k: u64, p: &Plant, noise: f64, rng: &mut u64) -> Observation {
    let mut n = || {
        *rng ^= *rng << 13;
        *rng ^= *rng >> 7;
        *rng ^= *rng << 17;
        // Roughly N(0, 1): the sum of four uniforms, centred and scaled.
        let u = (0..4)
            .map(|i| ((*rng >> (16 * i)) & 0xffff) as f64 / 65535.0)
            .sum::<f64>();
        (u - 2.0) * 3f64.sqrt()
    };
    let s = [
        p.s[0] + noise * n(),
        p.s[1] + noise * n(),
        p.s[2] + noise * n(),
    ];
    Observation {
        time_ns: k * 10_000_000,
        s,
        v: [0.0; 3],
        first: k == 0,
        hand_pos: p.q,
        hand_vel: [0.0; 3],
        error: [0.0; 3],
        sigma: noise,
        noise: [noise.max(1e-7); 3],
        gap: false,
    }
}

fn run(g: Mat3, w: V3, noise: f64, frames: u64, params: AdaptiveParams) -> AdaptiveNetwork {
    let mut a = AdaptiveNetwork::new(builtin(), params);
    let mut p = Plant {
        net: builtin(),
        g,
        s: [0.0, 0.0, 0.1],
        q: [0.0; 3],
        w,
    };
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    for k in 0..frames {
        let t = k as f64 * 0.01;
        // The hand moves about (as an approach would), staying near the start feature.
        let v = [
            0.05 * (t * 6.1).sin() + w[0],
            0.05 * (t * 4.3).cos() + w[1],
            0.04 * (t * 8.7).sin() + w[2],
        ];
        p.step([v[0] * 0.01, v[1] * 0.01, v[2] * 0.01], 0.01);
        a.observe(&obs(k, &p, noise, &mut rng));
    }
    a
}

/// The first-difference model (sessions 7–10): the object's motion b as a state.
fn fd() -> AdaptiveParams {
    AdaptiveParams {
        object_accel: 0.0,
        ..Default::default()
    }
}

/// The second-difference identification (the default), with a 5 σ excitation gate: the
/// synthetic hand of [`run`] accelerates at 0.2–0.35 m/s², and at the default 10 σ only about
/// 150 of its 3000 frames pass (not yet converged on the 0.2 m stick: 0.43 from the truth).
fn sd() -> AdaptiveParams {
    AdaptiveParams {
        min_snr: 25.0,
        ..Default::default()
    }
}

fn err(a: &Mat3, b: &Mat3) -> f64 {
    mat3::frobenius(&mat3::add_scaled(a, b, -1.0))
}

/// G of a mount turned by (roll, pitch, yaw) and a stick k times as long.
fn mount(roll: f64, pitch: f64, yaw: f64, k: f64) -> Mat3 {
    let r = mount_rotation(roll, pitch, yaw);
    mat3::scale(&r, k)
}

#[test]
fn identifies_mount_and_stick_changes() {
    for (g, what) in [
        (mount(0.0, 0.0, 90.0, 1.0), "90° about the optical axis"),
        (mount(-20.0, 40.0, 0.0, 1.0), "roll -20°, pitch 40°"),
        (mount(0.0, 0.0, 0.0, 2.0), "stick 0.2 m"),
        (mount(0.0, 0.0, 0.0, 0.5), "stick 0.05 m"),
        (mount(-20.0, 40.0, 0.0, 1.5), "both"),
    ] {
        // The applied correction is the estimate shrunk by the dead band (and, by default, by
        // its significance, `shrink.rs`: here nearly 1).
        let dead = fd().deadband;
        let b = run(
            g,
            [0.0; 3],
            0.0,
            3000,
            AdaptiveParams {
                shrink: false,
                ..fd()
            },
        );
        let (de, da) = (err(&b.estimate(), &IDENTITY), err(&b.gain(), &IDENTITY));
        assert!((de - da - dead).abs() < 1e-9, "{what}: {de} {da}");
        let a = run(g, [0.0; 3], 0.0, 3000, fd());
        let e = err(&a.estimate(), &g);
        assert!(
            e < 0.03 * mat3::frobenius(&g),
            "{what}: |G − G_true| = {e}: {:?} {:?}",
            a.gain(),
            a.status()
        );
        let st = a.status();
        assert!(st.updates > 100 && st.correction > 0.3, "{what}: {st:?}");
    }
}

#[test]
fn trained_plant_leaves_the_network_alone() {
    let a = run(IDENTITY, [0.0; 3], 0.0, 1500, fd());
    assert!(err(&a.estimate(), &IDENTITY) < 1e-3, "{:?}", a.estimate());
    assert!(a.status().correction < 1e-3, "{:?}", a.status());
}

#[test]
fn camera_noise_does_not_bias_the_correction() {
    // 0.5 px at an 800 px lens.
    let g = mount(0.0, 0.0, 90.0, 1.0);
    let a = run(g, [0.0; 3], 6.25e-4, 6000, fd());
    let e = err(&a.estimate(), &g);
    // Measured 0.16 (the z row is the least excited: a depth change moves the stick length only).
    assert!(e < 0.2, "|G − G_true| = {e}: {:?}", a.estimate());
    // And on the trained plant, noise does not move it far from the network.
    let b = run(IDENTITY, [0.0; 3], 6.25e-4, 6000, fd());
    assert!(err(&b.estimate(), &IDENTITY) < 0.15, "{:?}", b.estimate());
}

#[test]
fn a_hand_following_the_object_does_not_collapse_the_correction() {
    // Hand and object moving together: Δs = 0 while Δq ≠ 0; b takes it, not H.
    let mut a = AdaptiveNetwork::new(builtin(), fd());
    let mut p = Plant {
        net: builtin(),
        g: IDENTITY,
        s: [0.0, 0.0, 0.1],
        q: [0.0; 3],
        w: [0.03, -0.02, 0.01],
    };
    let mut rng = 1u64;
    for k in 0..6000 {
        p.step([0.03 * 0.01, -0.02 * 0.01, 0.01 * 0.01], 0.01);
        a.observe(&obs(k, &p, 0.0, &mut rng));
    }
    // Nothing moves in the image: no excitation, no update, the network untouched.
    let st = a.status();
    assert_eq!(st.updates, 0, "{st:?}");
    assert_eq!(a.gain(), IDENTITY);
}

#[test]
fn a_hand_tracking_an_accelerating_object_does_not_move_the_correction() {
    // Fig. 5(b)'s case: the object swings (its velocity changes all the time) and the hand
    // tracks it with a small lag; the image barely moves. The correction must stay near I
    // (before the relative-motion gate it went to ‖G − I‖_F ≈ 3 in closed loop).
    let mut a = AdaptiveNetwork::new(builtin(), fd());
    let mut p = Plant {
        net: builtin(),
        g: IDENTITY,
        s: [0.0, 0.0, 0.1],
        q: [0.0; 3],
        w: [0.0; 3],
    };
    let mut rng = 7u64;
    for k in 0..3000u64 {
        let t = k as f64 * 0.01;
        let w = [
            0.05 * (0.628 * t).cos(),
            0.038 * (0.628 * t).cos(),
            0.025 * (0.628 * t).cos(),
        ];
        p.w = w;
        // The hand lags the object's velocity by 2 % (a tracking error of about 1e-4).
        p.step(
            [0.98 * w[0] * 0.01, 0.98 * w[1] * 0.01, 0.98 * w[2] * 0.01],
            0.01,
        );
        a.observe(&obs(k, &p, 0.0, &mut rng));
    }
    assert!(
        err(&a.estimate(), &IDENTITY) < 0.1,
        "{:?} {:?}",
        a.estimate(),
        a.status()
    );
}

#[test]
fn the_correction_is_bounded() {
    // A truth beyond the bound: G never leaves it, and refusals are counted.
    let p = AdaptiveParams {
        max_correction: 1.0,
        ..fd()
    };
    let a = run(mount(0.0, 0.0, 180.0, 1.0), [0.0; 3], 0.0, 1500, p);
    let st = a.status();
    assert!(st.correction <= 1.0 + 1e-12, "{st:?}");
    assert!(st.refused > 0, "{st:?}");
    assert!(a.gain().iter().flatten().all(|x| x.is_finite()));
}

/// Learns the 90° turn for 15 s with `params`, then offers uncertain and gap frames (with a
/// wild feature and hand position) and checks that each leaves G and the update count alone
/// and freezes the correction; the network as it is after them.
fn learned_then_frozen(params: AdaptiveParams) -> AdaptiveNetwork {
    let mut a = run(mount(0.0, 0.0, 90.0, 1.0), [0.0; 3], 0.0, 1500, params);
    let learned = a.gain();
    let before = a.status().updates;
    for (k, (sigma, gap)) in [(1.0, false), (0.0, true), (1.0, true)].iter().enumerate() {
        let o = Observation {
            time_ns: (2000 + k as u64) * 10_000_000,
            s: [0.3, -0.3, 0.2],
            hand_pos: [1.0, 1.0, 1.0],
            sigma: *sigma,
            gap: *gap,
            noise: [1e-7; 3],
            ..Default::default()
        };
        a.observe(&o);
        assert_eq!(a.gain(), learned, "{params:?}");
        assert_eq!(a.status().updates, before, "{params:?}");
        assert!(
            matches!(
                a.status().state,
                state::FROZEN_GAP | state::FROZEN_UNCERTAIN
            ),
            "{params:?}"
        );
    }
    a
}

#[test]
fn frozen_across_gaps_and_uncertainty_and_forgets_toward_the_network() {
    let g = mount(0.0, 0.0, 90.0, 1.0);
    let params = AdaptiveParams {
        recall_time_s: 5.0,
        ..fd()
    };
    let mut a = learned_then_frozen(params);
    // Long without excitation, the next update starts from (nearly) the trained network
    // again: forgetting goes toward I, not toward anything.
    let mut p = Plant {
        net: builtin(),
        g: IDENTITY,
        s: [0.0, 0.0, 0.1],
        q: [0.0; 3],
        w: [0.0; 3],
    };
    let mut rng = 3u64;
    let t0 = 100_000u64; // 1000 s later
    a.observe(&obs(t0, &p, 0.0, &mut rng));
    p.step([0.003, 0.0, 0.0], 0.01);
    a.observe(&obs(t0 + 1, &p, 0.0, &mut rng));
    assert!(err(&a.gain(), &IDENTITY) < 0.05, "{:?}", a.gain());
    // And reset goes back to the network exactly.
    let mut b = run(g, [0.0; 3], 0.0, 500, fd());
    b.reset();
    assert_eq!(b.gain(), IDENTITY);
    assert_eq!(b.status().updates, 0);
}

#[test]
fn small_motions_do_not_update() {
    let mut a = AdaptiveNetwork::new(builtin(), fd());
    let mut p = Plant {
        net: builtin(),
        g: mount(0.0, 0.0, 90.0, 1.0),
        s: [0.0, 0.0, 0.1],
        q: [0.0; 3],
        w: [0.0; 3],
    };
    let mut rng = 5u64;
    for k in 0..3000 {
        // 0.1 mm per frame back and forth: never 2 mm within a baseline.
        let d = if (k / 5) % 2 == 0 { 1e-4 } else { -1e-4 };
        p.step([d, 0.0, 0.0], 0.01);
        a.observe(&obs(k, &p, 0.0, &mut rng));
    }
    assert_eq!(a.status().updates, 0);
    assert_eq!(a.gain(), IDENTITY);
}

#[test]
fn the_correction_maps_through_the_network_and_saves_exactly() {
    let g = mount(-20.0, 40.0, 0.0, 1.5);
    let mut a = run(g, [0.0; 3], 0.0, 1500, fd());
    let mut saved = a.network().with_output_correction(&a.gain());
    let (s, v, dv) = ([0.01, 0.0, 0.1], [0.001, 0.0, 0.0], [0.2, -0.1, 0.05]);
    let (x, y) = (a.map(s, v, dv), saved.forward(s, v, dv));
    assert!((0..3).all(|i| (x[i] - y[i]).abs() < 1e-12), "{x:?} {y:?}");
}

// The second-difference identification (the default, `object_accel` > 0).

#[test]
fn second_difference_identifies_mount_and_stick_changes() {
    for (g, what) in [
        (mount(0.0, 0.0, 90.0, 1.0), "90° about the optical axis"),
        (mount(-20.0, 40.0, 0.0, 1.0), "roll -20°, pitch 40°"),
        (mount(0.0, 0.0, 0.0, 2.0), "stick 0.2 m"),
        (mount(0.0, 0.0, 0.0, 0.5), "stick 0.05 m"),
        (mount(-20.0, 40.0, 0.0, 1.5), "both"),
        (mount(0.0, 0.0, 90.0, 0.5), "90° and stick 0.05 m"),
    ] {
        let a = run(g, [0.0; 3], 0.0, 3000, sd());
        let e = err(&a.estimate(), &g);
        assert!(
            e < 0.03 * mat3::frobenius(&g),
            "{what}: |G − G_true| = {e}: {:?} {:?}",
            a.gain(),
            a.status()
        );
        assert!(!a.learns_online());
    }
}

#[test]
fn second_difference_leaves_the_trained_plant_nearly_alone() {
    // Not exactly: the plant's Jacobian changes along the path, and the change of velocity
    // sees that second-order term (measured 0.013 here, 0.09 in closed loop on Fig. 5(b)).
    for p in [sd(), AdaptiveParams::default()] {
        let a = run(IDENTITY, [0.0; 3], 0.0, 3000, p);
        assert!(err(&a.estimate(), &IDENTITY) < 0.02, "{:?}", a.estimate());
    }
}

#[test]
fn second_difference_is_not_moved_by_a_tracked_accelerating_object() {
    // Fig. 5(b)'s case with the default gates: the object swings, the hand follows it with a
    // small lag and its own small manoeuvres; then the object starts moving abruptly (the
    // velocity step at a scenario's motion onset) and the hand catches up.
    let mut a = AdaptiveNetwork::new(builtin(), AdaptiveParams::default());
    let mut p = Plant {
        net: builtin(),
        g: IDENTITY,
        s: [0.0, 0.0, 0.1],
        q: [0.0; 3],
        w: [0.0; 3],
    };
    let mut rng = 7u64;
    let mut hand = [0.0; 3];
    for k in 0..3000u64 {
        let t = k as f64 * 0.01;
        let w = if t < 10.0 {
            [
                0.05 * (0.628 * t).cos(),
                0.038 * (0.628 * t).cos(),
                0.025 * (0.628 * t).cos(),
            ]
        } else {
            // A step of the object's velocity at 10 s.
            [0.05, -0.04, 0.03]
        };
        p.w = w;
        // The hand closes 10 % of its velocity error per frame (it lags the step by ~0.1 s).
        for i in 0..3 {
            hand[i] += 0.1 * (w[i] - hand[i]);
        }
        p.step([hand[0] * 0.01, hand[1] * 0.01, hand[2] * 0.01], 0.01);
        a.observe(&obs(k, &p, 0.0, &mut rng));
    }
    assert!(
        err(&a.estimate(), &IDENTITY) < 0.05,
        "{:?} {:?}",
        a.estimate(),
        a.status()
    );
}

#[test]
fn second_difference_under_camera_noise() {
    // 0.5 px at an 800 px lens: the baselines lengthen until the noise on their velocity is
    // below the object's possible change ((√2σ/a_obj)^½ = 0.21 s).
    let g = mount(0.0, 0.0, 90.0, 1.0);
    let a = run(g, [0.0; 3], 6.25e-4, 6000, sd());
    let e = err(&a.estimate(), &g);
    // Measured 0.35, nearly all in the least excited z row (G_zz 1.30 for 1); the first-
    // difference model reaches 0.16 on the same frames (`camera_noise_does_not_bias_the_correction`).
    assert!(
        e < 0.4,
        "|G − G_true| = {e}: {:?} {:?}",
        a.estimate(),
        a.status()
    );
    // On the trained plant the estimate wanders by what the noise says (measured 0.37, G_zz
    // most; 0.19 before the identification's noise was at least the frames' own), and the
    // correction applied is shrunk by its significance (measured 0: not applied).
    let b = run(IDENTITY, [0.0; 3], 6.25e-4, 6000, sd());
    let (de, da) = (err(&b.estimate(), &IDENTITY), err(&b.gain(), &IDENTITY));
    assert!(de < 0.5, "{:?}", b.estimate());
    assert!(da < 0.25, "{:?}", b.gain());
}

#[test]
fn second_difference_is_frozen_across_gaps() {
    learned_then_frozen(sd());
}

#[test]
fn only_the_first_difference_model_keeps_the_configured_gains() {
    assert!(AdaptiveNetwork::new(builtin(), fd()).learns_online());
    assert!(!AdaptiveNetwork::new(builtin(), AdaptiveParams::default()).learns_online());
}

#[test]
fn a_shrinking_correction_lets_the_plan_reach_beyond_the_box_along_its_ray() {
    let mut a = run(mount(0.0, 0.0, 0.0, 0.5), [0.0; 3], 0.0, 3000, sd());
    let (s, v) = ([0.0, 0.0, 0.1], [0.0; 3]);
    let mut net = builtin();
    // The default: the plan is not scaled, the network is extrapolated along its ray.
    let dv = [50.0, -40.0, 30.0];
    assert_eq!(a.plan_scale(s, dv), 1.0);
    let want = mat3::mul_vec(&a.gain(), net.evaluate_plan(s, v, dv));
    assert_eq!(a.map(s, v, dv), want);
    // With the plan scaled into the box (`mapping.plan_reach = "box"`):
    a.set_plan_reach(PlanReach::Box);
    net.set_plan_reach(PlanReach::Box);
    // A plan well beyond the trained box of ΔV.
    let beta = net.accel_scale(s, dv);
    assert!(beta < 0.5, "{beta}");
    let sigma = super::update::largest_singular_value(&a.gain());
    let reach = (1.0 / sigma).max(1.0);
    assert!(reach > 1.8, "{sigma}");
    let scale = a.plan_scale(s, dv);
    assert!((scale - beta * reach).abs() < 1e-12, "{scale} {beta}");
    // The plan as scaled is mapped along its ray: f(0) + (f(βΔV) − f(0))/β, β' its own box
    // factor.
    let u = [dv[0] * scale, dv[1] * scale, dv[2] * scale];
    let b2 = net.accel_scale(s, u);
    let f0 = net.evaluate(s, v, [0.0; 3]);
    let fc = net.evaluate(s, v, [u[0] * b2, u[1] * b2, u[2] * b2]);
    let f = [0, 1, 2].map(|i| f0[i] + (fc[i] - f0[i]) / b2);
    let want = mat3::mul_vec(&a.gain(), f);
    let got = a.map(s, v, u);
    assert!(
        (0..3).all(|i| (got[i] - want[i]).abs() < 1e-9),
        "{got:?} {want:?}"
    );
    // The trained plant (G ≈ I, σ_max ≥ 1 here or within the box): the network's own scaling.
    let mut b = AdaptiveNetwork::new(builtin(), AdaptiveParams::default());
    b.set_plan_reach(PlanReach::Box);
    assert_eq!(b.plan_scale(s, dv), beta);
}
