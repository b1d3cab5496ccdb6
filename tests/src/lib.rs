//! Harness for the integration tests: starts the real `sim-plant`, `handeyed` and `handeyectl`
//! binaries, each test under its own service prefix and its own iceoryx2 root directory, so that
//! tests run in parallel without meeting. Processes are stopped (SIGTERM, then SIGKILL) and
//! reaped when the [`Instance`] drops; its root directory is removed.
//!
//! Waiting is bounded by generous hang guards (they fail a test that would otherwise hang; they
//! are not performance assertions).
//!
//! Daemons run without real-time priority unless a test asks for it: [`Instance::new`] gives
//! every `handeyed` it starts `[rt] priority = 0` and `cpu = -1` (SCHED_OTHER, not pinned) for
//! whichever of the two keys its config does not set. The few tests that need the daemon's
//! real-time defaults (SCHED_FIFO 80 pinned to CPU 1) use [`Instance::realtime`], which runs
//! them one at a time (see [`RT_SERIAL`]).

use handeye_contract::process::{Child, Children, Signal};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// Held by every [`Instance::realtime`] for its whole life, so that at most one test at a time
/// has daemons at SCHED_FIFO 80 pinned to CPU 1: the tests run in parallel (one thread per
/// CPU by default) but all in one process, `it`, so a process-wide mutex serialises exactly the
/// real-time tests and leaves the others parallel. Two such daemons on one CPU would compete
/// for it at the same priority, and each test's figures (wake-up delays, late wake-ups) would
/// measure the other test.
static RT_SERIAL: Mutex<()> = Mutex::new(());

/// The `[rt]` keys a test daemon gets unless its config sets them: no real-time priority, no
/// pinning.
const NO_RT: [(&str, &str); 2] = [("priority", "0"), ("cpu", "-1")];

/// `config` with [`NO_RT`]'s keys added where `[rt]` does not set them. Text that is not valid
/// TOML is returned as it is (a test of bad input wants the daemon to see exactly that).
fn without_rt(config: &str) -> String {
    let Ok(table) = config.parse::<toml::Table>() else {
        return config.to_string();
    };
    let rt = table.get("rt").and_then(|v| v.as_table());
    let missing: String = NO_RT
        .iter()
        .filter(|(k, _)| rt.is_none_or(|t| !t.contains_key(*k)))
        .map(|(k, v)| format!("{k} = {v}\n"))
        .collect();
    if missing.is_empty() {
        return config.to_string();
    }
    let mut out = String::new();
    let mut added = false;
    for line in config.lines() {
        out.push_str(line);
        out.push('\n');
        let header = line.split('#').next().unwrap_or("").trim();
        if header == "[rt]" && !added {
            out.push_str(&missing);
            added = true;
        }
    }
    if !added {
        out.push_str("[rt]\n");
        out.push_str(&missing);
    }
    out
}

/// Directory holding the built binaries (the test executable lives in `<dir>/deps/`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target dir")
        .to_path_buf();
    for b in ["handeyed", "sim-plant", "handeyectl"] {
        assert!(
            dir.join(b).exists(),
            "{} missing: run the tests with `cargo test --release --workspace` so the binaries are built",
            dir.join(b).display()
        );
    }
    dir
}

/// Repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("repo root")
        .to_path_buf()
}

/// One isolated instance: a prefix, an iceoryx2 root, a scratch dir, and the processes started.
pub struct Instance {
    /// Service prefix, unique per instance.
    pub prefix: String,
    /// iceoryx2 root directory, unique per instance.
    pub iox_root: PathBuf,
    /// Scratch directory for configs and outputs.
    pub dir: PathBuf,
    bins: PathBuf,
    children: Children,
    /// Some for [`Instance::realtime`]: daemons keep their `[rt]` defaults. Dropped after the
    /// processes are stopped ([`Drop`] runs before the fields are dropped).
    realtime: Option<MutexGuard<'static, ()>>,
}

/// A named child process.
pub type Pid = usize;

impl Instance {
    /// A fresh instance named after the test; its daemons run without real-time priority.
    pub fn new(name: &str) -> Self {
        Self::make(name, None)
    }

