//! Checks the payload layouts against `docs/ipc.md` itself, not against numbers copied from it:
//! a plant in another language is written from that document alone, so every size, offset,
//! field name, field type, type name and constant it states is read from it here and compared
//! with this build (§3 tables, §6 C declarations and enumerations).

use super::*;
use core::mem::{align_of, offset_of, size_of, size_of_val};
use std::any::type_name_of_val;
use std::collections::BTreeMap;

/// `docs/ipc.md`, found from this crate's directory upwards (so that the test does not depend
/// on where in the workspace the crate sits).
pub(crate) fn ipc_md() -> String {
    let here = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = here
        .ancestors()
        .map(|d| d.join("docs/ipc.md"))
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("no docs/ipc.md above {}", here.display()));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// One field as this build lays it out; `ty` is the Rust type without paths ("[f64; 3]").
#[derive(Debug, PartialEq)]
pub(super) struct Field {
    pub(super) offset: usize,
    pub(super) name: String,
    ty: String,
}

/// One payload as this build lays it out.
pub(super) struct Layout {
    pub(super) name: &'static str,
    pub(super) type_name: Option<&'static str>,
    pub(super) size: usize,
    pub(super) align: usize,
    pub(super) fields: Vec<Field>,
    /// Sum of the field sizes (equal to `size` when there is no padding).
    field_bytes: usize,
}

/// "[handeye_contract::ipc::LatencySummary; 5]" → "[LatencySummary; 5]".
fn unqualified(ty: &str) -> String {
    let parts: Vec<&str> = ty.split("::").collect();
    let mut out = String::new();
    for (i, p) in parts.iter().enumerate() {
        if i + 1 == parts.len() {
            out.push_str(p);
        } else {
            out.push_str(p.trim_end_matches(|c: char| c.is_alphanumeric() || c == '_'));
        }
    }
    out
}

macro_rules! layout {
    ($t:ident, $named:expr; $($f:ident),* $(,)?) => {{
        let v = <$t>::default();
        Layout {
            name: stringify!($t),
            // SAFETY: type_name only returns the name given with #[type_name].
            type_name: $named.then(|| unsafe { <$t as ZeroCopySend>::type_name() }),
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$(Field {
                offset: offset_of!($t, $f),
                name: stringify!($f).to_string(),
                ty: unqualified(type_name_of_val(&v.$f)),
            }),*],
            field_bytes: 0 $(+ size_of_val(&v.$f))*,
        }
    }};
}

pub(super) fn layouts() -> Vec<Layout> {
    vec![
        layout!(FeatureSample, true; seq, capture_time_ns, feature, valid, link_latency_ns),
        layout!(Command, true; seq, feature_seq, feature_capture_time_ns, send_time_ns, accel,
            mode, regime, input_seq, target, target_set, hand_seq),
        layout!(Tick, true; step, time_ns),
        layout!(Permit, true; until_step, time_ns),
        layout!(GroundTruth, true; step, time_ns, hand_pos, hand_vel, object_pos,
            last_command_seq, resting, reserved),
        layout!(TrainingSample, true; index, time_ns, s, v, dv, accel),
        layout!(Request, true; kind, reserved, target, count, seed),
        layout!(Status, true; contract_version, mode, rest_reason, target_set, target, feature,
            error, regime, plant_connected, feature_age_us, cycles, deadline_misses,
            rejected_features, faults, last_accel, hand_vel_estimate, collected, collect_target,
            time_ns, rt_flags, rt_priority, rt_cpu, trigger, dropped, frame_interval_us,
            camera_latency_us, freshness_limit_us, prediction_sigma, feature_noise,
            rejected_by_reason, bridging, hand_source, unit_scale, hand_state_age_us, hand_states,
            hand_rejected_by_reason, dr_drift, feature_drift, drift_flags, extrapolating,
            adapt_correction, adapt_gain, adapt_updates, adapt_refused, weights_fingerprint,
            adapt_state, loop_speedup_milli, iox_files, iox_bytes, iox_segments, iox_segment_bytes,
            iox_leftovers_removed, iox_dead_nodes_removed, arm_lag_us, arm_lag_model, ring_cap_milli,
            reserved8),
        layout!(HandState, true; seq, vel_time_ns, pos_time_ns, vel, pos, valid, reserved),
        layout!(Response, true; result, reserved, status),
        layout!(PlantLatency, true; seq, start_time_ns, end_time_ns, count, len, reserved, data),
        layout!(ReportRequest, true; kind, which, snapshot, offset),
        layout!(LatencySummary, false; count, min_ns, max_ns, mean_ns, p50_ns, p90_ns, p99_ns,
            p99_9_ns, p99_99_ns),
        layout!(ReportScope, false; start_time_ns, end_time_ns, cycles, frame_cycles,
            deadline_misses, late_wakeups, histograms),
        layout!(ReportResponse, true; result, contract_version, since_start, last_interval,
            snapshot, total_len, offset, chunk_len, chunk),
    ]
}

