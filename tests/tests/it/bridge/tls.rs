//! Zenoh TLS and access control between bridges (issue 16; `docs/security.md`, "Zenoh TLS and
//! access control"). The daemon host's bridge runs the example config of the docs
//! (`deploy/zenoh-daemon-host.json5`, the text docs/security.md shows), the other bridges the
//! client config of the docs (`deploy/zenoh-operator.json5`), with only the certificate
//! directory, the endpoint and the key prefix replaced. Certificates are made here (rcgen):
//! one CA; `daemon-host`, `plant-host` and `operator` signed by it; an intruder's `operator`
//! signed by another CA. Four instances on loopback: the daemon's, the plant host's (allowed to
//! steer), the operator's (allowed to read) and the intruder's.

use super::{start_bridge, status_of, wait_synced};
use handeye_tests::{repo_root, Instance};
use rcgen::{
    BasicConstraints, Certificate, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa,
    KeyPair, KeyUsagePurpose,
};
use std::path::Path;
use std::time::{Duration, Instant};

struct Ca {
    cert: Certificate,
    key: KeyPair,
}

fn ca(name: &str) -> Ca {
    let mut p = CertificateParams::new(Vec::<String>::new()).expect("CA params");
    p.distinguished_name.push(DnType::CommonName, name);
    p.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    p.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let key = KeyPair::generate().expect("CA key");
    let cert = p.self_signed(&key).expect("CA certificate");
    Ca { cert, key }
}

/// Writes `<dir>/ca.pem` (the CA that verifies peers) and `<dir>/<cn>.pem`, `<dir>/<cn>.key`:
/// a certificate with common name `cn` for 127.0.0.1 and localhost, signed by `signer`.
fn issue(dir: &Path, trusted: &Ca, signer: &Ca, cn: &str) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("ca.pem"), trusted.cert.pem()).unwrap();
    let mut p = CertificateParams::new(vec!["127.0.0.1".to_string(), "localhost".to_string()])
        .expect("leaf params");
    p.distinguished_name.push(DnType::CommonName, cn);
    p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    p.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    let key = KeyPair::generate().expect("leaf key");
    let cert = p
        .signed_by(&key, &signer.cert, &signer.key)
        .expect("leaf certificate");
    std::fs::write(dir.join(format!("{cn}.pem")), cert.pem()).unwrap();
    std::fs::write(dir.join(format!("{cn}.key")), key.serialize_pem()).unwrap();
}

/// `text` with every `from` replaced, which must occur (so that a changed example breaks this
/// test instead of silently testing something else).
fn replace(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "the example config has no {from:?}");
    text.replace(from, to)
}

/// One of the example Zenoh configs of `deploy/`, for this test: its certificates in `tls`, its
/// endpoint `endpoint`, its key prefix `prefix`.
fn example(file: &str, tls: &Path, endpoint: (&str, &str), prefix: &str) -> String {
    let text = std::fs::read_to_string(repo_root().join("deploy").join(file)).unwrap();
    let text = replace(&text, "/etc/handeye/tls/", &format!("{}/", tls.display()));
    let text = replace(&text, endpoint.0, endpoint.1);
    if text.contains("handeye/arm1") {
        text.replace("handeye/arm1", prefix)
    } else {
        text
    }
}

/// The client side (plant host, operator, intruder): the operator example with `cn`'s files.
fn client_config(tls: &Path, port: u16, cn: &str) -> String {
    let text = example(
        "zenoh-operator.json5",
        tls,
        ("tls/10.0.0.2:7447", &format!("tls/127.0.0.1:{port}")),
        "",
    );
    replace(&text, "/operator.", &format!("/{cn}."))
}

