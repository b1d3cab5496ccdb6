//! End-to-end latency measured at the plant: from a frame's capture to the first command
//! computed from it arriving here (the command's `feature_capture_time_ns` names the frame it
//! answers). The plant's loop records into a preallocated histogram and hands it over once per
//! [`INTERVAL_NS`] through a [`Rotor`] double buffer, never waiting; a reporting thread
//! serializes each interval's histogram (HdrHistogram V2 compressed) and publishes it on
//! `plant_latency`, where `handeyed` adds it to its reports (`docs/ipc.md` §3.9).

use anyhow::{anyhow, Result};
use handeye_contract::ipc::{self, Command, IpcSettings, PlantLatency, BLOB_CAPACITY};
use handeye_contract::latency::{encode, new_histogram, rotor, Hist, Rotor, RotorPeer};
use iceoryx2::port::update_connections::UpdateConnections;
use std::time::Duration;

/// Length of one reporting interval, ns (1 s).
pub const INTERVAL_NS: u64 = 1_000_000_000;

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

/// The reporting thread: publishes every interval handed over, returns it emptied, and ends
/// when the loop has finished.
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
                .map_err(|e| anyhow!("cannot create the plant-latency publisher: {e:?}"))?;
            let mut seq = 0u64;
            let mut too_big = false;
            loop {
                // Connect to a new subscriber (a restarted daemon) promptly, not only at the next
                // report a second later.
                let _ = publisher.update_connections();
                match peer.full.recv_timeout(Duration::from_millis(20)) {
                    Ok(mut i) => {
                        seq += 1;
                        match payload(seq, &i) {
                            Some(p) => {
                                let _ = publisher.send_copy(p);
                            }
                            None if !too_big => {
                                eprintln!(
                                    "sim-plant: warning: an end-to-end latency histogram does \
                                     not fit in {BLOB_CAPACITY} bytes; such intervals are not \
                                     reported"
                                );
                                too_big = true;
                            }
                            None => {}
                        }
                        i.hist.reset();
                        let _ = peer.spare.try_send(i);
                    }
                    Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
                    Err(crossbeam_channel::RecvTimeoutError::Disconnected) => return Ok(()),
                }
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
}
