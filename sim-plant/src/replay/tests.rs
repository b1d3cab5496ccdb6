//! Unit tests of the session extraction and the command comparison (no IPC).

use super::*;
use handeye_contract::ipc::{Command, FeatureSample, HandState};
use handeye_contract::reclog::{Ending, Header, Item, Record, Recording};
use std::path::Path;

fn cmd(seq: u64, input_seq: u64, send: u64) -> Command {
    Command {
        seq,
        input_seq,
        send_time_ns: send,
        ..Default::default()
    }
}

fn feat(seq: u64, capture: u64) -> FeatureSample {
    FeatureSample {
        seq,
        capture_time_ns: capture,
        valid: 1,
        ..Default::default()
    }
}

fn recording(items: Vec<Item>) -> Recording {
    Recording {
        header: Header::new("t/", 0),
        records: items
            .into_iter()
            .map(|item| Record {
                recv_time_ns: 0,
                item,
            })
            .collect(),
        ending: Ending::NoEndMark,
    }
}

#[test]
fn session_pairs_commands_with_their_input_samples() {
    let rec = recording(vec![
        Item::Command(cmd(1, 0, 100)),
        Item::Features(feat(1, 150)),
        Item::Features(feat(1, 50)), // a restarted plant's older sample
        Item::Command(cmd(2, 1, 200)),
        Item::Command(cmd(2, 1, 200)), // resent by a lockstep daemon
        Item::Command(cmd(3, 0, 300)),
        Item::Command(cmd(1, 0, 400)), // a later daemon session
    ]);
    let s = lockstep_session(&rec, Path::new("f.hel")).unwrap();
    assert_eq!(s.commands.len(), 3);
    assert_eq!(s.inputs[0], None);
    assert_eq!(s.inputs[1], Some(feat(1, 150)));
    assert_eq!(s.later, 1);
}

#[test]
fn sessions_that_cannot_be_replayed_exactly_are_refused_plainly() {
    let err = |items| {
        lockstep_session(&recording(items), Path::new("f.hel"))
            .unwrap_err()
            .to_string()
    };
    let e = err(vec![Item::Command(cmd(5, 0, 1))]);
    assert!(
        e.contains("f.hel") && e.contains("starts at command seq 5"),
        "{e}"
    );
    let e = err(vec![
        Item::Command(cmd(1, 0, 1)),
        Item::Command(cmd(4, 0, 2)),
    ]);
    assert!(e.contains("seq 2..=3 are missing"), "{e}");
    let e = err(vec![Item::Command(cmd(1, 9, 1))]);
    assert!(e.contains("feature seq 9"), "{e}");
    let e = err(vec![Item::Features(feat(1, 1))]);
    assert!(e.contains("no commands"), "{e}");
}

fn hand(seq: u64, t: u64) -> HandState {
    HandState {
        seq,
        vel_time_ns: t,
        pos_time_ns: t,
        valid: 3,
        ..Default::default()
    }
}

fn cmd_hand(seq: u64, send: u64, hand_seq: u32) -> Command {
    Command {
        hand_seq,
        ..cmd(seq, 0, send)
    }
}

#[test]
fn contract_8_commands_get_the_hand_state_they_name() {
    // Cycle 2 read state 2, stamped after its clock reading (a real-time cycle reads what
    // has arrived): the time rule would give it to cycle 3. A restarted plant's state 1
    // has the value 1 too; the one nearest the cycle's clock is taken.
    let items = vec![
        Item::HandState(hand(1, 90)),
        Item::Command(cmd_hand(1, 100, 1)),
        Item::HandState(hand(2, 201)),
        Item::Command(cmd_hand(2, 200, 2)),
        Item::Command(cmd_hand(3, 300, 0)),
        Item::HandState(hand(1, 5000)),
    ];
    let s = lockstep_session(&recording(items.clone()), Path::new("f.hel")).unwrap();
    assert_eq!(
        s.hand_states,
        vec![Some(hand(1, 90)), Some(hand(2, 201)), None]
    );
    // The same file written by contract 7 (hand_seq reserved, 0): matched by time.
    let mut old = recording(items);
    old.header.contract_version = HAND_SEQ_CONTRACT - 1;
    let s = lockstep_session(&old, Path::new("f.hel")).unwrap();
    assert_eq!(
        s.hand_states,
        vec![Some(hand(1, 90)), None, Some(hand(2, 201))]
    );
    // A state the recorder lost is named in the refusal.
    let e = lockstep_session(
        &recording(vec![Item::Command(cmd_hand(1, 100, 7))]),
        Path::new("f.hel"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("f.hel") && e.contains("hand state seq 7"), "{e}");
}

#[test]
fn differences_name_each_field_and_compare_floats_bitwise() {
    let a = cmd(1, 0, 1);
    let mut b = a;
    assert!(diff_commands(&a, &b).is_empty());
    b.accel[2] = -0.0;
    b.regime = 3;
    let d = diff_commands(&a, &b);
    assert_eq!(d.len(), 2, "{d:?}");
    assert!(d
        .iter()
        .any(|s| s.starts_with("regime: recorded 0, replayed 3")));
    assert!(d.iter().any(|s| s.starts_with("accel[2]")));
}
