//! The control thread: everything that is not the servo cycle. It serves client requests
//! (request-response), validates them field by field, forwards accepted ones to the servo thread
//! through a bounded channel, publishes the status topic and streams collected samples.
//!
//! The servo thread never waits on this thread: every channel between them is bounded and used
//! with `try_send` / `try_recv`.

use anyhow::Context;
use crossbeam::channel::TryRecvError;
use handeye_config::daemon::DaemonConfig;
use handeye_contract::ipc::{
    self, qos, result, service, Request, RequestKind, Response, Status, CONTRACT_VERSION,
};
use handeye_contract::request;
use handeye_contract::shutdown as signals;
use handeyed::links::{Links, ServoRequest};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

fn validate(
    req: &Request,
    cfg: &DaemonConfig,
    has_net: bool,
    status: &Status,
) -> Result<ServoRequest, u32> {
    // Field-by-field checks live in core (pure, unit-tested and fuzzed); Status never gets here.
    match request::validate(req, &cfg.policy(has_net), status)? {
        request::Valid::SetTarget(t) => Ok(ServoRequest::SetTarget(t)),
        request::Valid::Stop => Ok(ServoRequest::Stop),
        request::Valid::Collect { count, seed } => Ok(ServoRequest::Collect { count, seed }),
        request::Valid::ResetAdaptation => Ok(ServoRequest::ResetAdaptation),
        request::Valid::Status => Err(result::UNKNOWN_REQUEST),
    }
}

/// What the control thread tells systemd (`docs/operations.md`).
pub struct Systemd {
    /// The notification socket, when `$NOTIFY_SOCKET` is set.
    pub notifier: Option<Arc<crate::notify::Notifier>>,
    /// Set by the reporting thread once its service is up.
    pub report_ready: Arc<AtomicBool>,
}

/// The `STATUS=` line for a snapshot.
fn status_line(s: &Status, cfg: &DaemonConfig) -> String {
    let mode = ipc::Mode::name(s.mode);
    let what = if s.mode == ipc::Mode::Rest as u32 {
        format!(
            "{mode} ({})",
            ipc::explain::rest(s).unwrap_or_else(|| ipc::rest_reason::name(s.rest_reason).into())
        )
    } else {
        format!("{mode}, error {:.2e}", s.error)
    };
    format!(
        "STATUS={what}; {} Hz {}; {} cycles, {} deadline misses; plant {}",
        1e9 / cfg.period_ns as f64,
        ipc::trigger::name(s.trigger),
        s.cycles,
        s.deadline_misses,
        if s.plant_connected == 1 {
            "connected"
        } else {
            "not connected"
        }
    )
}

/// Copies the housekeeping's counts into a status snapshot (contract 7).
fn set_iox(
    s: &mut Status,
    u: &handeye_contract::iox_files::Usage,
    hk: &handeye_contract::iox_files::Housekeeping,
    dead_nodes_removed: u64,
) {
    s.iox_files = u.files;
    s.iox_bytes = u.bytes;
    s.iox_segments = u.segments;
    s.iox_segment_bytes = u.segment_bytes;
    s.iox_leftovers_removed = hk.sweeper().removed;
    s.iox_dead_nodes_removed = dead_nodes_removed;
}

