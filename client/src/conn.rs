//! The client's connection to a daemon: opens (never creates) the control service, sends one
//! request and waits for the answer with a deadline, so that a missing daemon is reported
//! plainly within the timeout instead of hanging.

use anyhow::{bail, Context};
use handeye_config::IpcOverrides;
use handeye_contract::ipc::{service, IpcSettings, Request, Response};
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// Common connection options.
#[derive(Debug, Clone, clap::Args)]
pub struct ConnArgs {
    /// Service-name prefix of the daemon.
    #[arg(
        long,
        env = "HANDEYE_PREFIX",
        default_value = "handeye/",
        global = true
    )]
    pub prefix: String,
    /// iceoryx2 root directory (empty: iceoryx2's default).
    #[arg(long, env = "HANDEYE_IOX_ROOT", default_value = "", global = true)]
    pub iox_root: String,
    /// How long to wait for the daemon's answer, ms.
    #[arg(long, default_value_t = 1000, global = true)]
    pub timeout_ms: u64,
}

impl ConnArgs {
    /// The IPC settings these options name.
    pub fn settings(&self) -> anyhow::Result<IpcSettings> {
        let mut raw = handeye_config::RawIpc::default();
        IpcOverrides {
            service_prefix: Some(self.prefix.clone()),
            iceoryx2_root: Some(self.iox_root.clone()),
        }
        .apply(&mut raw);
        Ok(raw.validate(&handeye_config::Check::new("<command line>"))?)
    }
}

/// A connected client.
pub struct Conn {
    /// Settings.
    pub settings: IpcSettings,
    /// The node (kept alive for the ports).
    pub node: Node<handeye_contract::ipc::IoxService>,
    client: iceoryx2::port::client::Client<
        handeye_contract::ipc::IoxService,
        Request,
        (),
        Response,
        (),
    >,
    timeout: Duration,
}

impl Conn {
    /// Opens the daemon's control service; fails plainly when none runs under the prefix.
    pub fn open(args: &ConnArgs) -> anyhow::Result<Self> {
        let settings = args.settings()?;
        let node = settings.node(&format!("handeyectl_{}", std::process::id()))?;
        let name = settings.iox_service_name(service::CONTROL)?;
        let svc = node
            .service_builder(&name)
            .request_response::<Request, Response>()
            .open()
            .with_context(|| {
                format!(
                    "no handeyed is running under prefix {:?} (service {:?})",
                    settings.service_prefix,
                    settings.service_name(service::CONTROL)
                )
            })?;
        let client = svc
            .client_builder()
            .create()
            .context("cannot create a control client")?;
        Ok(Self {
            settings,
            node,
            client,
            timeout: Duration::from_millis(args.timeout_ms),
        })
    }

    /// Sends `req` and waits for the response.
    pub fn request(&self, req: Request) -> anyhow::Result<Response> {
        let pending = self
            .client
            .send_copy(req)
            .context("cannot send the request")?;
        let start = Instant::now();
        loop {
            match pending.receive() {
                Ok(Some(resp)) => return Ok(*resp.payload()),
                Ok(None) => {}
                Err(e) => {
                    return Err(anyhow::Error::new(e).context("receiving the response failed"))
                }
            }
            if start.elapsed() > self.timeout {
                bail!(
                    "no handeyed answered under prefix {:?} within {} ms (is the daemon running?)",
                    self.settings.service_prefix,
                    self.timeout.as_millis()
                );
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }
}

/// Message for a result code.
pub fn result_message(code: u32) -> &'static str {
    use handeye_contract::ipc::result::*;
    match code {
        OK => "ok",
        UNKNOWN_REQUEST => "the daemon does not know this request kind",
        TARGET_NOT_FINITE => "target rejected: a component is not finite",
        TARGET_OUT_OF_RANGE => "target rejected: outside the daemon's configured feature range (features.target_min / target_max)",
        BAD_COUNT => "collect rejected: sample count is 0 or above collect.max_samples",
        BUSY => "the daemon is busy; try again",
        COLLECTING => "a collect run is already in progress; run `handeyectl stop` first",
        NO_NETWORK => "the daemon runs without a network (mapping.weights = \"none\"); it can collect but not track",
        NOT_ADAPTIVE => "the daemon's mapping does not adapt (mapping.controller is not \"network-adaptive\")",
        _ => "unknown result code",
    }
}
