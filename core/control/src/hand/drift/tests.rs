//! The estimator on an eye-in-hand camera (the plant's default mount and object) during the
//! collect exploration, with an arm that follows the commands and one that does not.

use super::*;
use crate::exploration::{CollectParams, Exploration};
use crate::geometry::{mount_rotation, rotate, StickView};
use handeye_contract::vec3::add;

const MS: u64 = 1_000_000;

/// Runs `secs` of exploration at 1 kHz with 100 Hz frames (noise `noise`, deterministic), the
/// true hand velocity being the dead-reckoned one minus `offset(t)`. Returns the estimates at
/// each frame after `from_s`, with their times.
fn run(secs: f64, noise: f64, offset: impl Fn(f64) -> V3) -> Vec<(f64, Option<V3>, bool)> {
    let r = mount_rotation(30.0, 20.0, 0.0);
    let p = rotate(&r, [0.0, 0.0, 1.0]);
    let q = add(p, [0.0, 0.1, 0.0]);
    let mut e = Exploration::new(
        CollectParams {
            half_extent: 0.15,
            max_speed: 0.25,
            max_accel: 1.5,
            segment_s: 0.4,
            smoothing_s: 0.08,
            sample_interval_s: 0.02,
            max_samples: 1_000_000,
        },
        7,
    );
    let mut d = FeatureDrift::new(FeatureDriftParams {
        half_extent: 0.15,
        ..FeatureDriftParams::default()
    });
    let (mut dr_pos, mut true_pos) = ([0.0; 3], [0.0; 3]);
    let mut rng = 12345u64;
    let mut gauss = || {
        // A deterministic uniform sum (Irwin–Hall, 12 terms): mean 0, variance 1.
        let mut s = 0.0;
        for _ in 0..12 {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            s += (rng >> 11) as f64 / (1u64 << 53) as f64;
        }
        s - 6.0
    };
    let mut out = Vec::new();
    let steps = (secs * 1000.0) as u64;
    for k in 0..steps {
        let t = k as f64 * 1e-3;
        e.step(1e-3);
        let v_dr = e.velocity();
        let v_true = sub(v_dr, offset(t));
        for i in 0..3 {
            dr_pos[i] += v_dr[i] * 1e-3;
            true_pos[i] += v_true[i] * 1e-3;
        }
        if k % 10 == 0 {
            let f = StickView::project(&r, true_pos, p, q).feature();
            let f = [
                f[0] + noise * gauss(),
                f[1] + noise * gauss(),
                f[2] + noise * gauss(),
            ];
            d.frame(k * MS, f, dr_pos, noise);
            out.push((t, d.estimate(), d.drifting(0.005)));
        }
    }
    out
}

fn largest_after(est: &[(f64, Option<V3>, bool)], from_s: f64) -> f64 {
    est.iter()
        .filter(|(t, _, _)| *t >= from_s)
        .map(|(_, e, _)| e.map_or(0.0, norm))
        .fold(0.0, f64::max)
}

#[test]
fn an_arm_that_follows_the_commands_shows_no_drift() {
    let est = run(60.0, 1e-4, |_| [0.0; 3]);
    let first = est.iter().position(|(_, e, _)| e.is_some());
    assert!(first.is_some(), "the model is identified");
    let worst = largest_after(&est, 0.0);
    let flagged = est.iter().filter(|(_, _, d)| *d).count();
    eprintln!(
        "ideal arm: estimate from {:.2} s, largest {worst} m/s, {flagged} frames significant, \
         largest after 10 s {}",
        est[first.unwrap()].0,
        largest_after(&est, 10.0)
    );
    // Never significant. The estimate itself exceeds the 5 mm/s limit at times (measured: up to
    // 32 mm/s with this camera's 1e-4 noise, in the first seconds, where J is known to 20 % only;
    // 7.1 mm/s after 10 s), which is why the stop needs the test too.
    assert_eq!(flagged, 0, "a false drift");
    let late = largest_after(&est, 10.0);
    assert!(late < 0.02, "false drift {late} m/s after 10 s");
    // Given as soon as every hand axis is excited (measured: 3.75 s), not after a warm-up of a
    // full half-extent on every axis (7.9 s in session 7's runs).
    assert!(
        est[first.unwrap()].0 < 5.0,
        "first estimate at {} s",
        est[first.unwrap()].0
    );
}

#[test]
fn a_velocity_offset_after_a_gap_is_seen_within_a_second() {
    // 40 mm/s off for good after 12 s (issue 12's plant that braked harder than assumed).
    let off = [0.03, -0.02, 0.0162];
    let start = 12.0;
    let est = run(20.0, 1e-4, |t| if t >= start { off } else { [0.0; 3] });
    assert!(
        est.iter()
            .filter(|(t, _, _)| *t < start)
            .all(|(_, _, d)| !d),
        "no drift before the offset"
    );
    assert!(est.iter().any(|(t, e, _)| *t < start && e.is_some()));
    let first = est
        .iter()
        .find(|(t, _, d)| *t >= start && *d)
        .map(|(t, _, _)| t - start)
        .expect("the offset is seen");
    // One second in, while the hand is still near the box the model was fitted in.
    let (_, at, _) = est.iter().find(|(t, _, _)| *t >= start + 1.0).unwrap();
    let e = at.unwrap();
    eprintln!("offset {off:?}: significant {first} s after it began, estimate 1 s in {e:?}");
    assert!(first < 1.0, "seen {first} s after it began");
    assert!(
        norm(sub(e, off)) < 0.25 * norm(off),
        "estimate {e:?}, true {off:?}"
    );
}