    /// A fresh instance whose daemons keep the real-time defaults of `[rt]` (SCHED_FIFO 80,
    /// pinned to CPU 1, where the system permits them). Waits until no other real-time
    /// instance exists ([`RT_SERIAL`]); a test that panicked while holding it does not block
    /// the others.
    pub fn realtime(name: &str) -> Self {
        let guard = RT_SERIAL.lock().unwrap_or_else(PoisonError::into_inner);
        Self::make(name, Some(guard))
    }

    fn make(name: &str, realtime: Option<MutexGuard<'static, ()>>) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::SeqCst);
        let tag = format!("{name}-{}-{n}", std::process::id());
        let dir = std::env::temp_dir().join("handeye-it").join(&tag);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        let iox_root = dir.join("iox");
        std::fs::create_dir_all(&iox_root).expect("iox root");
        Self {
            prefix: format!("it-{tag}/"),
            iox_root,
            dir,
            bins: bin_dir(),
            children: Children::default(),
            realtime,
        }
    }

    /// The config text a daemon of this instance is started with: `config`, plus [`NO_RT`]
    /// unless this is a [`Instance::realtime`] instance. Empty: the daemon's defaults.
    pub fn daemon_config(&self, config: &str) -> String {
        if self.realtime.is_some() {
            config.to_string()
        } else {
            without_rt(config)
        }
    }

    fn common_args(&self) -> Vec<String> {
        vec![
            "--prefix".into(),
            self.prefix.clone(),
            "--iox-root".into(),
            self.iox_root.display().to_string(),
        ]
    }