/// A C or document type as this build spells it: `double[3]` → `[f64; 3]`, `handeye_Status` →
/// `Status`; array lengths that are names are looked up in `consts`.
fn rust_type(base: &str, len: Option<&str>, consts: &BTreeMap<String, i64>) -> String {
    let base = base.trim().trim_start_matches("handeye_");
    let elem = match base {
        "uint64_t" => "u64",
        "uint32_t" => "u32",
        "int32_t" => "i32",
        "double" => "f64",
        "uint8_t" => "u8",
        other => other,
    };
    match len {
        None => elem.to_string(),
        Some(n) => {
            let n = n.trim();
            let n = n.parse::<i64>().unwrap_or_else(|_| {
                *consts
                    .get(n)
                    .unwrap_or_else(|| panic!("array length {n} is not a C constant of §6"))
            });
            format!("[{elem}; {n}]")
        }
    }
}

/// "`double[3]`" / "`Status` (216 bytes)" → the type, from the first code span of a cell.
fn md_type(cell: &str, consts: &BTreeMap<String, i64>) -> String {
    let t = cell.split('`').nth(1).unwrap_or(cell);
    match t.split_once('[') {
        Some((b, n)) => rust_type(b, Some(n.trim_end_matches(']')), consts),
        None => rust_type(t, None, consts),
    }
}

/// What the document states about one payload.
#[derive(Default, Debug)]
struct Doc {
    type_name: Option<String>,
    size: Option<usize>,
    align: Option<usize>,
    fields: Vec<Field>,
}

fn number_after(s: &str, key: &str) -> Option<usize> {
    let rest = &s[s.find(key)? + key.len()..];
    let digits: String = rest
        .trim_start_matches(|c: char| !c.is_ascii_digit())
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    digits.parse().ok()
}

/// §3: a `### 3.n \`Name\`` heading, its `type_name **…**, size **N**, alignment A.` line and
/// its field table; `ReportScope` and `LatencySummary` have no heading of their own but a line
/// "`Name` (N bytes, no type name of its own):" before their tables in §3.11.
fn section3(md: &str, consts: &BTreeMap<String, i64>) -> BTreeMap<String, Doc> {
    let start = md.find("\n## 3.").expect("§3");
    let end = md.find("\n## 4.").expect("§4");
    let mut docs: BTreeMap<String, Doc> = BTreeMap::new();
    let mut current: Option<String> = None;
    for line in md[start..end].lines() {
        if let Some(h) = line.strip_prefix("### 3.") {
            current = h.split('`').nth(1).map(str::to_string);
            continue;
        }
        // "`ReportScope` (408 bytes, no type name of its own):"
        if line.starts_with('`') && line.contains(" bytes, no type name") {
            let name = line.split('`').nth(1).unwrap().to_string();
            docs.entry(name.clone()).or_default().size = number_after(line, "(");
            current = Some(name);
            continue;
        }
        let Some(name) = current.clone() else {
            continue;
        };
        let doc = docs.entry(name).or_default();
        if !line.is_empty() && !line.starts_with('|') && !doc.fields.is_empty() {
            // Prose after the field table: the tables that follow are not this payload's.
            current = None;
        } else if line.starts_with("type_name **") {
            doc.type_name = line.split('`').nth(1).map(str::to_string);
            doc.size = number_after(line, "size **");
            doc.align = number_after(line, "alignment ");
        } else if let Some(row) = line.strip_prefix("| ") {
            let cells: Vec<&str> = row.split(" | ").collect();
            if let (Ok(offset), Some(field), Some(ty)) =
                (cells[0].trim().parse(), cells.get(1), cells.get(2))
            {
                doc.fields.push(Field {
                    offset,
                    name: field.trim_matches('`').to_string(),
                    ty: md_type(ty, consts),
                });
            }
        }
    }
    docs
}

