//! The session a lockstep replay drives, taken from the recording alone: the commands of one
//! daemon session from seq 1, and for each the feature sample and the hand state its cycle
//! read; or why the recording cannot be replayed exactly.

use anyhow::{bail, Result};
use handeye_contract::ipc::{self, Command, CommandMode, FeatureSample, HandState};
use handeye_contract::reclog::{Item, Recording};
use std::path::Path;

/// The part of a recording a lockstep replay drives: one daemon session from command seq 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Session {
    /// The recorded commands, seq 1, 2, … without gaps.
    pub commands: Vec<Command>,
    /// For each command, the feature sample its cycle read (`input_seq`), if any.
    pub inputs: Vec<Option<FeatureSample>>,
    /// For each command, the hand state its cycle read, if a new one: since contract 8 the one
    /// its `hand_seq` names; in older recordings the newest recorded state measured at or before
    /// the cycle's clock reading and not given to an earlier cycle (exact in lockstep only).
    pub hand_states: Vec<Option<HandState>>,
    /// Commands after the session (a later daemon run), not replayed.
    pub later: usize,
}

/// Extracts the first daemon session of `rec` for a lockstep replay, or says plainly why the
/// recording cannot be replayed exactly.
pub fn lockstep_session(rec: &Recording, file: &Path) -> Result<Session> {
    let f = file.display();
    let mut commands: Vec<Command> = Vec::new();
    let mut later = 0usize;
    let mut ended = false;
    for r in &rec.records {
        let Item::Command(c) = r.item else { continue };
        if ended {
            later += 1;
            continue;
        }
        match commands.last() {
            None if c.seq != 1 => bail!(
                "{f}: the recording starts at command seq {}, not 1: the start of the daemon \
                 session is missing, so it cannot be replayed exactly (start `handeyectl record` \
                 before `handeyed`)",
                c.seq
            ),
            None => commands.push(c),
            Some(p) if c.seq == p.seq + 1 => commands.push(c),
            // A lockstep daemon resends its last command when a tick is repeated.
            Some(p) if c == *p => {}
            Some(p) if c.seq == p.seq => bail!(
                "{f}: command seq {} was recorded twice with different contents",
                c.seq
            ),
            Some(p) if c.seq > p.seq => bail!(
                "{f}: commands seq {}..={} are missing from the recording (lost by the \
                 recorder), so the session cannot be replayed exactly",
                p.seq + 1,
                c.seq - 1
            ),
            Some(_) => {
                ended = true; // seq went back: a restarted daemon
                later += 1;
            }
        }
    }
    if commands.is_empty() {
        bail!("{f}: the recording holds no commands");
    }
    if let Some(c) = commands
        .iter()
        .find(|c| c.mode == CommandMode::Collect as u32)
    {
        bail!(
            "{f}: command seq {} is a Collect command: collect runs cannot be replayed",
            c.seq
        );
    }
    // Every recorded feature sample by seq.
    let mut by_seq: std::collections::HashMap<u64, Vec<FeatureSample>> = Default::default();
    for r in &rec.records {
        if let Item::Features(s) = r.item {
            by_seq.entry(s.seq).or_default().push(s);
        }
    }
    let mut inputs = Vec::with_capacity(commands.len());
    for c in &commands {
        if c.input_seq == 0 {
            inputs.push(None);
            continue;
        }
        let Some(cands) = by_seq.get(&c.input_seq) else {
            bail!(
                "{f}: command seq {} read feature seq {}, which is not in the recording (lost by \
                 the recorder), so the session cannot be replayed exactly",
                c.seq,
                c.input_seq
            );
        };
        // The latest sample with that seq captured by the cycle's clock reading (a restarted
        // plant reuses seqs); failing that, the earliest.
        let pick = cands
            .iter()
            .filter(|s| s.capture_time_ns <= c.send_time_ns)
            .max_by_key(|s| s.capture_time_ns)
            .or_else(|| cands.iter().min_by_key(|s| s.capture_time_ns));
        inputs.push(pick.copied());
    }
    // The hand states (recorded since session 7).
    let hands: Vec<HandState> = rec
        .records
        .iter()
        .filter_map(|r| match r.item {
            Item::HandState(h) => Some(h),
            _ => None,
        })
        .collect();
    let hand_states = if rec.header.contract_version >= HAND_SEQ_CONTRACT {
        hand_states_named(&commands, &hands, file)?
    } else {
        hand_states_by_time(&commands, hands)
    };
    Ok(Session {
        commands,
        inputs,
        hand_states,
        later,
    })
}

/// The contract whose commands name the hand state their cycle read (`Command::hand_seq`).
pub const HAND_SEQ_CONTRACT: u32 = 8;

/// Contract 8: each command's `hand_seq` names the hand state its cycle read; of the recorded
/// states with that value, the one measured nearest the cycle's clock reading (the value
/// repeats only after 2³² − 1 states, or after a plant restart).
fn hand_states_named(
    commands: &[Command],
    hands: &[HandState],
    file: &Path,
) -> Result<Vec<Option<HandState>>> {
    let mut by_wire: std::collections::HashMap<u32, Vec<HandState>> = Default::default();
    for h in hands {
        by_wire
            .entry(ipc::hand_seq_wire(h.seq))
            .or_default()
            .push(*h);
    }
    let mut out = Vec::with_capacity(commands.len());
    for c in commands {
        if c.hand_seq == 0 {
            out.push(None);
            continue;
        }
        let Some(cands) = by_wire.get(&c.hand_seq) else {
            bail!(
                "{}: command seq {} read hand state seq {}, which is not in the recording (lost \
                 by the recorder), so the session cannot be replayed exactly",
                file.display(),
                c.seq,
                c.hand_seq
            );
        };
        let at = |h: &HandState| h.vel_time_ns.max(h.pos_time_ns).abs_diff(c.send_time_ns);
        out.push(cands.iter().min_by_key(|h| at(h)).copied());
    }
    Ok(out)
}

/// Before contract 8 the command does not say which hand state its cycle read: each cycle gets
/// the newest recorded state measured at or before its clock reading and not given to an earlier
/// cycle. Exact for a lockstep recording (the plant publishes the state of step k, stamped with
/// its time, before the tick of step k); in real time a state published within microseconds of
/// a cycle's read may be given to the cycle after the one that read it.
fn hand_states_by_time(commands: &[Command], mut hands: Vec<HandState>) -> Vec<Option<HandState>> {
    hands.sort_by_key(|h| (h.vel_time_ns.max(h.pos_time_ns), h.seq));
    let mut out = Vec::with_capacity(commands.len());
    let mut next = 0usize;
    for c in commands {
        let mut newest = None;
        while next < hands.len()
            && hands[next].vel_time_ns.max(hands[next].pos_time_ns) <= c.send_time_ns
        {
            newest = Some(hands[next]);
            next += 1;
        }
        out.push(newest);
    }
    out
}