fn start_client(inst: &mut Instance, name: &str, prefix: &str, tls: &Path, port: u16, cn: &str) {
    let zcfg = inst.write(
        &format!("{name}-zenoh.json5"),
        &client_config(tls, port, cn),
    );
    start_bridge(
        inst,
        name,
        &format!(
            "key_prefix = \"{prefix}\"\nconfig_file = \"{}\"",
            zcfg.display()
        ),
        &format!(
            "name = \"{name}\"\nimport_streams = [\"status\"]\n\
             import_services = [\"control\", \"report\"]\nclock_peer = \"daemon-host\"\n\
             query_timeout_ms = 1000"
        ),
    );
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn tls_lets_the_operator_read_but_not_steer_and_keeps_a_stranger_out() {
    let mut daemon_host = Instance::new("tls-daemon");
    let mut plant_host = Instance::new("tls-plant");
    let mut operator = Instance::new("tls-operator");
    let mut intruder = Instance::new("tls-intruder");
    let port = super::free_port();
    let prefix = format!("handeye-it/tls-{}-{port}", std::process::id());

    let good = ca("handeye test CA");
    let other = ca("another CA");
    let tls = daemon_host.dir.join("tls");
    for cn in ["daemon-host", "plant-host", "operator"] {
        issue(&tls, &good, &good, cn);
    }
    // The intruder trusts the right CA (it could verify the daemon host), but its own
    // certificate, named "operator", is signed by another one.
    let tls_x = intruder.dir.join("tls");
    issue(&tls_x, &good, &other, "operator");

    daemon_host.start_daemon("", &[]);
    let zcfg = daemon_host.write(
        "daemon-zenoh.json5",
        &example(
            "zenoh-daemon-host.json5",
            &tls,
            ("tls/0.0.0.0:7447", &format!("tls/127.0.0.1:{port}")),
            &prefix,
        ),
    );
    start_bridge(
        &mut daemon_host,
        "daemon-host",
        &format!(
            "key_prefix = \"{prefix}\"\nconfig_file = \"{}\"",
            zcfg.display()
        ),
        "name = \"daemon-host\"\nexport_streams = [\"commands\", \"status\"]\n\
         import_streams = [\"features\", \"hand_state\", \"ground_truth\"]\n\
         export_services = [\"control\", \"report\"]\nclock_peer = \"plant-host\"",
    );
    start_client(
        &mut plant_host,
        "plant-host",
        &prefix,
        &tls,
        port,
        "plant-host",
    );
    start_client(&mut operator, "operator", &prefix, &tls, port, "operator");

    // Over TLS, each allowed peer measured the daemon host's clock (the ping is allowed to
    // both), and the daemon host the plant host's.
    let guard = Duration::from_secs(60);
    wait_synced(&plant_host, "plant-host", guard);
    wait_synced(&operator, "operator", guard);
    wait_synced(&daemon_host, "daemon-host", guard);

    // The operator reads status and reports.
    let s = operator.wait_status("status through TLS, read-only", guard, |s| {
        s["contract_version"].as_u64().is_some()
    });
    assert!(s["target"].is_null(), "{s}");
    operator.wait_report("the operator's handeyectl report", guard, |r| {
        r["since_start"]["cycles"].as_u64().unwrap_or(0) > 0
    });

    // It may not steer: the target query is denied on the daemon host (its control key is
    // not the operator's), the request gets no answer, and the daemon's target stays unset.
    let t = operator.ctl(&["target", "0", "0", "0.1"]);
    assert!(
        !t.status.success(),
        "the operator set a target: {}",
        stderr(&t)
    );
    let st = operator.ctl(&["stop"]);
    assert!(
        !st.status.success(),
        "the operator stopped the arm: {}",
        stderr(&st)
    );
    let direct = daemon_host.status().expect("status on the daemon host");
    assert!(direct["target"].is_null(), "{direct}");
    // Nor reset the reports (a report request other than a read).
    let reset = operator.ctl(&["report", "--reset"]);
    assert!(
        !reset.status.success(),
        "the operator reset the reports: {}",
        stderr(&reset)
    );
    let b = status_of(&operator, "operator").unwrap();
    assert!(
        b["flows"]["control"]["failed"].as_u64().unwrap() >= 2,
        "the refused requests are counted as failed: {b}"
    );

    // The plant host's certificate allows the whole loop: its target is taken.
    let t = plant_host.ctl(&["target", "0", "0", "0.1"]);
    assert!(t.status.success(), "plant host's target: {}", stderr(&t));
    let direct = daemon_host.status().expect("status on the daemon host");
    assert_eq!(direct["target"], serde_json::json!([0.0, 0.0, 0.1]));

    // A peer whose certificate is not from the CA cannot connect: no clock exchange, no
    // status, while the others keep theirs.
    let zx = intruder.write(
        "intruder-zenoh.json5",
        &client_config(&tls_x, port, "operator"),
    );
    start_bridge(
        &mut intruder,
        "intruder",
        &format!(
            "key_prefix = \"{prefix}\"\nconfig_file = \"{}\"",
            zx.display()
        ),
        "name = \"intruder\"\nimport_streams = [\"status\"]\n\
         import_services = [\"control\", \"report\"]\nclock_peer = \"daemon-host\"",
    );
    let start = Instant::now();
    let mut seen = false;
    while start.elapsed() < Duration::from_secs(5) {
        if let Some(b) = status_of(&intruder, "intruder") {
            seen = true;
            assert_eq!(b["clock"]["synced"], false, "the intruder got through: {b}");
            assert_eq!(b["clock"]["exchanges"], 0, "{b}");
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        seen,
        "the intruder's bridge wrote no status; logs in {}",
        intruder.dir.display()
    );
    assert!(
        intruder.status().is_none(),
        "the intruder read the daemon's status"
    );
    let t = intruder.ctl(&["target", "0.01", "0", "0.1"]);
    assert!(!t.status.success(), "the intruder set a target");
    let direct = daemon_host.status().expect("status on the daemon host");
    assert_eq!(direct["target"], serde_json::json!([0.0, 0.0, 0.1]));
    // The allowed operator still reads.
    assert!(operator.status().is_some());
}
