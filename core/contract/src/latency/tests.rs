//! Unit tests of the latency histograms and reports.

use super::*;
use crate::ipc::{histogram, PlantLatency, ReportScope, HISTOGRAMS};

#[test]
fn histograms_have_fixed_bounds_and_clamp() {
    let mut h = new_histogram();
    assert!(!h.is_auto_resize());
    let before = h.distinct_values();
    h.saturating_record(u64::MAX);
    h.saturating_record(0);
    assert_eq!(h.distinct_values(), before, "no resize");
    assert!(h.max() >= HIGHEST_NS && h.max() <= HIGHEST_NS + HIGHEST_NS / 1000);
    assert_eq!(h.len(), 2);
}

#[test]
fn summary_percentiles_are_ordered() {
    let mut h = new_histogram();
    for v in 1..=100_000u64 {
        h.record(v * 10).unwrap();
    }
    let s = summarize(&h);
    assert_eq!(s.count, 100_000);
    assert!(s.min_ns <= s.p50_ns && s.p50_ns <= s.p90_ns && s.p90_ns <= s.p99_ns);
    assert!(s.p99_ns <= s.p99_9_ns && s.p99_9_ns <= s.p99_99_ns && s.p99_99_ns <= s.max_ns);
    assert!(
        (s.p50_ns as f64 - 500_000.0).abs() < 1_000.0,
        "{}",
        s.p50_ns
    );
    assert_eq!(summarize(&new_histogram()), LatencySummary::default());
}

#[test]
fn rotor_swaps_and_keeps_recording_without_a_spare() {
    let (mut r, peer) = rotor(1u32, 2u32);
    assert_eq!(*r.current(), 1);
    assert!(r.rotate(|_, _| {}));
    assert_eq!(*r.current(), 2);
    // The spare has not come back: keep the current one.
    assert!(!r.rotate(|_, _| {}));
    assert_eq!(*r.current(), 2);
    let full = peer.full.try_recv().unwrap();
    assert_eq!(*full, 1);
    peer.spare.try_send(full).unwrap();
    assert!(r.rotate(|_, _| {}));
    assert_eq!(*r.current(), 1);
    assert_eq!(*peer.full.try_recv().unwrap(), 2);
}

#[test]
fn recorder_rotates_by_time_and_on_reset() {
    let (mut rec, peer) = LoopRecorder::new(1_000, 10_000);
    rec.set().record(histogram::WAKEUP, 5);
    rec.set().cycles += 1;
    rec.set().deadline_misses += 3;
    rec.set().late_wakeups += 1;
    rec.end_cycle(10_500);
    assert!(peer.rotor.full.try_recv().is_err(), "interval not over");
    rec.end_cycle(11_000);
    let mut full = peer.rotor.full.try_recv().unwrap();
    assert_eq!(
        (full.start_ns, full.end_ns, full.cycles),
        (10_000, 11_000, 1)
    );
    assert!(!full.discard);
    let mut acc = Accumulator::new(10, 0);
    acc.absorb(&mut full);
    assert_eq!(full.cycles, 0, "emptied for reuse");
    peer.rotor.spare.try_send(full).unwrap();
    assert_eq!(acc.since_start().histograms[histogram::WAKEUP].count, 1);
    assert_eq!(acc.last_interval().cycles, 1);
    // One wake-up 3.x periods late: three skipped deadlines, one late wake-up.
    for scope in [acc.since_start(), acc.last_interval()] {
        assert_eq!((scope.deadline_misses, scope.late_wakeups), (3, 1));
    }
    let j = scope_json(&acc.since_start());
    assert_eq!(
        (j["deadline_misses"].as_u64(), j["late_wakeups"].as_u64()),
        (Some(3), Some(1))
    );
    // A reset: the partial interval is handed over early and dropped.
    rec.set().record(histogram::WAKEUP, 7);
    acc.reset();
    peer.request_reset();
    rec.end_cycle(11_100);
    let mut full = peer.rotor.full.try_recv().unwrap();
    assert!(full.discard);
    acc.absorb(&mut full);
    assert_eq!(acc.since_start().histograms[histogram::WAKEUP].count, 0);
    assert_eq!(acc.since_start(), ReportScope::default());
}

