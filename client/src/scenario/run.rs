//! `handeyectl scenario run`: one scenario with real processes. Writes the two generated config
//! files into the output directory, starts `handeyed` and `sim-plant` on a private service
//! prefix, sets the targets on the plant's simulation clock, records every frame's ground truth
//! with the features, commands and regime, and writes `trace.csv`, `metrics.json` and the plots.
//!
//! In real time the plant runs against CLOCK_MONOTONIC and this process observes it. With
//! `lockstep` (`handeye_contract::lockstep`) this process is the driver: it permits the plant one
//! camera frame's worth of steps at a time, waits until they are done, reads everything they
//! produced (no buffer can overflow), and sets each target exactly at its step, between two
//! chunks; the run is then deterministic and faster than real time.

use super::file::Scenario;
use crate::conn::{Conn, ConnArgs};
use crate::metrics::{self, Metrics, Row};
use crate::plot::lines::{Plot, Series, PALETTE};
use crate::procs::Children;
use anyhow::{bail, Context};
use handeye_contract::ipc::{
    self, qos, result, service, validity, Command, CommandMode, FeatureSample, GroundTruth, Permit,
    Request, RequestKind,
};
use handeye_contract::lockstep::{Backoff, RESEND_NS};
use handeye_contract::vec3::{norm, sub, V3};
use handeye_control::mapping::ControllerKind;
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

static RUNS: AtomicU32 = AtomicU32::new(0);

/// Everything one run produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Scenario name.
    pub name: String,
    /// Controller.
    pub controller: ControllerKind,
    /// Metrics.
    pub metrics: Metrics,
    /// Daemon deadline misses and cycles.
    pub deadline_misses: u64,
    /// Servo cycles.
    pub cycles: u64,
    /// Mapping faults (non-finite commands replaced by rest).
    pub faults: u64,
    /// (t, error) for overlays.
    pub errors: Vec<(f64, f64)>,
    /// Output directory.
    pub dir: PathBuf,
}

/// A recorded frame before joining.
struct Truth {
    t: f64,
    gt: GroundTruth,
}

/// What one run collected, before joining.
#[derive(Default)]
struct Collected {
    truths: Vec<Truth>,
    features: HashMap<u64, FeatureSample>,
    /// (send_time_ns, accel, mode, regime).
    commands: Vec<(u64, V3, u32, u32)>,
    /// (sim time, target) as applied.
    applied: Vec<(f64, V3)>,
}

type Sub<T> = iceoryx2::port::subscriber::Subscriber<ipc::IoxService, T, ()>;

/// The observer's subscriptions.
struct Observer {
    gt: Sub<GroundTruth>,
    features: Sub<FeatureSample>,
    commands: Sub<Command>,
}

impl Observer {
    fn open(conn: &Conn) -> anyhow::Result<Self> {
        fn sub<T: core::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy + 'static>(
            conn: &Conn,
            suffix: &str,
        ) -> anyhow::Result<Sub<T>> {
            ipc::open_stream::<T>(&conn.node, &conn.settings, suffix, qos::OBSERVER_BUFFER)?
                .subscriber_builder()
                .buffer_size(qos::OBSERVER_BUFFER)
                .create()
                .with_context(|| format!("{suffix} subscriber"))
        }
        Ok(Self {
            gt: sub(conn, service::GROUND_TRUTH)?,
            features: sub(conn, service::FEATURES)?,
            commands: sub(conn, service::COMMANDS)?,
        })
    }

    /// Takes in everything received; returns the simulated time of the newest ground truth.
    fn drain(&self, dt: f64, c: &mut Collected) -> Option<f64> {
        let mut newest = None;
        while let Ok(Some(g)) = self.gt.receive() {
            let g = *g;
            let t = g.step as f64 * dt;
            c.truths.push(Truth { t, gt: g });
            newest = Some(t);
        }
        while let Ok(Some(f)) = self.features.receive() {
            c.features.insert(f.capture_time_ns, *f);
        }
        while let Ok(Some(x)) = self.commands.receive() {
            c.commands.push((x.send_time_ns, x.accel, x.mode, x.regime));
        }
        newest
    }
}

