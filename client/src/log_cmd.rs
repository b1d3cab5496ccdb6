//! `handeyectl log`: reads a recording made by `handeyectl record` (`handeye_contract::reclog`).
//! `summary` prints what is in it (counts, rates, lost samples, command modes and regimes,
//! target changes, peak acceleration, feature-age percentiles, how the file ended), as text or
//! JSON; `plot` writes SVG curves of the features and target, the feature error and the
//! commanded acceleration.

use crate::plot::lines::{Plot, Series, PALETTE};
use anyhow::Context;
use handeye_contract::ipc::{validity, CommandMode};
use handeye_contract::reclog::{kind, Ending, Item, LogReader};
use handeye_contract::vec3::{norm, sub};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `log` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum LogCmd {
    /// Print a summary of a recording.
    Summary {
        /// The recording.
        file: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Write SVG plots of a recording (features.svg, error.svg, accel.svg) into --out.
    Plot {
        /// The recording.
        file: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
    },
}

/// Runs a `log` subcommand.
pub fn run(cmd: &LogCmd) -> anyhow::Result<()> {
    match cmd {
        LogCmd::Summary { file, json } => {
            let s = summarise(file)?;
            let text = if *json {
                serde_json::to_string_pretty(&s)? + "\n"
            } else {
                to_text(&s)
            };
            // A closed pipe (`| head`) is not an error.
            match std::io::Write::write_all(&mut std::io::stdout().lock(), text.as_bytes()) {
                Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
                    Err(anyhow::anyhow!("writing the summary: {e}"))
                }
                _ => Ok(()),
            }
        }
        LogCmd::Plot { file, out } => plot(file, out),
    }
}

/// Counts and sequence gaps of one stream.
#[derive(Debug, Default, Clone, Serialize)]
pub struct StreamStats {
    /// Records.
    pub count: u64,
    /// Records per second between the stream's first and last record (by receipt time).
    pub rate_hz: f64,
    #[serde(skip)]
    span: Option<(u64, u64)>,
    /// First sequence number (features: seq, commands: seq, lockstep_tick: step).
    pub first_seq: Option<u64>,
    /// Last sequence number.
    pub last_seq: Option<u64>,
    /// Samples missing between consecutive sequence numbers (lost by the recorder or never
    /// published); `None` for streams without a per-sample counter.
    pub lost: Option<u64>,
    /// Times the counter went back (a restarted publisher: a new session).
    pub restarts: u64,
    /// Repeated sequence numbers (lockstep ticks are resent with the same step).
    pub repeats: u64,
}

impl StreamStats {
    fn received(&mut self, ns: u64) {
        self.count += 1;
        let (a, b) = self.span.get_or_insert((ns, ns));
        *a = (*a).min(ns);
        *b = (*b).max(ns);
    }

    fn seq(&mut self, seq: u64) {
        if let Some(last) = self.last_seq {
            let lost = self.lost.get_or_insert(0);
            if seq > last {
                *lost += seq - last - 1;
            } else if seq == last {
                self.repeats += 1;
            } else {
                self.restarts += 1;
            }
        } else {
            self.first_seq = Some(seq);
            self.lost = Some(0);
        }
        self.last_seq = Some(seq);
    }
}

/// Percentiles of a set of durations, milliseconds.
#[derive(Debug, Default, Clone, Serialize)]
pub struct Percentiles {
    /// Values.
    pub count: u64,
    /// Median.
    pub p50_ms: f64,
    /// 90th percentile.
    pub p90_ms: f64,
    /// 99th percentile.
    pub p99_ms: f64,
    /// Largest.
    pub max_ms: f64,
}

fn percentiles(mut v: Vec<u64>) -> Percentiles {
    if v.is_empty() {
        return Percentiles::default();
    }
    v.sort_unstable();
    let at = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1] as f64 / 1e6;
    Percentiles {
        count: v.len() as u64,
        p50_ms: at(0.5),
        p90_ms: at(0.9),
        p99_ms: at(0.99),
        max_ms: *v.last().unwrap() as f64 / 1e6,
    }
}

/// One change of the target in force, as seen in the command stream.
#[derive(Debug, Clone, Serialize)]
pub struct TargetChange {
    /// Seq of the first command with the new target.
    pub seq: u64,
    /// Its send time, s since the recording started.
    pub time_s: f64,
    /// The new target (None: cleared).
    pub target: Option<[f64; 3]>,
}