#[test]
fn plant_reports_round_trip_and_land_in_the_next_interval() {
    let mut e2e = new_histogram();
    for v in [1_000u64, 2_000, 3_000] {
        e2e.record(v).unwrap();
    }
    let bytes = encode(&e2e);
    let mut r = PlantLatency {
        len: bytes.len() as u32,
        ..Default::default()
    };
    r.data[..bytes.len()].copy_from_slice(&bytes);
    let mut acc = Accumulator::new(10, 0);
    acc.add_plant_report(&r).unwrap();
    assert_eq!(acc.since_start().histograms[histogram::END_TO_END].count, 3);
    assert_eq!(
        acc.last_interval().histograms[histogram::END_TO_END].count,
        0
    );
    let mut set = LoopSet::new();
    set.start_ns = 1;
    set.end_ns = 2;
    set.cycles = 1;
    acc.absorb(&mut set);
    assert_eq!(
        acc.last_interval().histograms[histogram::END_TO_END].count,
        3
    );
    r.len = 3;
    assert!(acc.add_plant_report(&r).is_err(), "garbage is refused");
}

#[test]
fn interval_logs_parse_back_with_every_tag() {
    let mut acc = Accumulator::new(2, 1_000_000_000);
    for k in 0..3u64 {
        let mut set = LoopSet::new();
        set.start_ns = 1_000_000_000 * (k + 1);
        set.end_ns = 1_000_000_000 * (k + 2);
        set.cycles = 10;
        for v in 0..10 {
            set.record(histogram::PERIOD, 1_000_000 + v);
            set.record(histogram::COMPUTE, 1_000 + v);
        }
        acc.absorb(&mut set);
    }
    for (log, intervals, values) in [(acc.intervals_log(), 2, 20), (acc.totals_log(), 1, 30)] {
        let text = String::from_utf8(log.clone()).unwrap();
        assert!(text.contains("#[BaseTime: "), "{text}");
        let mut per_tag = std::collections::HashMap::new();
        let mut total_period = 0;
        for i in parse_log(&log).unwrap() {
            if i.tag == "period" {
                total_period += i.hist.len();
            }
            *per_tag.entry(i.tag).or_insert(0) += 1;
        }
        assert_eq!(per_tag.len(), HISTOGRAMS, "{per_tag:?}");
        assert!(per_tag.values().all(|&n| n == intervals), "{per_tag:?}");
        assert_eq!(total_period, values);
    }
    assert!(String::from_utf8(acc.intervals_log())
        .unwrap()
        .contains("1 earlier intervals were dropped"));
}

#[test]
fn report_json_names_every_histogram() {
    let acc = Accumulator::new(1, 0);
    let j = report_json(&acc.since_start(), &acc.last_interval());
    for name in histogram::NAMES {
        assert_eq!(j["since_start"]["histograms"][name]["count"], 0);
        assert!(j["last_interval"]["histograms"][name]["p99_99"].is_u64());
    }
}

/// What Python's `hdrh` (PyPI `hdrhistogram` 0.10.8) writes for the values 1000, 3 × 2000 and
/// 30000 ns (`HdrHistogram(1, 60e9, 3)`, `encode()`): base64 of the V2 compressed encoding
/// with the cookies 0x1c849314 (outer) / 0x1c849313 (inner) that every implementation
/// writes. Made with that package; a plant in Python
/// base64-decodes `encode()`'s result and puts those bytes in `PlantLatency.data`.
const PYTHON_HDRH: &str = "HISTFAAAACp4nJNpmSzMwMDAyQABzFCaEYh5f7hHMNh/gAic52c6y8/WbMcEAIJsBqw=";

#[test]
fn decodes_the_cookies_java_and_python_write() {
    use base64::Engine;
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(PYTHON_HDRH)
        .unwrap();
    assert_eq!(bytes[..4], [0x1c, 0x84, 0x93, 0x14], "Java/Python cookie");
    let h = decode(&bytes).expect("Python hdrh encoding");
    assert_eq!(h.len(), 5);
    assert_eq!(h.min(), 1000);
    assert_eq!(h.value_at_quantile(0.5), 2000);
    assert!(h.max() >= 30_000 && h.max() <= 30_015 + 15, "{}", h.max());
    // Ours writes the same cookie, and docs/ipc.md §3.9 states it.
    let mut ours = new_histogram();
    ours.saturating_record(1234);
    let enc = encode(&ours);
    assert_eq!(enc[..4], bytes[..4], "the Rust encoder's cookie");
    assert_eq!(decode(&enc).unwrap().len(), 1);
    let cookie = format!(
        "cookie `0x{:08x}`",
        u32::from_be_bytes(enc[..4].try_into().unwrap())
    );
    assert!(
        crate::ipc::layout_tests::ipc_md().contains(&cookie),
        "docs/ipc.md §3.9 must state the {cookie}"
    );
    // Garbage and a cut-short compressed stream are errors, not panics.
    assert!(decode(&bytes[..20]).is_err());
    assert!(decode(&[0x1c, 0x84, 0x93, 0x24, 0, 0, 0, 0]).is_err());
    assert!(decode(&[]).is_err());
}
