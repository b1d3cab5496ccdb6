//! The `sim-plant` and `handeyed` child processes that `demo` and `scenario run` start: found
//! next to `handeyectl`, stopped with SIGTERM (then SIGKILL) and reaped when dropped.

use anyhow::{anyhow, bail, Context};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Child processes by name.
#[derive(Default)]
pub struct Children(Vec<(String, Child)>);

impl Children {
    /// Starts the sibling binary `bin` with `args`; its stderr goes to `log` (a file created
    /// here) or, without one, to ours.
    pub fn spawn(&mut self, bin: &str, args: &[String], log: Option<&Path>) -> anyhow::Result<()> {
        let mut cmd = Command::new(sibling(bin)?);
        cmd.args(args);
        if let Some(log) = log {
            let f = std::fs::File::create(log)
                .with_context(|| format!("creating {}", log.display()))?;
            cmd.stdout(Stdio::null()).stderr(f);
        }
        let child = cmd.spawn().with_context(|| format!("starting {bin}"))?;
        self.0.push((bin.to_string(), child));
        Ok(())
    }

    /// Fails if a child has exited.
    pub fn check(&mut self) -> anyhow::Result<()> {
        for (name, c) in self.0.iter_mut() {
            if let Ok(Some(st)) = c.try_wait() {
                bail!("{name} exited early with {st} (see its log or stderr)");
            }
        }
        Ok(())
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in self.0.iter_mut() {
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        for (name, c) in self.0.iter_mut() {
            loop {
                match c.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(10))
                    }
                    _ => {
                        eprintln!("handeyectl: {name} did not stop on SIGTERM; killing it");
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
    }
}

/// The path of the binary `name` next to this `handeyectl`.
pub fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating handeyectl")?;
    let p = exe
        .parent()
        .map(|d| d.join(name))
        .ok_or_else(|| anyhow!("no parent dir"))?;
    if !p.exists() {
        bail!(
            "{} not found next to handeyectl; build the workspace first (cargo build --release)",
            p.display()
        );
    }
    Ok(p)
}
