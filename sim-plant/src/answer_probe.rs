//! Benchmark probe (`sim-plant --answer-probe`): how long after a frame's **publication** the
//! command answering it arrives, polled at the plant.
//!
//! The `e2e` histogram of [`crate::latency`] runs from the frame's capture stamp (the physics
//! step's deadline) to the command's receipt at the plant's next physics step, so it includes
//! the plant's own wake-up delay before publishing and the wait for its next step after the
//! answer has arrived. This probe removes both: right after publishing a frame the loop spins on
//! the command subscriber until the command whose `feature_seq` names that frame arrives, the
//! way a raw iceoryx2 ping-pong waits for its pong (`daemon/examples/iox_pingpong.rs`), so the
//! two are comparable in one run (`bench/frame_e2e.sh`).
//!
//! The probe is armed by the first command that answers any frame (the daemon is there and
//! serving): frames published before that are neither waited for nor counted.
//!
//! Spinning holds the plant's loop for up to [`AnswerProbe::budget_ns`] per frame; the physics
//! steps due meanwhile are caught up afterwards. A frame not answered within the budget is
//! counted, not recorded: the percentiles are those of the answered frames, and the count says
//! how many frames waited longer than the budget. (The camera publishes on its own clock, so a
//! stall of the daemon leaves every frame published meanwhile unanswered, whereas the raw
//! ping-pong, which sends its next ping only after the answer, sees one long round trip per
//! stall: report both numbers.) Only for benchmarks: a real rig never waits for its controller.

use handeye_contract::latency::{new_histogram, Hist};

/// Percentiles of the probe, ns, as printed at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ProbeSummary {
    /// Frames answered within the budget.
    pub answered: u64,
    /// Frames not answered within the budget (not in the percentiles).
    pub unanswered: u64,
    /// The budget, ns.
    pub budget_ns: u64,
    /// Median, ns.
    pub p50_ns: u64,
    /// 99th percentile, ns.
    pub p99_ns: u64,
    /// 99.99th percentile, ns.
    pub p99_99_ns: u64,
    /// Largest value, ns.
    pub max_ns: u64,
}

impl ProbeSummary {
    /// One line for the plant's log (parsed by `bench/frame_e2e.sh`).
    pub fn line(&self) -> String {
        let us = |ns: u64| ns as f64 / 1e3;
        format!(
            "answer probe: {} frames answered, {} not within {:.0} us; publication -> command \
             (answered frames) p50 {:.1} p99 {:.1} p99.99 {:.1} max {:.1} us",
            self.answered,
            self.unanswered,
            us(self.budget_ns),
            us(self.p50_ns),
            us(self.p99_ns),
            us(self.p99_99_ns),
            us(self.max_ns)
        )
    }
}

/// The probe's state: a preallocated histogram (recording never allocates) and the counts.
pub struct AnswerProbe {
    hist: Hist,
    /// Longest wait for an answer, ns.
    pub budget_ns: u64,
    unanswered: u64,
    armed: bool,
}

impl AnswerProbe {
    /// A probe that waits at most `budget_ns` (> 0) per frame.
    pub fn new(budget_ns: u64) -> Self {
        Self {
            hist: new_histogram(),
            budget_ns: budget_ns.max(1),
            unanswered: 0,
            armed: false,
        }
    }

    /// A command answering some frame has arrived: from now on every frame is waited for.
    #[inline]
    pub fn arm(&mut self) {
        self.armed = true;
    }

    /// Whether frames are waited for and counted.
    #[inline]
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Frame published at `published_ns`: calls `poll` (which drains the command subscriber and
    /// returns the receipt time of a command answering the frame, if one came) until it answers
    /// or `now()` is past the budget, and records the wait.
    #[inline]
    pub fn await_answer(
        &mut self,
        published_ns: u64,
        mut poll: impl FnMut() -> Option<u64>,
        now: impl Fn() -> u64,
    ) {
        loop {
            if let Some(receipt) = poll() {
                self.hist
                    .saturating_record(receipt.saturating_sub(published_ns));
                return;
            }
            if now().saturating_sub(published_ns) > self.budget_ns {
                self.unanswered += 1;
                return;
            }
            std::hint::spin_loop();
        }
    }

    /// The percentiles of the answered frames so far.
    pub fn summary(&self) -> ProbeSummary {
        let q = |x: f64| self.hist.value_at_quantile(x);
        ProbeSummary {
            answered: self.hist.len(),
            unanswered: self.unanswered,
            budget_ns: self.budget_ns,
            p50_ns: q(0.5),
            p99_ns: q(0.99),
            p99_99_ns: q(0.9999),
            max_ns: self.hist.max(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    #[test]
    fn records_the_wait_for_the_answer_or_the_budget() {
        let mut p = AnswerProbe::new(1_000);
        assert!(!p.armed());
        p.arm();
        // Answered on the third poll, 700 ns after publication.
        let polls = Cell::new(0);
        p.await_answer(
            10_000,
            || {
                polls.set(polls.get() + 1);
                (polls.get() == 3).then_some(10_700)
            },
            || 10_000 + 100 * polls.get(),
        );
        assert_eq!(polls.get(), 3);
        // Never answered: gives up once the clock is past the budget.
        let clock = Cell::new(20_000);
        p.await_answer(
            20_000,
            || None,
            || {
                clock.set(clock.get() + 400);
                clock.get()
            },
        );
        let s = p.summary();
        assert_eq!((s.answered, s.unanswered, s.budget_ns), (1, 1, 1_000));
        assert!(p.hist.equivalent(s.p50_ns, 700), "{s:?}");
        assert!(
            p.hist.equivalent(s.max_ns, 700),
            "only answered frames: {s:?}"
        );
        assert!(
            s.line().contains("1 frames answered, 1 not within 1 us"),
            "{}",
            s.line()
        );
    }
}
