//! The command watchdog of `docs/plant.md` §5, which every Rust plant obeys: the simulation
//! ([`crate::sim::Plant`]) and a hardware driver alike, through [`crate::hardware::ArmSide`],
//! whose provided `cycle` feeds it every command and hands the arm only its decision.
//!
//! It records when each command arrived (by the plant's own clock) and lets the arm apply its
//! acceleration only while it is at most the command timeout old and in Track or Collect mode.
//! Everything else (no command yet, a stale one, a Rest command, an unknown mode, a non-finite
//! acceleration) means: brake to rest. Pure logic, no I/O, no allocation.

use handeye_contract::ipc::{Command, CommandMode};
use handeye_contract::vec3::{self, V3};

/// The newest command received, as judged on receipt.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Received {
    seq: u64,
    /// The acceleration to apply, or None when the command asks for (or forces) rest.
    accel: Option<V3>,
    received_ns: u64,
}

/// Judges incoming commands and decides, each step, whether an acceleration is applied.
#[derive(Debug, Clone, PartialEq)]
pub struct Watchdog {
    timeout_ns: u64,
    newest: Option<Received>,
    last_applied_seq: u64,
    rejected: u64,
}

impl Watchdog {
    /// A watchdog with the given command timeout.
    pub fn new(timeout_ns: u64) -> Self {
        Self {
            timeout_ns,
            newest: None,
            last_applied_seq: 0,
            rejected: 0,
        }
    }

    /// Records a newly received command at `now_ns`. A command with a new `seq` replaces the
    /// earlier one, even when it is malformed (a malformed newest command means rest); a repeat
    /// of the current `seq` is ignored, so a resent command cannot keep itself fresh. Any other
    /// `seq`, lower ones included, counts as new, so that a restarted daemon is obeyed.
    pub fn receive(&mut self, cmd: &Command, now_ns: u64) {
        if self.newest.is_some_and(|n| n.seq == cmd.seq) {
            return;
        }
        let accel = match CommandMode::from_u32(cmd.mode) {
            Some(CommandMode::Track | CommandMode::Collect) if vec3::is_finite(cmd.accel) => {
                Some(cmd.accel)
            }
            Some(CommandMode::Rest) => None,
            _ => {
                self.rejected += 1;
                None
            }
        };
        self.newest = Some(Received {
            seq: cmd.seq,
            accel,
            received_ns: now_ns,
        });
    }

    /// The acceleration to apply at `now_ns`, or None to brake to rest.
    pub fn decide(&mut self, now_ns: u64) -> Option<V3> {
        let r = self.newest?;
        let accel = r.accel?;
        if now_ns.saturating_sub(r.received_ns) > self.timeout_ns {
            return None;
        }
        self.last_applied_seq = r.seq;
        Some(accel)
    }

    /// `seq` of the last command whose acceleration was applied (0: none).
    pub fn last_applied_seq(&self) -> u64 {
        self.last_applied_seq
    }

    /// Commands refused as malformed (unknown mode or non-finite acceleration).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn cmd(seq: u64, mode: u32, accel: V3) -> Command {
        Command {
            seq,
            accel,
            mode,
            ..Default::default()
        }
    }

    #[test]
    fn watchdog_rules() {
        let mut w = Watchdog::new(50 * MS);
        assert_eq!(w.decide(0), None, "no command yet");
        w.receive(&cmd(1, CommandMode::Track as u32, [1.0, 0.0, 0.0]), 10 * MS);
        assert_eq!(w.decide(10 * MS), Some([1.0, 0.0, 0.0]));
        assert_eq!(
            w.decide(60 * MS),
            Some([1.0, 0.0, 0.0]),
            "exactly at the timeout"
        );
        assert_eq!(w.last_applied_seq(), 1);
        assert_eq!(w.decide(60 * MS + 1), None, "stale");
        w.receive(
            &cmd(2, CommandMode::Collect as u32, [0.0, 2.0, 0.0]),
            70 * MS,
        );
        assert_eq!(w.decide(71 * MS), Some([0.0, 2.0, 0.0]));
        w.receive(&cmd(3, CommandMode::Rest as u32, [5.0, 0.0, 0.0]), 72 * MS);
        assert_eq!(w.decide(72 * MS), None, "rest ignores accel");
        w.receive(&cmd(4, 9, [1.0, 0.0, 0.0]), 73 * MS);
        assert_eq!(w.decide(73 * MS), None, "unknown mode");
        w.receive(
            &cmd(5, CommandMode::Track as u32, [f64::NAN, 0.0, 0.0]),
            74 * MS,
        );
        assert_eq!(w.decide(74 * MS), None, "non-finite");
        assert_eq!(w.rejected(), 2);
        assert_eq!(w.last_applied_seq(), 2);
        // A restarted daemon (seq back to 1) is obeyed; a resent seq does not refresh.
        w.receive(&cmd(1, CommandMode::Track as u32, [0.5, 0.0, 0.0]), 80 * MS);
        assert_eq!(w.decide(80 * MS), Some([0.5, 0.0, 0.0]));
        w.receive(
            &cmd(1, CommandMode::Track as u32, [0.5, 0.0, 0.0]),
            120 * MS,
        );
        assert_eq!(w.decide(131 * MS), None, "stale despite the resend");
        assert_eq!(w.last_applied_seq(), 1);
    }
}
