//! The real-time replay: the recorded features and ground truth at their original pace, their
//! time stamps shifted to now, with a `frame_event` notification after each feature; open loop.

use super::publisher;
use anyhow::{bail, Context, Result};
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{self, service, FeatureSample, GroundTruth, IpcSettings};
use handeye_contract::reclog::{self, Item};
use iceoryx2::prelude::*;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// What a real-time replay did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeOutcome {
    /// Feature samples published.
    pub features: u64,
    /// Ground-truth samples published.
    pub ground_truth: u64,
    /// Span of the replayed samples, ns.
    pub span_ns: u64,
}

fn shift(t: u64, by: i128) -> u64 {
    (t as i128 + by).clamp(1, u64::MAX as i128) as u64
}

/// Publishes the recorded features (and ground truth) of `file` at their original relative
/// receipt times, with their time stamps shifted to now, until done or `stop` is set.
pub fn run_realtime(
    settings: &IpcSettings,
    file: &Path,
    stop: &AtomicBool,
) -> Result<RealtimeOutcome> {
    let rec = reclog::read_all(file)?;
    let mut items: Vec<(u64, Item)> = rec
        .records
        .iter()
        .filter(|r| matches!(r.item, Item::Features(_) | Item::GroundTruth(_)))
        .map(|r| (r.recv_time_ns, r.item))
        .collect();
    if !items.iter().any(|(_, i)| matches!(i, Item::Features(_))) {
        bail!("{}: the recording holds no feature samples", file.display());
    }
    items.sort_by_key(|(t, _)| *t);
    let node = settings.node("sim-plant_replay")?;
    let (features_svc, feature_pub) =
        publisher::<FeatureSample>(&node, settings, service::FEATURES, "features")?;
    let (_, truth_pub) =
        publisher::<GroundTruth>(&node, settings, service::GROUND_TRUTH, "ground-truth")?;
    let notifier = ipc::open_frame_event(&node, settings)?
        .notifier_builder()
        .create()
        .context("cannot create the frame-event notifier")?;
    // Give a daemon started alongside a moment to subscribe (not required).
    let wait_until = monotonic_ns() + 5_000_000_000;
    while features_svc.dynamic_config().number_of_subscribers() == 0
        && monotonic_ns() < wait_until
        && !stop.load(Ordering::Relaxed)
    {
        std::thread::sleep(Duration::from_millis(5));
    }
    let first = items[0].0;
    let last = items[items.len() - 1].0;
    let start = monotonic_ns() + 10_000_000;
    let by = start as i128 - first as i128;
    eprintln!(
        "sim-plant: replay: {} samples over {:.3} s from {} in real time on prefix {}",
        items.len(),
        (last - first) as f64 * 1e-9,
        file.display(),
        settings.service_prefix
    );
    let mut out = RealtimeOutcome {
        features: 0,
        ground_truth: 0,
        span_ns: last - first,
    };
    for (t, item) in items {
        let due = shift(t, by);
        loop {
            if stop.load(Ordering::Relaxed) {
                return Ok(out);
            }
            let now = monotonic_ns();
            if now >= due {
                break;
            }
            std::thread::sleep(Duration::from_nanos((due - now).min(5_000_000)));
        }
        match item {
            Item::Features(mut f) => {
                f.capture_time_ns = shift(f.capture_time_ns, by);
                feature_pub
                    .send_copy(f)
                    .context("cannot publish a feature sample")?;
                let _ = notifier.notify();
                out.features += 1;
            }
            Item::GroundTruth(mut g) => {
                g.time_ns = shift(g.time_ns, by);
                truth_pub
                    .send_copy(g)
                    .context("cannot publish ground truth")?;
                out.ground_truth += 1;
            }
            _ => {}
        }
    }
    Ok(out)
}