/// What the command stream says.
#[derive(Debug, Default, Clone, Serialize)]
pub struct CommandStats {
    /// Commands per mode.
    pub modes: BTreeMap<String, u64>,
    /// Commands per generator regime ("0" none, "1" approach, "2" slow-down, "3" PI).
    pub regimes: BTreeMap<String, u64>,
    /// Changes of the target in force (from none at the start of the recording).
    pub target_changes: u64,
    /// Each change.
    pub targets: Vec<TargetChange>,
    /// Largest |accel|, m/s².
    pub peak_accel: f64,
    /// Commands whose cycle read a feature sample it did not accept (rejected or invalid).
    pub inputs_not_accepted: u64,
    /// send_time_ns − feature_capture_time_ns over commands computed from a feature.
    pub feature_age: Percentiles,
}

/// Counters from the status stream, as differences between its last and first record.
#[derive(Debug, Default, Clone, Serialize)]
pub struct StatusDeltas {
    /// Servo cycles run during the recording.
    pub cycles: u64,
    /// Deadlines missed.
    pub deadline_misses: u64,
    /// Feature samples rejected by the daemon.
    pub rejected_features: u64,
    /// Mapping faults.
    pub faults: u64,
}

/// A summary of a recording.
#[derive(Debug, Default, Clone, Serialize)]
pub struct Summary {
    /// The file.
    pub file: String,
    /// Format version.
    pub format_version: u32,
    /// Wire contract version.
    pub contract_version: u32,
    /// Service prefix recorded.
    pub service_prefix: String,
    /// Recording start, Unix time ns.
    pub start_unix_ns: u64,
    /// From the recording's start to its last record, s.
    pub duration_s: f64,
    /// True when the file ends with the end record.
    pub ended_cleanly: bool,
    /// How it ended, in words.
    pub ending: String,
    /// Bytes of an incomplete last record skipped (0 if none).
    pub torn_tail_bytes: u64,
    /// Records the recorder dropped (from the end record; None without one).
    pub dropped_by_recorder: Option<u64>,
    /// Per stream.
    pub streams: BTreeMap<String, StreamStats>,
    /// Feature samples flagged INVALID by the plant.
    pub invalid_features: u64,
    /// Command details.
    pub commands: CommandStats,
    /// Status counters over the recording (None without two status records).
    pub status: Option<StatusDeltas>,
}

fn rel_s(ns: u64, start: u64) -> f64 {
    (ns as f64 - start as f64) * 1e-9
}

/// Reads `file` and summarises it.
pub fn summarise(file: &Path) -> anyhow::Result<Summary> {
    let mut r = LogReader::open(file)?;
    let h = r.header().clone();
    let mut s = Summary {
        file: file.display().to_string(),
        format_version: h.format_version,
        contract_version: h.contract_version,
        service_prefix: h.service_prefix.clone(),
        start_unix_ns: h.start_unix_ns,
        ..Default::default()
    };
    for k in [
        kind::FEATURES,
        kind::COMMAND,
        kind::STATUS,
        kind::GROUND_TRUTH,
        kind::TICK,
    ] {
        s.streams
            .insert(kind::name(k).into(), StreamStats::default());
    }
    let mut last_ns = h.start_time_ns;
    let mut ages = Vec::new();
    let mut target: Option<[f64; 3]> = None;
    let (mut first_status, mut last_status) = (None, None);
    while let Some((_, rec)) = r.next_record()? {
        last_ns = last_ns.max(rec.recv_time_ns);
        let name = kind::name(rec.item.kind());
        match rec.item {
            Item::Features(f) => {
                let st = s.streams.get_mut(name).unwrap();
                st.received(rec.recv_time_ns);
                st.seq(f.seq);
                if f.valid != validity::VALID {
                    s.invalid_features += 1;
                }
            }
            Item::Command(c) => {
                let st = s.streams.get_mut(name).unwrap();
                st.received(rec.recv_time_ns);
                st.seq(c.seq);
                let m = match CommandMode::from_u32(c.mode) {
                    Some(CommandMode::Rest) => "rest",
                    Some(CommandMode::Track) => "track",
                    Some(CommandMode::Collect) => "collect",
                    None => "unknown",
                };
                *s.commands.modes.entry(m.into()).or_default() += 1;
                *s.commands.regimes.entry(c.regime.to_string()).or_default() += 1;
                let t = (c.target_set != 0).then_some(c.target);
                if t != target {
                    target = t;
                    s.commands.target_changes += 1;
                    s.commands.targets.push(TargetChange {
                        seq: c.seq,
                        time_s: rel_s(c.send_time_ns, h.start_time_ns),
                        target: t,
                    });
                }
                s.commands.peak_accel = s.commands.peak_accel.max(norm(c.accel));
                if c.input_seq != 0 && c.input_seq != c.feature_seq {
                    s.commands.inputs_not_accepted += 1;
                }
                if c.feature_seq != 0 {
                    ages.push(c.send_time_ns.saturating_sub(c.feature_capture_time_ns));
                }
            }
            Item::Status(st) => {
                s.streams.get_mut(name).unwrap().received(rec.recv_time_ns);
                if first_status.is_none() {
                    first_status = Some(st);
                }
                last_status = Some(st);
            }
            Item::GroundTruth(_) => s.streams.get_mut(name).unwrap().received(rec.recv_time_ns),
            Item::Tick(t) => {
                let st = s.streams.get_mut(name).unwrap();
                st.received(rec.recv_time_ns);
                st.seq(t.step);
            }
            Item::HandState(h) => {
                // Listed only when recorded (recordings before session 7 have none).
                let st = s.streams.entry(name.into()).or_default();
                st.received(rec.recv_time_ns);
                st.seq(h.seq);
            }
            Item::End(_) => {}
        }
    }
    s.duration_s = rel_s(last_ns, h.start_time_ns);
    for st in s.streams.values_mut() {
        if let Some((a, b)) = st.span {
            if b > a {
                st.rate_hz = (st.count - 1) as f64 / ((b - a) as f64 * 1e-9);
            }
        }
    }
    s.commands.feature_age = percentiles(ages);
    if let (Some(a), Some(b)) = (first_status, last_status) {
        s.status = Some(StatusDeltas {
            cycles: b.cycles.saturating_sub(a.cycles),
            deadline_misses: b.deadline_misses.saturating_sub(a.deadline_misses),
            rejected_features: b.rejected_features.saturating_sub(a.rejected_features),
            faults: b.faults.saturating_sub(a.faults),
        });
    }
    let ending = r.ending();
    s.ended_cleanly = ending.is_clean();
    s.ending = ending.describe();
    if let Ending::TornTail { bytes, .. } = ending {
        s.torn_tail_bytes = bytes;
    }
    if let Ending::Clean(e) = ending {
        s.dropped_by_recorder = Some(e.dropped);
    }
    Ok(s)
}

