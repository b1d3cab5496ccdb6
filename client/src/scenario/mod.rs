//! `handeyectl scenario`: reproducible scenario runs (issue 3). `run FILE --out DIR` runs one
//! scenario file (schema: `docs/scenarios.md`) with real `sim-plant` and `handeyed` processes;
//! `compare DIR --out OUT` runs every scenario in a folder with every controller and writes the
//! results table into `OUT/results.md`, or into the Markdown file given with `--table` (the
//! project's own table: `--table docs/results.md`).

pub mod compare;
pub mod file;
pub mod run;

use crate::conn::ConnArgs;
use handeye_control::mapping::ControllerKind;
use std::path::{Path, PathBuf};

/// `scenario` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum ScenarioCmd {
    /// Run one scenario file; write trace.csv, metrics.json and SVG plots into --out.
    Run {
        /// The scenario file (TOML).
        file: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Replace the file's `daemon.mapping.controller`.
        #[arg(long)]
        controller: Option<String>,
        /// Lockstep: the plant advances one step only when the daemon's command for it has
        /// arrived; deterministic and faster than real time (docs/scenarios.md).
        #[arg(long)]
        lockstep: bool,
        /// Real time across two handeye-bridge processes: the daemon on an iceoryx2 instance
        /// of its own (root OUT/iox-daemon-host), joined over Zenoh on loopback
        /// (docs/operations.md §9).
        #[arg(long, conflicts_with = "lockstep")]
        bridge: bool,
        /// With --bridge: the port the plant host's bridge listens on (default: a free one).
        #[arg(long, requires = "bridge", default_value_t = 0)]
        bridge_listen_port: u16,
        /// With --bridge: the port the daemon host's bridge connects to (default: the listen
        /// port; another one puts a proxy, e.g. a delay line, in between).
        #[arg(long, requires = "bridge", default_value_t = 0)]
        bridge_connect_port: u16,
    },
    /// Validate a scenario file and print what it would run.
    Check {
        /// The scenario file (TOML).
        file: PathBuf,
    },
    /// Run every scenario in a folder with every controller; write the results table.
    Compare {
        /// Folder of scenario files (*.toml, run in name order).
        dir: PathBuf,
        /// Output folder (one subfolder per scenario and controller).
        #[arg(long)]
        out: PathBuf,
        /// Markdown file whose results section is (re)written, the rest of it kept (created
        /// when missing) [default: OUT/results.md].
        #[arg(long)]
        table: Option<PathBuf>,
        /// Only these controllers (comma-separated names); default all.
        #[arg(long, value_delimiter = ',')]
        controllers: Vec<String>,
        /// Run in real time instead of lockstep (the table then varies from run to run with
        /// the machine's load, and shows deadline misses).
        #[arg(long)]
        real_time: bool,
    },
}

fn parse_kind(s: &str) -> anyhow::Result<ControllerKind> {
    ControllerKind::parse(s).ok_or_else(|| {
        anyhow::anyhow!(
            "unknown controller {s:?}; use one of {}",
            ControllerKind::ALL.map(|k| k.name()).join(", ")
        )
    })
}

/// Runs a `scenario` subcommand.
pub fn run(conn: &ConnArgs, cmd: &ScenarioCmd) -> anyhow::Result<()> {
    match cmd {
        ScenarioCmd::Run {
            file,
            out,
            controller,
            lockstep,
            bridge,
            bridge_listen_port,
            bridge_connect_port,
        } => {
            let kind = controller.as_deref().map(parse_kind).transpose()?;
            let s = file::Scenario::load(file, kind, &out.join("sim-plant.toml"))?;
            println!(
                "scenario {}: {} s with controller {}{}",
                s.header.name,
                s.header.duration_s,
                s.controller().label(),
                if *lockstep {
                    ", lockstep"
                } else if *bridge {
                    ", real time across two bridges"
                } else {
                    ""
                }
            );
            for w in s.camera_warnings() {
                eprintln!("handeyectl: {w}");
            }
            if let Some((true, w)) = s.arm_lag_note() {
                eprintln!("handeyectl: {w}");
            }
            let bridged = bridge.then(|| run::Bridged {
                listen_port: *bridge_listen_port,
                connect_port: *bridge_connect_port,
            });
            let o = run::run(&s, conn, out, *lockstep, bridged.as_ref())?;
            print_summary(&o);
            Ok(())
        }
        ScenarioCmd::Check { file } => {
            let s = file::Scenario::load(file, None, Path::new("sim-plant.toml"))?;
            println!(
                "scenario {} ok: {} s, {} target(s), controller {}",
                s.header.name,
                s.header.duration_s,
                s.targets.len(),
                s.controller().label()
            );
            let warnings = s.camera_warnings();
            for w in &warnings {
                println!("{w}");
            }
            if warnings.is_empty() {
                println!(
                    "camera: {} Hz, {} ms latency: the daemon config can track it",
                    s.plant.camera.rate_hz, s.plant.camera.latency_ms
                );
            }
            if let Some((_, note)) = s.arm_lag_note() {
                println!("{note}");
            }
            Ok(())
        }
        ScenarioCmd::Compare {
            dir,
            out,
            table,
            controllers,
            real_time,
        } => {
            let kinds = if controllers.is_empty() {
                ControllerKind::ALL.to_vec()
            } else {
                controllers
                    .iter()
                    .map(|c| parse_kind(c))
                    .collect::<anyhow::Result<_>>()?
            };
            let mut command = format!(
                "handeyectl scenario compare {} --out {}",
                dir.display(),
                out.display()
            );
            if let Some(t) = table {
                command += &format!(" --table {}", t.display());
            }
            if !controllers.is_empty() {
                command += &format!(" --controllers {}", controllers.join(","));
            }
            if *real_time {
                command += " --real-time";
            }
            let table = table.clone().unwrap_or_else(|| out.join("results.md"));
            compare::run(conn, dir, out, &table, &kinds, !*real_time, &command)
        }
    }
}

/// One summary block on stdout.
pub fn print_summary(o: &run::Outcome) {
    let m = &o.metrics;
    let opt = |v: Option<f64>| {
        v.map(|x| format!("{x:.2} s"))
            .unwrap_or_else(|| "never".into())
    };
    println!(
        "{} / {}: settling {} (2 % band), overshoot {:.1} %, steady state mean {:.3e} max {:.3e}, \
         RMS {:.3e}, peak accel {:.3} m/s², final accel RMS {:.3} m/s² (rest {:.0} %), drift {:.2} mm, \
         in view {}, deadline misses {} of {} cycles, mapping faults {}",
        o.name,
        o.controller.label(),
        opt(m.settling_time_s),
        m.overshoot_pct,
        m.steady_state_mean,
        m.steady_state_max,
        m.rms_error,
        m.peak_accel,
        m.accel_rms_final,
        m.rest_fraction_final * 100.0,
        m.offset_drift_max_m * 1e3,
        m.stayed_in_view,
        o.deadline_misses,
        o.cycles,
        o.faults
    );
    println!("outputs in {}", o.dir.display());
}
