//! The peer's clock as seen from here. Time stamps on the wire are CLOCK_MONOTONIC of the host
//! that made them; two hosts' monotonic clocks have unrelated origins. The receiving bridge
//! measures the offset with a ping exchange and maps every received time stamp into its own
//! clock before publishing locally, so that the daemon's freshness checks (now − capture) and
//! the estimator's latency compensation measure the real age, link included.
//!
//! One exchange: the local bridge reads its clock (`t0`), asks the peer for its clock (`tp`), and
//! reads its clock again when the answer arrives (`t3`). If both legs take the same time, the
//! peer read `tp` at local time (t0 + t3) / 2, so offset = tp − (t0 + t3) / 2; the error is at
//! most half the round trip's asymmetry, itself at most (t3 − t0) / 2. Of the last
//! [`OffsetEstimator::window`] exchanges the one with the shortest round trip is kept (the one
//! least disturbed by queueing, as NTP's clock filter does), and its half round trip is the
//! link's one-way latency estimate. Monotonic clocks do not step, and their rates differ by
//! parts per million, so a window of a few seconds tracks them.

/// One ping exchange, all in nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exchange {
    /// Local clock when the ping left.
    pub t0: u64,
    /// The peer's clock when it answered.
    pub peer: u64,
    /// Local clock when the answer arrived.
    pub t3: u64,
}

impl Exchange {
    /// Round trip, ns.
    pub fn rtt(&self) -> u64 {
        self.t3.saturating_sub(self.t0)
    }
    /// Peer clock minus local clock, ns, assuming symmetric legs.
    pub fn offset(&self) -> i64 {
        let mid = (self.t0 as i128 + self.t3 as i128) / 2;
        (self.peer as i128 - mid).clamp(i64::MIN as i128, i64::MAX as i128) as i64
    }
}

/// The current estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Estimate {
    /// Peer clock minus local clock, ns.
    pub offset_ns: i64,
    /// Round trip of the exchange the offset comes from, ns.
    pub rtt_ns: u64,
    /// One-way latency estimate, ns (half that round trip).
    pub one_way_ns: u64,
}

/// Keeps the last exchanges and estimates the peer's clock offset from the best of them.
#[derive(Debug, Clone)]
pub struct OffsetEstimator {
    ring: Vec<Exchange>,
    next: usize,
    window: usize,
    exchanges: u64,
    refused: u64,
}

impl OffsetEstimator {
    /// An estimator over the last `window` exchanges (at least 1).
    pub fn new(window: usize) -> Self {
        let window = window.max(1);
        Self {
            ring: Vec::with_capacity(window),
            next: 0,
            window,
            exchanges: 0,
            refused: 0,
        }
    }

    /// The window length.
    pub fn window(&self) -> usize {
        self.window
    }

    /// Adds one exchange; one whose answer came before its question (t3 < t0) is refused.
    pub fn add(&mut self, x: Exchange) -> bool {
        if x.t3 < x.t0 {
            self.refused += 1;
            return false;
        }
        if self.ring.len() < self.window {
            self.ring.push(x);
        } else {
            self.ring[self.next] = x;
        }
        self.next = (self.next + 1) % self.window;
        self.exchanges += 1;
        true
    }

    /// Exchanges accepted since start.
    pub fn exchanges(&self) -> u64 {
        self.exchanges
    }

    /// Exchanges refused since start.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// The estimate from the shortest round trip in the window; None before the first exchange.
    pub fn estimate(&self) -> Option<Estimate> {
        let best = self.ring.iter().min_by_key(|x| x.rtt())?;
        Some(Estimate {
            offset_ns: best.offset(),
            rtt_ns: best.rtt(),
            one_way_ns: best.rtt() / 2,
        })
    }
}

/// Maps a peer time stamp into the local clock: `peer − offset`, saturating at 1 (0 means "no
/// time stamp" on the wire).
pub fn to_local(peer_ns: u64, offset_ns: i64) -> u64 {
    let t = peer_ns as i128 - offset_ns as i128;
    t.clamp(1, u64::MAX as i128) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A peer whose clock is `offset` ahead, reached over legs of `up` and `down` ns.
    fn exchange(t0: u64, offset: i64, up: u64, down: u64) -> Exchange {
        let peer = (t0 + up) as i64 + offset;
        Exchange {
            t0,
            peer: peer as u64,
            t3: t0 + up + down,
        }
    }

    #[test]
    fn symmetric_legs_give_the_exact_offset() {
        let mut e = OffsetEstimator::new(8);
        assert_eq!(e.estimate(), None);
        e.add(exchange(1_000_000, 5_000_000_000, 40_000, 40_000));
        let est = e.estimate().unwrap();
        assert_eq!(est.offset_ns, 5_000_000_000);
        assert_eq!(est.rtt_ns, 80_000);
        assert_eq!(est.one_way_ns, 40_000);
        // A peer behind us: a negative offset.
        e = OffsetEstimator::new(8);
        e.add(exchange(9_000_000_000, -3_000_000_000, 10, 10));
        assert_eq!(e.estimate().unwrap().offset_ns, -3_000_000_000);
    }

    #[test]
    fn the_shortest_round_trip_in_the_window_wins() {
        let mut e = OffsetEstimator::new(4);
        let offset = 1_234_567;
        // A queued (asymmetric) exchange is off by half its asymmetry...
        e.add(exchange(1_000, offset, 500_000, 50_000));
        assert_eq!(e.estimate().unwrap().offset_ns, offset + 225_000);
        // ... and replaced by a clean one.
        e.add(exchange(2_000_000, offset, 50_000, 50_000));
        assert_eq!(e.estimate().unwrap().offset_ns, offset);
        // The clean one ages out of the window after 4 more.
        for k in 0..4 {
            e.add(exchange(10_000_000 + k * 1_000_000, offset, 70_000, 90_000));
        }
        let est = e.estimate().unwrap();
        assert_eq!(est.rtt_ns, 160_000);
        assert_eq!(est.offset_ns, offset - 10_000);
    }

    #[test]
    fn the_error_is_bounded_by_half_the_round_trip() {
        let offset = -987_654_321;
        for (up, down) in [(1, 999_999), (999_999, 1), (300_000, 700_000)] {
            let x = exchange(5_000_000_000, offset, up, down);
            assert!((x.offset() - offset).unsigned_abs() <= x.rtt() / 2);
        }
    }

    #[test]
    fn an_answer_before_its_question_is_refused() {
        let mut e = OffsetEstimator::new(2);
        assert!(!e.add(Exchange {
            t0: 10,
            peer: 5,
            t3: 9
        }));
        assert_eq!((e.exchanges(), e.refused()), (0, 1));
        assert_eq!(e.estimate(), None);
    }

    #[test]
    fn mapping_subtracts_the_offset_and_never_gives_zero() {
        assert_eq!(to_local(5_000_100, 5_000_000), 100);
        assert_eq!(to_local(100, -50), 150);
        assert_eq!(to_local(100, 1_000), 1);
    }
}
