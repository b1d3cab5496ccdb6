//! The wire contract is real: `examples/python-plant/`, a plant written in Python against
//! docs/ipc.md alone (iceoryx2's own Python bindings, no code shared with `sim-plant`), runs the
//! whole pipeline with the real `handeyed`: collect, train, track a static object, track an
//! object at constant velocity, and brake to rest on its own when the daemon dies.
//!
//! The interpreter comes from `HANDEYE_PYTHON` (CI points it at a venv with
//! `examples/python-plant/requirements.txt` installed); without it, the test uses (and on first
//! use creates, from PyPI) the venv `target/py`. If that fails the test fails and says how to
//! make the venv: it never skips.

use handeye_contract::process::Signal;
use handeye_contract::vec3;
use handeye_tests::{num, repo_root, Instance, Pid};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// Feature-error bound, normalised image units. The network is trained below from 600 samples
/// (9-16-3, 2000 iterations, the trainer's default weight decay); the samples, and so the
/// network, differ from run to run with the timing. Without weight decay 2 of 4 such networks
/// never converged (docs/method.md §6, "Weight decay", `bench/weight_decay.sh`; the CI failure
/// of 2026-12-14 was one, stuck at an error of 2.6e-2). With it, measured on the development VM in six runs: the
/// error fell below 1e-6 2.1 to 2.9 s after the target was set (static object) and 1.8 to
/// 2.0 s after the new plant was seen (constant velocity); the largest error 1 s later was
/// 3e-10 to 2.6e-9. The PI regime starts at d2 = 1e-3, so 1e-6 fails any loop that does not
/// converge. The whole test took 16 to 17 s.
const BOUND: f64 = 1e-6;

/// Collection attempts (see `longest_stall_ms`).
const COLLECT_ATTEMPTS: u32 = 3;

/// `servo.max_feature_age_ms` (default): a plant stall longer than this makes the daemon see
/// the stream stale.
const STALE_MS: f64 = 50.0;

/// The longest wake-up delay of the plant's loop, from its exit line. A plant held up longer
/// than [`STALE_MS`] (a CPU-starved machine) interrupts a collect run: the daemon rests while
/// its exploration keeps the velocity it had dead-reckoned, the arm brakes, and the samples
/// after the gap come from a box that has drifted. Such a collection is redone.
fn longest_stall_ms(log: &str) -> f64 {
    let tail = log
        .split("longest wake-up delay ")
        .nth(1)
        .unwrap_or_else(|| panic!("no stall report in the plant's log:\n{log}"));
    tail.split(' ')
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("unreadable stall report in the plant's log:\n{log}"))
}

/// How to make the interpreter the test needs (the same lines as `.ci/run`).
const SETUP: &str = "python3 -m venv target/py && \
     target/py/bin/pip install -q -r examples/python-plant/requirements.txt && \
     export HANDEYE_PYTHON=$PWD/target/py/bin/python";

/// `<repo>/target/py/bin/python`, creating that venv with the pinned requirements from PyPI if
/// it does not exist yet, so that the README's test command works on a fresh clone.
fn local_venv() -> PathBuf {
    let root = repo_root();
    let py = root.join("target/py/bin/python");
    if py.exists() {
        return py;
    }
    let run = |cmd: &mut Command| {
        let out = cmd.current_dir(&root).output();
        match out {
            Ok(o) if o.status.success() => {}
            Ok(o) => panic!(
                "setting up target/py failed: {:?}\n{}\nSet it up by hand with:\n  {SETUP}",
                cmd,
                String::from_utf8_lossy(&o.stderr)
            ),
            Err(e) => panic!(
                "setting up target/py failed: {cmd:?}: {e}\nSet it up by hand with:\n  {SETUP}"
            ),
        }
    };
    run(Command::new("python3").args(["-m", "venv", "target/py"]));
    run(Command::new(&py).args([
        "-m",
        "pip",
        "install",
        "-q",
        "--disable-pip-version-check",
        "-r",
        "examples/python-plant/requirements.txt",
    ]));
    py
}

