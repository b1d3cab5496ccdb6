//! The systemd notification protocol against a real datagram socket: `handeyed` started with
//! `$NOTIFY_SOCKET` (and `$WATCHDOG_USEC`) sends READY=1 once serving, STATUS= lines, WATCHDOG=1
//! pings while its loop runs, STOPPING=1 on SIGTERM and no ping after it, and exits 0.

use handeye_contract::process::Signal;
use handeye_tests::Instance;
use std::os::unix::net::UnixDatagram;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Reads the socket all the time, as systemd does, so the daemon never finds its queue full.
struct Reader {
    msgs: Arc<Mutex<Vec<String>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Reader {
    fn new(sock: UnixDatagram) -> Self {
        let msgs = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (m, s) = (msgs.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            sock.set_read_timeout(Some(Duration::from_millis(20)))
                .unwrap();
            let mut buf = [0u8; 4096];
            while !s.load(Ordering::SeqCst) {
                if let Ok(n) = sock.recv(&mut buf) {
                    m.lock()
                        .unwrap()
                        .push(String::from_utf8_lossy(&buf[..n]).into_owned());
                }
            }
        });
        Self {
            msgs,
            stop,
            thread: Some(thread),
        }
    }

    fn snapshot(&self) -> Vec<String> {
        self.msgs.lock().unwrap().clone()
    }

    /// Waits (bounded) until `until(messages so far)` holds.
    fn wait(&self, guard: Duration, until: impl Fn(&[String]) -> bool) -> bool {
        let start = Instant::now();
        while start.elapsed() < guard {
            if until(&self.snapshot()) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        until(&self.snapshot())
    }
}

impl Drop for Reader {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn count(msgs: &[String], what: &str) -> usize {
    msgs.iter()
        .filter(|m| m.lines().any(|l| l.starts_with(what)))
        .count()
}

#[test]
fn notify_ready_status_watchdog_then_stopping_and_exit_zero() {
    let mut inst = Instance::new("sdnotify");
    let path = inst.dir.join("notify.sock");
    let sock = UnixDatagram::bind(&path).unwrap();
    let daemon = inst.start_daemon_env(
        "",
        &[],
        &[
            ("NOTIFY_SOCKET", path.to_str().unwrap()),
            ("WATCHDOG_USEC", "200000"),
        ],
    );
    let reader = Reader::new(sock);
    let ok = reader.wait(Duration::from_secs(30), |m| {
        count(m, "READY=1") == 1 && count(m, "STATUS=") >= 1 && count(m, "WATCHDOG=1") >= 3
    });
    let msgs = reader.snapshot();
    assert!(ok, "messages: {msgs:?}\nlog: {}", inst.log(daemon));
    // READY=1 comes before any ping and carries a status line.
    let ready = msgs.iter().position(|m| m.contains("READY=1")).unwrap();
    assert!(msgs[ready].contains("STATUS="), "{msgs:?}");
    assert!(
        !msgs[..ready].iter().any(|m| m.contains("WATCHDOG=1")),
        "{msgs:?}"
    );
    // The daemon answers as READY=1 promised.
    assert!(inst.status().is_some());

    inst.signal(daemon, Signal::TERM);
    let code = inst.wait_exit(daemon, Duration::from_secs(20));
    // Everything sent before the exit has been read by now.
    std::thread::sleep(Duration::from_millis(200));
    let msgs = reader.snapshot();
    assert_eq!(code, Some(0), "{}", inst.log(daemon));
    let stopping = msgs
        .iter()
        .position(|m| m.contains("STOPPING=1"))
        .unwrap_or_else(|| panic!("no STOPPING=1: {msgs:?}"));
    assert!(
        !msgs[stopping..].iter().any(|m| m.contains("WATCHDOG=1")),
        "a watchdog ping after STOPPING=1: {msgs:?}"
    );
}

#[test]
fn abstract_socket_without_watchdog_gets_ready_and_no_pings() {
    let mut inst = Instance::new("sdabstract");
    let name = format!("handeye-it-sd-{}-{}", std::process::id(), inst.prefix.len());
    use std::os::linux::net::SocketAddrExt;
    let addr = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
    let sock = UnixDatagram::bind_addr(&addr).unwrap();
    let at = format!("@{name}");
    let daemon = inst.start_daemon_env("", &[], &[("NOTIFY_SOCKET", at.as_str())]);
    let reader = Reader::new(sock);
    let ok = reader.wait(Duration::from_secs(30), |m| count(m, "READY=1") == 1);
    assert!(
        ok,
        "messages: {:?}\nlog: {}",
        reader.snapshot(),
        inst.log(daemon)
    );
    std::thread::sleep(Duration::from_millis(500));
    let msgs = reader.snapshot();
    assert_eq!(count(&msgs, "WATCHDOG=1"), 0, "{msgs:?}");
    inst.signal(daemon, Signal::TERM);
    assert_eq!(
        inst.wait_exit(daemon, Duration::from_secs(20)),
        Some(0),
        "{}",
        inst.log(daemon)
    );
}
