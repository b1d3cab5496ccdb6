//! The selector on a mock clock: a simulated arm whose realised acceleration differs from the
//! command (a gain error), a daemon-side dead reckoning of the commands, and hand states
//! published with a delay.

use super::*;
use crate::hand::HandCycle;
use handeye_contract::ipc::hand_reject;

const MS: u64 = 1_000_000;
const DT: f64 = 1e-3;

fn params() -> HandParams {
    HandParams {
        enabled: true,
        gate: HandGateParams {
            max_age_ns: 20 * MS,
            max_speed: 1.0,
            future_tolerance_ns: MS,
        },
        crossfade_ns: 50 * MS,
        drift_window_ns: 1000 * MS,
        drift_limit: 0.005,
        drift_hold_ns: 500 * MS,
        stop_collect_on_drift: true,
        max_accel: 2.0,
        input_capacity: 256,
    }
}

/// The loop around the selector: commands `a(t)`, the true arm realises `gain · a`, the arm's
/// state is published `delay` after it is measured, every `every` cycles while `publishing(k)`.
struct Rig {
    src: HandSource,
    now: u64,
    vel: V3,
    pos: V3,
    true_vel: V3,
    true_pos: V3,
    /// (measured at, vel, pos), published later.
    queue: Vec<(u64, V3, V3)>,
    seq: u64,
    cmd: V3,
}

impl Rig {
    fn new(p: HandParams) -> Self {
        Self {
            src: HandSource::new(p),
            now: 1_000_000 * MS,
            vel: [0.0; 3],
            pos: [0.0; 3],
            true_vel: [0.0; 3],
            true_pos: [0.0; 3],
            queue: Vec::new(),
            seq: 0,
            cmd: [0.0; 3],
        }
    }

    /// One cycle: the previous command acts for DT, then the selector runs. Returns the velocity
    /// in use.
    fn step(&mut self, gain: f64, delay: u64, publish: bool) -> V3 {
        let prev = self.now;
        self.now += MS;
        self.true_pos = add(self.true_pos, scale(self.true_vel, DT));
        self.true_vel = add(self.true_vel, scale(self.cmd, gain * DT));
        if publish {
            self.queue.push((self.now, self.true_vel, self.true_pos));
        }
        // Publish the states measured at least `delay` ago; the subscriber keeps the newest.
        let mut newest = None;
        while self.queue.first().is_some_and(|q| q.0 + delay <= self.now) {
            newest = Some(self.queue.remove(0));
        }
        if let Some((t, v, q)) = newest {
            self.seq += 1;
            self.src.offer(&HandState {
                seq: self.seq,
                vel_time_ns: t,
                pos_time_ns: t,
                vel: v,
                pos: q,
                valid: hand_valid::VELOCITY | hand_valid::POSITION,
                reserved: 0,
            });
        }
        let before = self.vel;
        let dr = add(self.vel, scale(self.cmd, DT));
        let est = self.src.update(&HandCycle {
            now_ns: self.now,
            prev_ns: prev,
            before,
            dr_vel: dr,
            pos_now: self.pos,
            resting: false,
            dt: DT,
        });
        self.vel = est.vel;
        self.pos = est.pos.unwrap_or(add(self.pos, scale(self.vel, DT)));
        self.vel
    }
}

fn command(k: u64) -> V3 {
    let t = k as f64 * DT;
    [(6.0 * t).sin(), (4.0 * t).cos() * 0.5, 0.2]
}

#[test]
fn disabled_is_dead_reckoning_bit_for_bit() {
    let mut p = params();
    p.enabled = false;
    let mut r = Rig::new(p);
    for k in 0..2000 {
        r.cmd = command(k);
        let expected = add(r.vel, scale(r.cmd, DT));
        assert_eq!(r.step(1.1, 5 * MS, true), expected);
    }
    let mut st = Status::default();
    r.src.status_into(&mut st);
    assert_eq!(st.hand_source, hand_source::DEAD_RECKONING);
    assert_eq!(st.hand_states, 0);
    assert_eq!(st.hand_state_age_us, u64::MAX);
}

