//! Child processes that their parent stops and reaps: the `handeyed` and `sim-plant` children
//! of `handeyectl demo` and `scenario run`, and those of the integration tests.
//!
//! Signalling a child by its process id is only safe while the child has not been reaped: a
//! process that has exited keeps its id as a zombie until its parent waits for it, and after
//! that the kernel may give the id to an unrelated process. [`Child::signal`] therefore first
//! asks whether the child has exited (`try_wait`, which reaps it if so) and sends nothing to a
//! child that has; std's `Child` remembers a reaped status, so a later call does not signal
//! either. A [`Child`] is killed and reaped when dropped; [`Children`] stops every child it holds when dropped: SIGTERM to all, a grace
//! period, then SIGKILL and a wait for those still running, so no child outlives its owner and
//! none is left a zombie.
//!
//! Not for the real-time path (it sleeps and allocates).

use rustix::process::Pid;
use std::io;
use std::process::ExitStatus;
use std::time::{Duration, Instant};

pub use rustix::process::Signal;

/// How long [`Children`] waits after SIGTERM before SIGKILL, unless told otherwise.
pub const DEFAULT_GRACE: Duration = Duration::from_secs(5);

/// How often a wait polls the child.
const POLL: Duration = Duration::from_millis(10);

/// One child process with a name for messages; killed (if still running) and reaped on drop.
#[derive(Debug)]
pub struct Child {
    name: String,
    child: std::process::Child,
}

/// How [`Child::stop`] ended a child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stopped {
    /// Its exit status.
    pub status: ExitStatus,
    /// It had to be killed (SIGKILL) because it did not exit within the grace period.
    pub killed: bool,
}

impl Child {
    /// Takes ownership of a spawned `child`, named `name` in messages.
    pub fn new(name: impl Into<String>, child: std::process::Child) -> Self {
        Self {
            name: name.into(),
            child,
        }
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its process id (only meaningful while it has not been reaped).
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// The std child, for its pipes (`stdout`, `stderr`).
    pub fn inner_mut(&mut self) -> &mut std::process::Child {
        &mut self.child
    }

    /// Its exit status if it has exited (reaping it), without waiting.
    pub fn try_wait(&mut self) -> io::Result<Option<ExitStatus>> {
        self.child.try_wait()
    }

    /// Sends `sig` unless the child has already exited. Returns whether it was sent: `false`
    /// when the child had exited (it is reaped now, and its id is never signalled again).
    pub fn signal(&mut self, sig: Signal) -> io::Result<bool> {
        if self.child.try_wait()?.is_some() {
            return Ok(false);
        }
        // Not reaped: only this process reaps it, so the id still names our child (at worst a
        // zombie, to which the signal does nothing).
        rustix::process::kill_process(Pid::from_child(&self.child), sig)?;
        Ok(true)
    }

    /// Waits for it to exit.
    pub fn wait(&mut self) -> io::Result<ExitStatus> {
        self.child.wait()
    }

    /// Waits at most `guard` for it to exit; `None` if it is still running then.
    pub fn wait_timeout(&mut self, guard: Duration) -> io::Result<Option<ExitStatus>> {
        let deadline = Instant::now() + guard;
        loop {
            if let Some(st) = self.child.try_wait()? {
                return Ok(Some(st));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            std::thread::sleep(POLL.min(deadline - now));
        }
    }

    /// Kills it (SIGKILL, unless it has exited) and waits for it.
    pub fn kill(&mut self) -> io::Result<ExitStatus> {
        // std's kill does nothing to a child it has already reaped.
        self.child.kill()?;
        self.child.wait()
    }

    /// SIGTERM, up to `grace` for it to exit, then SIGKILL; reaped either way.
    pub fn stop(&mut self, grace: Duration) -> io::Result<Stopped> {
        self.signal(Signal::TERM)?;
        if let Some(status) = self.wait_timeout(grace)? {
            return Ok(Stopped {
                status,
                killed: false,
            });
        }
        Ok(Stopped {
            status: self.kill()?,
            killed: true,
        })
    }
}

/// A child still running when dropped is killed (SIGKILL) and reaped; one that has exited is
/// only reaped. (Inside [`Children`] the set has stopped it gracefully first.)
impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.kill();
    }
}

/// A set of children, stopped together when dropped (SIGTERM to all, one shared grace period,
/// then SIGKILL for the rest).
#[derive(Debug)]
pub struct Children {
    list: Vec<Child>,
    grace: Duration,
}

impl Default for Children {
    fn default() -> Self {
        Self::new(DEFAULT_GRACE)
    }
}

impl Children {
    /// An empty set whose children get `grace` between SIGTERM and SIGKILL.
    pub fn new(grace: Duration) -> Self {
        Self {
            list: Vec::new(),
            grace,
        }
    }

