//! The systemd notification protocol (`sd_notify(3)`), without libsystemd: datagrams of
//! newline-separated `KEY=VALUE` assignments sent to the Unix socket named by `$NOTIFY_SOCKET`
//! (a path, or an abstract name written with a leading `@`).
//!
//! `handeyed` sends `READY=1` once it serves (servo loop running, control and report services
//! up), `STATUS=…` on mode changes and periodically (control thread), `WATCHDOG=1` from the
//! supervisor thread only while the servo loop's cycle counter advances, at half of
//! `$WATCHDOG_USEC`, and `STOPPING=1` on SIGTERM. Without `$NOTIFY_SOCKET` nothing is sent.

use std::io;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Longest wait for room in the receiver's queue before a message is dropped.
pub const SEND_TIMEOUT: Duration = Duration::from_millis(50);

/// A connection to the service manager's notification socket.
pub struct Notifier {
    sock: UnixDatagram,
    addr: SocketAddr,
}

/// Parses a `$NOTIFY_SOCKET` value: an absolute path, or `@name` for an abstract socket.
pub fn parse_address(s: &str) -> io::Result<SocketAddr> {
    if let Some(name) = s.strip_prefix('@') {
        use std::os::linux::net::SocketAddrExt;
        SocketAddr::from_abstract_name(name.as_bytes())
    } else if s.starts_with('/') {
        SocketAddr::from_pathname(s)
    } else {
        Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("NOTIFY_SOCKET={s:?} is neither an absolute path nor an @abstract name"),
        ))
    }
}

impl Notifier {
    /// From `$NOTIFY_SOCKET`; None when it is unset or empty.
    pub fn from_env() -> Option<io::Result<Self>> {
        let v = std::env::var("NOTIFY_SOCKET").ok()?;
        if v.is_empty() {
            return None;
        }
        Some(Self::new(&v))
    }

    /// A notifier for socket address `s` (see [`parse_address`]).
    pub fn new(s: &str) -> io::Result<Self> {
        let addr = parse_address(s)?;
        let sock = UnixDatagram::unbound()?;
        // A receiver that does not read (its queue full) must not hang the sending thread.
        sock.set_write_timeout(Some(SEND_TIMEOUT))?;
        Ok(Self { sock, addr })
    }

    /// Sends one datagram, e.g. `"READY=1\nSTATUS=serving"`; gives up after [`SEND_TIMEOUT`].
    pub fn send(&self, msg: &str) -> io::Result<()> {
        self.sock
            .send_to_addr(msg.as_bytes(), &self.addr)
            .map(|_| ())
    }
}

/// The watchdog interval from `$WATCHDOG_USEC` (honoured only when `$WATCHDOG_PID` is unset or
/// names this process).
pub fn watchdog_interval() -> Option<Duration> {
    if let Ok(pid) = std::env::var("WATCHDOG_PID") {
        if pid.trim().parse::<u32>().ok() != Some(std::process::id()) {
            return None;
        }
    }
    let us: u64 = std::env::var("WATCHDOG_USEC").ok()?.trim().parse().ok()?;
    (us > 0).then(|| Duration::from_micros(us))
}

