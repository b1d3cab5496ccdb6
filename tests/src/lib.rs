//! Harness for the integration tests: starts the real `sim-plant`, `handeyed` and `handeyectl`
//! binaries, each test under its own service prefix and its own iceoryx2 root directory, so that
//! tests run in parallel without meeting. Processes are stopped (SIGTERM, then SIGKILL) and
//! reaped when the [`Instance`] drops; its root directory is removed.
//!
//! Waiting is bounded by generous hang guards (they fail a test that would otherwise hang; they
//! are not performance assertions).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

static COUNTER: AtomicU32 = AtomicU32::new(0);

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
    children: Vec<(String, Child)>,
}

/// A named child process.
pub type Pid = usize;

impl Instance {
    /// A fresh instance named after the test.
    pub fn new(name: &str) -> Self {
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
            children: Vec::new(),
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
        self.children.push((bin.into(), child));
        self.children.len() - 1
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

    /// Starts `handeyed` with the given config text (empty: defaults) and extra arguments.
    pub fn start_daemon(&mut self, config: &str, more: &[&str]) -> Pid {
        let mut extra: Vec<String> = Vec::new();
        if !config.is_empty() {
            let p = self.write("daemon.toml", config);
            extra = vec!["--config".into(), p.display().to_string()];
        }
        extra.extend(more.iter().map(|s| s.to_string()));
        self.spawn("handeyed", &extra)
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
        let log =
            std::fs::File::create(self.dir.join(format!("{name}-{}.log", self.children.len())))
                .expect("log file");
        let child = Command::new(program.as_ref())
            .args(args)
            .args(self.common_args())
            .current_dir(&self.dir)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name} ({:?}): {e}", program.as_ref()));
        self.children.push((name.into(), child));
        self.children.len() - 1
    }

    /// Starts `handeyed` like [`Instance::start_daemon`], with extra environment variables.
    pub fn start_daemon_env(&mut self, config: &str, more: &[&str], env: &[(&str, &str)]) -> Pid {
        let mut extra: Vec<String> = Vec::new();
        if !config.is_empty() {
            let p = self.write("daemon.toml", config);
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
        self.children[pid].1.id()
    }

    /// Sends `sig` to a started process.
    pub fn signal(&mut self, pid: Pid, sig: i32) {
        let id = self.children[pid].1.id() as i32;
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(id, sig) };
    }

    /// Waits (bounded) for a started process to exit and returns its exit code.
    pub fn wait_exit(&mut self, pid: Pid, guard: Duration) -> Option<i32> {
        let start = Instant::now();
        loop {
            if let Ok(Some(st)) = self.children[pid].1.try_wait() {
                return st.code();
            }
            if start.elapsed() > guard {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// True while the process runs.
    pub fn running(&mut self, pid: Pid) -> bool {
        matches!(self.children[pid].1.try_wait(), Ok(None))
    }

    /// The stderr log of a started process.
    pub fn log(&self, pid: Pid) -> String {
        let name = &self.children[pid].0;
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
        for (_, c) in self.children.iter_mut() {
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        for (_, c) in self.children.iter_mut() {
            loop {
                match c.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(20))
                    }
                    _ => {
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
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