    /// Adds a child; returns its index.
    pub fn push(&mut self, child: Child) -> usize {
        self.list.push(child);
        self.list.len() - 1
    }

    /// Number of children held (exited ones included).
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// True when none is held.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// The child at `index`.
    pub fn get(&self, index: usize) -> &Child {
        &self.list[index]
    }

    /// The child at `index`.
    pub fn get_mut(&mut self, index: usize) -> &mut Child {
        &mut self.list[index]
    }

    /// The first child that has exited, with its status (reaping those that have).
    pub fn first_exited(&mut self) -> Option<(&str, ExitStatus)> {
        let i = self
            .list
            .iter_mut()
            .position(|c| matches!(c.try_wait(), Ok(Some(_))))?;
        let c = &mut self.list[i];
        let st = c.try_wait().ok().flatten()?;
        Some((c.name(), st))
    }

    /// Stops every child: SIGTERM to those still running, up to the grace period for all of
    /// them together, then SIGKILL and a wait for each one left. Returns the names of those
    /// that had to be killed. Children already stopped are left alone, so a second call does
    /// nothing.
    pub fn stop_all(&mut self) -> Vec<String> {
        for c in &mut self.list {
            let _ = c.signal(Signal::TERM);
        }
        let deadline = Instant::now() + self.grace;
        let mut killed = Vec::new();
        for c in &mut self.list {
            let left = deadline.saturating_duration_since(Instant::now());
            if !matches!(c.wait_timeout(left), Ok(Some(_))) {
                let _ = c.kill();
                killed.push(c.name.clone());
            }
        }
        killed
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.stop_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Command;

    fn sh(script: &str) -> Child {
        Child::new(
            "sh",
            Command::new("sh").args(["-c", script]).spawn().unwrap(),
        )
    }

    /// A child that has exited and been reaped is never signalled again: `signal` says so
    /// instead of sending to an id the kernel may have reused.
    #[test]
    fn an_exited_child_is_not_signalled() {
        let mut c = sh("exit 3");
        let st = c.wait_timeout(Duration::from_secs(10)).unwrap().unwrap();
        assert_eq!(st.code(), Some(3));
        assert!(!c.signal(Signal::TERM).unwrap());
        assert!(!c.signal(Signal::KILL).unwrap());
        // Exited but not yet waited for: signal reaps it first and sends nothing.
        let mut c = sh("exit 4");
        std::thread::sleep(Duration::from_millis(200));
        assert!(!c.signal(Signal::TERM).unwrap());
        assert_eq!(c.try_wait().unwrap().and_then(|s| s.code()), Some(4));
    }

    #[test]
    fn stop_terminates_a_running_child_and_kills_one_that_ignores_sigterm() {
        use std::os::unix::process::ExitStatusExt;
        let mut c = sh("sleep 30");
        let s = c.stop(Duration::from_secs(10)).unwrap();
        assert_eq!(
            (s.status.signal(), s.killed),
            (Some(Signal::TERM.as_raw()), false)
        );
        // The shell ignores SIGTERM and waits in a loop of short sleeps.
        let mut c = sh("trap '' TERM; while :; do sleep 0.05; done");
        std::thread::sleep(Duration::from_millis(200));
        let s = c.stop(Duration::from_millis(300)).unwrap();
        assert_eq!(
            (s.status.signal(), s.killed),
            (Some(Signal::KILL.as_raw()), true)
        );
    }

    #[test]
    fn a_dropped_child_is_killed_and_reaped() {
        let c = sh("sleep 30");
        let pid = c.id();
        assert!(is_our_child(pid));
        drop(c);
        assert!(!is_our_child(pid));
    }

    #[test]
    fn children_stop_together_on_drop_and_report_the_killed() {
        let mut set = Children::new(Duration::from_millis(500));
        let a = set.push(sh("sleep 30"));
        set.push(sh("trap '' TERM; while :; do sleep 0.05; done"));
        set.push(sh("exit 0"));
        std::thread::sleep(Duration::from_millis(200));
        assert_eq!(
            set.first_exited().map(|(n, s)| (n.to_string(), s.code())),
            Some(("sh".into(), Some(0)))
        );
        let pid = set.get(a).id();
        assert_eq!(set.stop_all(), vec!["sh".to_string()]);
        assert!(set.stop_all().is_empty(), "a second stop does nothing");
        // Reaped: no process (or zombie) with that id is a child of ours any more.
        assert!(!is_our_child(pid));
    }

    /// Whether `pid` is a child of this process (its parent id in /proc is ours).
    fn is_our_child(pid: u32) -> bool {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .ok()
            .and_then(|s| {
                let after = s.rsplit_once(')')?.1.split_whitespace().nth(1)?.to_string();
                after.parse::<u32>().ok()
            })
            .is_some_and(|ppid| ppid == std::process::id())
    }
}
