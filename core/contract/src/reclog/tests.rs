//! Unit tests of the recording log: round trips, torn tails, and bad files.

use super::*;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("reclog-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn items() -> Vec<Item> {
    let f = FeatureSample {
        seq: 7,
        capture_time_ns: 123_456_789,
        feature: [0.1, -0.2, 0.30000000000000004],
        valid: 1,
        link_latency_ns: 0,
    };
    let c = Command {
        seq: 1,
        feature_seq: 6,
        feature_capture_time_ns: 99,
        send_time_ns: 1000,
        accel: [1e-300, -0.0, f64::MIN_POSITIVE],
        mode: 1,
        regime: 3,
        input_seq: 7,
        target: [0.0, 0.01, 0.1],
        target_set: 1,
        hand_seq: 0,
    };
    let s = Status {
        contract_version: CONTRACT_VERSION,
        mode: 1,
        rest_reason: 2,
        target_set: 1,
        target: [1.0, 2.0, 3.0],
        feature: [4.0, 5.0, 6.0],
        error: 7.0,
        regime: 3,
        plant_connected: 1,
        feature_age_us: u64::MAX,
        cycles: 10,
        deadline_misses: 11,
        rejected_features: 12,
        faults: 13,
        last_accel: [14.0, 15.0, 16.0],
        hand_vel_estimate: [17.0, 18.0, 19.0],
        collected: 20,
        collect_target: 21,
        time_ns: 22,
        rt_flags: 23,
        rt_priority: 24,
        rt_cpu: -1,
        trigger: 3,
        dropped: 27,
        frame_interval_us: 28,
        camera_latency_us: 29,
        freshness_limit_us: 30,
        prediction_sigma: 31.0,
        feature_noise: [32.0, 33.0, 34.0],
        rejected_by_reason: [35, 36, 37, 38, 39],
        bridging: 1,
        hand_source: 1,
        unit_scale: 40.0,
        hand_state_age_us: 41,
        hand_states: 42,
        hand_rejected_by_reason: [43, 44, 45, 46, 47],
        dr_drift: 48.0,
        feature_drift: 49.0,
        drift_flags: 3,
        extrapolating: 0b100,
        adapt_correction: 0.5,
        adapt_gain: [1.0, 0.5, 0.0, -0.5, 1.0, 0.0, 0.0, 0.0, 2.0],
        adapt_updates: 12,
        adapt_refused: 1,
        weights_fingerprint: 0xdead_beef,
        adapt_state: 1,
        loop_speedup_milli: 0,
        iox_files: 50,
        iox_bytes: 51,
        iox_segments: 52,
        iox_segment_bytes: 53,
        iox_leftovers_removed: 54,
        iox_dead_nodes_removed: 55,
        arm_lag_us: 56,
        arm_lag_model: 1,
        ring_cap_milli: 57,
        reserved8: 0,
    };
    let g = GroundTruth {
        step: 1,
        time_ns: 2,
        hand_pos: [3.0, 4.0, 5.0],
        hand_vel: [6.0, 7.0, 8.0],
        object_pos: [9.0, 10.0, 11.0],
        last_command_seq: 12,
        resting: 1,
        reserved: 0,
    };
    vec![
        Item::Features(f),
        Item::Command(c),
        Item::Status(s),
        Item::GroundTruth(g),
        Item::Tick(Tick {
            step: 5,
            time_ns: 6,
        }),
    ]
}

