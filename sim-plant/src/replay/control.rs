//! The replay's requests on the daemon's control service: one request with a deadline, and
//! putting the recorded target in force before a tick.

use super::ANSWER_TIMEOUT;
use anyhow::{anyhow, bail, Context, Result};
use handeye_contract::clock::monotonic_ns;
use handeye_contract::ipc::{self, result, Request, RequestKind, Response};
use handeye_contract::lockstep::Backoff;
use std::time::Duration;

pub(super) type ControlClient =
    iceoryx2::port::client::Client<ipc::IoxService, Request, (), Response, ()>;

/// Sends `req` and waits up to `timeout` for the answer.
pub(super) fn request(
    client: &ControlClient,
    req: Request,
    timeout: Duration,
) -> Result<Option<Response>> {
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

/// Puts `target` in force (SetTarget, or Stop for none) before recorded command `seq`; an
/// unanswered or refused request is an error.
pub(super) fn set_target(client: &ControlClient, target: Option<[f64; 3]>, seq: u64) -> Result<()> {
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
    let r = request(client, req, ANSWER_TIMEOUT)?.ok_or_else(|| {
        anyhow!(
            "{what} before command seq {}: the daemon did not answer",
            seq
        )
    })?;
    if r.result != result::OK {
        bail!(
            "{what} before command seq {}: the daemon refused it (result code {})",
            seq,
            r.result
        );
    }
    Ok(())
}
