//! End-to-end check of the `sim-plant` binary over iceoryx2: it publishes features and ground
//! truth, obeys fresh Track commands, brakes to rest when they stop, and exits 0 on SIGTERM.
//! Each run uses its own service prefix and iceoryx2 root so that it cannot disturb others.

use handeye_contract::ipc::{
    self, qos, service, validity, Command, CommandMode, FeatureSample, GroundTruth, IpcSettings,
};
use handeye_contract::process::{Child, Signal};
use std::process::{Command as Process, Stdio};
use std::time::{Duration, Instant};

#[test]
fn serves_features_obeys_commands_and_stops_on_sigterm() {
    let pid = std::process::id();
    let settings = IpcSettings {
        service_prefix: format!("simplant-itest-{pid}/"),
        iceoryx2_prefix: "iox2_".into(),
        iceoryx2_root: format!("/tmp/iox-simplant-itest-{pid}"),
    };
    std::fs::create_dir_all(&settings.iceoryx2_root).unwrap();
    let child = Process::new(env!("CARGO_BIN_EXE_sim-plant"))
        .args(["--prefix", &settings.service_prefix])
        .args(["--iox-root", &settings.iceoryx2_root])
        .args(["--duration", "30"])
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Stopped and reaped on drop, so that a failing test does not leave a plant running.
    let mut child = Child::new("sim-plant", child);

    let node = settings.node("simplant-itest").unwrap();
    let features =
        ipc::open_stream::<FeatureSample>(&node, &settings, service::FEATURES, qos::LATEST_BUFFER)
            .unwrap();
    let truth = ipc::open_stream::<GroundTruth>(
        &node,
        &settings,
        service::GROUND_TRUTH,
        qos::LATEST_BUFFER,
    )
    .unwrap();
    let commands =
        ipc::open_stream::<Command>(&node, &settings, service::COMMANDS, qos::LATEST_BUFFER)
            .unwrap();
    let feature_sub = features
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .unwrap();
    let truth_sub = truth
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .unwrap();
    let command_pub = commands.publisher_builder().create().unwrap();

    // Features arrive, valid, with increasing seq, centred on the default object.
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut seen: Vec<FeatureSample> = Vec::new();
    while seen.len() < 20 {
        assert!(Instant::now() < deadline, "no features from the plant");
        while let Ok(Some(s)) = feature_sub.receive() {
            seen.push(*s);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(seen.windows(2).all(|w| w[1].seq > w[0].seq));
    for s in &seen {
        assert_eq!(s.valid, validity::VALID);
        assert!(
            s.feature[0].abs() < 1e-9 && s.feature[1].abs() < 1e-9,
            "{s:?}"
        );
        assert!((s.feature[2] - 0.1).abs() < 1e-9, "{s:?}");
    }
    let first = ipc::take_newest(&truth_sub).expect("ground truth");
    assert_eq!(first.resting, 1);
    assert_eq!(first.hand_vel, [0.0; 3]);

    // 300 ms of fresh Track commands at about 1 kHz.
    let mut seq = 0;
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(300) {
        seq += 1;
        command_pub
            .send_copy(Command {
                seq,
                accel: [0.5, 0.0, 0.0],
                mode: CommandMode::Track as u32,
                send_time_ns: handeye_contract::clock::monotonic_ns(),
                ..Default::default()
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let moving = ipc::take_newest(&truth_sub).expect("ground truth while tracking");
    assert_eq!(moving.resting, 0, "{moving:?}");
    assert!(moving.hand_vel[0] > 0.05, "{moving:?}");
    assert!(moving.last_command_seq > 0 && moving.last_command_seq <= seq);

    // Commands stop: the watchdog (50 ms) brakes the arm to rest (< 0.2 m/s at 3 m/s²).
    std::thread::sleep(Duration::from_millis(300));
    let _ = ipc::take_newest(&truth_sub);
    std::thread::sleep(Duration::from_millis(30));
    let rest = ipc::take_newest(&truth_sub).expect("ground truth after commands stop");
    assert_eq!(rest.resting, 1, "{rest:?}");
    assert_eq!(rest.hand_vel, [0.0; 3], "{rest:?}");
    assert!(rest.hand_pos[0] > 0.0);

    // SIGTERM: clean exit 0.
    assert!(
        child.signal(Signal::TERM).unwrap(),
        "sim-plant exited before SIGTERM"
    );
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.inner_mut().stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{status:?}: {err}");
    assert!(err.contains("sim-plant: serving on prefix"), "{err}");
    drop((feature_sub, truth_sub, command_pub));
    let _ = std::fs::remove_dir_all(&settings.iceoryx2_root);
}