/// §8 of docs/ipc.md, read from the document: the record kinds table (kind, stream, payload
/// type, size) and the header and record sizes it states.
#[test]
fn kinds_and_sizes_are_those_of_docs_ipc_md_section_8() {
    let md = crate::ipc::layout_tests::ipc_md();
    let s8 = &md[md.find("\n## 8.").expect("§8")..];
    let number_after = |key: &str| -> usize {
        let rest = &s8[s8.find(key).unwrap_or_else(|| panic!("no {key:?} in §8")) + key.len()..];
        let n: String = rest.chars().take_while(char::is_ascii_digit).collect();
        n.parse()
            .unwrap_or_else(|_| panic!("no number after {key:?} in §8"))
    };
    assert_eq!(number_after("**Header** ("), HEADER_FIXED);
    assert_eq!(number_after("| kind table | "), KIND_ENTRY);
    assert_eq!(number_after("**Record** ("), RECORD_HEADER);
    let table = &s8[s8.find("**Record kinds**").unwrap()..s8.find("**Record** (").unwrap()];
    // "| 1 | `features` | `FeatureSample` (§3.1) | 48 |": (kind, payload type or none, size).
    let documented: Vec<(u32, Option<String>, u32)> = table
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.strip_prefix("| ")?.split(" | ").collect();
            let kind = cells[0].trim().parse().ok()?;
            let payload = cells[2]
                .strip_prefix('`')
                .map(|p| p[..p.find('`').unwrap()].into());
            let size = cells[3].trim_end_matches(" |").trim().parse().unwrap();
            Some((kind, payload, size))
        })
        .collect();
    let ours: Vec<(u32, Option<String>, u32)> = known_kinds()
        .iter()
        .map(|k| {
            let payload = k
                .type_name
                .strip_prefix("handeye::")
                .filter(|p| !p.contains(':'));
            (k.kind, payload.map(str::to_string), k.size)
        })
        .collect();
    assert_eq!(
        documented, ours,
        "left: docs/ipc.md §8, right: known_kinds()"
    );
    let kinds = known_kinds().len();
    assert_eq!(
        Header::new("abc/", 0).len(),
        HEADER_FIXED + kinds * KIND_ENTRY + 8
    );
}

#[test]
fn crc32_matches_the_standard_check_value() {
    assert_eq!(crc32(0, b"123456789"), 0xCBF4_3926);
    assert_eq!(crc32(crc32(0, b"1234"), b"56789"), 0xCBF4_3926);
    assert_eq!(crc32(0, b""), 0);
}