#[test]
fn measured_velocity_follows_the_arm_despite_delay_and_gain_error() {
    let mut r = Rig::new(params());
    let mut worst: f64 = 0.0;
    for k in 0..3000 {
        r.cmd = command(k);
        let v = r.step(1.1, 8 * MS, true);
        if k > 200 {
            // Latency compensated with the commands: the error left is the gain error over the
            // 8 ms delay only.
            worst = worst.max(norm(sub(v, r.true_vel)));
        }
    }
    assert_eq!(r.src.source(), hand_source::MEASURED);
    // |a| ≤ 1.2 m/s², 10 % gain error over 8 ms: ≤ 1e-3 m/s.
    assert!(worst < 1.0e-3, "worst velocity error {worst}");
    // The measured displacement is the arm's (the origin is the dead-reckoned one).
    let mut st = Status::default();
    r.src.status_into(&mut st);
    assert!(st.hand_state_age_us >= 8000 && st.hand_state_age_us < 10_000);
    // Dead reckoning with a 10 % gain error drifts by 10 % of the velocity change over a window.
    assert!(st.dr_drift > 0.01, "drift {}", st.dr_drift);
    assert_ne!(st.drift_flags & drift_flags::DRIFTING, 0);
}

#[test]
fn dead_reckoning_drifts_where_the_measurement_does_not() {
    let mut dr = Rig::new(params());
    let mut meas = Rig::new(params());
    for k in 0..3000 {
        dr.cmd = command(k);
        meas.cmd = command(k);
        dr.step(1.1, 8 * MS, false);
        meas.step(1.1, 8 * MS, true);
    }
    let e_dr = norm(sub(dr.vel, dr.true_vel));
    let e_meas = norm(sub(meas.vel, meas.true_vel));
    assert!(
        e_dr > 20.0 * e_meas,
        "dead reckoning {e_dr}, measured {e_meas}"
    );
}

#[test]
fn switching_source_makes_no_jump() {
    let mut r = Rig::new(params());
    // Dead reckoning first, with a gain error: it drifts away from the arm.
    let mut last = [0.0; 3];
    let mut max_step: f64 = 0.0;
    let mut fade_steps = 0;
    for k in 0..4000u64 {
        r.cmd = command(k);
        let publishing = (1000..2500).contains(&k);
        let v = r.step(1.3, 5 * MS, publishing);
        let free_step = norm(r.cmd) * DT;
        if k > 0 {
            max_step = max_step.max(norm(sub(v, last)) - free_step);
        }
        if r.src.source() == hand_source::BLENDING {
            fade_steps += 1;
        }
        last = v;
    }
    // The difference at the switch was 0.3 · ∫a over a second: the fade takes it in 50 steps.
    assert!(
        (49..=51).contains(&fade_steps),
        "{fade_steps} blending cycles"
    );
    // Each cycle's change beyond what the command explains is a 50th of the difference or
    // less (no jump), and nothing at all when the measurement stops (continuation).
    assert!(max_step < 0.01, "largest extra step {max_step}");
    assert_eq!(r.src.source(), hand_source::DEAD_RECKONING);
}

#[test]
fn stopping_continues_from_the_last_measured_estimate() {
    let mut r = Rig::new(params());
    for k in 0..1000 {
        r.cmd = command(k);
        r.step(1.2, 5 * MS, true);
    }
    assert_eq!(r.src.source(), hand_source::MEASURED);
    let before = r.vel;
    r.cmd = [0.0; 3];
    // The last state published arrives, then none: fresh for max_age, then dead reckoning
    // continues from it (with a zero command: unchanged).
    for _ in 0..30 {
        r.step(1.2, 5 * MS, false);
    }
    assert_eq!(r.src.source(), hand_source::DEAD_RECKONING);
    assert!(
        norm(sub(r.vel, before)) < 1e-3,
        "{:?} vs {:?}",
        r.vel,
        before
    );
    assert!(norm(sub(r.vel, r.true_vel)) < 1e-3);
}