/// §6: the C block's `enum { NAME = value, … };` constants.
fn c_block(md: &str) -> &str {
    let s = md.find("```c\n").expect("§6 C block");
    &md[s..s + md[s..].find("\n```\n").unwrap()]
}

fn c_constants(c: &str) -> BTreeMap<String, i64> {
    let mut out = BTreeMap::new();
    let mut rest = c;
    while let Some(i) = rest.find("enum {") {
        let body = &rest[i + 6..];
        let end = body.find("};").expect("enum end");
        for item in body[..end].split(',') {
            let (k, v) = item.split_once('=').expect("NAME = value");
            let v = v
                .trim()
                .parse()
                .unwrap_or_else(|_| panic!("enum value {item}"));
            assert!(out.insert(k.trim().to_string(), v).is_none(), "{k} twice");
        }
        rest = &body[end..];
    }
    out
}

/// §6: every `typedef struct { … } handeye_X;` with the size stated in the comment before it
/// (`/* type_name "…", N bytes; … */` or `/* N bytes */`) and in its `_Static_assert`.
fn c_structs(c: &str, consts: &BTreeMap<String, i64>) -> BTreeMap<String, (Doc, usize)> {
    let mut out = BTreeMap::new();
    let lines: Vec<&str> = c.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        if *line != "typedef struct {" {
            continue;
        }
        let comment = lines[i - 1];
        let mut doc = Doc {
            type_name: comment
                .strip_prefix("/* type_name \"")
                .map(|s| s[..s.find('"').unwrap()].to_string()),
            size: comment
                .strip_prefix("/* ")
                .and_then(|s| s.split(" bytes").next())
                .and_then(|s| s.rsplit(' ').next())
                .and_then(|n| n.parse().ok()),
            ..Doc::default()
        };
        let mut j = i + 1;
        while !lines[j].starts_with('}') {
            // "    double   feature[3];              /* 16 */"
            let (decl, comment) = lines[j].split_once(';').expect("field;");
            let offset = number_after(comment, "/*").expect("offset comment");
            let decl = decl.trim();
            let (ty, name) = decl.rsplit_once(' ').expect("type name");
            let (name, len) = match name.split_once('[') {
                Some((n, l)) => (n, Some(l.trim_end_matches(']'))),
                None => (name, None),
            };
            doc.fields.push(Field {
                offset,
                name: name.to_string(),
                ty: rust_type(ty, len, consts),
            });
            j += 1;
        }
        let name = lines[j]
            .trim_start_matches('}')
            .trim()
            .trim_end_matches(';');
        let name = name.trim_start_matches("handeye_").to_string();
        let assert = format!("_Static_assert(sizeof(handeye_{name}) == ");
        let asserted = number_after(c, &assert).unwrap_or_else(|| panic!("no {assert}"));
        out.insert(name, (doc, asserted));
    }
    out
}

/// §7: the lockstep payloads' field table ("| `Tick` | `step` | count | …"): names in order.
fn section7_fields(md: &str, payload: &str) -> Vec<String> {
    let s7 = &md[md.find("\n## 7.").expect("§7")..md.find("\n## 8.").expect("§8")];
    let row = format!("| `{payload}` | `");
    s7.lines()
        .filter_map(|l| l.strip_prefix(row.as_str()))
        .map(|rest| rest[..rest.find('`').unwrap()].to_string())
        .collect()
}

#[test]
fn sizes_offsets_types_and_names_match_docs_ipc_md() {
    let md = ipc_md();
    let c = c_block(&md);
    let consts = c_constants(c);
    let s3 = section3(&md, &consts);
    let s6 = c_structs(c, &consts);
    for l in layouts() {
        let n = l.name;
        assert_eq!(l.field_bytes, l.size, "{n}: padding inside or at the end");
        assert_eq!(l.align, 8, "{n}: alignment");
        let type_name = l.type_name.map(str::to_string);
        let (c_doc, c_assert) = s6
            .get(n)
            .unwrap_or_else(|| panic!("{n}: no C declaration in §6"));
        assert_eq!(c_doc.size, Some(l.size), "{n}: size in the §6 comment");
        assert_eq!(*c_assert, l.size, "{n}: size in the §6 _Static_assert");
        assert_eq!(c_doc.type_name, type_name, "{n}: type_name in §6");
        assert_eq!(c_doc.fields, l.fields, "{n}: fields in §6");
        if matches!(n, "Tick" | "Permit") {
            // Described in §7 (fields and meaning, no offsets: §6 has the layout).
            assert!(!s3.contains_key(n), "{n} is in §3 now: check it there");
            let names: Vec<&String> = l.fields.iter().map(|f| &f.name).collect();
            let documented = section7_fields(&md, n);
            assert_eq!(
                documented.iter().collect::<Vec<_>>(),
                names,
                "{n}: fields in §7"
            );
            continue;
        }
        let doc = s3
            .get(n)
            .unwrap_or_else(|| panic!("{n}: not described in §3"));
        assert_eq!(doc.size, Some(l.size), "{n}: size in §3");
        if l.type_name.is_some() {
            assert_eq!(doc.type_name, type_name, "{n}: type_name in §3");
            assert_eq!(doc.align, Some(l.align), "{n}: alignment in §3");
        }
        assert_eq!(doc.fields, l.fields, "{n}: fields in §3");
    }
}

