//! Issue 12's collect box, in process on a mock clock: the real controller with the daemon's
//! default config, collecting against an arm that does not follow the commands exactly (a
//! +10 % gain error on the realised acceleration, braking at 3 m/s² where the daemon assumes
//! 2), a static object, 100 Hz frames with a 300 ms gap every 5 s, and a hand state published at
//! 500 Hz, 2 ms old on arrival. With the hand state the box holds on the real hand; without it, dead reckoning
//! drifts and the real hand leaves the box.

use handeye_config::daemon::DaemonConfig;
use handeye_config::IpcOverrides;
use handeye_contract::ipc::{
    hand_source, hand_valid, validity, CommandMode, FeatureSample, HandState,
};
use handeye_contract::vec3::{add, norm, scale, V3};
use handeye_control::controller::{Controller, ControllerParams};
use handeye_control::mapping::Mapping;

const MS: u64 = 1_000_000;

/// Runs `secs` of collection; returns the largest |true position| per axis reached, relative
/// to the start, and the cycles spent on the measured velocity.
fn collect(secs: u64, publish: bool) -> (V3, u64) {
    let cfg = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    let mut ctl = Controller::<Mapping>::new(ControllerParams::from(&cfg), None);
    let (mut pos, mut vel) = ([0.0; 3], [0.0; 3]);
    let mut now = 1_000_000 * MS;
    let (mut frame_seq, mut hand_seq) = (0, 0);
    let mut far = [0.0f64; 3];
    let mut measured = 0;
    // (measured at, pos, vel), delivered 2 ms later.
    let mut queue: Vec<(u64, V3, V3)> = Vec::new();
    let mut cmd = ([0.0; 3], CommandMode::Rest);
    ctl.start_collect(1_000_000, 4);
    for k in 0..secs * 1000 {
        // The arm over the last millisecond.
        let a = match cmd.1 {
            CommandMode::Rest => {
                let n = norm(vel);
                if n <= 3.0e-3 {
                    scale(vel, -1e3)
                } else {
                    scale(vel, -3.0 / n)
                }
            }
            _ => scale(cmd.0, 1.1),
        };
        vel = add(vel, scale(a, 1e-3));
        pos = add(pos, scale(vel, 1e-3));
        now += MS;
        for i in 0..3 {
            far[i] = far[i].max(pos[i].abs());
        }
        if publish && k % 2 == 0 {
            queue.push((now, pos, vel));
        }
        if let Some(&(t, q, v)) = queue.first().filter(|s| s.0 + 2 * MS <= now) {
            queue.remove(0);
            hand_seq += 1;
            ctl.hand_state(&HandState {
                seq: hand_seq,
                vel_time_ns: t,
                pos_time_ns: t,
                vel: v,
                pos: q,
                valid: hand_valid::VELOCITY | hand_valid::POSITION,
                reserved: 0,
            });
        }
        // A 300 ms gap in the frames every 5 s (beyond the freshness limit: the daemon rests), the
        // arm brakes harder than
        // assumed (issue 12 first report).
        let gap = (2000..2300).contains(&(k % 5000));
        let frame = (k % 10 == 0 && !gap).then(|| {
            frame_seq += 1;
            FeatureSample {
                seq: frame_seq,
                capture_time_ns: now,
                feature: [0.0, 0.0, 0.1],
                valid: validity::VALID,
                link_latency_ns: 0,
            }
        });
        let out = ctl.tick(now, frame.as_ref());
        cmd = (out.accel, out.mode);
        if ctl.status().hand_source == hand_source::MEASURED {
            measured += 1;
        }
    }
    assert!(ctl.collecting(), "the run went on: {:?}", ctl.status());
    (far, measured)
}

#[test]
fn with_the_hand_state_the_collect_box_holds_on_an_arm_that_does_not_follow_the_commands() {
    let cfg = DaemonConfig::load(None, &IpcOverrides::default()).unwrap();
    let h = cfg.collect.half_extent;
    let (with, measured) = collect(60, true);
    let (without, _) = collect(60, false);
    eprintln!(
        "60 s collect, half extent {h} m: with hand state |pos| ≤ {with:?}, without {without:?}"
    );
    assert!(
        measured > 59_000,
        "{measured} cycles on the measured velocity"
    );
    assert!(
        with.iter().all(|&x| x <= 1.05 * h),
        "with the hand state the hand left the box: {with:?}"
    );
    assert!(
        without.iter().any(|&x| x > 1.05 * h),
        "the arm's errors are large enough to matter: without hand state {without:?}"
    );
}
