//! The replay plant (`sim-plant replay FILE [--lockstep]`): plays a recording made by
//! `handeyectl record` (`handeye_contract::reclog`) back into a daemon instead of simulating.
//!
//! - **Real time** ([`run_realtime`]): publishes the recorded feature samples (and ground truth)
//!   at their original relative times, their time stamps shifted to now, and notifies
//!   `frame_event` after each feature, so that a real-time daemon sees a fresh camera stream.
//!   Open loop: the daemon's commands are not read. For offline analysis of a session.
//! - **Lockstep** ([`run_lockstep`]), the exact check: drives a daemon running with
//!   `servo.trigger = "lockstep"` through the recorded daemon session, one recorded command at a
//!   time, and compares every command it answers with the recorded one, field by field and
//!   floats bitwise. For each recorded command, in seq order: set the recorded target through
//!   the control service if it differs from the one in force; publish the feature sample the
//!   recorded cycle read (`input_seq`), if any, and the recorded hand state it read
//!   (`hand_seq`, contract 8), if any ([`Session::hand_states`]); publish `Tick { step: i, time_ns:
//!   send_time_ns }`; wait for the daemon's command with that `send_time_ns` (resending the
//!   tick every 50 ms of wall time, giving up after 10 s) and compare.
//!
//! What the daemon does not see on a stream cannot be replayed: a SetTarget repeating the
//! target in force, a Stop while no target is set, or a collect run (refused) leave no trace in
//! the commands. The daemon must run the recorded session's configuration and network.

use anyhow::{anyhow, bail, Context, Result};
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{
    self, qos, result, service, Command, CommandMode, FeatureSample, GroundTruth, HandState,
    IpcSettings, Request, RequestKind, Response, Tick, CONTRACT_VERSION,
};
use handeye_contract::lockstep::{Backoff, RESEND_NS};
use handeye_contract::reclog::{self, Item, Recording};
use iceoryx2::prelude::*;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// How long to wait for the daemon's answer to one tick, or for the daemon to appear.
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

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

/// The fields of `got` that differ from `want` (floats compared bitwise), as
/// "field: recorded X, replayed Y".
pub fn diff_commands(want: &Command, got: &Command) -> Vec<String> {
    let mut out = Vec::new();
    let mut int = |name: &str, a: u64, b: u64| {
        if a != b {
            out.push(format!("{name}: recorded {a}, replayed {b}"));
        }
    };
    int("seq", want.seq, got.seq);
    int("feature_seq", want.feature_seq, got.feature_seq);
    int(
        "feature_capture_time_ns",
        want.feature_capture_time_ns,
        got.feature_capture_time_ns,
    );
    int("send_time_ns", want.send_time_ns, got.send_time_ns);
    int("mode", want.mode.into(), got.mode.into());
    int("regime", want.regime.into(), got.regime.into());
    int("input_seq", want.input_seq, got.input_seq);
    int("target_set", want.target_set.into(), got.target_set.into());
    int("hand_seq", want.hand_seq.into(), got.hand_seq.into());
    let mut float = |name: &str, a: &[f64; 3], b: &[f64; 3]| {
        for i in 0..3 {
            if a[i].to_bits() != b[i].to_bits() {
                out.push(format!(
                    "{name}[{i}]: recorded {:e} ({:#018x}), replayed {:e} ({:#018x})",
                    a[i],
                    a[i].to_bits(),
                    b[i],
                    b[i].to_bits()
                ));
            }
        }
    };
    float("accel", &want.accel, &got.accel);
    float("target", &want.target, &got.target);
    out
}

/// What a lockstep replay found.
#[derive(Debug, Clone, PartialEq)]
pub struct LockstepOutcome {
    /// Commands replayed.
    pub replayed: usize,
    /// Of those, bit-identical to the recording.
    pub identical: usize,
    /// The first that differed: its seq and the differing fields.
    pub first_difference: Option<(u64, Vec<String>)>,
    /// Target changes sent to the daemon.
    pub target_requests: usize,
    /// Commands of a later daemon session in the recording, not replayed.
    pub later: usize,
}

impl LockstepOutcome {
    /// "replayed N commands: M identical[, first difference at seq K: …]".
    pub fn line(&self) -> String {
        let mut s = format!(
            "replayed {} commands: {} identical",
            self.replayed, self.identical
        );
        if let Some((seq, fields)) = &self.first_difference {
            s.push_str(&format!(
                ", first difference at seq {seq}: {}",
                fields.join("; ")
            ));
        }
        s
    }
}