#[test]
fn constants_match_docs_ipc_md() {
    let md = ipc_md();
    let consts = c_constants(c_block(&md));
    let u = |v: u32| i64::from(v);
    let ours: Vec<(&str, i64)> = vec![
        ("HANDEYE_CONTRACT_VERSION", u(CONTRACT_VERSION)),
        ("HANDEYE_INVALID", u(validity::INVALID)),
        ("HANDEYE_VALID", u(validity::VALID)),
        ("HANDEYE_CMD_REST", CommandMode::Rest as i64),
        ("HANDEYE_CMD_TRACK", CommandMode::Track as i64),
        ("HANDEYE_CMD_COLLECT", CommandMode::Collect as i64),
        ("HANDEYE_REQ_STATUS", RequestKind::Status as i64),
        ("HANDEYE_REQ_SET_TARGET", RequestKind::SetTarget as i64),
        ("HANDEYE_REQ_STOP", RequestKind::Stop as i64),
        ("HANDEYE_REQ_COLLECT", RequestKind::Collect as i64),
        (
            "HANDEYE_REQ_RESET_ADAPTATION",
            RequestKind::ResetAdaptation as i64,
        ),
        ("HANDEYE_OK", u(result::OK)),
        ("HANDEYE_UNKNOWN_REQUEST", u(result::UNKNOWN_REQUEST)),
        ("HANDEYE_NOT_ADAPTIVE", u(result::NOT_ADAPTIVE)),
        ("HANDEYE_TARGET_NOT_FINITE", u(result::TARGET_NOT_FINITE)),
        (
            "HANDEYE_TARGET_OUT_OF_RANGE",
            u(result::TARGET_OUT_OF_RANGE),
        ),
        ("HANDEYE_BAD_COUNT", u(result::BAD_COUNT)),
        ("HANDEYE_BUSY", u(result::BUSY)),
        ("HANDEYE_COLLECTING", u(result::COLLECTING)),
        ("HANDEYE_NO_NETWORK", u(result::NO_NETWORK)),
        ("HANDEYE_MODE_REST", Mode::Rest as i64),
        ("HANDEYE_MODE_TRACK", Mode::Track as i64),
        ("HANDEYE_MODE_COLLECT", Mode::Collect as i64),
        ("HANDEYE_REST_NONE", u(rest_reason::NONE)),
        ("HANDEYE_REST_NO_TARGET", u(rest_reason::NO_TARGET)),
        ("HANDEYE_REST_FEATURE_STALE", u(rest_reason::FEATURE_STALE)),
        (
            "HANDEYE_REST_FEATURE_INVALID",
            u(rest_reason::FEATURE_INVALID),
        ),
        ("HANDEYE_REST_STOPPED", u(rest_reason::STOPPED)),
        ("HANDEYE_REST_FAULT", u(rest_reason::FAULT)),
        ("HANDEYE_REST_COLLECT_DONE", u(rest_reason::COLLECT_DONE)),
        ("HANDEYE_REST_SHUTDOWN", u(rest_reason::SHUTDOWN)),
        ("HANDEYE_REST_WARMING_UP", u(rest_reason::WARMING_UP)),
        ("HANDEYE_REST_UNCERTAIN", u(rest_reason::UNCERTAIN)),
        ("HANDEYE_REST_DRIFT", u(rest_reason::DRIFT)),
        ("HANDEYE_HAND_VELOCITY", u(hand_valid::VELOCITY)),
        ("HANDEYE_HAND_POSITION", u(hand_valid::POSITION)),
        (
            "HANDEYE_HAND_DEAD_RECKONING",
            u(hand_source::DEAD_RECKONING),
        ),
        ("HANDEYE_HAND_MEASURED", u(hand_source::MEASURED)),
        ("HANDEYE_HAND_BLENDING", u(hand_source::BLENDING)),
        (
            "HANDEYE_HAND_REJ_NON_FINITE",
            hand_reject::NON_FINITE as i64,
        ),
        ("HANDEYE_HAND_REJ_FUTURE", hand_reject::FUTURE as i64),
        (
            "HANDEYE_HAND_REJ_OUT_OF_ORDER",
            hand_reject::OUT_OF_ORDER as i64,
        ),
        ("HANDEYE_HAND_REJ_OLD", hand_reject::OLD as i64),
        (
            "HANDEYE_HAND_REJ_OVER_LIMIT",
            hand_reject::OVER_LIMIT as i64,
        ),
        ("HANDEYE_DRIFTING", u(drift_flags::DRIFTING)),
        (
            "HANDEYE_DRIFT_COLLECT_STOPPED",
            u(drift_flags::COLLECT_STOPPED),
        ),
        ("HANDEYE_ARM_LAG_NONE", u(arm_lag_model::NONE)),
        ("HANDEYE_ARM_LAG_FIRST_ORDER", u(arm_lag_model::FIRST_ORDER)),
        ("HANDEYE_ARM_LAG_DELAY", u(arm_lag_model::DELAY)),
        ("HANDEYE_RT_FIFO", u(rt_flags::FIFO)),
        ("HANDEYE_RT_PINNED", u(rt_flags::PINNED)),
        ("HANDEYE_RT_MEMORY_LOCKED", u(rt_flags::MEMORY_LOCKED)),
        ("HANDEYE_RT_DMA_LATENCY", u(rt_flags::DMA_LATENCY)),
        ("HANDEYE_TRIGGER_FIXED_RATE", u(trigger::FIXED_RATE)),
        ("HANDEYE_TRIGGER_FRAME_EVENT", u(trigger::FRAME_EVENT)),
        ("HANDEYE_TRIGGER_FRAME_POLL", u(trigger::FRAME_POLL)),
        ("HANDEYE_TRIGGER_LOCKSTEP", u(trigger::LOCKSTEP)),
        ("HANDEYE_REPORT_SUMMARY", u(report_kind::SUMMARY)),
        ("HANDEYE_REPORT_RESET", u(report_kind::RESET)),
        ("HANDEYE_REPORT_HDR_LOG", u(report_kind::HDR_LOG)),
        ("HANDEYE_LOG_INTERVALS", u(report_log::INTERVALS)),
        ("HANDEYE_LOG_TOTALS", u(report_log::TOTALS)),
        ("HANDEYE_REPORT_OK", u(report_result::OK)),
        (
            "HANDEYE_REPORT_UNKNOWN_REQUEST",
            u(report_result::UNKNOWN_REQUEST),
        ),
        (
            "HANDEYE_REPORT_STALE_SNAPSHOT",
            u(report_result::STALE_SNAPSHOT),
        ),
        ("HANDEYE_REPORT_BAD_OFFSET", u(report_result::BAD_OFFSET)),
        ("HANDEYE_H_WAKEUP", histogram::WAKEUP as i64),
        ("HANDEYE_H_COMPUTE", histogram::COMPUTE as i64),
        ("HANDEYE_H_FEATURE_AGE", histogram::FEATURE_AGE as i64),
        ("HANDEYE_H_PERIOD", histogram::PERIOD as i64),
        ("HANDEYE_H_E2E", histogram::END_TO_END as i64),
        ("HANDEYE_H_LINK", histogram::LINK as i64),
        ("HANDEYE_HISTOGRAMS", HISTOGRAMS as i64),
        ("HANDEYE_BLOB_CAPACITY", BLOB_CAPACITY as i64),
    ];
    let ours: BTreeMap<String, i64> = ours.into_iter().map(|(k, v)| (k.into(), v)).collect();
    let names: std::collections::BTreeSet<&String> = consts.keys().chain(ours.keys()).collect();
    let differ: Vec<String> = names
        .into_iter()
        .filter(|k| consts.get(*k) != ours.get(*k))
        .map(|k| {
            format!(
                "{k}: docs/ipc.md {:?}, this build {:?}",
                consts.get(k),
                ours.get(k)
            )
        })
        .collect();
    assert!(differ.is_empty(), "§6 enumerations differ: {differ:#?}");
    // Every "CONTRACT_VERSION = n" / "CONTRACT_VERSION n" the prose states is this build's.
    let mut rest = md.as_str();
    while let Some(i) = rest.find("CONTRACT_VERSION") {
        rest = &rest[i + "CONTRACT_VERSION".len()..];
        let stated = rest.trim_start_matches(['`', ' ', '=']);
        if stated.starts_with(|c: char| c.is_ascii_digit()) {
            let n: String = stated.chars().take_while(char::is_ascii_digit).collect();
            let context: String = rest.chars().take(40).collect();
            assert_eq!(
                n.parse::<u32>(),
                Ok(CONTRACT_VERSION),
                "CONTRACT_VERSION{context}"
            );
        }
    }
}

