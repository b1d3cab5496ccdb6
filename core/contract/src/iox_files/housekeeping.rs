//! The periodic round a process runs: sweep, iceoryx2's dead-node cleanup, then the totals.

use super::*;

/// The periodic iceoryx2 housekeeping of a process: [`Sweeper::sweep`], then
/// `try_cleanup_dead_nodes`, then the instance's [`Usage`]. Run [`Housekeeping::run`] about
/// once a second on a non-real-time thread.
#[derive(Debug)]
pub struct Housekeeping {
    cfg: iceoryx2::config::Config,
    sweeper: Sweeper,
}

/// What one [`Housekeeping::run`] did and saw.
#[derive(Debug, Default, Clone)]
pub struct Round {
    /// The sweep.
    pub sweep: SweepReport,
    /// Dead nodes iceoryx2 removed.
    pub cleaned: u64,
    /// The instance's files after it.
    pub usage: Usage,
}

impl Housekeeping {
    /// Housekeeping for `node`'s instance (`settings`).
    pub fn new(
        settings: &crate::ipc::IpcSettings,
        node: &iceoryx2::node::Node<crate::ipc::IoxService>,
    ) -> Result<Self, crate::ipc::IpcError> {
        Ok(Self {
            cfg: settings.iceoryx2_config()?,
            sweeper: Sweeper::new(Instance::of(settings), Some(node.id().value())),
        })
    }

    /// The sweeper (its running totals).
    pub fn sweeper(&self) -> &Sweeper {
        &self.sweeper
    }

    /// One round.
    pub fn run(&mut self, node: &iceoryx2::node::Node<crate::ipc::IoxService>) -> Round {
        let sweep = match list_nodes(&self.cfg) {
            Some(listed) => self.sweeper.sweep(&listed),
            None => SweepReport::default(),
        };
        // iceoryx2's cleanup would hang on an empty segment (Reason::EmptySegment): wait until
        // the sweep has removed it (a few seconds).
        let own_shm = self.sweeper.instance.prefix != DEFAULT_PREFIX;
        let empty_segment = own_shm
            && self
                .sweeper
                .instance
                .files()
                .iter()
                .any(|f| f.shm && f.bytes == 0);
        let cleaned = if empty_segment {
            0
        } else {
            node.try_cleanup_dead_nodes().cleanups
        };
        Round {
            sweep,
            cleaned,
            usage: self.sweeper.instance.usage(),
        }
    }
}