type ControlClient = iceoryx2::port::client::Client<ipc::IoxService, Request, (), Response, ()>;

/// Sends `req` and waits up to `timeout` for the answer.
fn request(client: &ControlClient, req: Request, timeout: Duration) -> Result<Option<Response>> {
    let pending = client
        .send_copy(req)
        .context("cannot send a control request")?;
    let start = monotonic_ns();
    let mut backoff = Backoff::new();
    loop {
        match pending.receive() {
            Ok(Some(r)) => return Ok(Some(*r.payload())),
            Ok(None) => {}
            Err(e) => {
                return Err(anyhow::Error::new(e).context("receiving a control response failed"))
            }
        }
        if monotonic_ns() - start > timeout.as_nanos() as u64 {
            return Ok(None);
        }
        backoff.snooze();
    }
}

/// Replays the session of `file` into a lockstep daemon and compares every command.
pub fn run_lockstep(
    settings: &IpcSettings,
    file: &Path,
    stop: &AtomicBool,
) -> Result<LockstepOutcome> {
    let rec = reclog::read_all(file)?;
    let session = lockstep_session(&rec, file)?;
    if !rec.ending.is_clean() {
        eprintln!(
            "sim-plant: replay: note: {} ended {}",
            file.display(),
            rec.ending.describe()
        );
    }
    let node = settings.node("sim-plant_replay")?;
    let features_svc =
        ipc::open_stream::<FeatureSample>(&node, settings, service::FEATURES, qos::LATEST_BUFFER)?;
    let feature_pub = features_svc
        .publisher_builder()
        .create()
        .context("cannot create the features publisher")?;
    let hand_svc =
        ipc::open_stream::<HandState>(&node, settings, service::HAND_STATE, qos::LATEST_BUFFER)?;
    let hand_pub = hand_svc
        .publisher_builder()
        .create()
        .context("cannot create the hand-state publisher")?;
    let with_hand = session.hand_states.iter().any(Option::is_some);
    let tick_svc =
        ipc::open_stream::<Tick>(&node, settings, service::LOCKSTEP_TICK, qos::LATEST_BUFFER)?;
    let tick_pub = tick_svc
        .publisher_builder()
        .create()
        .context("cannot create the tick publisher")?;
    let command_sub =
        ipc::open_stream::<Command>(&node, settings, service::COMMANDS, qos::OBSERVER_BUFFER)?
            .subscriber_builder()
            .buffer_size(qos::OBSERVER_BUFFER)
            .create()
            .context("cannot create the commands subscriber")?;
    let client = ipc::open_control(&node, settings)?
        .client_builder()
        .create()
        .context("cannot create a control client")?;

    // The daemon: answering, subscribed to features and ticks, and not free-running.
    let prefix = &settings.service_prefix;
    let t0 = monotonic_ns();
    let timeout_ns = ANSWER_TIMEOUT.as_nanos() as u64;
    let status = loop {
        if let Some(r) = request(&client, Request::default(), Duration::from_millis(500))? {
            break r.status;
        }
        if stop.load(Ordering::Relaxed) {
            bail!("interrupted before the replay started");
        }
        if monotonic_ns() - t0 > timeout_ns {
            bail!(
                "no handeyed answered under prefix {prefix:?} within {} s (start one with \
                 servo.trigger = \"lockstep\" and the recorded session's configuration)",
                ANSWER_TIMEOUT.as_secs()
            );
        }
    };
    if status.contract_version != CONTRACT_VERSION {
        bail!(
            "the daemon under prefix {prefix:?} speaks contract version {}, this replay {}",
            status.contract_version,
            CONTRACT_VERSION
        );
    }
    let mut backoff = Backoff::new();
    while features_svc.dynamic_config().number_of_subscribers() == 0
        || tick_svc.dynamic_config().number_of_subscribers() == 0
        || (with_hand && hand_svc.dynamic_config().number_of_subscribers() == 0)
    {
        if monotonic_ns() - t0 > timeout_ns {
            bail!(
                "the daemon under prefix {prefix:?} did not subscribe to features and \
                 lockstep_tick{} within {} s: is it running with servo.trigger = \"lockstep\"{}?",
                if with_hand { " and hand_state" } else { "" },
                ANSWER_TIMEOUT.as_secs(),
                if with_hand {
                    " and hand_state.enable (the recording holds hand states)"
                } else {
                    ""
                }
            );
        }
        backoff.snooze();
    }
    std::thread::sleep(Duration::from_millis(100));
    if let Ok(Some(c)) = command_sub.receive() {
        bail!(
            "the daemon under prefix {prefix:?} publishes commands without ticks (seq {}): it \
             does not run with servo.trigger = \"lockstep\"",
            c.seq
        );
    }

    let n = session.commands.len();
    eprintln!(
        "sim-plant: replay: {} commands (seq 1..={n}) from {} in lockstep on prefix {prefix}{}",
        n,
        file.display(),
        if session.later > 0 {
            format!(
                "; {} commands of a later daemon session not replayed",
                session.later
            )
        } else {
            String::new()
        }
    );
    let mut in_force = (status.target_set != 0).then_some(status.target);
    let mut out = LockstepOutcome {
        replayed: 0,
        identical: 0,
        first_difference: None,
        target_requests: 0,
        later: session.later,
    };
    for (i, ((want, input), hand)) in session
        .commands
        .iter()
        .zip(&session.inputs)
        .zip(&session.hand_states)
        .enumerate()
    {
        if stop.load(Ordering::Relaxed) {
            bail!("interrupted after {} of {n} commands", out.replayed);
        }
        // (1) The target in force, before the tick.
        let target = (want.target_set != 0).then_some(want.target);
        if target != in_force {
            let req = match target {
                Some(t) => Request {
                    kind: RequestKind::SetTarget as u32,
                    target: t,
                    ..Default::default()
                },
                None => Request {
                    kind: RequestKind::Stop as u32,
                    ..Default::default()
                },
            };
            let what = match target {
                Some(t) => format!("setting the target {t:?}"),
                None => "clearing the target".into(),
            };
            let r = request(&client, req, ANSWER_TIMEOUT)?.ok_or_else(|| {
                anyhow!(
                    "{what} before command seq {}: the daemon did not answer",
                    want.seq
                )
            })?;
            if r.result != result::OK {
                bail!(
                    "{what} before command seq {}: the daemon refused it (result code {})",
                    want.seq,
                    r.result
                );
            }
            in_force = target;
            out.target_requests += 1;
        }
        // (2) The feature sample the recorded cycle read.
        if let Some(f) = input {
            feature_pub
                .send_copy(*f)
                .context("cannot publish a feature sample")?;
        }
        // (2b) The hand state it read, if a new one.
        if let Some(h) = hand {
            hand_pub
                .send_copy(*h)
                .context("cannot publish a hand state")?;
        }
        // (3) The tick, (4) its answer.
        let tick = Tick {
            step: i as u64,
            time_ns: want.send_time_ns,
        };
        tick_pub.send_copy(tick).context("cannot publish a tick")?;
        let started = monotonic_ns();
        let mut sent_at = started;
        backoff.reset();
        let got = loop {
            let mut found = None;
            while let Ok(Some(c)) = command_sub.receive() {
                if c.send_time_ns == tick.time_ns {
                    found = Some(*c);
                }
            }
            if let Some(c) = found {
                break c;
            }
            if stop.load(Ordering::Relaxed) {
                bail!("interrupted after {} of {n} commands", out.replayed);
            }
            let now = monotonic_ns();
            if now - started > timeout_ns {
                bail!(
                    "no command answered tick step {i} (time_ns {}, recorded command seq {}) \
                     within {} s; {} of {n} commands replayed so far",
                    tick.time_ns,
                    want.seq,
                    ANSWER_TIMEOUT.as_secs(),
                    out.replayed
                );
            }
            if now - sent_at > RESEND_NS {
                let _ = tick_pub.send_copy(tick);
                sent_at = now;
            }
            backoff.snooze();
        };
        out.replayed += 1;
        let d = diff_commands(want, &got);
        if d.is_empty() {
            out.identical += 1;
        } else if out.first_difference.is_none() {
            out.first_difference = Some((want.seq, d));
        }
    }
    Ok(out)
}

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
    let features_svc =
        ipc::open_stream::<FeatureSample>(&node, settings, service::FEATURES, qos::LATEST_BUFFER)?;
    let feature_pub = features_svc
        .publisher_builder()
        .create()
        .context("cannot create the features publisher")?;
    let truth_pub = ipc::open_stream::<GroundTruth>(
        &node,
        settings,
        service::GROUND_TRUTH,
        qos::LATEST_BUFFER,
    )?
    .publisher_builder()
    .create()
    .context("cannot create the ground-truth publisher")?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_contract::reclog::{Ending, Header, Record};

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
}
