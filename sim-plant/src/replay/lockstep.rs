//! The lockstep replay: drives a daemon running with `servo.trigger = "lockstep"` through the
//! recorded session, one tick per recorded command, and compares every answer.

use super::control::{request, set_target};
use super::{diff_commands, lockstep_session, publisher, LockstepOutcome, ANSWER_TIMEOUT};
use anyhow::{bail, Context, Result};
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{
    self, qos, service, Command, FeatureSample, HandState, IpcSettings, Request, Tick,
    CONTRACT_VERSION,
};
use handeye_contract::lockstep::{Backoff, RESEND_NS};
use handeye_contract::reclog;
use iceoryx2::prelude::*;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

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
    let (features_svc, feature_pub) =
        publisher::<FeatureSample>(&node, settings, service::FEATURES, "features")?;
    let (hand_svc, hand_pub) =
        publisher::<HandState>(&node, settings, service::HAND_STATE, "hand-state")?;
    let with_hand = session.hand_states.iter().any(Option::is_some);
    let (tick_svc, tick_pub) = publisher::<Tick>(&node, settings, service::LOCKSTEP_TICK, "tick")?;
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
            set_target(&client, target, want.seq)?;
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