/// The supervisor thread: pings the watchdog at half its interval while `heartbeat` (the servo
/// loop's cycle counter) advances; on shutdown sends `STOPPING=1` and returns. Never pings a
/// stalled loop, so systemd restarts a daemon whose loop hangs.
pub fn supervise(
    n: &Notifier,
    watchdog: Option<Duration>,
    heartbeat: &Arc<AtomicU64>,
    stopping: impl Fn() -> bool,
) {
    let half = watchdog.map(|w| w / 2);
    let step = half
        .map(|h| h.min(Duration::from_millis(20)))
        .unwrap_or(Duration::from_millis(20));
    let mut last_seen = heartbeat.load(Ordering::Relaxed);
    let mut next_ping = Instant::now() + half.unwrap_or_default();
    loop {
        if stopping() {
            let _ = n.send("STOPPING=1\nSTATUS=stopping: bringing the arm to rest");
            return;
        }
        if let Some(h) = half {
            if Instant::now() >= next_ping {
                let beat = heartbeat.load(Ordering::Relaxed);
                if beat != last_seen {
                    let _ = n.send("WATCHDOG=1");
                    last_seen = beat;
                }
                next_ping += h;
                if next_ping < Instant::now() {
                    next_ping = Instant::now() + h;
                }
            }
        }
        std::thread::sleep(step);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recv_all(s: &UnixDatagram, wait: Duration) -> Vec<String> {
        s.set_read_timeout(Some(wait)).unwrap();
        let mut out = Vec::new();
        let mut buf = [0u8; 4096];
        while let Ok(n) = s.recv(&mut buf) {
            out.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        }
        out
    }

    #[test]
    fn sends_to_a_path_and_to_an_abstract_name() {
        let dir = std::env::temp_dir().join(format!("handeyed-notify-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let path = dir.join("notify.sock");
        let _ = std::fs::remove_file(&path);
        let rx = UnixDatagram::bind(&path).unwrap();
        Notifier::new(path.to_str().unwrap())
            .unwrap()
            .send("READY=1")
            .unwrap();
        assert_eq!(recv_all(&rx, Duration::from_millis(200)), ["READY=1"]);

        use std::os::linux::net::SocketAddrExt;
        let name = format!("handeyed-notify-test-{}", std::process::id());
        let abs = SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let rx2 = UnixDatagram::bind_addr(&abs).unwrap();
        Notifier::new(&format!("@{name}"))
            .unwrap()
            .send("STATUS=x")
            .unwrap();
        assert_eq!(recv_all(&rx2, Duration::from_millis(200)), ["STATUS=x"]);
        let _ = std::fs::remove_dir_all(&dir);
        assert!(parse_address("relative").is_err());
    }

    #[test]
    fn pings_only_while_the_heartbeat_advances_then_stops() {
        use std::os::linux::net::SocketAddrExt;
        let name = format!("handeyed-wd-test-{}", std::process::id());
        let rx = UnixDatagram::bind_addr(&SocketAddr::from_abstract_name(name.as_bytes()).unwrap())
            .unwrap();
        // Read all the time, as systemd does, into a shared list.
        let got = Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
        let reader_done = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (g2, d2) = (got.clone(), reader_done.clone());
        let reader = std::thread::spawn(move || {
            rx.set_read_timeout(Some(Duration::from_millis(5))).unwrap();
            let mut buf = [0u8; 256];
            while !d2.load(Ordering::SeqCst) {
                if let Ok(n) = rx.recv(&mut buf) {
                    g2.lock()
                        .unwrap()
                        .push(String::from_utf8_lossy(&buf[..n]).into_owned());
                }
            }
        });
        let n = Notifier::new(&format!("@{name}")).unwrap();
        let beat = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (b2, s2) = (beat.clone(), stop.clone());
        let t = std::thread::spawn(move || {
            supervise(&n, Some(Duration::from_millis(20)), &b2, || {
                s2.load(Ordering::SeqCst)
            })
        });
        // Stalled loop: no pings.
        std::thread::sleep(Duration::from_millis(100));
        let stalled = got.lock().unwrap().clone();
        assert!(stalled.is_empty(), "{stalled:?}");
        // Advancing loop: pings.
        for k in 1..=20 {
            beat.store(k, Ordering::Relaxed);
            std::thread::sleep(Duration::from_millis(10));
        }
        stop.store(true, Ordering::SeqCst);
        t.join().unwrap();
        std::thread::sleep(Duration::from_millis(50));
        reader_done.store(true, Ordering::SeqCst);
        reader.join().unwrap();
        let msgs = got.lock().unwrap().clone();
        assert!(msgs.iter().any(|m| m == "WATCHDOG=1"), "{msgs:?}");
        assert!(msgs.last().unwrap().starts_with("STOPPING=1"), "{msgs:?}");
    }
}