#[test]
fn rejected_states_are_counted_and_leave_dead_reckoning_in_force() {
    let mut src = HandSource::new(params());
    let now = 1000 * MS;
    let good = HandState {
        seq: 1,
        vel_time_ns: now,
        pos_time_ns: now,
        vel: [0.1, 0.0, 0.0],
        pos: [0.0; 3],
        valid: hand_valid::VELOCITY,
        reserved: 0,
    };
    let bad = [
        HandState {
            vel: [f64::NAN, 0.0, 0.0],
            ..good
        },
        HandState {
            vel_time_ns: now + 5 * MS,
            ..good
        },
        HandState {
            vel_time_ns: now - 30 * MS,
            ..good
        },
        HandState {
            vel: [5.0, 0.0, 0.0],
            ..good
        },
    ];
    let dr = [0.2, 0.0, 0.0];
    for (i, h) in bad.iter().enumerate() {
        src.offer(h);
        let t = now + i as u64 * MS;
        let e = src.update(&HandCycle {
            now_ns: t,
            prev_ns: t - MS,
            before: dr,
            dr_vel: dr,
            pos_now: [0.0; 3],
            resting: false,
            dt: DT,
        });
        assert_eq!(e.vel, dr, "{h:?} was used");
        assert_eq!(src.source(), hand_source::DEAD_RECKONING);
    }
    let r = src.rejections();
    assert_eq!(r[hand_reject::NON_FINITE], 1);
    assert_eq!(r[hand_reject::FUTURE], 1);
    assert_eq!(r[hand_reject::OLD], 1);
    assert_eq!(r[hand_reject::OVER_LIMIT], 1);
    // A good one is used, then its repeat is out of order.
    let t = now + 4 * MS;
    src.offer(&HandState {
        vel_time_ns: t,
        ..good
    });
    src.update(&HandCycle {
        now_ns: t,
        prev_ns: t - MS,
        before: dr,
        dr_vel: dr,
        pos_now: [0.0; 3],
        resting: false,
        dt: DT,
    });
    assert_eq!(src.source(), hand_source::BLENDING);
    src.offer(&HandState {
        vel_time_ns: t,
        ..good
    });
    src.update(&HandCycle {
        now_ns: t + MS,
        prev_ns: t,
        before: dr,
        dr_vel: dr,
        pos_now: [0.0; 3],
        resting: false,
        dt: DT,
    });
    assert_eq!(src.rejections()[hand_reject::OUT_OF_ORDER], 1);
}

#[test]
fn at_rest_the_measurement_is_braked_not_replayed() {
    let mut src = HandSource::new(params());
    let mut now = 1000 * MS;
    let mut v = [0.3, 0.0, 0.0];
    // Resting for a while: the estimate brakes at max_accel.
    for _ in 0..5 {
        let b = v;
        v = brake(v, 2.0 * DT);
        src.update(&HandCycle {
            now_ns: now + MS,
            prev_ns: now,
            before: b,
            dr_vel: v,
            pos_now: [0.0; 3],
            resting: true,
            dt: DT,
        });
        now += MS;
    }
    // The plant braked harder: it reports 0.1 m/s measured 4 ms ago.
    src.offer(&HandState {
        seq: 1,
        vel_time_ns: now - 4 * MS,
        pos_time_ns: 0,
        vel: [0.1, 0.0, 0.0],
        pos: [0.0; 3],
        valid: hand_valid::VELOCITY,
        reserved: 0,
    });
    let b = v;
    v = brake(v, 2.0 * DT);
    let e = src.update(&HandCycle {
        now_ns: now + MS,
        prev_ns: now,
        before: b,
        dr_vel: v,
        pos_now: [0.0; 3],
        resting: true,
        dt: DT,
    });
    // Blending starts at weight 0: the estimate in use is still the dead-reckoned one; the
    // measured one brought forward is 0.1 − 2 · 0.005 = 0.09.
    assert_eq!(e.vel, v);
    let mut t = now + MS;
    let mut last = e.vel;
    for _ in 0..60 {
        let b = last;
        let dr = brake(last, 2.0 * DT);
        // Fresh state every cycle from here on, 4 ms old.
        src.offer(&HandState {
            seq: (t / MS),
            vel_time_ns: t - 4 * MS,
            pos_time_ns: 0,
            vel: brake(
                [0.1, 0.0, 0.0],
                2.0 * (t - 4 * MS - (now - 4 * MS)) as f64 * 1e-9,
            ),
            pos: [0.0; 3],
            valid: hand_valid::VELOCITY,
            reserved: 0,
        });
        last = src
            .update(&HandCycle {
                now_ns: t + MS,
                prev_ns: t,
                before: b,
                dr_vel: dr,
                pos_now: [0.0; 3],
                resting: true,
                dt: DT,
            })
            .vel;
        t += MS;
    }
    assert_eq!(src.source(), hand_source::MEASURED);
    assert_eq!(last, [0.0; 3], "braked to rest like the plant");
}