/// `Command` as contract 7 declared it (its last field reserved), which a plant written against
/// contract 7 still declares.
#[derive(Default, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::Command")]
struct Command7 {
    seq: u64,
    feature_seq: u64,
    feature_capture_time_ns: u64,
    send_time_ns: u64,
    accel: [f64; 3],
    mode: u32,
    regime: u32,
    input_seq: u64,
    target: [f64; 3],
    target_set: u32,
    reserved: u32,
}

#[test]
fn a_contract_7_plant_opens_the_contract_8_command_stream() {
    // iceoryx2 compares the type name, the size and the alignment: all equal, and every field a
    // plant reads is where contract 7 put it; contract 8 named the reserved u32 `hand_seq`.
    let mut ours = layout!(Command, true; seq, feature_seq, feature_capture_time_ns,
        send_time_ns, accel, mode, regime, input_seq, target, target_set, hand_seq);
    let old = layout!(Command7, true; seq, feature_seq, feature_capture_time_ns, send_time_ns,
        accel, mode, regime, input_seq, target, target_set, reserved);
    assert_eq!(ours.type_name, old.type_name);
    assert_eq!((ours.size, ours.align), (old.size, old.align));
    let last = ours.fields.last_mut().unwrap();
    assert_eq!((last.name.as_str(), last.ty.as_str()), ("hand_seq", "u32"));
    last.name = "reserved".into();
    assert_eq!(ours.fields, old.fields);
}