fn opt(v: Option<u64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_else(|| "-".into())
}

/// The text form of a summary.
pub fn to_text(s: &Summary) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let _ = writeln!(o, "recording {}", s.file);
    let _ = writeln!(
        o,
        "  format {}, contract {}, prefix {}, {:.3} s",
        s.format_version, s.contract_version, s.service_prefix, s.duration_s
    );
    let _ = writeln!(o, "  ended {}", s.ending);
    let _ = writeln!(
        o,
        "  {:<14} {:>9} {:>10} {:>10} {:>10} {:>8} {:>8}",
        "stream", "records", "rate [Hz]", "first seq", "last seq", "lost", "restarts"
    );
    for (name, st) in &s.streams {
        let _ = writeln!(
            o,
            "  {:<14} {:>9} {:>10.1} {:>10} {:>10} {:>8} {:>8}",
            name,
            st.count,
            st.rate_hz,
            opt(st.first_seq),
            opt(st.last_seq),
            opt(st.lost),
            st.restarts
        );
    }
    let c = &s.commands;
    let _ = writeln!(o, "  invalid features: {}", s.invalid_features);
    let _ = writeln!(
        o,
        "  commands whose input feature was not accepted: {}",
        c.inputs_not_accepted
    );
    let join = |m: &BTreeMap<String, u64>| {
        m.iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let _ = writeln!(o, "  command modes: {}", join(&c.modes));
    let _ = writeln!(o, "  regimes: {}", join(&c.regimes));
    let _ = writeln!(o, "  target changes: {}", c.target_changes);
    for t in &c.targets {
        let what = t
            .target
            .map(|v| format!("[{}, {}, {}]", v[0], v[1], v[2]))
            .unwrap_or_else(|| "none".into());
        let _ = writeln!(o, "    seq {} at {:.3} s: {what}", t.seq, t.time_s);
    }
    let _ = writeln!(o, "  peak |accel|: {:.4} m/s²", c.peak_accel);
    let a = &c.feature_age;
    let _ = writeln!(
        o,
        "  feature age at command (ms, {} commands): p50 {:.3}, p90 {:.3}, p99 {:.3}, max {:.3}",
        a.count, a.p50_ms, a.p90_ms, a.p99_ms, a.max_ms
    );
    if let Some(st) = &s.status {
        let _ = writeln!(
            o,
            "  status deltas: cycles {}, deadline misses {}, rejected features {}, faults {}",
            st.cycles, st.deadline_misses, st.rejected_features, st.faults
        );
    }
    if let Some(d) = s.dropped_by_recorder {
        let _ = writeln!(o, "  records dropped by the recorder: {d}");
    }
    o
}

