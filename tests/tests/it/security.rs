//! Security (issue 5, item 10; threat model in `docs/security.md`): what the handeye processes
//! leave in shared memory is owner-only except iceoryx2's global management segment, every
//! field of a client request is validated over the wire, and a malicious plant publishing
//! garbage features cannot make the daemon command anything but rest or limited motion.

use crate::faults_loop::{Rig, MOVING};
use handeye_contract::ipc::{
    self, qos, result, service, validity, Command, CommandMode, FeatureSample, Mode, Request,
    RequestKind,
};
use handeye_contract::vec3::{is_finite, norm};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::time::{Duration, Instant};

#[test]
fn shared_memory_and_files_are_owner_only_except_the_global_management_segment() {
    let mut rig = Rig::new("perms");
    rig.daemon("[collect]\nsample_interval_ms = 10.0\n");
    rig.plant(MOVING);
    rig.wait("plant connected", Duration::from_secs(30), |s| {
        s.plant_connected == 1
    });
    rig.set_target([0.0, 0.0, 0.1]);
    rig.wait("tracking", Duration::from_secs(60), |s| {
        s.mode == Mode::Track as u32
    });
    let me = rustix::process::geteuid().as_raw();
    let files = rig.iox_files();
    let (mut segments, mut global) = (0, 0);
    let mut bad = Vec::new();
    for f in &files {
        let Ok(m) = std::fs::metadata(f) else {
            continue; // removed meanwhile
        };
        let mode = m.permissions().mode() & 0o777;
        let name = f.file_name().unwrap_or_default().to_string_lossy();
        if m.uid() != me {
            bad.push(format!("{} owned by uid {}", f.display(), m.uid()));
        }
        if m.is_dir() {
            // Nobody but the owner may add or remove entries; others may not even look.
            if mode & 0o022 != 0 || mode & 0o007 != 0 {
                bad.push(format!("{} directory mode {mode:o}", f.display()));
            }
        } else if name.ends_with(".global_mgmt") {
            global += 1;
        } else {
            if f.starts_with("/dev/shm") {
                segments += 1;
            }
            if mode & 0o077 != 0 {
                bad.push(format!("{} mode {mode:o}", f.display()));
            }
        }
    }
    assert!(bad.is_empty(), "accessible to other users: {bad:#?}");
    assert!(segments > 0, "no shared-memory segments found: {files:?}");
    assert_eq!(
        global, 1,
        "the one exception, iceoryx2's global management segment"
    );
}

#[test]
fn every_request_field_is_validated_over_the_wire() {
    let mut rig = Rig::new("reqfields");
    rig.daemon("[collect]\nmax_samples = 1000\n");
    let before = rig.wait("daemon up", Duration::from_secs(30), |_| true);
    let cfg =
        handeye_config::daemon::DaemonConfig::load(None, &handeye_config::IpcOverrides::default())
            .unwrap();
    let target = |t: [f64; 3]| Request {
        kind: RequestKind::SetTarget as u32,
        target: t,
        ..Default::default()
    };
    let collect = |count: u64| Request {
        kind: RequestKind::Collect as u32,
        count,
        ..Default::default()
    };
    let mut cases = vec![
        // Kind 4 (`ResetAdaptation`, contract 7) from a daemon whose mapping does not adapt.
        (
            Request {
                kind: 4,
                ..Default::default()
            },
            result::NOT_ADAPTIVE,
        ),
        (
            Request {
                kind: 5,
                ..Default::default()
            },
            result::UNKNOWN_REQUEST,
        ),
        (
            Request {
                kind: u32::MAX,
                target: [0.0, 0.0, 0.1],
                ..Default::default()
            },
            result::UNKNOWN_REQUEST,
        ),
        (collect(0), result::BAD_COUNT),
        (collect(1001), result::BAD_COUNT),
        (collect(u64::MAX), result::BAD_COUNT),
    ];
    for i in 0..3 {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut t = [0.0, 0.0, 0.1];
            t[i] = bad;
            cases.push((target(t), result::TARGET_NOT_FINITE));
        }
        for bad in [
            cfg.target_min[i] - 1e-6,
            cfg.target_max[i] + 1e-6,
            1e300,
            -1e300,
        ] {
            let mut t = [0.0, 0.0, 0.1];
            t[i] = bad;
            cases.push((target(t), result::TARGET_OUT_OF_RANGE));
        }
    }
    for (req, code) in &cases {
        let r = rig.request(*req).expect("the daemon answers");
        assert_eq!(r.result, *code, "{req:?}");
    }
    // Nothing was set or started, and the loop ran on.
    let after = rig.next_status(Duration::from_secs(5)).expect("status");
    assert_eq!(after.target_set, 0);
    assert_eq!(after.mode, Mode::Rest as u32);
    assert!(after.cycles > before.cycles);
    // Unused fields and `reserved` are ignored: a well-formed request with garbage there is fine.
    let r = rig
        .request(Request {
            reserved: 0xdead_beef,
            count: 0,
            seed: u64::MAX,
            ..target([0.0, 0.0, 0.1])
        })
        .expect("answer");
    assert_eq!(r.result, result::OK);
    rig.wait("target set", Duration::from_secs(10), |s| s.target_set == 1);
}

