//! The walk-through of docs/plant.md ("A plant in about 50 lines") works as written: its Python
//! block is extracted from the page and run, unchanged, with the real `handeyed`, and so are its
//! shell commands. A page edit that breaks the plant, or a contract change that the page does
//! not follow, fails here.

use crate::python_plant::python;
use handeye_contract::process::Signal;
use handeye_tests::{bin_dir, num, repo_root, Instance};
use std::process::Command;
use std::time::{Duration, Instant};

/// The fenced block after `marker` in `page`, without its fence lines.
fn block_after<'a>(page: &'a str, marker: &str) -> &'a str {
    let at = page
        .find(marker)
        .unwrap_or_else(|| panic!("docs/plant.md: no {marker:?}"));
    let rest = &page[at..];
    let open = rest.find("```").expect("a fenced block after the marker");
    let body = &rest[open..];
    let body = &body[body.find('\n').expect("fence line") + 1..];
    &body[..body.find("\n```").expect("closing fence")]
}

/// Feature-error bound. The PI regime starts at d2 = 1e-3, so a loop that does not converge
/// fails it. On an idle machine the walk-through reached 3.5e-7 4 s after the target was set and
/// 3e-12 at 6 s; with the other integration tests running beside it (a Python loop starved of
/// CPU steps unevenly, and Broyden's estimate sees that as noise) it has hovered near 1e-6.
const BOUND: f64 = 1e-5;

#[test]
fn the_walk_through_plant_tracks_with_the_real_daemon() {
    let page = std::fs::read_to_string(repo_root().join("docs/plant.md")).expect("docs/plant.md");
    let script = block_after(
        &page,
        "<!-- plant-guide: the test runs this block as written -->",
    );
    let code_lines = script
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .count();
    assert!(
        code_lines <= 60,
        "the walk-through promises about 50 lines; it has {code_lines}"
    );
    let commands = block_after(&page, "<!-- plant-guide: the test runs these commands -->");

    let python = python();
    let mut inst = Instance::new("plantguide");
    inst.write("my_plant.py", script);
    let env = [
        ("HANDEYE_PREFIX", inst.prefix.clone()),
        ("HANDEYE_IOX_ROOT", inst.iox_root.display().to_string()),
    ];
    let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
    // The page's commands, in order: `cmd &` starts a process this test owns (and stops); any
    // other line runs through sh in the scratch directory, with the instance's variables and
    // the built binaries first on PATH. After the background processes, a line waits until
    // the daemon sees the plant (a user typing it does too).
    let path = format!(
        "{}:{}",
        bin_dir().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut daemon = None;
    let mut plant = None;
    let mut status_out = String::new();
    for line in commands.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if let Some(bg) = line.strip_suffix('&') {
            let words: Vec<String> = bg.split_whitespace().map(str::to_string).collect();
            match words[0].as_str() {
                "handeyed" => {
                    // The tests' daemons run without real-time priority (NO_RT), so that
                    // parallel tests do not starve each other.
                    let cfg = inst.dir.join(&words[2]);
                    let text = std::fs::read_to_string(&cfg).expect("the config the page wrote");
                    std::fs::write(&cfg, inst.daemon_config(&text)).unwrap();
                    daemon = Some(inst.start_program_env(
                        "handeyed",
                        bin_dir().join("handeyed"),
                        &words[1..],
                        &env,
                    ));
                }
                "python3" => {
                    let mut args = vec!["-B".to_string()];
                    args.extend(words[1..].iter().cloned());
                    plant = Some(inst.start_program_env("my-plant", &python, &args, &env));
                }
                other => panic!("docs/plant.md: unexpected background command {other:?}"),
            }
            continue;
        }
        if let Some(p) = plant {
            let start = Instant::now();
            while !inst.status().is_some_and(|s| s["plant_connected"] == true) {
                assert!(
                    inst.running(p),
                    "the walk-through plant exited:\n{}",
                    inst.log(p)
                );
                assert!(
                    start.elapsed() < Duration::from_secs(30),
                    "hang guard: the daemon never saw the walk-through plant; plant log:\n{}\ndaemon log:\n{}",
                    inst.log(p),
                    daemon.map(|d| inst.log(d)).unwrap_or_default()
                );
                std::thread::sleep(Duration::from_millis(50));
            }
        }
        if line.starts_with("handeyectl status") {
            // The page shows it after convergence; wait for that first.
            inst.wait_status("the error below the bound", Duration::from_secs(60), |s| {
                s["mode"] == "track" && s["regime"] == 3 && num(s, "error") < BOUND
            });
        }
        let out = Command::new("sh")
            .args(["-c", line])
            .current_dir(&inst.dir)
            .env("PATH", &path)
            .envs(env.iter().copied())
            .output()
            .expect("sh");
        assert!(
            out.status.success(),
            "docs/plant.md: `{line}` failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        if line.starts_with("handeyectl status") {
            status_out = String::from_utf8_lossy(&out.stdout).into_owned();
        }
    }
    let (daemon, plant) = (
        daemon.expect("the page starts handeyed"),
        plant.expect("and the plant"),
    );
    assert!(
        status_out.contains("track"),
        "handeyectl status:\n{status_out}"
    );
    // It stays converged, and nothing it sent was refused.
    let s = inst.status().expect("status");
    assert!(num(&s, "error") < BOUND, "{s}");
    assert_eq!(num(&s, "rejected_features"), 0.0, "{s}");
    eprintln!("walk-through plant: converged; status:\n{status_out}");
    // SIGTERM: the plant exits 0, as the page says.
    inst.signal(plant, Signal::TERM);
    assert_eq!(
        inst.wait_exit(plant, Duration::from_secs(10)),
        Some(0),
        "the walk-through plant on SIGTERM:\n{}",
        inst.log(plant)
    );
    inst.signal(daemon, Signal::TERM);
    assert_eq!(inst.wait_exit(daemon, Duration::from_secs(10)), Some(0));
}