/// The Python interpreter with the pinned `iceoryx2` package; panics (never skips) without one.
pub(crate) fn python() -> PathBuf {
    let (python, origin) = match std::env::var_os("HANDEYE_PYTHON").filter(|v| !v.is_empty()) {
        Some(p) => {
            let p = PathBuf::from(p);
            let p = if p.is_relative() && p.components().count() > 1 {
                repo_root().join(p)
            } else {
                p
            };
            (p, "HANDEYE_PYTHON")
        }
        None => (
            local_venv(),
            "target/py, made on first use; HANDEYE_PYTHON unset",
        ),
    };
    let probe = Command::new(&python)
        .args([
            "-c",
            "import importlib.metadata as m, iceoryx2; print(m.version('iceoryx2'))",
        ])
        .output();
    let version = match probe {
        Ok(out) if out.status.success() => String::from_utf8_lossy(&out.stdout).trim().to_string(),
        Ok(out) => panic!(
            "the Python plant test needs a Python with the iceoryx2 package, but {} ({origin}) \
             cannot import it:\n{}\nSet up the venv from the repository root with:\n  {SETUP}",
            python.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        ),
        Err(e) => panic!(
            "the Python plant test needs a Python with the iceoryx2 package, but {} ({origin}) \
             does not run: {e}\nSet up the venv from the repository root with:\n  {SETUP}",
            python.display()
        ),
    };
    assert!(
        version.starts_with("0.10."),
        "{} ({origin}) has iceoryx2 {version}; the daemon speaks 0.10 (segment names carry the \
         version, so other versions never meet). Set up the venv with:\n  {SETUP}",
        python.display()
    );
    python
}

/// Starts the Python plant with `args` under the instance's prefix and root.
fn start_python_plant(inst: &mut Instance, python: &Path, args: &[&str]) -> Pid {
    let script = repo_root().join("examples/python-plant/plant.py");
    // -B: no __pycache__ in the source tree.
    let mut all = vec!["-B".to_string(), script.display().to_string()];
    all.extend(args.iter().map(|s| s.to_string()));
    inst.start_program("python-plant", python, &all)
}