/// A plant publishing corrupt frames with a target set: the daemon rejects and counts them, and
/// every command it sends meanwhile is finite and at rest; with good frames interleaved it tracks
/// with every command within `limits.max_accel`.
#[test]
fn a_malicious_plant_cannot_make_the_daemon_command_motion() {
    let mut rig = Rig::new("evilplant");
    rig.daemon("");
    rig.wait("daemon up", Duration::from_secs(30), |_| true);
    rig.set_target([0.0, 0.0, 0.1]);
    let node = rig.settings.node("it_evil_plant").expect("node");
    let features = ipc::open_stream::<FeatureSample>(
        &node,
        &rig.settings,
        service::FEATURES,
        qos::LATEST_BUFFER,
    )
    .expect("features")
    .publisher_builder()
    .create()
    .expect("publisher");
    let commands =
        ipc::open_stream::<Command>(&node, &rig.settings, service::COMMANDS, qos::LATEST_BUFFER)
            .expect("commands")
            .subscriber_builder()
            .buffer_size(qos::LATEST_BUFFER)
            .create()
            .expect("subscriber");
    let now = handeye_contract::clock::monotonic_ns;
    let garbage = |k: u64| -> FeatureSample {
        let mut f = FeatureSample {
            seq: 1_000 + k,
            capture_time_ns: now(),
            feature: [0.0, 0.0, 0.1],
            valid: validity::VALID,
            link_latency_ns: 0,
        };
        match k % 7 {
            0 => f.feature[0] = f64::NAN,
            1 => f.feature[1] = f64::INFINITY,
            2 => f.feature[2] = 1e300,
            3 => f.feature[2] = -0.1,
            4 => f.capture_time_ns += 10_000_000_000, // from the future
            5 => f.feature[0] = 1e6,
            _ => {
                f.seq = 1; // reordered
                f.feature = [f64::NAN; 3];
            }
        }
        f
    };
    let mut seen = 0u64;
    let mut check = |phase: &str, expect_rest: bool| {
        while let Ok(Some(c)) = commands.receive() {
            seen += 1;
            assert!(is_finite(c.accel), "{phase}: non-finite command {c:?}");
            assert!(norm(c.accel) <= 2.0, "{phase}: command beyond limits {c:?}");
            if expect_rest {
                assert_eq!(c.mode, CommandMode::Rest as u32, "{phase}: {c:?}");
                assert_eq!(c.accel, [0.0; 3], "{phase}: {c:?}");
            }
        }
    };
    // Phase 1: garbage only, 1 kHz for about a second.
    let start = Instant::now();
    let mut k = 0;
    while start.elapsed() < Duration::from_secs(1) {
        features.send_copy(garbage(k)).expect("send");
        k += 1;
        check("garbage only", true);
        std::thread::sleep(Duration::from_millis(1));
    }
    let s = rig.next_status(Duration::from_secs(5)).expect("status");
    assert!(s.rejected_features > 0, "{s:?}");
    assert_eq!(s.mode, Mode::Rest as u32);
    assert_eq!(s.faults, 0);
    // Phase 2: good frames of a feature that moves, garbage in between.
    let mut seq = 2_000_000;
    let start = Instant::now();
    let mut tracked = false;
    while start.elapsed() < Duration::from_secs(3) {
        seq += 1;
        let t = start.elapsed().as_secs_f64();
        features
            .send_copy(FeatureSample {
                seq,
                capture_time_ns: now(),
                feature: [0.05 * t.sin(), 0.03, 0.1],
                valid: validity::VALID,
                link_latency_ns: 0,
            })
            .expect("send");
        std::thread::sleep(Duration::from_millis(5));
        let mut g = garbage(k);
        k += 1;
        if g.seq != 1 {
            g.seq = seq + 1; // so that the gate has to look at the content
        }
        features.send_copy(g).expect("send");
        std::thread::sleep(Duration::from_millis(5));
        check("mixed", false);
        tracked |= rig
            .next_status(Duration::from_millis(1))
            .is_some_and(|s| s.mode == Mode::Track as u32);
    }
    assert!(tracked, "the daemon tracked the good frames");
    assert!(seen > 500, "commands observed: {seen}");
}
