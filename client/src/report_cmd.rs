//! `handeyectl report`: the daemon's latency histograms as a percentile table (text or JSON),
//! as a standard HdrHistogram interval log (`--hdr-log`), as a percentile-distribution plot
//! (`--plot`, SVG), and `--reset`.
//!
//! The summaries come in every answer of the daemon's `report` service; interval logs are paged
//! through in chunks of a snapshot (`docs/ipc.md` §5.4).

use crate::conn::ConnArgs;
use crate::plot;
use anyhow::{bail, Context, Result};
use handeye_contract::ipc::{
    self, histogram, report_kind, report_log, report_result, IoxService, ReportRequest,
    ReportResponse, ReportScope, HISTOGRAMS,
};
use handeye_contract::latency::{parse_log, report_json};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Options of `handeyectl report`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write every retained interval as a standard HdrHistogram interval log (tags: wakeup,
    /// compute, feature_age, period, link, e2e; values in ns).
    #[arg(long, value_name = "FILE")]
    pub hdr_log: Option<PathBuf>,
    /// Write a percentile-distribution plot (SVG) of the since-start histograms.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// After reporting, clear the since-start and interval histograms.
    #[arg(long)]
    pub reset: bool,
}

struct ReportConn {
    prefix: String,
    _node: iceoryx2::prelude::Node<IoxService>,
    client: iceoryx2::port::client::Client<IoxService, ReportRequest, (), ReportResponse, ()>,
    timeout: Duration,
}

impl ReportConn {
    fn open(args: &ConnArgs) -> Result<Self> {
        let settings = args.settings()?;
        let node = settings.node(&format!("handeyectl_report_{}", std::process::id()))?;
        let svc = ipc::open_report(&node, &settings, false).with_context(|| {
            format!(
                "no handeyed is running under prefix {:?}",
                settings.service_prefix
            )
        })?;
        let client = svc
            .client_builder()
            .create()
            .context("cannot create a report client")?;
        Ok(Self {
            prefix: settings.service_prefix.clone(),
            _node: node,
            client,
            timeout: Duration::from_millis(args.timeout_ms),
        })
    }