/// The bitwise definition of the CRC (reflected polynomial 0xEDB88320), as the format was
/// first written with, against `crc32` on every length up to 300 bytes and in two pieces: the
/// library computing it cannot change a checksum.
#[test]
fn crc32_equals_the_bitwise_definition() {
    fn bitwise(bytes: &[u8]) -> u32 {
        let mut c = !0u32;
        for &b in bytes {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let data: Vec<u8> = (0..300u32).map(|i| (i * 7919 % 251) as u8).collect();
    for n in 0..=data.len() {
        assert_eq!(crc32(0, &data[..n]), bitwise(&data[..n]), "length {n}");
        let (a, b) = data[..n].split_at(n / 3);
        assert_eq!(
            crc32(crc32(0, a), b),
            bitwise(&data[..n]),
            "length {n} in two pieces"
        );
    }
}

/// The recording kept as the fuzz seed (`fuzz/seeds/recording-short-session.hel`, written by an
/// earlier build's recorder) still reads, every record's checksum verified, with a clean end;
/// and writing its records again under its header gives the same bytes.
#[test]
fn the_committed_seed_recording_decodes_and_is_rewritten_byte_for_byte() {
    let seed =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/recording-short-session.hel");
    let rec = read_all(&seed).unwrap();
    assert!(rec.ending.is_clean(), "{}", rec.ending.describe());
    let Some(Item::End(end)) = rec.records.last().map(|r| r.item) else {
        panic!("no end mark");
    };
    assert_eq!(end.records as usize, rec.records.len() - 1);
    assert!(rec
        .records
        .iter()
        .any(|r| matches!(r.item, Item::Features(_))));
    assert!(rec
        .records
        .iter()
        .any(|r| matches!(r.item, Item::Command(_))));
    let p = tmp("seed-again.hel");
    // An older contract's seed (shorter Status records) is rewritten in this build's layout,
    // under this build's header.
    let header = if rec.header.contract_version == CONTRACT_VERSION {
        rec.header.clone()
    } else {
        Header::new(&rec.header.service_prefix, rec.header.start_time_ns)
    };
    let mut w = LogWriter::create(&p, &header).unwrap();
    for r in &rec.records[..rec.records.len() - 1] {
        w.push(r);
    }
    w.finish(end.end_time_ns, end.dropped).unwrap();
    if rec.header.contract_version == CONTRACT_VERSION {
        assert_eq!(std::fs::read(&p).unwrap(), std::fs::read(&seed).unwrap());
    } else {
        // It reads back to the same records.
        let again = read_all(&p).unwrap();
        assert_eq!(again.records.len(), rec.records.len());
        assert!(again
            .records
            .iter()
            .zip(&rec.records)
            .all(|(a, b)| a.item == b.item));
    }
}

#[test]
fn payloads_are_the_wire_layout_and_round_trip_bit_exact() {
    for item in items() {
        let mut b = Vec::new();
        item.encode(&mut b);
        assert_eq!(b.len(), payload_size(item.kind()).unwrap());
        let back = Item::decode(item.kind(), &b).unwrap();
        // Bitwise: -0.0 and subnormals survive.
        assert_eq!(format!("{back:?}"), format!("{item:?}"));
        if let (Item::Command(a), Item::Command(c)) = (back, item) {
            assert_eq!(a.accel[1].to_bits(), c.accel[1].to_bits());
        }
    }
    // A command's bytes are its documented offsets.
    let mut b = Vec::new();
    items()[1].encode(&mut b);
    assert_eq!(u64::get(&b[24..]), 1000, "send_time_ns at 24");
    assert_eq!(u32::get(&b[60..]), 3, "regime at 60");
    assert_eq!(u64::get(&b[64..]), 7, "input_seq at 64");
    assert_eq!(f64::get(&b[80..]), 0.01, "target[1] at 80");
}

fn write_sample(path: &Path, clean: bool) -> Vec<Record> {
    let mut w = LogWriter::create(path, &Header::new("it/", 1000)).unwrap();
    let recs: Vec<Record> = items()
        .into_iter()
        .enumerate()
        .map(|(i, item)| Record {
            recv_time_ns: 2000 + i as u64,
            item,
        })
        .collect();
    for r in &recs {
        w.push(r);
    }
    w.flush().unwrap();
    if clean {
        w.finish(5000, 3).unwrap();
    }
    recs
}

#[test]
fn writes_and_reads_back_with_a_clean_end() {
    let p = tmp("clean.hel");
    let recs = write_sample(&p, true);
    let all = read_all(&p).unwrap();
    assert_eq!(all.header.service_prefix, "it/");
    assert_eq!(all.header.start_time_ns, 1000);
    assert_eq!(all.header.contract_version, CONTRACT_VERSION);
    assert_eq!(all.records.len(), recs.len() + 1);
    assert_eq!(&all.records[..recs.len()], &recs[..]);
    match all.ending {
        Ending::Clean(e) => {
            assert_eq!((e.records, e.dropped, e.end_time_ns), (5, 3, 5000));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_file_without_end_mark_reads_and_says_so() {
    let p = tmp("noend.hel");
    let recs = write_sample(&p, false);
    let all = read_all(&p).unwrap();
    assert_eq!(all.records, recs);
    assert_eq!(all.ending, Ending::NoEndMark);
}

#[test]
fn every_truncation_inside_the_records_is_a_torn_tail_never_an_error() {
    let p = tmp("full.hel");
    write_sample(&p, true);
    let full = std::fs::read(&p).unwrap();
    let header_len = Header::new("it/", 0).len();
    let q = tmp("cut.hel");
    for cut in header_len..full.len() {
        std::fs::write(&q, &full[..cut]).unwrap();
        let all = read_all(&q).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        match all.ending {
            Ending::NoEndMark => {}
            Ending::TornTail { offset, bytes } => {
                assert_eq!(offset + bytes, cut as u64);
            }
            other => panic!("cut at {cut}: {other:?}"),
        }
    }
}

#[test]
fn bad_files_give_errors_naming_file_offset_and_reason() {
    let p = tmp("bad-src.hel");
    write_sample(&p, true);
    let full = std::fs::read(&p).unwrap();
    let q = tmp("bad.hel");
    let err = |bytes: &[u8]| -> String {
        std::fs::write(&q, bytes).unwrap();
        let e = read_all(&q).unwrap_err().to_string();
        assert!(e.contains(&q.display().to_string()), "{e}");
        e
    };
    let e = err(b"time,x,y,z\n1,2,3,4\n");
    assert!(
        e.contains("offset 0") && e.contains("not a handeye recording"),
        "{e}"
    );
    let e = err(&full[..20]);
    assert!(e.contains("offset 20") && e.contains("truncated"), "{e}");
    let e = err(&full[..60]);
    assert!(e.contains("truncated") && e.contains("header"), "{e}");
    let mut v = full.clone();
    v[8] = 9;
    let e = err(&v);
    assert!(e.contains("format version 9"), "{e}");
    let mut v = full.clone();
    v[12] = 2;
    let e = err(&v);
    assert!(e.contains("contract version 2"), "{e}");
    let mut v = full.clone();
    // A contract newer than this build's.
    v[12] = (CONTRACT_VERSION + 1) as u8;
    assert!(err(&v).contains(&format!("contract version {}", CONTRACT_VERSION + 1)));
    // Version 3 recorded the same payload layouts (4 changed only the latency reports).
    let mut v = full.clone();
    v[12] = 3;
    let path = tmp("v3.hel");
    std::fs::write(&path, &v).unwrap();
    let back = read_all(&path).expect("a version-3 recording reads");
    assert_eq!(back.header.contract_version, 3);
    // The kind table (found by the fuzz target `recording`: a name filling all 40 bytes was
    // read without its NUL and written back shorter): no NUL, and a known kind renamed.
    let first_name = HEADER_FIXED + 8;
    let mut v = full.clone();
    v[first_name..first_name + TYPE_NAME_LEN].fill(b'a');
    let e = err(&v);
    assert!(e.contains("no terminating NUL"), "{e}");
    let mut v = full.clone();
    v[first_name + 9] = b'B';
    let e = err(&v);
    assert!(e.contains("declared as \"handeye::BeatureSample\""), "{e}");
    // A flipped bit in the second record's payload.
    let h = Header::new("it/", 0).len();
    let second = h + RECORD_HEADER + size_of::<FeatureSample>();
    let mut v = full.clone();
    v[second + RECORD_HEADER + 3] ^= 0x10;
    let e = err(&v);
    assert!(
        e.contains(&format!("offset {second}")) && e.contains("checksum mismatch"),
        "{e}"
    );
    // An undeclared kind.
    let mut v = full.clone();
    v[second] = 99;
    let e = err(&v);
    assert!(e.contains("kind 99"), "{e}");
    // Data after the end mark.
    let mut v = full.clone();
    v.extend_from_slice(&[0; 16]);
    let e = err(&v);
    assert!(e.contains("after the end record"), "{e}");
    // Missing file.
    let e = read_all(Path::new("/nonexistent/x.hel"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/nonexistent/x.hel") && e.contains("cannot open"),
        "{e}"
    );
}

#[test]
fn background_writer_flushes_periodically_and_finishes_cleanly() {
    let p = tmp("bg.hel");
    let w = LogWriter::create(&p, &Header::new("bg/", 0)).unwrap();
    let mut s = spawn_writer(w, 4, Duration::from_millis(20)).unwrap();
    for (i, item) in items().into_iter().enumerate() {
        assert!(s.offer(Record {
            recv_time_ns: i as u64,
            item
        }));
    }
    // Flushed within a few intervals without finish().
    let mut seen = 0;
    for _ in 0..100 {
        std::thread::sleep(Duration::from_millis(10));
        seen = read_all(&p).unwrap().records.len();
        if seen >= 4 {
            break;
        }
    }
    assert!(seen >= 4, "records flushed: {seen}");
    let st = s.finish().unwrap();
    assert!(st.clean);
    assert_eq!(st.records + st.dropped, 5);
    let all = read_all(&p).unwrap();
    assert!(all.ending.is_clean());
}

/// This build's recording `b` rewritten as one of `contract`, whose `Status` payloads are
/// `status_size` bytes: the header's version and `Status` size changed, each `Status` record
/// cut, each record's checksum recomputed.
fn as_older_recording(b: &[u8], contract: u32, status_size: usize) -> Vec<u8> {
    let u32_at = |b: &[u8], i: usize| u32::from_le_bytes(b[i..i + 4].try_into().unwrap());
    let header_len = u32_at(b, 16) as usize;
    let kinds = u32_at(b, 20) as usize;
    let mut sizes = std::collections::BTreeMap::new();
    let mut out = b[..header_len].to_vec();
    out[12..16].copy_from_slice(&contract.to_le_bytes());
    for i in 0..kinds {
        let e = HEADER_FIXED + i * KIND_ENTRY;
        let (k, size) = (u32_at(b, e), u32_at(b, e + 4) as usize);
        sizes.insert(k, size);
        if k == kind::STATUS {
            out[e + 4..e + 8].copy_from_slice(&(status_size as u32).to_le_bytes());
        }
    }
    let mut at = header_len;
    while at < b.len() {
        let k = u32_at(b, at);
        let size = sizes[&k];
        let keep = if k == kind::STATUS { status_size } else { size };
        let mut r = b[at..at + RECORD_HEADER + keep].to_vec();
        let crc = crc32(crc32(0, &r[..4]), &r[8..]);
        r[4..8].copy_from_slice(&crc.to_le_bytes());
        out.extend_from_slice(&r);
        at += RECORD_HEADER + size;
    }
    out
}

/// A recording of contract 10 (568-byte `Status` records, before the arm-lag fields) reads,
/// with the contract-11 fields zero.
#[test]
fn a_contract_10_recording_reads_with_the_arm_lag_fields_zero() {
    let p = tmp("v11.hel");
    let recs = write_sample(&p, true);
    assert_eq!(STATUS_V10_SIZE, 568);
    let out = as_older_recording(&std::fs::read(&p).unwrap(), 10, STATUS_V10_SIZE);
    let p10 = tmp("v10.hel");
    std::fs::write(&p10, &out).unwrap();
    let back = read_all(&p10).expect("a contract-10 recording reads");
    assert_eq!(back.header.contract_version, 10);
    let mut statuses = 0;
    for (r, orig) in back.records.iter().zip(&recs) {
        match (&r.item, &orig.item) {
            (Item::Status(s), Item::Status(o)) => {
                statuses += 1;
                assert_eq!(s.iox_dead_nodes_removed, o.iox_dead_nodes_removed);
                assert_eq!(s.loop_speedup_milli, o.loop_speedup_milli);
                assert_eq!((s.arm_lag_us, s.arm_lag_model, s.ring_cap_milli), (0, 0, 0));
                assert_ne!(o.arm_lag_us, 0, "the sample has the fields set");
            }
            (a, b) => assert_eq!(a, b),
        }
    }
    assert_eq!(statuses, 1);
}

/// A recording of contract 5 (328-byte `Status` records, before the hand-state fields) reads,
/// with the contract-6 fields zero. Made from this build's file by rewriting its header and
/// cutting its `Status` payloads, each record's checksum recomputed.
#[test]
fn a_contract_5_recording_reads_with_the_hand_state_fields_zero() {
    let p = tmp("v6.hel");
    let recs = write_sample(&p, true);
    let out = as_older_recording(&std::fs::read(&p).unwrap(), 5, STATUS_V5_SIZE);
    let p5 = tmp("v5.hel");
    std::fs::write(&p5, &out).unwrap();
    let back = read_all(&p5).expect("a contract-5 recording reads");
    assert_eq!(back.header.contract_version, 5);
    assert!(back.ending.is_clean(), "{}", back.ending.describe());
    let mut statuses = 0;
    for (r, orig) in back.records.iter().zip(&recs) {
        match (&r.item, &orig.item) {
            (Item::Status(s), Item::Status(o)) => {
                statuses += 1;
                assert_eq!(s.unit_scale, o.unit_scale, "the contract-5 prefix is kept");
                assert_eq!(s.hand_source, o.hand_source);
                assert_eq!(
                    (
                        s.hand_state_age_us,
                        s.hand_states,
                        s.dr_drift,
                        s.drift_flags
                    ),
                    (0, 0, 0.0, 0),
                    "the contract-6 fields read as zero"
                );
            }
            (a, b) => assert_eq!(a, b),
        }
    }
    assert_eq!(statuses, 1);
    // A contract-5 Status size under this build's contract is refused.
    let mut v = out.clone();
    v[12..16].copy_from_slice(&CONTRACT_VERSION.to_le_bytes());
    std::fs::write(&p5, &v).unwrap();
    let e = read_all(&p5).unwrap_err().to_string();
    assert!(e.contains("328-byte payloads"), "{e}");
}

/// docs/ipc.md §8 states the versions a reader accepts as "`reclog::READABLE_CONTRACTS`: …".
#[test]
fn docs_state_the_readable_contract_versions() {
    let readable = regex::Regex::new(r"READABLE_CONTRACTS`?:\s*([0-9, and]+)").unwrap();
    let ipc = crate::ipc::layout_tests::ipc_md();
    let m = readable
        .captures(&ipc)
        .expect("docs/ipc.md §8 states `reclog::READABLE_CONTRACTS`: …");
    let stated: Vec<u32> = m[1]
        .split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    assert_eq!(stated, READABLE_CONTRACTS, "docs/ipc.md §8: \"{}\"", &m[0]);
}
