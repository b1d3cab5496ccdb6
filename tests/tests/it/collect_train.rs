//! The learning pipeline through the real processes: collect random-motion samples from the
//! plant, train a network on them, and load it in the daemon.

use handeye_contract::process::Child;
use handeye_tests::{bin_dir, Instance};
use std::process::Command;
use std::time::Duration;

#[test]
fn collect_then_train_then_load() {
    let mut inst = Instance::new("collect");
    inst.start_daemon(
        "[collect]\nsample_interval_ms = 10.0\n",
        &["--weights", "none"],
    );
    inst.start_plant("");
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let csv = inst.dir.join("samples.csv");
    let out = inst.ctl(&[
        "collect",
        "--samples",
        "150",
        "--out",
        csv.to_str().unwrap(),
        "--seed",
        "3",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(handeye_train::samples::HEADER));
    assert_eq!(lines.count(), 150);
    let rows = handeye_train::samples::load(&csv).expect("parses");
    // The arm really moved: commanded accelerations and feature velocities vary.
    let spread = |f: &dyn Fn(&handeye_train::samples::Sample) -> f64| {
        let v: Vec<f64> = rows.iter().map(f).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(spread(&|r| r.output[0]) > 0.1, "ax spread");
    assert!(spread(&|r| r.input[3]) > 1e-3, "u spread");
    let s = inst.wait_status("rest after collect", Duration::from_secs(10), |s| {
        s["mode"] == "rest"
    });
    assert_eq!(s["rest_reason"], "collect-done");

    let weights = inst.dir.join("w.json");
    let out = inst.ctl(&[
        "train",
        "--samples",
        csv.to_str().unwrap(),
        "--out",
        weights.to_str().unwrap(),
        "--hidden",
        "8",
        "--iterations",
        "200",
        "--seed",
        "2",
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(bin_dir().join("handeyed"))
        .args(["--weights", weights.to_str().unwrap(), "--check"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("9-8-3"));
}

#[test]
fn collect_interrupted_keeps_whole_rows() {
    let mut inst = Instance::new("collectint");
    inst.start_daemon(
        "[collect]\nsample_interval_ms = 10.0\n",
        &["--weights", "none"],
    );
    inst.start_plant("");
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let csv = inst.dir.join("samples.csv");
    let mut all = vec![
        "--prefix".to_string(),
        inst.prefix.clone(),
        "--iox-root".into(),
        inst.iox_root.display().to_string(),
    ];
    all.extend(
        [
            "collect",
            "--samples",
            "100000",
            "--out",
            csv.to_str().unwrap(),
            "--labels",
            "causal",
        ]
        .map(String::from),
    );
    let child = Command::new(bin_dir().join("handeyectl"))
        .args(&all)
        .spawn()
        .unwrap();
    let mut child = Child::new("handeyectl collect", child);
    inst.wait_status("collecting", Duration::from_secs(30), |s| {
        s["collected"].as_u64().unwrap_or(0) > 20
    });
    child.kill().unwrap();
    let rows = handeye_train::samples::load(&csv).expect("whole rows only");
    assert!(!rows.is_empty());
    // The raw recording reads back too (at most a torn last record).
    let raw = handeye_contract::reclog::read_all(&inst.dir.join("samples.csv.raw"))
        .expect("the raw recording reads back");
    assert!(raw.records.len() > rows.len(), "{}", raw.ending.describe());
    let _ = inst.ctl(&["stop"]);
}

/// Issue 11: a collect run with a noisy, slow, late, jittery, dropping camera keeps its raw
/// stream, labels its samples offline, and `samples relabel` recomputes exactly those labels
/// from the raw file alone.
#[test]
fn noisy_collect_keeps_the_raw_stream_and_relabels_it() {
    use handeye_contract::reclog::{self, Item};
    let mut inst = Instance::new("collectnoisy");
    let noise = 6.25e-4; // 0.5 px at f = 800 px
    let plant_toml = format!(
        "[camera]\nrate_hz = 50.0\nlatency_ms = 15.0\nnoise_std = {noise}\n\
         frame_jitter_ms = 2.0\ndrop_probability = 0.02\nnoise_seed = 4\n"
    );
    inst.start_daemon("", &["--weights", "none"]);
    inst.start_plant(&plant_toml);
    inst.wait_status("plant connected", Duration::from_secs(30), |s| {
        s["plant_connected"] == true
    });
    let csv = inst.dir.join("noisy.csv");
    let out = inst.ctl(&[
        "collect",
        "--samples",
        "150",
        "--out",
        csv.to_str().unwrap(),
        "--seed",
        "5",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(summary.contains("±300 ms"), "{summary}");
    let rows = handeye_train::samples::load(&csv).expect("sample file");
    assert_eq!(rows.len(), 150, "{summary}");

    // The raw stream: the noisy frames (with their lost seq numbers), the collect commands
    // without a gap, and the plant's ground truth.
    let raw = reclog::read_all(&inst.dir.join("noisy.csv.raw")).expect("raw recording");
    assert!(raw.ending.is_clean(), "{}", raw.ending.describe());
    let mut frames = Vec::new();
    let mut commands = Vec::new();
    let mut truth = Vec::new();
    for r in &raw.records {
        match r.item {
            Item::Features(f) => frames.push(f),
            Item::Command(c) => commands.push(c),
            Item::GroundTruth(g) => truth.push(g),
            _ => {}
        }
    }
    let collect = commands.iter().filter(|c| c.mode == 2).count();
    assert!(collect > 150 * 20, "{collect} collect commands");
    assert!(
        commands.windows(2).all(|w| w[1].seq == w[0].seq + 1),
        "no command lost"
    );
    let lost: u64 = frames.windows(2).map(|w| w[1].seq - w[0].seq - 1).sum();
    assert!(lost > 0, "the camera dropped frames");
    assert!(truth.len() as u64 >= frames.len() as u64 + lost - 5);

    // The offline labels remove the noise: the same smoother on the noise-free projection of
    // the ground truth at the same frames gives what the labels would be without noise; the
    // labels' distance from those is what the noise left in them.
    let plant =
        handeye_config::plant::PlantConfig::from_toml_str(&plant_toml, "p", &Default::default())
            .unwrap();
    use handeye_train::relabel::{self as rl, RawCommand, RawFrame};
    let mut noisy = Vec::new();
    let mut clean = Vec::new();
    for f in frames.iter().filter(|f| f.valid == 1) {
        // (A frame received from the stream's history at subscription may lack its truth.)
        let Some(g) = truth.iter().find(|g| g.time_ns == f.capture_time_ns) else {
            continue;
        };
        let s_true = plant
            .camera
            .view(g.hand_pos, g.object_pos, &plant.object)
            .feature();
        let frame = |s| RawFrame {
            time_ns: f.capture_time_ns,
            s,
            valid: true,
        };
        noisy.push(frame(f.feature));
        clean.push(frame(s_true));
    }
    let rc: Vec<RawCommand> = commands
        .iter()
        .map(|c| RawCommand {
            seq: c.seq,
            time_ns: c.send_time_ns,
            accel: c.accel,
            collect: c.mode == 2,
        })
        .collect();
    let times = rl::pick_times(&noisy, &rc, 0.0);
    let p = rl::SmootherParams::default();
    let (ln, lc) = (
        rl::relabel(&noisy, &rc, &times, &p),
        rl::relabel(&clean, &rc, &times, &p),
    );
    assert!(ln.samples.len() > 150 && ln.samples.len() == lc.samples.len());
    let rms = |f: &dyn Fn(usize) -> f64| {
        let n = ln.samples.len();
        ((0..n).map(|i| f(i).powi(2)).sum::<f64>() / n as f64).sqrt()
    };
    let frame_noise = {
        let n = noisy.len();
        ((0..n)
            .map(|i| (noisy[i].s[0] - clean[i].s[0]).powi(2))
            .sum::<f64>()
            / n as f64)
            .sqrt()
    };
    assert!(
        (frame_noise / noise - 1.0).abs() < 0.2,
        "frame noise {frame_noise:e}"
    );
    let s_err = rms(&|i| ln.samples[i].s[0] - lc.samples[i].s[0]);
    let dv_err = rms(&|i| ln.samples[i].dv[0] - lc.samples[i].dv[0]);
    // A causal second difference at 50 Hz carries σ·√6/Δt² = 3.8 /s² of noise.
    let causal = noise * 6f64.sqrt() / (0.02 * 0.02);
    eprintln!(
        "noisy collect: frame noise {frame_noise:.3e}; noise left in the labels: s {s_err:.3e}, \
         ΔV {dv_err:.3e} /s² (a causal second difference: {causal:.3e} /s²)"
    );
    assert!(s_err < 0.5 * frame_noise, "feature label noise {s_err:e}");
    assert!(
        dv_err < 0.02 * causal,
        "ΔV label noise {dv_err:e} (causal {causal:e})"
    );
    // The commands are the same in both: so is the acceleration label.
    assert!(ln
        .samples
        .iter()
        .zip(&lc.samples)
        .all(|(a, b)| a.accel == b.accel));

    // Relabelling the raw file at every frame reproduces every collected row bit for bit.
    let again = inst.dir.join("again.csv");
    let out = inst.ctl(&[
        "samples",
        "relabel",
        inst.dir.join("noisy.csv.raw").to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
        "--interval-ms",
        "0",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let all: std::collections::HashSet<String> = std::fs::read_to_string(&again)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(all.len() > 150);
    for line in text.lines() {
        assert!(all.contains(line), "not reproduced by relabel: {line}");
    }
}

#[test]
fn retraining_on_the_committed_samples_reaches_the_committed_validation_error() {
    let inst = Instance::new("retrain");
    let root = handeye_tests::repo_root();
    let committed = handeye_control::network::Mlp::load(&root.join("config/weights/default.json"))
        .expect("committed weights");
    let info = committed.training.clone();
    assert_eq!(
        (info.samples, info.iterations, committed.hidden()),
        (3061, 20000, 40)
    );
    let out_path = inst.dir.join("retrained.json");
    let out = inst.ctl(&[
        "train",
        "--samples",
        root.join("config/weights/default-samples.csv")
            .to_str()
            .unwrap(),
        "--out",
        out_path.to_str().unwrap(),
        "--hidden",
        "40",
        "--iterations",
        "20000",
        "--seed",
        &info.seed.to_string(),
        // The committed network is the paper's unregularised fit (no `weight_decay` recorded
        // = 0), not the trainer's default.
        "--weight-decay",
        &info.weight_decay.to_string(),
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let again = handeye_control::network::Mlp::load(&out_path)
        .unwrap()
        .training;
    // Same data, sizes and seed: the validation error is the committed one (to 25 %; it is
    // bit-identical on the machine that produced the file).
    assert!(
        again.validation_mse <= info.validation_mse * 1.25,
        "retrained validation MSE {} vs committed {}",
        again.validation_mse,
        info.validation_mse
    );
    assert!(again.validation_mse >= info.validation_mse * 0.75);
}