    /// Writes `text` to `<dir>/<name>` and returns the path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.dir.join(name);
        std::fs::write(&p, text).expect("write file");
        p
    }

    fn spawn(&mut self, bin: &str, extra: &[String]) -> Pid {
        self.spawn_env(bin, extra, &[])
    }

    fn spawn_env(&mut self, bin: &str, extra: &[String], env: &[(&str, &str)]) -> Pid {
        let mut args = self.common_args();
        args.extend_from_slice(extra);
        let log =
            std::fs::File::create(self.dir.join(format!("{bin}-{}.log", self.children.len())))
                .expect("log file");
        let child = Command::new(self.bins.join(bin))
            .args(&args)
            .envs(env.iter().copied())
            .current_dir(&self.dir)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {bin}: {e}"));
        self.children.push(Child::new(bin, child))
    }

    /// Starts `sim-plant` with the given config text (empty: defaults).
    pub fn start_plant(&mut self, config: &str) -> Pid {
        let mut extra = Vec::new();
        if !config.is_empty() {
            let p = self.write("plant.toml", config);
            extra = vec!["--config".into(), p.display().to_string()];
        }
        self.spawn("sim-plant", &extra)
    }

    /// Starts `handeyed` with the given config text (empty: defaults) and extra arguments;
    /// outside [`Instance::realtime`] without real-time priority (see [`NO_RT`]).
    pub fn start_daemon(&mut self, config: &str, more: &[&str]) -> Pid {
        self.start_daemon_env(config, more, &[])
    }

    /// Starts any program (a plant in another language, say) as `program args… --prefix P
    /// --iox-root R` with this instance's prefix and root, in the scratch directory. Its stderr
    /// goes to `<dir>/<name>-<pid>.log` (read it with [`Instance::log`]); like every started
    /// process it is stopped and reaped when the instance drops.
    pub fn start_program(
        &mut self,
        name: &str,
        program: impl AsRef<std::ffi::OsStr>,
        args: &[String],
    ) -> Pid {
        self.start_program_env(name, program, args, &[])
    }

    /// [`Instance::start_program`] with extra environment variables.
    pub fn start_program_env(
        &mut self,
        name: &str,
        program: impl AsRef<std::ffi::OsStr>,
        args: &[String],
        env: &[(&str, &str)],
    ) -> Pid {
        let log =
            std::fs::File::create(self.dir.join(format!("{name}-{}.log", self.children.len())))
                .expect("log file");
        let child = Command::new(program.as_ref())
            .args(args)
            .args(self.common_args())
            .envs(env.iter().copied())
            .current_dir(&self.dir)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name} ({:?}): {e}", program.as_ref()));
        self.children.push(Child::new(name, child))
    }

    /// Starts `handeyed` like [`Instance::start_daemon`], with extra environment variables.
    pub fn start_daemon_env(&mut self, config: &str, more: &[&str], env: &[(&str, &str)]) -> Pid {
        let config = self.daemon_config(config);
        let mut extra: Vec<String> = Vec::new();
        if !config.is_empty() {
            let p = self.write("daemon.toml", &config);
            extra = vec!["--config".into(), p.display().to_string()];
        }
        extra.extend(more.iter().map(|s| s.to_string()));
        self.spawn_env("handeyed", &extra, env)
    }

    /// `handeyectl report --json` plus `more` arguments, or None when the daemon does not
    /// answer.
    pub fn report(&self, more: &[&str]) -> Option<serde_json::Value> {
        let mut args = vec!["report", "--json"];
        args.extend_from_slice(more);
        let out = self.ctl(&args);
        if !out.status.success() {
            return None;
        }
        serde_json::from_slice(&out.stdout).ok()
    }

    /// Polls `handeyectl report --json` until `pred` holds; returns that report. Panics after
    /// `guard`.
    pub fn wait_report(
        &self,
        what: &str,
        guard: Duration,
        pred: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let start = Instant::now();
        let mut last = None;
        loop {
            if let Some(r) = self.report(&[]) {
                if pred(&r) {
                    return r;
                }
                last = Some(r);
            }
            if start.elapsed() > guard {
                panic!(
                    "hang guard: {what} not reached within {guard:?}; last report: {last:?}\nlogs in {}",
                    self.dir.display()
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Process id of a started process.
    pub fn os_pid(&self, pid: Pid) -> u32 {
        self.children.get(pid).id()
    }

    /// Sends `sig` to a started process, unless it has already exited (then nothing is sent:
    /// its id may belong to another process by now).
    pub fn signal(&mut self, pid: Pid, sig: Signal) {
        let c = self.children.get_mut(pid);
        c.signal(sig)
            .unwrap_or_else(|e| panic!("signalling {}: {e}", c.name()));
    }

    /// Waits (bounded) for a started process to exit and returns its exit code.
    pub fn wait_exit(&mut self, pid: Pid, guard: Duration) -> Option<i32> {
        match self.children.get_mut(pid).wait_timeout(guard) {
            Ok(Some(st)) => st.code(),
            _ => None,
        }
    }

    /// True while the process runs.
    pub fn running(&mut self, pid: Pid) -> bool {
        matches!(self.children.get_mut(pid).try_wait(), Ok(None))
    }

    /// The stderr log of a started process.
    pub fn log(&self, pid: Pid) -> String {
        let name = self.children.get(pid).name();
        std::fs::read_to_string(self.dir.join(format!("{name}-{pid}.log"))).unwrap_or_default()
    }

    /// Runs `handeyectl` with this instance's prefix and root, in the instance's directory.
    pub fn ctl(&self, args: &[&str]) -> Output {
        self.ctl_in(&self.dir, args)
    }

    /// Runs `handeyectl` with this instance's prefix and root, in `dir`.
    pub fn ctl_in(&self, dir: &Path, args: &[&str]) -> Output {
        let mut all = self.common_args();
        all.extend(args.iter().map(|s| s.to_string()));
        Command::new(self.bins.join("handeyectl"))
            .args(&all)
            .current_dir(dir)
            .output()
            .expect("running handeyectl")
    }

    /// `handeyectl scenario run FILE --lockstep --controller CONTROLLER --out DIR/OUT` from the
    /// repository root (`file` relative to it); panics unless it succeeds; its `metrics.json`.
    pub fn scenario_lockstep(&self, file: &str, controller: &str, out: &str) -> serde_json::Value {
        let dir = self.dir.join(out);
        let file = repo_root().join(file);
        let run = self.ctl_in(
            &repo_root(),
            &[
                "scenario",
                "run",
                &file.display().to_string(),
                "--out",
                &dir.display().to_string(),
                "--lockstep",
                "--controller",
                controller,
            ],
        );
        assert!(
            run.status.success(),
            "{controller}: {}\n{}",
            String::from_utf8_lossy(&run.stdout),
            String::from_utf8_lossy(&run.stderr)
        );
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap()
    }

    /// `handeyectl status --json`, or None when the daemon does not answer.
    pub fn status(&self) -> Option<serde_json::Value> {
        let out = self.ctl(&["status", "--json"]);
        if !out.status.success() {
            return None;
        }
        serde_json::from_slice(&out.stdout).ok()
    }

    /// Polls the status until `pred` holds; returns the last status. Panics after `guard`.
    pub fn wait_status(
        &self,
        what: &str,
        guard: Duration,
        pred: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let start = Instant::now();
        let mut last = None;
        loop {
            if let Some(s) = self.status() {
                if pred(&s) {
                    return s;
                }
                last = Some(s);
            }
            if start.elapsed() > guard {
                panic!(
                    "hang guard: {what} not reached within {guard:?}; last status: {last:?}\nlogs in {}",
                    self.dir.display()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// A subscriber on this instance's ground truth (for observing the arm).
    pub fn observer(&self) -> Observer {
        Observer::new(self)
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SIGTERM, then SIGKILL after 5 s; each process reaped (before the real-time guard is
        // released, since Drop runs before the fields drop).
        self.children.stop_all();
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Reads ground truth straight from the plant over iceoryx2.
pub struct Observer {
    _node: iceoryx2::prelude::Node<handeye_contract::ipc::IoxService>,
    sub: iceoryx2::port::subscriber::Subscriber<
        handeye_contract::ipc::IoxService,
        handeye_contract::ipc::GroundTruth,
        (),
    >,
}

impl Observer {
    fn new(inst: &Instance) -> Self {
        let settings = handeye_contract::ipc::IpcSettings {
            service_prefix: inst.prefix.clone(),
            iceoryx2_root: inst.iox_root.display().to_string(),
            ..Default::default()
        };
        let node = settings
            .node(&format!("it_observer_{}", std::process::id()))
            .expect("observer node");
        let svc = handeye_contract::ipc::open_stream::<handeye_contract::ipc::GroundTruth>(
            &node,
            &settings,
            handeye_contract::ipc::service::GROUND_TRUTH,
            handeye_contract::ipc::qos::LATEST_BUFFER,
        )
        .expect("ground truth service");
        let sub = svc
            .subscriber_builder()
            .buffer_size(handeye_contract::ipc::qos::LATEST_BUFFER)
            .create()
            .expect("ground truth subscriber");
        Self { _node: node, sub }
    }

    /// Newest ground truth within `guard`.
    pub fn newest(&self, guard: Duration) -> handeye_contract::ipc::GroundTruth {
        let start = Instant::now();
        loop {
            if let Some(g) = handeye_contract::ipc::take_newest(&self.sub) {
                return g;
            }
            assert!(
                start.elapsed() < guard,
                "hang guard: no ground truth within {guard:?}"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// Reads a number from a status JSON value.
pub fn num(s: &serde_json::Value, key: &str) -> f64 {
    s[key].as_f64().unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::without_rt;

    #[test]
    fn test_daemons_get_no_real_time_unless_their_config_says_otherwise() {
        assert_eq!(without_rt(""), "[rt]\npriority = 0\ncpu = -1\n");
        assert_eq!(
            without_rt("[servo]\nrate_hz = 100.0\n"),
            "[servo]\nrate_hz = 100.0\n[rt]\npriority = 0\ncpu = -1\n"
        );
        // Keys the config sets are kept; the missing one goes into its own [rt] section.
        assert_eq!(
            without_rt("[rt] # real time\npriority = 10\n[report]\ninterval_ms = 100.0\n"),
            "[rt] # real time\ncpu = -1\npriority = 10\n[report]\ninterval_ms = 100.0\n"
        );
        let full = "[rt]\npriority = 0\ncpu = 0\n";
        assert_eq!(without_rt(full), full);
        // Not TOML: left for the daemon to refuse.
        assert_eq!(without_rt("[rt\npriority = "), "[rt\npriority = ");
        for text in [
            "",
            "[servo]\nrate_hz = 100.0\n",
            "[rt]\nlock_memory = false\n",
        ] {
            let t: toml::Table = without_rt(text).parse().unwrap();
            assert_eq!(t["rt"]["priority"].as_integer(), Some(0), "{text}");
            assert_eq!(t["rt"]["cpu"].as_integer(), Some(-1), "{text}");
        }
    }
}