/// `FeatureSample` as contract 8 declared it (its last field reserved), which a plant written
/// against contract 8 still declares.
#[derive(Default, ZeroCopySend)]
#[repr(C)]
#[type_name("handeye::FeatureSample")]
struct FeatureSample8 {
    seq: u64,
    capture_time_ns: u64,
    feature: [f64; 3],
    valid: u32,
    reserved: u32,
}

#[test]
fn a_contract_8_plant_opens_the_contract_9_feature_stream() {
    // iceoryx2 compares the type name, the size and the alignment: all equal, and every field a
    // plant writes is where contract 8 put it; contract 9 named the reserved u32
    // `link_latency_ns`, which a plant leaves 0 ("not bridged").
    let mut ours = layout!(FeatureSample, true; seq, capture_time_ns, feature, valid,
        link_latency_ns);
    let old = layout!(FeatureSample8, true; seq, capture_time_ns, feature, valid, reserved);
    assert_eq!(ours.type_name, old.type_name);
    assert_eq!((ours.size, ours.align), (old.size, old.align));
    let last = ours.fields.last_mut().unwrap();
    assert_eq!(
        (last.name.as_str(), last.ty.as_str()),
        ("link_latency_ns", "u32")
    );
    last.name = "reserved".into();
    assert_eq!(ours.fields, old.fields);
}

#[test]
fn hand_seq_wire_is_the_seq_below_its_period_and_never_zero() {
    let m = u64::from(u32::MAX);
    for seq in [1, 2, 1000, m - 1, m] {
        assert_eq!(u64::from(hand_seq_wire(seq)), seq, "seq {seq}");
    }
    for seq in [m + 1, 2 * m + 1] {
        assert_eq!(hand_seq_wire(seq), 1, "seq {seq}");
    }
    assert_eq!(hand_seq_wire(m + 5), 5);
    // Never 0 (a cycle that read no hand state), also for a bad plant's seq 0 and u64::MAX.
    for seq in [0, u64::MAX, u64::MAX - 1, 1 << 40, (1 << 32) - 1, 1 << 32] {
        assert_ne!(hand_seq_wire(seq), 0, "seq {seq}");
    }
}
