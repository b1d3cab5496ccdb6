//! Several arms from one operator host (issue 16; `docs/operations.md` §9.2, "Several arms from
//! one operator host"): two daemons, each on its own instance (its own host) with its own
//! bridge and Zenoh key prefix, and one operator instance (one iceoryx2 root) running one
//! bridge per arm, each under its own service prefix. `handeyectl` on the operator host reaches
//! each daemon by its prefix alone.

use super::{free_port, start_bridge, wait_synced};
use handeye_tests::Instance;
use std::time::Duration;

#[test]
fn one_operator_host_steers_two_daemons_each_by_its_prefix() {
    // The operator host: one iceoryx2 root, a service prefix per arm.
    let mut op1 = Instance::new("arms-op-arm1");
    let mut op2 = Instance::new("arms-op-arm2");
    op2.iox_root = op1.iox_root.clone();
    assert_ne!(op1.prefix, op2.prefix);
    let mut hosts = [Instance::new("arms-arm1"), Instance::new("arms-arm2")];
    let targets = [[0.0, 0.0, 0.1], [0.01, 0.005, 0.11]];
    let guard = Duration::from_secs(60);

    for (i, (host, op)) in hosts.iter_mut().zip([&mut op1, &mut op2]).enumerate() {
        let arm = format!("arm{}", i + 1);
        let port = free_port();
        let key_prefix = format!("handeye-it/arms-{}-{port}/{arm}", std::process::id());
        host.start_daemon("", &[]);
        start_bridge(
            host,
            "bridge",
            &format!("key_prefix = \"{key_prefix}\"\nlisten = [\"tcp/127.0.0.1:{port}\"]"),
            &format!(
                "name = \"{arm}-daemon\"\nexport_streams = [\"commands\", \"status\"]\n\
                 import_streams = [\"features\", \"hand_state\", \"ground_truth\"]\n\
                 export_services = [\"control\", \"report\"]"
            ),
        );
        start_bridge(
            op,
            &format!("operator-{arm}"),
            &format!("key_prefix = \"{key_prefix}\"\nconnect = [\"tcp/127.0.0.1:{port}\"]"),
            &format!(
                "name = \"operator-{arm}\"\nimport_streams = [\"status\"]\n\
                 import_services = [\"control\", \"report\"]"
            ),
        );
    }
    wait_synced(&op1, "operator-arm1", guard);
    wait_synced(&op2, "operator-arm2", guard);

    // Each daemon answers under its own prefix on the operator host...
    for op in [&op1, &op2] {
        let s = op.wait_status("status through the arm's bridge", guard, |s| {
            s["contract_version"].as_u64().is_some()
        });
        assert!(s["target"].is_null(), "{s}");
    }
    // ...and takes its own target, not the other's.
    for (op, t) in [&op1, &op2].into_iter().zip(targets) {
        let args: Vec<String> = t.iter().map(|v| v.to_string()).collect();
        let mut cmd = vec!["target"];
        cmd.extend(args.iter().map(String::as_str));
        let out = op.ctl(&cmd);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    for ((host, op), t) in hosts.iter().zip([&op1, &op2]).zip(targets) {
        let direct = host.status().expect("status on the arm's own host");
        assert_eq!(direct["target"], serde_json::json!(t), "{direct}");
        let remote = op.status().expect("status on the operator host");
        assert_eq!(remote["target"], serde_json::json!(t), "{remote}");
        assert!(remote["cycles"].is_u64(), "{remote}");
        // A report through each arm's bridge, once its first interval is complete.
        op.wait_report("a report through the arm's bridge", guard, |r| {
            r["since_start"]["cycles"].as_u64().unwrap_or(0) > 0
        });
    }
    // The same command under the wrong prefix reaches nothing.
    let mut stray = Instance::new("arms-op-none");
    stray.iox_root = op1.iox_root.clone();
    assert!(
        stray.status().is_none(),
        "a daemon answered under an unused prefix"
    );
}
