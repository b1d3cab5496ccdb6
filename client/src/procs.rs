//! The `sim-plant` and `handeyed` child processes that `demo` and `scenario run` start: found
//! next to `handeyectl`, and held in `core::process::Children`, which stops them with SIGTERM
//! (then SIGKILL) and reaps them when dropped, never signalling one already reaped.

use anyhow::{anyhow, bail, Context};
use handeye_contract::process::{self, Child};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Child processes by name.
#[derive(Default)]
pub struct Children(process::Children);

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
        self.0.push(Child::new(bin, child));
        Ok(())
    }

    /// Fails if a child has exited.
    pub fn check(&mut self) -> anyhow::Result<()> {
        if let Some((name, st)) = self.0.first_exited() {
            bail!("{name} exited early with {st} (see its log or stderr)");
        }
        Ok(())
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for name in self.0.stop_all() {
            eprintln!("handeyectl: {name} did not stop on SIGTERM; killed it");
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