/// Writes features.svg, error.svg and accel.svg for `file` into `out`.
// Component-wise 3-vector code reads best with explicit indices (as in core).
#[allow(clippy::needless_range_loop)]
pub fn plot(file: &Path, out: &Path) -> anyhow::Result<()> {
    let mut r = LogReader::open(file)?;
    let t0 = r.header().start_time_ns;
    let mut feat: [Vec<(f64, f64)>; 3] = Default::default();
    let mut tgt: [Vec<(f64, f64)>; 3] = Default::default();
    let mut err = Vec::new();
    let mut acc: [Vec<(f64, f64)>; 4] = Default::default();
    let mut markers = Vec::new();
    let mut target: Option<[f64; 3]> = None;
    let mut last_cmd_t = None;
    while let Some((_, rec)) = r.next_record()? {
        match rec.item {
            Item::Features(f) if f.valid == validity::VALID => {
                let t = rel_s(f.capture_time_ns, t0);
                for i in 0..3 {
                    feat[i].push((t, f.feature[i]));
                }
                if let Some(s) = target {
                    err.push((t, norm(sub(f.feature, s))));
                }
            }
            Item::Command(c) => {
                let t = rel_s(c.send_time_ns, t0);
                let new = (c.target_set != 0).then_some(c.target);
                if new != target {
                    // A step: close the old level, open the new one.
                    for i in 0..3 {
                        tgt[i].push((t, target.map_or(f64::NAN, |v| v[i])));
                        tgt[i].push((t, new.map_or(f64::NAN, |v| v[i])));
                    }
                    markers.push((
                        t,
                        if new.is_some() {
                            "target".to_string()
                        } else {
                            "cleared".to_string()
                        },
                    ));
                    target = new;
                }
                for i in 0..3 {
                    acc[i].push((t, c.accel[i]));
                }
                acc[3].push((t, norm(c.accel)));
                last_cmd_t = Some(t);
            }
            _ => {}
        }
    }
    if let (Some(t), Some(v)) = (last_cmd_t, target) {
        for i in 0..3 {
            tgt[i].push((t, v[i]));
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let axes = ["x", "y", "z"];
    let mut series = Vec::new();
    for i in 0..3 {
        series.push(Series {
            label: format!("feature {}", axes[i]),
            color: PALETTE[i],
            dashed: false,
            points: std::mem::take(&mut feat[i]),
        });
        series.push(Series {
            label: format!("target {}*", axes[i]),
            color: PALETTE[i],
            dashed: true,
            points: std::mem::take(&mut tgt[i]),
        });
    }
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let plots = [
        (
            "features.svg",
            Plot {
                title: format!("{name}: image features and target"),
                x_label: "t [s] since the recording started".into(),
                y_label: "normalised image units".into(),
                log_y: false,
                log_floor: 0.0,
                series,
                markers: markers.clone(),
            },
        ),
        (
            "error.svg",
            Plot {
                title: format!("{name}: feature error |s − s*|"),
                x_label: "t [s] since the recording started".into(),
                y_label: "|s − s*| (normalised)".into(),
                log_y: true,
                log_floor: 1e-16,
                series: vec![Series {
                    label: "|s − s*|".into(),
                    color: PALETTE[0],
                    dashed: false,
                    points: err,
                }],
                markers: markers.clone(),
            },
        ),
        (
            "accel.svg",
            Plot {
                title: format!("{name}: commanded acceleration"),
                x_label: "t [s] since the recording started".into(),
                y_label: "m/s², base frame".into(),
                log_y: false,
                log_floor: 0.0,
                series: (0..4)
                    .map(|i| Series {
                        label: if i < 3 {
                            format!("ΔT_h{}", axes[i].to_uppercase())
                        } else {
                            "|ΔT_h|".into()
                        },
                        color: PALETTE[i],
                        dashed: i == 3,
                        points: std::mem::take(&mut acc[i]),
                    })
                    .collect(),
                markers,
            },
        ),
    ];
    for (f, p) in plots {
        let path = out.join(f);
        std::fs::write(&path, p.render())
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if !r.ending().is_clean() {
        eprintln!(
            "handeyectl: warning: {}: the recording ended {}",
            file.display(),
            r.ending().describe()
        );
    }
    Ok(())
}