/// Runs until shutdown and the servo thread has finished.
pub fn run(cfg: &DaemonConfig, links: Links, has_net: bool, sd: &Systemd) -> anyhow::Result<()> {
    let Links {
        req_tx,
        req_rx,
        status_tx,
        status_rx,
        sample_tx,
        sample_rx,
        ready,
        heartbeat,
    } = links;
    // Only the servo thread holds these ends from now on, so disconnection means it finished.
    drop((req_rx, status_tx, sample_tx));
    let node = cfg.ipc.node("handeyed_control").context("control node")?;
    let control = ipc::open_control(&node, &cfg.ipc)?;
    let server = control
        .server_builder()
        .create()
        .context("control server")?;
    let status_svc =
        ipc::open_stream::<Status>(&node, &cfg.ipc, service::STATUS, qos::LATEST_BUFFER)?;
    let status_pub = status_svc
        .publisher_builder()
        .create()
        .context("status publisher")?;
    let sample_svc = ipc::open_sample_stream(&node, &cfg.ipc)?;
    let sample_pub = sample_svc
        .publisher_builder()
        .create()
        .context("sample publisher")?;
    let mut newest = Status {
        contract_version: CONTRACT_VERSION,
        feature_age_us: u64::MAX,
        hand_state_age_us: u64::MAX,
        ..Default::default()
    };
    let mut last_pub = std::time::Instant::now();
    let status_period = Duration::from_nanos(cfg.status_period_ns);
    let mut announced = false;
    let mut logged_rest = ipc::rest_reason::NONE;
    let mut logged_arm = (0u32, 0u32);
    // Dead peers' iceoryx2 resources (a SIGKILLed plant or client) are removed about once a
    // second, not only when some process next creates a node (docs/operations.md).
    let mut last_cleanup = std::time::Instant::now();
    // ... and what iceoryx2's cleanup cannot see (files of processes killed while they created
    // their node, a tag or a service) is swept first; the instance's files are counted for
    // status (handeye_contract::iox_files).
    let mut housekeeping = handeye_contract::iox_files::Housekeeping::new(&cfg.ipc, &node)?;
    let mut iox = housekeeping.run(&node).usage;
    let mut dead_nodes_removed = 0u64;
    let mut notified_ready = false;
    let mut last_state = (u32::MAX, u32::MAX);
    let mut last_status_line = std::time::Instant::now();
    loop {
        let mut servo_done = false;
        loop {
            match status_rx.try_recv() {
                Ok(s) => {
                    newest = s;
                    set_iox(&mut newest, &iox, &housekeeping, dead_nodes_removed);
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    servo_done = true;
                    break;
                }
            }
        }
        while let Ok(s) = sample_rx.try_recv() {
            let _ = sample_pub.send_copy(s);
        }
        if !announced && ready.load(Ordering::SeqCst) {
            eprintln!(
                "handeyed: serving on prefix {:?} at {} Hz",
                cfg.ipc.service_prefix,
                1e9 / cfg.period_ns as f64
            );
            announced = true;
        }
        // Once per rest episode: why the arm rests, when it is not what a client asked for.
        let resting = newest.mode == ipc::Mode::Rest as u32;
        let unasked = matches!(
            newest.rest_reason,
            ipc::rest_reason::FEATURE_STALE
                | ipc::rest_reason::UNCERTAIN
                | ipc::rest_reason::FEATURE_INVALID
                | ipc::rest_reason::FAULT
        );
        if resting && unasked && newest.rest_reason != logged_rest && newest.target_set == 1 {
            if let Some(why) = ipc::explain::rest(&newest) {
                eprintln!("handeyed: resting: {why}");
            }
            logged_rest = newest.rest_reason;
        } else if !resting {
            logged_rest = ipc::rest_reason::NONE;
        }
        // When the arm's lag is measured (or moves by a fifth), and when the ring guard cuts.
        if arm_news(logged_arm, &newest) {
            if let Some(arm) = ipc::explain::arm(&newest) {
                eprintln!("handeyed: arm: {arm} (docs/method.md §3, \"An arm that lags\")");
            }
            logged_arm = (newest.arm_lag_us, newest.ring_cap_milli);
        } else if newest.ring_cap_milli > logged_arm.1 || newest.ring_cap_milli == 0 {
            // The cap recovering (or gone) is not news; a cut from there is.
            logged_arm.1 = newest.ring_cap_milli;
        }
        if let Some(n) = &sd.notifier {
            let serving = announced
                && heartbeat.load(Ordering::Relaxed) > 0
                && sd.report_ready.load(Ordering::SeqCst);
            if serving && !notified_ready {
                let _ = n.send(&format!("READY=1\n{}", status_line(&newest, cfg)));
                notified_ready = true;
                last_status_line = std::time::Instant::now();
                last_state = (newest.mode, newest.rest_reason);
            } else if notified_ready
                && !signals::requested()
                && ((newest.mode, newest.rest_reason) != last_state
                    || last_status_line.elapsed() >= Duration::from_secs(10))
            {
                let _ = n.send(&status_line(&newest, cfg));
                last_status_line = std::time::Instant::now();
                last_state = (newest.mode, newest.rest_reason);
            }
        }
        while let Ok(Some(active)) = server.receive() {
            let req = *active.payload();
            let code = if RequestKind::from_u32(req.kind) == Some(RequestKind::Status) {
                result::OK
            } else {
                match validate(&req, cfg, has_net, &newest) {
                    Ok(r) => match req_tx.try_send(r) {
                        Ok(()) => result::OK,
                        Err(_) => result::BUSY,
                    },
                    Err(code) => code,
                }
            };
            let _ = active.send_copy(Response {
                result: code,
                reserved: 0,
                status: newest,
            });
        }
        if last_cleanup.elapsed() >= Duration::from_secs(1) {
            let round = housekeeping.run(&node);
            if !round.sweep.removed.is_empty() || !round.sweep.repaired.is_empty() {
                let names: Vec<String> = round
                    .sweep
                    .removed
                    .iter()
                    .map(|l| format!("{} ({:?})", l.path.display(), l.reason))
                    .collect();
                eprintln!(
                    "handeyed: removed {} leftover iceoryx2 files of dead processes{}{}",
                    names.len(),
                    if names.is_empty() { "" } else { ": " },
                    names.join(", ")
                );
                if !round.sweep.repaired.is_empty() {
                    eprintln!(
                        "handeyed: repaired {} dead iceoryx2 nodes whose details were lost, so \
                         that their cleanup completes",
                        round.sweep.repaired.len()
                    );
                }
            }
            dead_nodes_removed += round.cleaned;
            iox = round.usage;
            set_iox(&mut newest, &iox, &housekeeping, dead_nodes_removed);
            last_cleanup = std::time::Instant::now();
        }
        if last_pub.elapsed() >= status_period {
            let _ = status_pub.send_copy(newest);
            last_pub = std::time::Instant::now();
        }
        if servo_done {
            let _ = status_pub.send_copy(newest);
            if newest.adapt_state != ipc::adapt_state::OFF {
                // The correction the run ended with (the control thread, not the cycle).
                let g = &newest.adapt_gain;
                eprintln!(
                    "handeyed: network-adaptive: |G - I|_F = {:.4}, G = [[{:.4}, {:.4}, {:.4}], \
                     [{:.4}, {:.4}, {:.4}], [{:.4}, {:.4}, {:.4}]], {} updates, {} refused",
                    newest.adapt_correction,
                    g[0],
                    g[1],
                    g[2],
                    g[3],
                    g[4],
                    g[5],
                    g[6],
                    g[7],
                    g[8],
                    newest.adapt_updates,
                    newest.adapt_refused
                );
            }
            break;
        }
        if signals::requested() {
            // Keep serving until the servo thread has brought the arm to rest and exited.
            std::thread::sleep(Duration::from_millis(1));
            continue;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

/// True when the arm's lag or the ring guard's cap in `s` is news against what was logged
/// (`logged` = (lag µs, cap × 1000)): a first lag, a lag a fifth (and 1 ms) away from the
/// logged one, or a cut of the cap (a first one, or one below the logged cap).
fn arm_news(logged: (u32, u32), s: &Status) -> bool {
    let (lag, cap) = (s.arm_lag_us, s.ring_cap_milli);
    let moved = (f64::from(lag) - f64::from(logged.0)).abs();
    let lag_news =
        lag != 0 && (logged.0 == 0 || (moved > 0.2 * f64::from(logged.0) && moved > 1000.0));
    lag_news || (cap != 0 && (logged.1 == 0 || cap < logged.1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arm_is_logged_when_its_lag_is_first_measured_moves_or_a_cap_comes() {
        let mut s = Status::default();
        assert!(!arm_news((0, 0), &s), "nothing measured");
        s.arm_lag_us = 50_000;
        assert!(arm_news((0, 0), &s), "a first lag");
        assert!(!arm_news((50_000, 0), &s), "the same lag");
        s.arm_lag_us = 55_000;
        assert!(!arm_news((50_000, 0), &s), "within a fifth");
        s.arm_lag_us = 65_000;
        assert!(arm_news((50_000, 0), &s), "a fifth away");
        s.ring_cap_milli = 700;
        assert!(arm_news((65_000, 0), &s), "a new cap");
        assert!(!arm_news((65_000, 700), &s), "the same cap");
        assert!(!arm_news((65_000, 690), &s), "a cap recovering");
        s.ring_cap_milli = 490;
        assert!(arm_news((65_000, 700), &s), "a second cut");
        s.arm_lag_us = 600;
        assert!(
            !arm_news((1, 490), &s),
            "a short lag that moves by less than 1 ms"
        );
    }
}
