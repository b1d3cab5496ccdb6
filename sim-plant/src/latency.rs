//! End-to-end latency measured at the plant: from a frame's capture to the first command
//! computed from it arriving here (the command's `feature_capture_time_ns` names the frame it
//! answers). The plant's loop records into a preallocated histogram and hands it over once per
//! [`INTERVAL_NS`] through a [`Rotor`] double buffer, never waiting; a reporting thread
//! serializes each interval's histogram (HdrHistogram V2 compressed) and publishes it on
//! `plant_latency`, where `handeyed` adds it to its reports (`docs/ipc.md` §3.9).
//!
//! The reporting thread polls ([`POLL`]) instead of blocking on the channel: a receiver blocked
//! in `recv` would make every hand-off of the loop take the channel's waker lock and wake it with
//! a syscall. With nobody blocked, the loop's `try_send`/`try_recv` are a few atomic operations.

use anyhow::{anyhow, Context, Result};
use crossbeam_channel::TryRecvError;
use handeye_contract::ipc::{self, Command, IpcSettings, PlantLatency, BLOB_CAPACITY};
use handeye_contract::latency::{encode, new_histogram, rotor, Hist, Rotor, RotorPeer};
use iceoryx2::port::update_connections::UpdateConnections;
use std::time::Duration;

/// Length of one reporting interval, ns (1 s).
pub const INTERVAL_NS: u64 = 1_000_000_000;

/// How often the reporting thread looks for a full interval (and for new subscribers).
pub const POLL: Duration = Duration::from_millis(20);

/// One interval's end-to-end histogram.
pub struct Interval {
    /// Capture → receipt, ns.
    pub hist: Hist,
    /// Interval start (CLOCK_MONOTONIC ns).
    pub start_ns: u64,
    /// Interval end.
    pub end_ns: u64,
}

impl Interval {
    fn new() -> Self {
        Self {
            hist: new_histogram(),
            start_ns: 0,
            end_ns: 0,
        }
    }
}

/// The loop's side: records one value per answered frame. Never allocates or blocks.
pub struct E2e {
    rotor: Rotor<Interval>,
    last_answered: u64,
}

impl E2e {
    /// A recorder whose first interval starts at `now_ns`, and the reporting side.
    pub fn new(now_ns: u64) -> (Self, RotorPeer<Interval>) {
        let mut first = Interval::new();
        first.start_ns = now_ns;
        let (rotor, peer) = rotor(first, Interval::new());
        (
            Self {
                rotor,
                last_answered: 0,
            },
            peer,
        )
    }

    /// A command received at `receipt_ns`: records its end-to-end latency when it is the first
    /// one answering its frame.
    #[inline]
    pub fn on_command(&mut self, cmd: &Command, receipt_ns: u64) {
        if cmd.feature_seq != 0 && cmd.feature_seq != self.last_answered {
            self.last_answered = cmd.feature_seq;
            self.rotor
                .current()
                .hist
                .saturating_record(receipt_ns.saturating_sub(cmd.feature_capture_time_ns));
        }
    }

    /// Once per step: hands the interval over when it is complete.
    #[inline]
    pub fn end_step(&mut self, now_ns: u64) {
        if now_ns.saturating_sub(self.rotor.current().start_ns) < INTERVAL_NS {
            return;
        }
        self.rotor.rotate(|out, inc| {
            out.end_ns = now_ns;
            inc.start_ns = now_ns;
        });
    }

    /// After the loop: hands the partial interval over.
    pub fn finish(self, now_ns: u64) {
        self.rotor.finish(|i| i.end_ns = now_ns);
    }
}

/// Fills a [`PlantLatency`] payload; None when the encoding does not fit.
pub fn payload(seq: u64, i: &Interval) -> Option<PlantLatency> {
    let bytes = encode(&i.hist);
    if bytes.len() > BLOB_CAPACITY {
        return None;
    }
    let mut p = PlantLatency {
        seq,
        start_time_ns: i.start_ns,
        end_time_ns: i.end_ns,
        count: i.hist.len(),
        len: bytes.len() as u32,
        ..Default::default()
    };
    p.data[..bytes.len()].copy_from_slice(&bytes);
    Some(p)
}

/// Whether the loop side is still there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Drained {
    /// Every interval handed over so far was published; the loop goes on.
    Idle,
    /// The loop has finished and its last interval was published.
    Finished,
}

/// The reporting side's state between polls.
pub struct Reporter {
    peer: RotorPeer<Interval>,
    seq: u64,
    warned: bool,
}

impl Reporter {
    /// The reporting side of an [`E2e`].
    pub fn new(peer: RotorPeer<Interval>) -> Self {
        Self {
            peer,
            seq: 0,
            warned: false,
        }
    }

