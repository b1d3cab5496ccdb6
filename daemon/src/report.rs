//! The reporting thread (not real-time): collects the servo loop's latency histograms and the
//! plant's end-to-end reports, answers `report` requests, and writes the final report at
//! shutdown.
//!
//! It receives each full interval set from the loop, adds it to "since start", keeps it as "last
//! interval", logs it for the interval log, empties it and hands it back as the loop's next spare
//! (`core::latency`). The loop never waits for this thread: when it is slow, the loop just keeps
//! recording into its current set.
//!
//! Interval logs are transferred in chunks: a request at offset 0 takes a snapshot of the log
//! text and returns its id, length and first chunk; the client asks for the following offsets
//! with that id (`docs/ipc.md` §5.4).

use anyhow::Context;
use handeye_config::daemon::DaemonConfig;
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{
    self, report_kind, report_log, report_result, ReportRequest, ReportResponse, BLOB_CAPACITY,
};
use handeye_contract::latency::{report_json, Accumulator, LoopPeer};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// A log snapshot being paged through by a client.
struct Snapshot {
    id: u64,
    bytes: Vec<u8>,
}

/// The hdr log path that goes with a final JSON report path.
pub fn hdr_path(json: &Path) -> PathBuf {
    json.with_extension("hdr")
}

fn write_final(path: &Path, acc: &Accumulator) -> anyhow::Result<()> {
    let json = report_json(&acc.since_start(), &acc.last_interval());
    let text = serde_json::to_string_pretty(&json)? + "\n";
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    let hdr = hdr_path(path);
    std::fs::write(&hdr, acc.intervals_log())
        .with_context(|| format!("writing {}", hdr.display()))?;
    eprintln!(
        "handeyed: final report written to {} and {}",
        path.display(),
        hdr.display()
    );
    Ok(())
}

fn answer(
    req: &ReportRequest,
    acc: &mut Accumulator,
    peer: &LoopPeer,
    snaps: &mut [Option<Snapshot>; 2],
    next_id: &mut u64,
) -> ReportResponse {
    let mut r = ReportResponse::default();
    match req.kind {
        report_kind::SUMMARY => {}
        report_kind::RESET => {
            acc.reset();
            peer.request_reset();
            *snaps = [None, None];
        }
        report_kind::HDR_LOG if (req.which as usize) < snaps.len() => {
            let slot = &mut snaps[req.which as usize];
            if req.offset == 0 {
                *next_id += 1;
                let bytes = if req.which == report_log::INTERVALS {
                    acc.intervals_log()
                } else {
                    acc.totals_log()
                };
                *slot = Some(Snapshot {
                    id: *next_id,
                    bytes,
                });
            }
            match slot {
                Some(s) if req.offset == 0 || s.id == req.snapshot => {
                    let off = req.offset as usize;
                    if off > s.bytes.len() {
                        r.result = report_result::BAD_OFFSET;
                    } else {
                        let n = (s.bytes.len() - off).min(BLOB_CAPACITY);
                        r.chunk[..n].copy_from_slice(&s.bytes[off..off + n]);
                        r.snapshot = s.id;
                        r.total_len = s.bytes.len() as u64;
                        r.offset = off as u64;
                        r.chunk_len = n as u64;
                    }
                }
                _ => r.result = report_result::STALE_SNAPSHOT,
            }
        }
        _ => r.result = report_result::UNKNOWN_REQUEST,
    }
    r.since_start = acc.since_start();
    r.last_interval = acc.last_interval();
    r
}