/// Sets `target` on the daemon (retrying while its request queue is full).
fn set_target(conn: &Conn, target: V3) -> anyhow::Result<()> {
    for _ in 0..1000 {
        let r = conn.request(Request {
            kind: RequestKind::SetTarget as u32,
            target,
            ..Default::default()
        })?;
        match r.result {
            result::OK => return Ok(()),
            result::BUSY => std::thread::sleep(Duration::from_millis(1)),
            code => bail!(
                "the daemon refused target {target:?}: {}",
                crate::conn::result_message(code)
            ),
        }
    }
    bail!("the daemon stayed busy for 1 s and did not take target {target:?}")
}

/// Real time: observes the free-running plant and sets each target once its time has come.
fn observe_real_time(
    scenario: &Scenario,
    conn: &Conn,
    obs: &Observer,
    children: &mut Children,
    c: &mut Collected,
) -> anyhow::Result<()> {
    let dt = scenario.plant.physics.dt();
    let duration = scenario.header.duration_s;
    let mut next_target = 0usize;
    let mut sim_t = -1.0f64;
    let mut last_gt = Instant::now();
    let started = Instant::now();
    while sim_t < duration {
        children.check()?;
        if let Some(t) = obs.drain(dt, c) {
            sim_t = t;
            last_gt = Instant::now();
        }
        if let Some(&(time, target)) = scenario.targets.get(next_target) {
            if sim_t >= time {
                set_target(conn, target)?;
                c.applied.push((sim_t.max(time), target));
                next_target += 1;
            }
        }
        if last_gt.elapsed() > Duration::from_secs(10) {
            bail!("no ground truth from sim-plant for 10 s");
        }
        if started.elapsed().as_secs_f64() > 3.0 * duration + 60.0 {
            bail!("hang guard: the run took more than 3 × its duration + 60 s of wall time");
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

/// Lockstep: drives the plant chunk by chunk (at most one camera frame, never across a
/// target's step), reads all each chunk produced, sets targets between chunks.
fn drive_lockstep(
    scenario: &Scenario,
    conn: &Conn,
    obs: &Observer,
    children: &mut Children,
    c: &mut Collected,
) -> anyhow::Result<()> {
    let physics = &scenario.plant.physics;
    let dt = physics.dt();
    let total = (scenario.header.duration_s / dt + 1e-9).floor() as u64 + 1;
    let per_frame = (physics.rate_hz / scenario.plant.camera.rate_hz).floor() as u64;
    // Commands per chunk must fit the observer's buffer.
    let chunk = per_frame.clamp(1, qos::OBSERVER_BUFFER as u64 / 2);
    let permit_pub = ipc::open_stream::<Permit>(
        &conn.node,
        &conn.settings,
        service::LOCKSTEP_PERMIT,
        qos::LATEST_BUFFER,
    )?
    .publisher_builder()
    .create()
    .context("permit publisher")?;
    let done_sub = ipc::open_stream::<Permit>(
        &conn.node,
        &conn.settings,
        service::LOCKSTEP_DONE,
        qos::LATEST_BUFFER,
    )?
    .subscriber_builder()
    .buffer_size(qos::LATEST_BUFFER)
    .create()
    .context("done subscriber")?;
    let target_step = |time: f64| (time / dt - 1e-9).ceil().max(0.0) as u64;
    let mut next_target = 0usize;
    let mut done = 0u64;
    while done < total {
        while let Some(&(time, target)) = scenario.targets.get(next_target) {
            if target_step(time) > done {
                break;
            }
            set_target(conn, target)?;
            c.applied.push((done as f64 * dt, target));
            next_target += 1;
        }
        let mut until = (done + chunk).min(total);
        if let Some(&(time, _)) = scenario.targets.get(next_target) {
            until = until.min(target_step(time));
        }
        let permit = Permit {
            until_step: until,
            time_ns: 0,
        };
        permit_pub
            .send_copy(permit)
            .context("cannot publish a permit")?;
        let mut sent = Instant::now();
        let waiting = Instant::now();
        let mut backoff = Backoff::new();
        while done < until {
            while let Ok(Some(d)) = done_sub.receive() {
                done = done.max(d.until_step);
            }
            if done >= until {
                break;
            }
            if sent.elapsed() > Duration::from_nanos(RESEND_NS) {
                children.check()?;
                let _ = permit_pub.send_copy(permit);
                sent = Instant::now();
            }
            if waiting.elapsed() > Duration::from_secs(10) {
                bail!("lockstep stalled: step {done} not done after 10 s (see the logs in the output directory)");
            }
            backoff.snooze();
        }
        obs.drain(dt, c);
    }
    Ok(())
}

/// A real-time run across two `handeye-bridge` processes (issue 16): the daemon on an iceoryx2
/// instance of its own (root `OUT/iox-daemon-host`), the plant and this observer on the
/// instance of `--prefix`/`--iox-root`, joined over Zenoh TCP on loopback.
#[derive(Debug, Clone, Default)]
pub struct Bridged {
    /// The port the plant host's bridge listens on (0: a free one).
    pub listen_port: u16,
    /// The port the daemon host's bridge connects to (0: `listen_port`); another port puts a
    /// proxy in between (a delay line, `bench/bridge_fig5.sh`).
    pub connect_port: u16,
}

/// A TCP port free on loopback now.
fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// The two bridges' configs of a [`Bridged`] run.
fn bridge_configs(out: &Path, key_prefix: &str, listen: u16, connect: u16) -> (String, String) {
    let conf = |name: &str, endpoint: String, exports: &str, imports: &str, services: &str| {
        format!(
            "[zenoh]\nkey_prefix = \"{key_prefix}\"\n{endpoint}\n[bridge]\nname = \"{name}\"\n\
             export_streams = [{exports}]\nimport_streams = [{imports}]\n{services}\n\
             status_file = \"{}\"\nstatus_interval_ms = 500\n",
            out.join(format!("bridge-{name}-status.json")).display()
        )
    };
    (
        conf(
            "plant-host",
            format!("listen = [\"tcp/127.0.0.1:{listen}\"]"),
            "\"features\", \"hand_state\", \"ground_truth\", \"plant_latency\"",
            "\"commands\", \"status\"",
            "import_services = [\"control\", \"report\"]",
        ),
        conf(
            "daemon-host",
            format!("connect = [\"tcp/127.0.0.1:{connect}\"]"),
            "\"commands\", \"status\"",
            "\"features\", \"hand_state\", \"ground_truth\", \"plant_latency\"",
            "export_services = [\"control\", \"report\"]",
        ),
    )
}

/// Runs `scenario` and writes its outputs into `out`; `lockstep` drives the plant step by step
/// (deterministic) instead of running it in real time; `bridged` puts the daemon behind two
/// bridges (real time only).
pub fn run(
    scenario: &Scenario,
    conn_args: &ConnArgs,
    out: &Path,
    lockstep: bool,
    bridged: Option<&Bridged>,
) -> anyhow::Result<Outcome> {
    if lockstep && bridged.is_some() {
        bail!("a bridged run is real time only (lockstep is not bridged, docs/ipc.md §9)");
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let every = if lockstep {
        Some(scenario.lockstep_every()?)
    } else {
        None
    };
    let plant_file = out.join("sim-plant.toml");
    let daemon_file = out.join("handeyed.toml");
    std::fs::write(&plant_file, scenario.plant_toml())?;
    std::fs::write(&daemon_file, scenario.daemon_toml_for(lockstep))?;
    let n = RUNS.fetch_add(1, Ordering::SeqCst);
    let mut conn_args = conn_args.clone();
    if conn_args.prefix == "handeye/" {
        conn_args.prefix = format!("handeye-scn-{}-{n}/", std::process::id());
    }
    let mut common = vec!["--prefix".to_string(), conn_args.prefix.clone()];
    if !conn_args.iox_root.is_empty() {
        common.extend(["--iox-root".to_string(), conn_args.iox_root.clone()]);
    }
    let mut children = Children::default();
    let mut dargs = common.clone();
    if let Some(b) = bridged {
        // The daemon host: the same service prefix on an iceoryx2 root of its own.
        let root = std::fs::canonicalize(out)?.join("iox-daemon-host");
        std::fs::create_dir_all(&root)?;
        dargs = vec![
            "--prefix".into(),
            conn_args.prefix.clone(),
            "--iox-root".into(),
            root.display().to_string(),
        ];
        let listen = if b.listen_port == 0 {
            free_port()?
        } else {
            b.listen_port
        };
        let connect = if b.connect_port == 0 {
            listen
        } else {
            b.connect_port
        };
        let key_prefix = format!("handeye-scn/{}-{n}", std::process::id());
        let (plant_conf, daemon_conf) = bridge_configs(out, &key_prefix, listen, connect);
        let (pf, df) = (
            out.join("bridge-plant.toml"),
            out.join("bridge-daemon.toml"),
        );
        std::fs::write(&pf, plant_conf)?;
        std::fs::write(&df, daemon_conf)?;
        let mut a = dargs.clone();
        a.extend(["--config".into(), df.display().to_string()]);
        children.spawn("handeye-bridge", &a, Some(&out.join("bridge-daemon.log")))?;
        let mut a = common.clone();
        a.extend(["--config".into(), pf.display().to_string()]);
        children.spawn("handeye-bridge", &a, Some(&out.join("bridge-plant.log")))?;
    }
    dargs.extend(["--config".into(), daemon_file.display().to_string()]);
    children.spawn("handeyed", &dargs, Some(&out.join("handeyed.log")))?;
    let t0 = Instant::now();
    let conn = loop {
        children.check()?;
        // Across the bridges the control service exists (the plant host's bridge serves it)
        // before the daemon answers through it: wait for an answer.
        match Conn::open(&conn_args).and_then(|c| c.request(Request::default()).map(|_| c)) {
            Ok(c) => break c,
            Err(e) if t0.elapsed() > Duration::from_secs(30) => {
                return Err(e.context("handeyed did not answer within 30 s"))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    };
    // Subscribe before the plant starts, so that the trace starts at step 0.
    let obs = Observer::open(&conn)?;
    let mut pargs = common.clone();
    pargs.extend(["--config".into(), plant_file.display().to_string()]);
    if let Some(every) = every {
        pargs.extend([
            "--lockstep".into(),
            "--lockstep-every".into(),
            every.to_string(),
        ]);
    }
    children.spawn("sim-plant", &pargs, Some(&out.join("sim-plant.log")))?;
    let wall = Instant::now();
    let mut col = Collected::default();
    if lockstep {
        drive_lockstep(scenario, &conn, &obs, &mut children, &mut col)?;
    } else {
        observe_real_time(scenario, &conn, &obs, &mut children, &mut col)?;
    }
    let wall_s = wall.elapsed().as_secs_f64();
    let status = conn.request(Request::default())?.status;
    // The daemon's latency report (its `link` histogram is the bridge's share of the features'
    // age), and the bridges' own status.
    let report = crate::report_cmd::summary(&conn_args).ok();
    let bridges: Vec<serde_json::Value> = ["plant-host", "daemon-host"]
        .iter()
        .filter_map(|n| std::fs::read_to_string(out.join(format!("bridge-{n}-status.json"))).ok())
        .filter_map(|t| serde_json::from_str(&t).ok())
        .collect();
    drop(children);
    let Collected {
        truths,
        features,
        commands,
        applied,
    } = col;
    let duration = scenario.header.duration_s;

    // Join: one row per frame.
    let cam = &scenario.plant.camera;
    let obj = &scenario.plant.object;
    let mut rows = Vec::with_capacity(truths.len());
    let mut csv = std::io::BufWriter::new(std::fs::File::create(out.join("trace.csv"))?);
    writeln!(
        csv,
        "t,x,y,z,valid,x_true,y_true,z_true,tx,ty,tz,error,ax,ay,az,mode,regime,\
         hand_x,hand_y,hand_z,hand_vx,hand_vy,hand_vz,obj_x,obj_y,obj_z"
    )?;
    let (mut ci, mut ti) = (0usize, 0usize);
    let (mut cmd, mut mode, mut regime) = ([0.0; 3], 0u32, 0u32);
    let mut target: Option<V3> = None;
    for tr in &truths {
        let g = &tr.gt;
        while ci < commands.len() && commands[ci].0 <= g.time_ns {
            (cmd, mode, regime) = (commands[ci].1, commands[ci].2, commands[ci].3);
            ci += 1;
        }
        while ti < applied.len() && applied[ti].0 <= tr.t {
            target = Some(applied[ti].1);
            ti += 1;
        }
        let view = cam.view(g.hand_pos, g.object_pos, obj);
        // In the units the plant publishes (pixels with `camera.units = "pixels"`).
        let truth = cam.to_output_units(view.feature());
        let f = features.get(&g.time_ns);
        let valid = f.map(|f| f.valid == validity::VALID);
        let meas = match f {
            Some(f) if f.valid == validity::VALID => f.feature,
            _ => [f64::NAN; 3],
        };
        let err = target.map(|t| norm(sub(truth, t))).unwrap_or(f64::NAN);
        let tt = target.unwrap_or([f64::NAN; 3]);
        writeln!(
            csv,
            "{:.4},{:e},{:e},{:e},{},{:e},{:e},{:e},{},{},{},{:e},{:e},{:e},{:e},{},{},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7},{:.7}",
            tr.t, meas[0], meas[1], meas[2],
            match valid { Some(true) => 1, Some(false) => 0, None => -1 },
            truth[0], truth[1], truth[2], tt[0], tt[1], tt[2], err,
            cmd[0], cmd[1], cmd[2], CommandMode::from_u32(mode).map(|m| m as i32).unwrap_or(-1), regime,
            g.hand_pos[0], g.hand_pos[1], g.hand_pos[2], g.hand_vel[0], g.hand_vel[1], g.hand_vel[2],
            g.object_pos[0], g.object_pos[1], g.object_pos[2]
        )?;
        rows.push(Row {
            t: tr.t,
            feature: truth,
            target,
            // A frame not received (lost in a full buffer) is not counted as out of view.
            in_view: valid.unwrap_or(true) && view.is_valid(cam.min_depth, cam.fov_half_width),
            hand: g.hand_pos,
            object: g.object_pos,
            regime,
        });
    }
    csv.flush()?;
    let accels: Vec<V3> = commands
        .iter()
        .filter(|c| c.2 != CommandMode::Rest as u32)
        .map(|c| c.1)
        .collect();
    let mut m = metrics::compute(&rows, &accels, &scenario.metrics);
    // Commands on the simulation time line (the ground truth links the two clocks).
    if let Some(first) = truths.first() {
        let to_t = |ns: u64| first.t + (ns as f64 - first.gt.time_ns as f64) * 1e-9;
        let timed: Vec<(f64, V3, bool)> = commands
            .iter()
            .map(|c| (to_t(c.0), c.1, c.2 == CommandMode::Rest as u32))
            .collect();
        let end = truths.last().map(|t| t.t).unwrap_or(0.0);
        (m.accel_rms_final, m.rest_fraction_final) =
            metrics::command_figures(&timed, end, scenario.metrics.final_window_s);
    }
    let controller = scenario.controller();
    let json = serde_json::json!({
        "scenario": scenario.header.name,
        "description": scenario.header.description,
        "file": scenario.file.display().to_string(),
        "controller": controller.name(),
        "controller_label": controller.label(),
        "calibrated": controller.calibrated(),
        "duration_s": duration,
        "lockstep": lockstep,
        "bridged": bridged.is_some(),
        "wall_time_s": wall_s,
        "targets": scenario.targets,
        "metric_params": {
            "band": scenario.metrics.band,
            "final_window_s": scenario.metrics.final_window_s,
            "from_s": scenario.metrics.from_s,
            "threshold": scenario.metrics.threshold,
        },
        "metrics": m,
        "daemon": {
            "cycles": status.cycles,
            "deadline_misses": status.deadline_misses,
            "rejected_features": status.rejected_features,
            "faults": status.faults,
        },
        "plant_log": std::fs::read_to_string(out.join("sim-plant.log"))
            .ok()
            .and_then(|l| l.lines().find(|x| x.contains("stopped after")).map(str::to_string)),
        "frames_received": features.len(),
        "commands_received": commands.len(),
        "report": report,
        "bridges": bridges,
    });
    std::fs::write(
        out.join("metrics.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )?;
    let errors: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| {
            (
                r.t,
                r.target
                    .map(|t| norm(sub(r.feature, t)))
                    .unwrap_or(f64::NAN),
            )
        })
        .collect();
    let label = format!("{} — {}", scenario.header.name, controller.label());
    let markers: Vec<(f64, String)> = applied
        .iter()
        .map(|(t, _)| (*t, "target".to_string()))
        .collect();
    std::fs::write(
        out.join("fig5.svg"),
        fig5_plot(&label, &rows, &markers).render(),
    )?;
    std::fs::write(
        out.join("error.svg"),
        error_plot(
            &format!("{label}: feature error"),
            vec![(controller.label().to_string(), errors.clone())],
            markers,
        )
        .render(),
    )?;
    Ok(Outcome {
        name: scenario.header.name.clone(),
        controller,
        metrics: m,
        deadline_misses: status.deadline_misses,
        cycles: status.cycles,
        faults: status.faults,
        errors,
        dir: out.to_path_buf(),
    })
}

/// Hand X, Y, Z (solid) against object X, Y, Z (dashed) over time, as in the paper's Fig. 5.
pub fn fig5_plot(title: &str, rows: &[Row], markers: &[(f64, String)]) -> Plot {
    let mut series = Vec::new();
    for (i, axis) in ["X", "Y", "Z"].iter().enumerate() {
        series.push(Series {
            label: format!("{axis}_h (hand)"),
            color: PALETTE[i],
            dashed: false,
            points: rows.iter().map(|r| (r.t, r.hand[i])).collect(),
        });
        series.push(Series {
            label: format!("{axis}_o (object)"),
            color: PALETTE[i],
            dashed: true,
            points: rows.iter().map(|r| (r.t, r.object[i])).collect(),
        });
    }
    Plot {
        title: format!("{title}: hand and object, base frame"),
        x_label: "t [s]".into(),
        y_label: "position [m]".into(),
        log_y: false,
        log_floor: 0.0,
        series,
        markers: markers.to_vec(),
    }
}

/// Feature error on a log scale, one line per run.
pub fn error_plot(
    title: &str,
    runs: Vec<(String, Vec<(f64, f64)>)>,
    markers: Vec<(f64, String)>,
) -> Plot {
    Plot {
        title: title.into(),
        x_label: "t [s]".into(),
        y_label: "|s − s*| [normalised image units]".into(),
        log_y: true,
        log_floor: 1e-17,
        series: runs
            .into_iter()
            .enumerate()
            .map(|(i, (label, points))| Series {
                label,
                color: PALETTE[i % PALETTE.len()],
                dashed: false,
                points,
            })
            .collect(),
        markers,
    }
}
