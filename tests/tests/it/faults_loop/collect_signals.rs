//! SIGTERM and SIGKILL during `collect`: every sample up to the last complete row is kept
//! (issue 5, item 9), and with offline labels (issue 11) what was recorded is labelled.

use super::*;

/// SIGTERM, then SIGKILL, to `handeyectl collect` and to the daemon during a collect run: the
/// file keeps every sample up to the last complete row, never a torn one. With the daemon's
/// causal labels rows stream into the file; with offline labels a client stopped by SIGTERM
/// labels the run recorded so far (the first and last 300 ms of it get no label).
#[test]
fn signals_during_collect_keep_whole_rows() {
    for (victim, sig, labels, before) in [
        ("client", Signal::TERM, "causal", 20),
        ("daemon", Signal::TERM, "causal", 20),
        ("daemon", Signal::KILL, "causal", 20),
        ("client", Signal::TERM, "smoothed", 150),
    ] {
        let mut inst = Instance::new("collectsig");
        let daemon = inst.start_daemon(
            "[collect]\nsample_interval_ms = 10.0\n",
            &["--weights", "none"],
        );
        inst.start_plant("");
        inst.wait_status("plant connected", Duration::from_secs(30), |s| {
            s["plant_connected"] == true
        });
        let csv = inst.dir.join("samples.csv");
        let mut args = vec![
            "--prefix".to_string(),
            inst.prefix.clone(),
            "--iox-root".into(),
            inst.iox_root.display().to_string(),
        ];
        args.extend(
            [
                "collect",
                "--samples",
                "100000",
                "--out",
                csv.to_str().unwrap(),
                "--labels",
                labels,
            ]
            .map(String::from),
        );
        let child = Command::new(bin_dir().join("handeyectl"))
            .args(&args)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut child = process::Child::new("handeyectl collect", child);
        inst.wait_status("collecting", Duration::from_secs(30), |s| {
            s["collected"].as_u64().unwrap_or(0) > before
        });
        if victim == "client" {
            assert!(
                child.signal(sig).unwrap(),
                "the client exited before {sig:?}"
            );
        } else {
            inst.signal(daemon, sig);
        }
        // The client exits by itself: on its signal, or when the daemon's stream ends.
        let start = Instant::now();
        let status = loop {
            if let Some(st) = child.try_wait().unwrap() {
                break st;
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "hang guard: collect client still running after {sig:?} to the {victim}"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        let text = std::fs::read_to_string(&csv).unwrap();
        assert!(text.ends_with('\n'), "{victim}/{sig:?}: torn last row");
        let rows = handeye_train::samples::load(&csv)
            .unwrap_or_else(|e| panic!("{victim}/{sig:?}: whole rows only: {e}"));
        assert!(
            rows.len() > 20,
            "{victim}/{sig:?}/{labels}: {} rows kept",
            rows.len()
        );
        assert_eq!(rows.len(), text.lines().count() - 1);
        // The raw recording reads back whatever stopped the run.
        let raw = handeye_contract::reclog::read_all(&inst.dir.join("samples.csv.raw"))
            .unwrap_or_else(|e| panic!("{victim}/{sig:?}/{labels}: raw recording: {e}"));
        assert!(raw.records.len() > rows.len());
        let _ = status;
        if victim == "client" {
            // The client told the daemon to stop: the arm rests.
            inst.wait_status(
                "rest after interrupted collect",
                Duration::from_secs(20),
                |s| s["mode"] == "rest",
            );
        }
    }
}