    /// Publishes every interval handed over so far with `publish`, and returns each emptied to
    /// the loop; never blocks.
    pub fn drain(&mut self, mut publish: impl FnMut(PlantLatency)) -> Drained {
        loop {
            match self.peer.full.try_recv() {
                Ok(mut i) => {
                    self.seq += 1;
                    match payload(self.seq, &i) {
                        Some(p) => publish(p),
                        None if !self.warned => {
                            eprintln!(
                                "sim-plant: warning: an end-to-end latency histogram does not \
                                 fit in {BLOB_CAPACITY} bytes; such intervals are not reported"
                            );
                            self.warned = true;
                        }
                        None => {}
                    }
                    i.hist.reset();
                    let _ = self.peer.spare.try_send(i);
                }
                Err(TryRecvError::Empty) => return Drained::Idle,
                Err(TryRecvError::Disconnected) => return Drained::Finished,
            }
        }
    }
}

/// The reporting thread: every [`POLL`], publishes the intervals handed over and returns them
/// emptied; ends when the loop has finished.
pub fn spawn_reporter(
    settings: IpcSettings,
    peer: RotorPeer<Interval>,
) -> Result<std::thread::JoinHandle<Result<()>>> {
    std::thread::Builder::new()
        .name("latency".into())
        .spawn(move || {
            let node = settings.node("sim-plant_latency")?;
            let svc = ipc::open_latency_stream(&node, &settings)?;
            let publisher = svc
                .publisher_builder()
                .create()
                .context("cannot create the plant-latency publisher")?;
            let mut reporter = Reporter::new(peer);
            loop {
                // Connect to a new subscriber (a restarted daemon) promptly, not only at the next
                // report a second later.
                let _ = publisher.update_connections();
                let drained = reporter.drain(|p| {
                    let _ = publisher.send_copy(p);
                });
                if drained == Drained::Finished {
                    return Ok(());
                }
                std::thread::sleep(POLL);
            }
        })
        .map_err(|e| anyhow!("cannot start the latency reporting thread: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_contract::latency::decode;

    #[test]
    fn records_once_per_answered_frame_and_encodes() {
        let (mut e, peer) = E2e::new(0);
        let cmd = |feature_seq, cap| Command {
            feature_seq,
            feature_capture_time_ns: cap,
            ..Default::default()
        };
        e.on_command(&cmd(0, 0), 10); // no frame answered yet
        e.on_command(&cmd(1, 1_000), 3_000);
        e.on_command(&cmd(1, 1_000), 4_000); // the same frame again
        e.on_command(&cmd(2, 5_000), 6_500);
        e.end_step(INTERVAL_NS);
        let i = peer.full.try_recv().unwrap();
        assert_eq!(i.hist.len(), 2);
        assert_eq!((i.start_ns, i.end_ns), (0, INTERVAL_NS));
        let p = payload(7, &i).unwrap();
        let h = decode(&p.data[..p.len as usize]).unwrap();
        assert_eq!(h.len(), 2);
        assert_eq!(p.count, 2);
        assert!(h.equivalent(h.max(), 2_000));
    }

    #[test]
    fn the_reporter_publishes_each_handed_over_interval_returns_it_and_sees_the_end() {
        let (mut e, peer) = E2e::new(0);
        let mut r = Reporter::new(peer);
        let mut published = Vec::new();
        assert_eq!(r.drain(|p| published.push(p)), Drained::Idle);
        assert!(published.is_empty(), "nothing handed over yet");
        let answer = |feature_seq, cap| Command {
            feature_seq,
            feature_capture_time_ns: cap,
            ..Default::default()
        };
        e.on_command(&answer(1, 1_000), 4_000);
        e.end_step(INTERVAL_NS);
        assert_eq!(r.drain(|p| published.push(p)), Drained::Idle);
        assert_eq!(published.len(), 1);
        assert_eq!((published[0].seq, published[0].count), (1, 1));
        // The emptied interval came back: the next hand-over finds a spare and rotates again.
        e.on_command(&answer(2, 2 * INTERVAL_NS), 2 * INTERVAL_NS + 7_000);
        e.end_step(2 * INTERVAL_NS);
        assert_eq!(r.drain(|p| published.push(p)), Drained::Idle);
        assert_eq!(published.len(), 2);
        assert_eq!((published[1].seq, published[1].count), (2, 1));
        assert_eq!(
            (published[1].start_time_ns, published[1].end_time_ns),
            (INTERVAL_NS, 2 * INTERVAL_NS)
        );
        // The loop finishes: its partial interval, then the end.
        e.finish(2 * INTERVAL_NS + 10);
        assert_eq!(r.drain(|p| published.push(p)), Drained::Finished);
        assert_eq!(published.len(), 3);
        assert_eq!(published[2].count, 0);
    }
}
