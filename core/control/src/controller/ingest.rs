//! The frame intake of a cycle: the newest sample through the gate (a repeated `seq` refused
//! as out of order, a restarted plant's stream accepted once the old one is stale), the camera's
//! measured timing, and the newest frame's validity and identity; and whether the newest frame
//! is stale.

use super::Controller;
use crate::estimator::Rejection;
use crate::mapping::InverseMapping;
use handeye_contract::ipc::{validity, FeatureSample};

impl<M: InverseMapping> Controller<M> {
    /// Takes the newest sample through the gate (accepting a restarted plant's stream once the
    /// old one is stale), into the camera timing, and records it; true when it is a new valid
    /// frame, and the rejection when it was refused.
    pub(super) fn ingest(&mut self, f: &FeatureSample, now_ns: u64) -> (bool, Option<Rejection>) {
        // A repeated `seq` is rejected and counted as out of order: the daemon's subscriber only
        // hands over newly received samples, so a repeat means the plant sent it twice.
        let limit = self.timing.limit_ns();
        let mut check = self.gate.check(f, now_ns, limit);
        if check == Err(Rejection::OutOfOrder)
            && f.seq <= self.gate.last_seq()
            && self.is_stale(now_ns)
        {
            // A restarted plant counts from 1 again: accept once the old stream is stale.
            self.gate.reset();
            self.timing.restart();
            check = self.gate.check(f, now_ns, limit);
        }
        if let Err(r) = check {
            self.rejected += 1;
            self.rejections[r.index()] += 1;
            return (false, Some(r));
        }
        self.gate.pass(f);
        self.timing.frame(f.capture_time_ns, now_ns);
        self.last_frame_ns = Some(f.capture_time_ns);
        if f.valid != validity::VALID {
            self.filter.reset();
            self.last_valid = false;
            return (false, None);
        }
        self.last_valid = true;
        self.feature_seq = f.seq;
        self.feature_capture_ns = f.capture_time_ns;
        (true, None)
    }

    /// No frame yet, or the newest older than the freshness limit.
    pub(super) fn is_stale(&self, now_ns: u64) -> bool {
        match self.last_frame_ns {
            None => true,
            Some(t) => now_ns.saturating_sub(t) > self.timing.limit_ns(),
        }
    }
}