/// Runs until the servo loop has handed over its last set; then writes the final report.
pub fn run(cfg: &DaemonConfig, peer: LoopPeer, ready: Arc<AtomicBool>) -> anyhow::Result<()> {
    let node = cfg.ipc.node("handeyed_report").context("report node")?;
    let report = ipc::open_report(&node, &cfg.ipc, true)?;
    let server = report.server_builder().create().context("report server")?;
    let latency = ipc::open_latency_stream(&node, &cfg.ipc)?;
    let plant_sub = latency
        .subscriber_builder()
        .buffer_size(ipc::qos::LATENCY_BUFFER)
        .create()
        .context("plant latency subscriber")?;
    let mut acc = Accumulator::new(cfg.report.log_intervals, monotonic_ns());
    let mut snaps: [Option<Snapshot>; 2] = [None, None];
    let mut next_id = 0u64;
    let mut warned = false;
    ready.store(true, Ordering::SeqCst);
    loop {
        let mut servo_done = false;
        loop {
            match peer.rotor.full.try_recv() {
                Ok(mut set) => {
                    acc.absorb(&mut set);
                    let _ = peer.rotor.spare.try_send(set);
                }
                Err(crossbeam::channel::TryRecvError::Empty) => break,
                Err(crossbeam::channel::TryRecvError::Disconnected) => {
                    servo_done = true;
                    break;
                }
            }
        }
        while let Ok(Some(s)) = plant_sub.receive() {
            if let Err(e) = acc.add_plant_report(&s) {
                if !warned {
                    crate::rt::warn(&format!(
                        "ignoring a malformed plant_latency report ({:#}); further ones are \
                         ignored silently",
                        anyhow::Error::new(e)
                    ));
                    warned = true;
                }
            }
        }
        while let Ok(Some(active)) = server.receive() {
            let req = *active.payload();
            let resp = answer(&req, &mut acc, &peer, &mut snaps, &mut next_id);
            let _ = active.send_copy(resp);
        }
        if servo_done {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    if let Some(p) = &cfg.report.final_path {
        write_final(p, &acc).context("final report")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_contract::ipc::histogram;
    use handeye_contract::latency::LoopRecorder;

    #[test]
    fn pages_through_a_snapshot_and_detects_a_stale_one() {
        let (mut rec, peer) = LoopRecorder::new(10, 0);
        let mut acc = Accumulator::new(1000, 0);
        // Enough intervals for a log longer than one chunk.
        for k in 1..200u64 {
            for v in 0..50 {
                rec.set().record(histogram::PERIOD, 1_000_000 + v * 997 + k);
            }
            rec.set().cycles += 50;
            rec.end_cycle(k * 10);
            let mut s = peer.rotor.full.try_recv().unwrap();
            acc.absorb(&mut s);
            peer.rotor.spare.try_send(s).unwrap();
        }
        let mut snaps = [None, None];
        let mut id = 0;
        let mut req = ReportRequest {
            kind: report_kind::HDR_LOG,
            which: report_log::INTERVALS,
            ..Default::default()
        };
        let first = answer(&req, &mut acc, &peer, &mut snaps, &mut id);
        assert_eq!(first.result, report_result::OK);
        assert!(
            first.total_len as usize > BLOB_CAPACITY,
            "{}",
            first.total_len
        );
        let mut log = first.chunk[..first.chunk_len as usize].to_vec();
        while (log.len() as u64) < first.total_len {
            req.offset = log.len() as u64;
            req.snapshot = first.snapshot;
            let r = answer(&req, &mut acc, &peer, &mut snaps, &mut id);
            assert_eq!(r.result, report_result::OK);
            log.extend_from_slice(&r.chunk[..r.chunk_len as usize]);
        }
        assert_eq!(log, acc.intervals_log());
        req.snapshot = 999;
        assert_eq!(
            answer(&req, &mut acc, &peer, &mut snaps, &mut id).result,
            report_result::STALE_SNAPSHOT
        );
        let reset = ReportRequest {
            kind: report_kind::RESET,
            ..Default::default()
        };
        let r = answer(&reset, &mut acc, &peer, &mut snaps, &mut id);
        assert_eq!(r.since_start.cycles, 0);
        let bad = ReportRequest {
            kind: 77,
            ..Default::default()
        };
        assert_eq!(
            answer(&bad, &mut acc, &peer, &mut snaps, &mut id).result,
            report_result::UNKNOWN_REQUEST
        );
    }
}
