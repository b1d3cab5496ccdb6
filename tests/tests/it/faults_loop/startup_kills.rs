//! The plant, and the daemon, SIGKILLed at random moments of their start-up, again and again
//! (issue 15): whatever a process killed while it creates its node, its tags, its services or
//! its ports leaves behind, the other side's periodic housekeeping removes; no file of the
//! instance is left once it has run, and nothing dead is listed.
//!
//! Each test kills `HANDEYE_STARTUP_KILLS` times (default 20); `bench/faults/startup_kill.sh`
//! runs them 1000 times. The delays are uniform in [0, `HANDEYE_STARTUP_KILL_MAX_MS`) (default
//! 150 ms for the plant, 250 ms for the daemon: about their start-up, exec to serving, on the
//! loaded development VM), from a seed printed at the start (`HANDEYE_STARTUP_KILL_SEED`
//! repeats a run).

use super::*;

fn kills(default: usize) -> usize {
    std::env::var("HANDEYE_STARTUP_KILLS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// A small xorshift generator: the delays need no quality, only a seed to repeat them.
struct Delays {
    state: u64,
    max_us: u64,
}

impl Delays {
    fn new(what: &str, default_max_ms: u64) -> Self {
        let seed = std::env::var("HANDEYE_STARTUP_KILL_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(1, |d| d.as_nanos() as u64)
                    | 1
            });
        let max_ms: u64 = std::env::var("HANDEYE_STARTUP_KILL_MAX_MS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(default_max_ms);
        eprintln!("{what}: HANDEYE_STARTUP_KILL_SEED={seed}, delays in [0, {max_ms}) ms");
        Self {
            state: seed,
            max_us: max_ms.max(1) * 1000,
        }
    }

    fn next(&mut self) -> Duration {
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        Duration::from_micros(self.state % self.max_us)
    }
}

/// Kills `n` processes started by `start` at random moments of their start-up, then waits for
/// the survivors' housekeeping: nothing dead listed, and no more files than `baseline`.
fn startup_kill_loop(
    rig: &mut Rig,
    what: &str,
    n: usize,
    max_ms: u64,
    start: impl Fn(&mut Rig) -> Pid,
) {
    let baseline = rig.iox_files();
    let mut delays = Delays::new(what, max_ms);
    let t0 = Instant::now();
    for _ in 0..n {
        let pid = start(rig);
        std::thread::sleep(delays.next());
        rig.kill(pid);
    }
    eprintln!(
        "{what}: {n} kills in {:.1} s; files before {}",
        t0.elapsed().as_secs_f64(),
        baseline.len()
    );
    rig.wait_no_dead_nodes(what, Duration::from_secs(60));
    let start = Instant::now();
    loop {
        let files = rig.iox_files();
        let extra: Vec<&PathBuf> = files.iter().filter(|f| !baseline.contains(f)).collect();
        if files.len() <= baseline.len() {
            eprintln!(
                "{what}: no file left {:.1} s after the last kill ({} files, as before)",
                start.elapsed().as_secs_f64(),
                files.len()
            );
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{what}: {} files left after {n} kills and 30 s of housekeeping (before: {}): {extra:?}",
            files.len(),
            baseline.len()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
#[ignore = "long with HANDEYE_STARTUP_KILLS=1000 (bench/faults/startup_kill.sh runs it)"]
fn plant_killed_during_startup_leaves_no_file() {
    let mut rig = Rig::new("plant-startup-kill");
    rig.daemon("");
    rig.wait("daemon up", Duration::from_secs(30), |_| true);
    // The daemon's housekeeping has run once at least.
    std::thread::sleep(Duration::from_millis(1500));
    startup_kill_loop(&mut rig, "plant start-up kills", kills(20), 150, |r| {
        r.plant(MOVING)
    });
    // The daemon still works: a fresh plant is picked up.
    rig.plant(MOVING);
    rig.wait("plant connected", Duration::from_secs(30), |s| {
        s.plant_connected == 1
    });
}

#[test]
#[ignore = "long with HANDEYE_STARTUP_KILLS=1000 (bench/faults/startup_kill.sh runs it)"]
fn daemon_killed_during_startup_leaves_no_file() {
    let mut rig = Rig::new("daemon-startup-kill");
    rig.plant(MOVING);
    // The plant's services exist and its housekeeping has run.
    std::thread::sleep(Duration::from_millis(1500));
    startup_kill_loop(&mut rig, "daemon start-up kills", kills(20), 250, |r| {
        r.daemon("")
    });
    // A daemon that is left to start serves.
    rig.daemon("");
    rig.wait("plant connected", Duration::from_secs(30), |s| {
        s.plant_connected == 1
    });
}