/// Waits for the daemon to see the plant's frames; fails early with the plant's log if the
/// plant exits instead.
fn wait_connected(inst: &mut Instance, plant: Pid) {
    let start = Instant::now();
    loop {
        if !inst.running(plant) {
            panic!(
                "the Python plant exited before the daemon saw it:\n{}",
                inst.log(plant)
            );
        }
        if inst.status().is_some_and(|s| s["plant_connected"] == true) {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "hang guard: the daemon never saw the Python plant's frames; plant log:\n{}",
            inst.log(plant)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `handeyectl collect` of the tests' 600 samples into `csv`, seed 3.
fn collect_args(csv: &str) -> [&str; 7] {
    ["collect", "--samples", "600", "--out", csv, "--seed", "3"]
}

/// SIGTERM, then the exit code must be 0.
fn stop(inst: &mut Instance, pid: Pid, what: &str) {
    inst.signal(pid, Signal::TERM);
    let code = inst.wait_exit(pid, Duration::from_secs(10));
    let log = inst.log(pid);
    assert_eq!(code, Some(0), "{what} on SIGTERM; log:\n{log}");
    eprint!("{log}");
}

fn ctl_ok(inst: &Instance, args: &[&str]) -> String {
    let out = inst.ctl(args);
    assert!(
        out.status.success(),
        "handeyectl {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Waits (hang guard 60 s) for the tracking error to fall below [`BOUND`], lets it settle for
/// a second, then requires it to stay below the bound, in the PI regime, for `hold`. Returns
/// the seconds it took to get below the bound and the largest error seen while holding.
fn converge(inst: &Instance, hold: Duration) -> (f64, f64) {
    let t0 = Instant::now();
    inst.wait_status("error below the bound", Duration::from_secs(60), |s| {
        s["mode"] == "track" && num(s, "error") < BOUND
    });
    let reached = t0.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_secs(1));
    let until = Instant::now() + hold;
    let mut worst = 0.0f64;
    while Instant::now() < until {
        let s = inst.status().expect("status");
        assert_eq!(s["mode"], "track", "{s}");
        assert_eq!(s["regime"], 3, "settled in the PI regime: {s}");
        worst = worst.max(num(&s, "error"));
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(worst < BOUND, "max error over {hold:?}: {worst:e}");
    (reached, worst)
}

#[test]
fn python_plant_collects_trains_and_tracks() {
    let python = python();
    let mut inst = Instance::new("pyplant");
    let home = handeye_config::plant::PlantConfig::from_file(None, &Default::default())
        .expect("default plant config")
        .object
        .home;

    // 1. Collect 600 random-motion samples from the Python plant (static object, start pose),
    // publishing no hand state: a plant of contract 5, dead-reckoned.
    // A collection during which the plant was starved of CPU for longer than the daemon's
    // feature-age limit is taken again (see `longest_stall_ms`).
    let csv = inst.dir.join("samples.csv");
    for attempt in 1..=COLLECT_ATTEMPTS {
        let daemon = inst.start_daemon(
            "[collect]\nsample_interval_ms = 10.0\n",
            &["--weights", "none"],
        );
        let plant = start_python_plant(&mut inst, &python, &["--no-hand-state"]);
        wait_connected(&mut inst, plant);
        let args = collect_args(csv.to_str().unwrap());
        let out = inst.ctl(&args);
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        // A plant starved of CPU does not follow the commands in time: its hand really leaves
        // the dead reckoning, and the daemon stops the collect run for drift, as it should
        // (measured once in the full suite on this 2-core machine: 5.2 mm/s after 578 of 750
        // samples). That run is taken again, as a stalled one is below.
        if !out.status.success() && err.contains("drifts") && attempt < COLLECT_ATTEMPTS {
            stop(&mut inst, daemon, "handeyed");
            stop(&mut inst, plant, "the Python plant");
            eprintln!(
                "python plant: collect attempt {attempt} stopped for drift (longest plant \
                 wake-up delay {:.0} ms), collecting again: {err}",
                longest_stall_ms(&inst.log(plant))
            );
            continue;
        }
        assert!(out.status.success(), "handeyectl {args:?}: {err}");
        let rows = handeye_train::samples::load(&csv).expect("sample file");
        assert_eq!(rows.len(), 600);
        let spread = |i: usize| {
            let v = rows.iter().map(|r| r.output[i]);
            v.clone().fold(f64::MIN, f64::max) - v.fold(f64::MAX, f64::min)
        };
        assert!(
            spread(0) > 0.1 && spread(1) > 0.1 && spread(2) > 0.1,
            "the arm explored"
        );
        stop(&mut inst, daemon, "handeyed");
        stop(&mut inst, plant, "the Python plant");
        let stall = longest_stall_ms(&inst.log(plant));
        if stall < STALE_MS || attempt == COLLECT_ATTEMPTS {
            break;
        }
        eprintln!(
            "python plant: collect attempt {attempt}: the plant was held up {stall:.0} ms \
             (CPU starvation, the feature stream went stale), collecting again"
        );
    }

    // 2. Train a small network on them.
    let weights = inst.dir.join("w.json");
    let summary = ctl_ok(
        &inst,
        &[
            "train",
            "--samples",
            csv.to_str().unwrap(),
            "--out",
            weights.to_str().unwrap(),
            "--hidden",
            "16",
            "--iterations",
            "2000",
            "--seed",
            "1",
            "--quiet",
        ],
    );
    eprintln!("python plant: training summary:\n{summary}");

    // 3. Track a static object off target with the trained network.
    let daemon = inst.start_daemon("", &["--weights", weights.to_str().unwrap()]);
    let plant = start_python_plant(
        &mut inst,
        &python,
        &["--object-offset", "0.04", "-0.03", "0.03"],
    );
    wait_connected(&mut inst, plant);
    ctl_ok(&inst, &["target", "0", "0", "0.1"]);
    let (reached, worst) = converge(&inst, Duration::from_secs(2));
    eprintln!(
        "python plant, static object: error < {BOUND:e} {reached:.1} s after the target was \
         set; max over 2 s from 1 s later: {worst:e}"
    );
    let s = inst.status().expect("status");
    assert_eq!(num(&s, "rejected_features"), 0.0, "{s}");
    // This plant publishes its hand state (contract 6): the daemon accepted it.
    assert!(s["hand"]["states"].as_u64().unwrap_or(0) > 0, "{s}");
    // Ground truth from the Python plant: the hand sits where the object is seen centred at
    // 1 m, i.e. object − hand = the default home (R_default · [0, 0, 1]).
    let obs = inst.observer();
    let g = obs.newest(Duration::from_secs(5));
    let miss = vec3::norm(vec3::sub(vec3::sub(g.object_pos, g.hand_pos), home));
    assert!(miss < 1e-5, "hand-object geometry off by {miss} m: {g:?}");
    assert_eq!(g.resting, 0, "tracking applies commands");
    assert!(g.last_command_seq > 0);

    // 4. A new Python plant with a moving object: the daemon drops the old stream once it is
    // stale, picks up the new one (seq from 1 again) and tracks it. Until the old stream is
    // `servo.max_feature_age_ms` old the status still shows it connected and converged, so the
    // test waits for the daemon to declare it stale before starting the new plant (without
    // this wait, a status taken within 50 ms of the old plant's exit passed `converge`'s first
    // check with the old error, and the hold then failed on the new stream's regime 2).
    stop(&mut inst, plant, "the Python plant");
    let s = inst.wait_status("the old stream seen stale", Duration::from_secs(10), |s| {
        s["plant_connected"] == false && s["rest_reason"] == "feature-stale"
    });
    assert_eq!(s["regime"], 0, "resting: {s}");
    let plant = start_python_plant(
        &mut inst,
        &python,
        &[
            "--motion",
            "constant-velocity",
            "--velocity",
            "0.01",
            "-0.008",
            "0.005",
            "--object-offset",
            "0.02",
            "0.0",
            "0.0",
        ],
    );
    wait_connected(&mut inst, plant);
    let (reached, worst) = converge(&inst, Duration::from_secs(1));
    eprintln!(
        "python plant, constant velocity: error < {BOUND:e} {reached:.1} s after the plant was \
         seen; max over 1 s from 1 s later: {worst:e}"
    );
    let g = obs.newest(Duration::from_secs(5));
    let dv = vec3::norm(vec3::sub(g.hand_vel, [0.01, -0.008, 0.005]));
    assert!(dv < 1e-3, "the hand follows the object's velocity: {g:?}");

    // 5. The daemon dies: the Python plant's watchdog brakes the arm to rest, no coasting.
    assert!(inst.running(daemon));
    inst.signal(daemon, Signal::KILL);
    inst.wait_exit(daemon, Duration::from_secs(5));
    let start = Instant::now();
    let g = loop {
        let g = obs.newest(Duration::from_secs(5));
        if g.resting == 1 && g.hand_vel == [0.0; 3] {
            break g;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "hang guard: the arm did not come to rest after the daemon died: {g:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    std::thread::sleep(Duration::from_millis(200));
    let later = obs.newest(Duration::from_secs(5));
    assert_eq!(later.hand_pos, g.hand_pos, "at rest means staying put");
    assert!(later.step > g.step);
    stop(&mut inst, plant, "the Python plant");
}

/// The daemon's config for the Python plant in pixel mode: the one key that makes every
/// feature-unit setting pixels (`features.unit_scale` = the focal length), the camera's noise
/// (0.5 px at 800 px, normalised like every estimator key) and the camera's rate. The paper's
/// plain network (`mapping.extrapolation = "off"`): with the default, the network trained here
/// on a short collect, whose box of trained accelerations is narrow, has its noise-driven plans
/// scaled into that box (docs/method.md §3, "The loop's bandwidth"), and the hand then followed
/// the object's velocity in depth less well: hand − object up to 1.2 mm/s against this test's
/// 1 mm/s bound in 3 of 5 runs (session 10; 0 of 5 without the box). With the plan extrapolated
/// along its ray instead (`mapping.plan_reach = "ray"`, the default since session 15) 1 of 3
/// runs was over (1.2 mm/s in depth, load 0.6). Left open in wip/README.md.
/// A fixed process noise (`estimator.adapt_process_noise = false`): with the default, the
/// process noise falls while the object's constant velocity fits the model, and this rough
/// network's own error then accumulates over the filter's longer memory: constant velocity
/// mean 7.3e-4 alone and 1.1e-3 in the full suite (over the bound), against 4.9e-4 fixed
/// (session 11, load 4.4; docs/method.md §3a, "The process noise follows the object").
const PIXEL_DAEMON: &str = "[features]\nunit_scale = 800.0\ncamera_rate_hz = 50.0\n\
                            [mapping]\nextrapolation = \"off\"\n[estimator]\nadapt_process_noise = false\n\
                            noise_xy = 6.25e-4\nnoise_z = 6.25e-4\n";

/// The Python plant's pixel camera: 50 Hz, 0.5 px of noise, f = 800 px, principal point
/// (320, 240) (the defaults of `--focal-px` and `--principal-point`).
const PIXEL_PLANT: [&str; 6] = [
    "--units",
    "pixels",
    "--camera-rate",
    "50",
    "--noise-px",
    "0.5",
];

/// Bound on the true feature error (ground truth projected with the plant's geometry),
/// normalised units, averaged over a 5 s hold. Measured on the development VM in real time
/// (`docs/results.md`, "The Python plant in pixels, in real time"), for frames with 6.25e-4
/// (0.5 px) of noise, in five runs: 3.9e-4 to 4.6e-4 (static), 3.8e-4 to 4.5e-4 (constant
/// velocity); the same run with normalised features gave 3.8e-4 for both. The bound is the PI regime's threshold d2 (0.8 px): a network that
/// does not track (issue 11's noisy-trained one lost the object) stays far above it.
const PIXEL_MEAN_BOUND: f64 = 1e-3;

/// Samples the true feature error for `hold` from the plant's ground truth (one per frame);
/// requires the daemon to track (not rest) throughout. Returns (mean, RMS, max), normalised,
/// and the hand's mean velocity over the hold less the object's over the same ground-truth
/// samples, m/s (both from the plant's own stamps, so that a late plant step moves neither).
fn true_error(
    inst: &Instance,
    obs: &handeye_tests::Observer,
    plant: &handeye_config::plant::PlantConfig,
    target: vec3::V3,
    hold: Duration,
) -> (f64, f64, f64, vec3::V3) {
    let until = Instant::now() + hold;
    let mut errs = Vec::new();
    let mut next_status = Instant::now();
    let first = obs.newest(Duration::from_secs(5));
    let mut last = first;
    while Instant::now() < until {
        let g = obs.newest(Duration::from_secs(5));
        last = g;
        let v = plant.camera.view(g.hand_pos, g.object_pos, &plant.object);
        errs.push(vec3::norm(vec3::sub([v.x, v.y, v.z], target)));
        if Instant::now() >= next_status {
            let s = inst.status().expect("status");
            assert_eq!(s["mode"], "track", "tracks throughout the hold: {s}");
            next_status = Instant::now() + Duration::from_millis(250);
        }
    }
    assert!(errs.len() > 50, "{} ground-truth samples", errs.len());
    let n = errs.len() as f64;
    let mean = errs.iter().sum::<f64>() / n;
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let dt = (last.time_ns - first.time_ns) as f64 * 1e-9;
    let hand = vec3::sub(last.hand_pos, first.hand_pos);
    let object = vec3::sub(last.object_pos, first.object_pos);
    let vel = vec3::scale(vec3::sub(hand, object), 1.0 / dt);
    (mean, rms, errs.iter().fold(0.0, |a: f64, &b| a.max(b)), vel)
}

/// Issue 11, pixels: the Python plant publishing raw pixel features (origin at the image
/// corner, z the stick's length in pixels) at 50 Hz with 0.5 px of noise; the daemon with
/// `features.unit_scale` = the focal length. Collect, train and track a static object and one
/// at constant velocity, in real time; the true feature error comes from the plant's ground
/// truth, projected with its geometry (the Python plant's defaults are sim-plant's). Then the
/// static object with `features.unit_scale` at half the focal length.
#[test]
fn python_plant_in_pixels_collects_trains_and_tracks() {
    let python = python();
    let mut inst = Instance::new("pyplantpx");
    let plant_cfg = handeye_config::plant::PlantConfig::from_file(None, &Default::default())
        .expect("default plant config");
    let csv = inst.dir.join("samples.csv");
    for attempt in 1..=COLLECT_ATTEMPTS {
        let daemon = inst.start_daemon(PIXEL_DAEMON, &["--weights", "none"]);
        let plant = start_python_plant(&mut inst, &python, &PIXEL_PLANT);
        wait_connected(&mut inst, plant);
        let s = inst.status().expect("status");
        assert_eq!(s["estimator"]["unit_scale"].as_f64(), Some(800.0), "{s}");
        ctl_ok(&inst, &collect_args(csv.to_str().unwrap()));
        let rows = handeye_train::samples::load(&csv).expect("sample file");
        assert_eq!(rows.len(), 600);
        // The samples are in pixels: z about the stick's 80 px at 1 m (0.1 in normalised
        // units). (x and y spread around the principal point; a collection with a stall may
        // drift, see `longest_stall_ms`.)
        let mean_z = rows.iter().map(|r| r.input[2]).sum::<f64>() / 600.0;
        assert!((20.0..400.0).contains(&mean_z), "pixel z: {mean_z}");
        stop(&mut inst, daemon, "handeyed");
        stop(&mut inst, plant, "the Python plant");
        let stall = longest_stall_ms(&inst.log(plant));
        if stall < STALE_MS || attempt == COLLECT_ATTEMPTS {
            break;
        }
        eprintln!("python plant (pixels): collect attempt {attempt}: held up {stall:.0} ms, again");
    }
    let weights = inst.dir.join("w.json");
    let summary = ctl_ok(
        &inst,
        &[
            "train",
            "--samples",
            csv.to_str().unwrap(),
            "--out",
            weights.to_str().unwrap(),
            "--hidden",
            "16",
            "--iterations",
            "2000",
            "--seed",
            "1",
            "--quiet",
        ],
    );
    eprintln!("python plant (pixels): training summary:\n{summary}");

    // Static object off target; the target is the image centre at 1 m, in pixels.
    let daemon = inst.start_daemon(PIXEL_DAEMON, &["--weights", weights.to_str().unwrap()]);
    let mut args = PIXEL_PLANT.to_vec();
    args.extend(["--object-offset", "0.04", "-0.03", "0.03"]);
    let plant = start_python_plant(&mut inst, &python, &args);
    wait_connected(&mut inst, plant);
    ctl_ok(&inst, &["target", "320", "240", "80"]);
    let target = [0.0, 0.0, 0.1];
    // Settled: the PI regime (d2 = 1e-3 normalised = 0.8 px), then 2 s more.
    inst.wait_status("the PI regime", Duration::from_secs(60), |s| {
        s["mode"] == "track" && s["regime"] == 3
    });
    std::thread::sleep(Duration::from_secs(2));
    let obs = inst.observer();
    let (mean, rms, max, _) = true_error(&inst, &obs, &plant_cfg, target, Duration::from_secs(5));
    eprintln!(
        "python plant (pixels, 50 Hz, 0.5 px), static object: true feature error over 5 s: mean \
         {mean:.2e} ({:.3} px), RMS {rms:.2e}, max {max:.2e}",
        mean * 800.0
    );
    assert!(mean < PIXEL_MEAN_BOUND, "static: mean true error {mean:e}");
    let s = inst.status().expect("status");
    assert_eq!(num(&s, "rejected_features"), 0.0, "{s}");

    // An object at constant velocity.
    stop(&mut inst, plant, "the Python plant");
    inst.wait_status("the old stream seen stale", Duration::from_secs(10), |s| {
        s["plant_connected"] == false
    });
    let mut args = PIXEL_PLANT.to_vec();
    args.extend([
        "--motion",
        "constant-velocity",
        "--velocity",
        "0.01",
        "-0.008",
        "0.005",
        "--object-offset",
        "0.02",
        "0.0",
        "0.0",
    ]);
    let plant = start_python_plant(&mut inst, &python, &args);
    wait_connected(&mut inst, plant);
    inst.wait_status("the PI regime", Duration::from_secs(60), |s| {
        s["mode"] == "track" && s["regime"] == 3
    });
    std::thread::sleep(Duration::from_secs(2));
    let (mean, rms, max, rel) = true_error(&inst, &obs, &plant_cfg, target, Duration::from_secs(5));
    eprintln!(
        "python plant (pixels, 50 Hz, 0.5 px), constant velocity: true feature error over 5 s: \
         mean {mean:.2e} ({:.3} px), RMS {rms:.2e}, max {max:.2e}",
        mean * 800.0
    );
    assert!(
        mean < PIXEL_MEAN_BOUND,
        "constant velocity: mean true error {mean:e}"
    );
    // Over the hold the hand moves with the object (its velocity from frame to frame carries
    // the noise-driven corrections): their mean velocities over the hold, from the same
    // ground-truth samples, agree.
    let dv = vec3::norm(rel);
    assert!(
        dv < 1e-3,
        "the hand follows the object's velocity: hand − object {rel:?} m/s"
    );
    stop(&mut inst, daemon, "handeyed");
    stop(&mut inst, plant, "the Python plant");

    // The scale is a unit, not a calibration: the same network and plant with
    // features.unit_scale at half the focal length still track (every feature-unit threshold,
    // limit and noise is then half as large). Measured in three runs: 3.3e-4 to 4.9e-4. Twice the
    // focal length (1600) is not tested: measured twice, it tracked with a mean error of 1.2e-3
    // and 3.0e-3 and excursions up to 1.6e-2 (docs/results.md), which the issue's goal of
    // "2x off still tracks" does not accept as tracking.
    let mut args = PIXEL_PLANT.to_vec();
    args.extend(["--object-offset", "0.04", "-0.03", "0.03"]);
    let plant = start_python_plant(&mut inst, &python, &args);
    {
        let scale = "400.0";
        let config = PIXEL_DAEMON.replace("unit_scale = 800.0", &format!("unit_scale = {scale}"));
        let daemon = inst.start_daemon(&config, &["--weights", weights.to_str().unwrap()]);
        wait_connected(&mut inst, plant);
        ctl_ok(&inst, &["target", "320", "240", "80"]);
        inst.wait_status("the PI regime", Duration::from_secs(60), |s| {
            s["mode"] == "track" && s["regime"] == 3
        });
        std::thread::sleep(Duration::from_secs(2));
        let (mean, rms, max, _) =
            true_error(&inst, &obs, &plant_cfg, target, Duration::from_secs(3));
        eprintln!(
            "python plant (pixels, 50 Hz, 0.5 px), features.unit_scale = {scale} for f = 800 px, \
             static object: true feature error over 3 s: mean {mean:.2e}, RMS {rms:.2e}, max \
             {max:.2e}"
        );
        assert!(
            mean < PIXEL_MEAN_BOUND,
            "unit_scale {scale}: mean true error {mean:e}"
        );
        stop(&mut inst, daemon, "handeyed");
    }
    stop(&mut inst, plant, "the Python plant");
}
