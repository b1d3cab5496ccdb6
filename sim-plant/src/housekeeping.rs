//! The plant's own iceoryx2 housekeeping thread (`docs/operations.md` §7): about once a second,
//! the resources of dead processes of the instance (a killed daemon, client or earlier plant)
//! are removed, with the leftovers iceoryx2's dead-node cleanup cannot see, even while no daemon
//! runs. A thread of its own, on a node of its own: nothing it waits on can delay the plant's
//! loop or its latency reports, and they cannot delay it.

use anyhow::{anyhow, Result};
use handeye_contract::iox_files::Housekeeping;
use handeye_contract::ipc::IpcSettings;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often a round runs.
pub const PERIOD: Duration = Duration::from_secs(1);

/// Starts the thread; it ends soon after `stop` is set.
pub fn spawn(
    settings: IpcSettings,
    stop: Arc<AtomicBool>,
) -> Result<std::thread::JoinHandle<Result<()>>> {
    std::thread::Builder::new()
        .name("iox-housekeeping".into())
        .spawn(move || {
            let node = settings.node("sim-plant_housekeeping")?;
            let mut hk = Housekeeping::new(&settings, &node)?;
            let mut last = Instant::now();
            while !stop.load(Ordering::Relaxed) {
                if last.elapsed() >= PERIOD {
                    let round = hk.run(&node);
                    if !round.sweep.removed.is_empty() {
                        let names: Vec<String> = round
                            .sweep
                            .removed
                            .iter()
                            .map(|l| format!("{} ({:?})", l.path.display(), l.reason))
                            .collect();
                        eprintln!(
                            "sim-plant: removed {} leftover iceoryx2 files of dead processes: {}",
                            names.len(),
                            names.join(", ")
                        );
                    }
                    last = Instant::now();
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            Ok(())
        })
        .map_err(|e| anyhow!("cannot start the iceoryx2 housekeeping thread: {e}"))
}