    fn request(&self, req: ReportRequest) -> Result<ReportResponse> {
        let pending = self
            .client
            .send_copy(req)
            .context("cannot send the report request")?;
        let start = Instant::now();
        loop {
            match pending.receive() {
                Ok(Some(r)) => return Ok(*r.payload()),
                Ok(None) => {}
                Err(e) => return Err(anyhow::Error::new(e).context("receiving the report failed")),
            }
            if start.elapsed() > self.timeout {
                bail!(
                    "no handeyed answered the report request under prefix {:?} within {} ms",
                    self.prefix,
                    self.timeout.as_millis()
                );
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }

    /// The answer to a request of `kind` that takes no other field ([`report_kind::SUMMARY`],
    /// [`report_kind::RESET`]), refused unless the daemon did it.
    fn ask(&self, kind: u32) -> Result<ReportResponse> {
        let r = self.request(ReportRequest {
            kind,
            ..Default::default()
        })?;
        check(&r)?;
        Ok(r)
    }

    /// The whole log `which`, paged through one snapshot (restarted if it goes stale).
    fn log(&self, which: u32) -> Result<Vec<u8>> {
        'again: for _ in 0..5 {
            let first = self.request(ReportRequest {
                kind: report_kind::HDR_LOG,
                which,
                snapshot: 0,
                offset: 0,
            })?;
            check(&first)?;
            let mut out = first.chunk[..first.chunk_len as usize].to_vec();
            while (out.len() as u64) < first.total_len {
                let r = self.request(ReportRequest {
                    kind: report_kind::HDR_LOG,
                    which,
                    snapshot: first.snapshot,
                    offset: out.len() as u64,
                })?;
                if r.result == report_result::STALE_SNAPSHOT {
                    continue 'again;
                }
                check(&r)?;
                if r.chunk_len == 0 {
                    bail!("the daemon sent an empty chunk at offset {}", out.len());
                }
                out.extend_from_slice(&r.chunk[..r.chunk_len as usize]);
            }
            return Ok(out);
        }
        bail!("the interval log kept changing while it was read; try again")
    }
}

fn check(r: &ReportResponse) -> Result<()> {
    match r.result {
        report_result::OK => Ok(()),
        report_result::UNKNOWN_REQUEST => bail!("the daemon does not know this report request"),
        report_result::STALE_SNAPSHOT => bail!("the report snapshot was replaced"),
        report_result::BAD_OFFSET => bail!("the daemon refused the log offset"),
        c => bail!("unknown report result code {c}"),
    }
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

/// The percentile table of one scope.
pub fn scope_text(title: &str, s: &ReportScope) -> String {
    let dur = s.end_time_ns.saturating_sub(s.start_time_ns) as f64 * 1e-9;
    let mut out = format!(
        "{title}: {dur:.1} s, {} cycles ({} started by a frame), {} deadline misses in {} late \
         wake-ups\n",
        s.cycles, s.frame_cycles, s.deadline_misses, s.late_wakeups
    );
    out += &format!(
        "  {:<12} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}   [us]\n",
        "histogram", "count", "p50", "p90", "p99", "p99.9", "p99.99", "max"
    );
    for i in 0..HISTOGRAMS {
        let h = &s.histograms[i];
        if i == histogram::LINK && h.count == 0 {
            // A local plant (or one of contract 8 or older): its features crossed no bridge.
            out += &format!(
                "  {:<12} {:>10}   (no feature crossed a bridge)\n",
                "link", 0
            );
            continue;
        }
        out += &format!(
            "  {:<12} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}\n",
            histogram::NAMES[i],
            h.count,
            us(h.p50_ns),
            us(h.p90_ns),
            us(h.p99_ns),
            us(h.p99_9_ns),
            us(h.p99_99_ns),
            us(h.max_ns)
        );
    }
    out
}

/// The daemon's summary report as `handeyectl report --json` prints it (without the iceoryx2
/// file counts): for `scenario run`'s metrics.
pub fn summary(conn: &ConnArgs) -> Result<serde_json::Value> {
    let r = ReportConn::open(conn)?.ask(report_kind::SUMMARY)?;
    Ok(report_json(&r.since_start, &r.last_interval))
}

/// Runs `handeyectl report`.
pub fn run(conn: &ConnArgs, a: &ReportArgs) -> Result<()> {
    let c = ReportConn::open(conn)?;
    let r = c.ask(report_kind::SUMMARY)?;
    // The instance's iceoryx2 files, from a status snapshot (an operator sees growth here).
    let status = crate::conn::Conn::open(conn)
        .and_then(|c| c.request(ipc::Request::default()))
        .map(|r| r.status)
        .ok();
    if a.json {
        let mut j = report_json(&r.since_start, &r.last_interval);
        if let (Some(s), Some(o)) = (&status, j.as_object_mut()) {
            o.insert("iceoryx2".into(), crate::status_cmd::iox_json(s));
        }
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        print!("{}", scope_text("since start", &r.since_start));
        print!("{}", scope_text("last interval", &r.last_interval));
        match &status {
            Some(s) => println!("iceoryx2: {}", crate::status_cmd::iox_text(s)),
            None => println!("iceoryx2: no status answer"),
        }
    }
    if let Some(path) = &a.hdr_log {
        let log = c.log(report_log::INTERVALS)?;
        std::fs::write(path, &log).with_context(|| format!("writing {}", path.display()))?;
        if !a.json {
            println!("interval log written to {}", path.display());
        }
    }
    if let Some(path) = &a.plot {
        let log = c.log(report_log::TOTALS)?;
        let intervals = parse_log(&log).context("reading the daemon's interval log")?;
        let svg = plot::percentile::percentile_svg(&intervals, "handeyed latency since start");
        std::fs::write(path, svg).with_context(|| format!("writing {}", path.display()))?;
        if !a.json {
            println!("plot written to {}", path.display());
        }
    }
    if a.reset {
        c.ask(report_kind::RESET)?;
        if !a.json {
            println!("histograms reset");
        }
    }
    Ok(())
}
