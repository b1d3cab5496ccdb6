//! `handeyectl demo`: the paper's Fig. 5(a) end to end. Starts `sim-plant` and `handeyed` as
//! separate processes on a private service prefix, sets the target through the control service,
//! lets the plant move the object at constant velocity out of the training space, prints one
//! line per second, writes a trace CSV, and exits 0 only if tracking converged.

use crate::conn::{result_message, Conn, ConnArgs};
use crate::procs::Children;
use anyhow::{bail, Context};
use handeye_contract::ipc::{
    self, qos, result, service, Command, FeatureSample, GroundTruth, Mode, Request, RequestKind,
};
use handeye_contract::vec3::{norm, sub};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Arguments.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Plant config (object motion of Fig. 5(a)).
    #[arg(long, default_value = "config/demo-fig5a.toml")]
    pub plant_config: PathBuf,
    /// Daemon config (embedded defaults when omitted).
    #[arg(long)]
    pub daemon_config: Option<PathBuf>,
    /// Run time, s.
    #[arg(long, default_value_t = 30.0)]
    pub duration: f64,
    /// Desired feature [x, y, z].
    #[arg(long, num_args = 3, allow_hyphen_values = true, default_values_t = [0.0, 0.0, 0.1])]
    pub target: Vec<f64>,
    /// Trace CSV output.
    #[arg(long, default_value = "demo-trace.csv")]
    pub trace: PathBuf,
    /// Converged when the max feature error over the final window is below this.
    #[arg(long, default_value_t = 1e-5)]
    pub bound: f64,
    /// Final window for the steady-state figures, s.
    #[arg(long, default_value_t = 3.0)]
    pub window: f64,
}

/// Runs the demo.
pub fn run(conn_args: &ConnArgs, args: &DemoArgs) -> anyhow::Result<()> {
    if !args.plant_config.exists() {
        bail!(
            "plant config {} not found (run the demo from the repository root)",
            args.plant_config.display()
        );
    }
    let target = [args.target[0], args.target[1], args.target[2]];
    let mut conn_args = conn_args.clone();
    if conn_args.prefix == "handeye/" {
        conn_args.prefix = format!("handeye-demo-{}/", std::process::id());
    }
    let mut common = vec!["--prefix".to_string(), conn_args.prefix.clone()];
    if !conn_args.iox_root.is_empty() {
        common.extend(["--iox-root".to_string(), conn_args.iox_root.clone()]);
    }
    let mut plant_args = common.clone();
    plant_args.extend(["--config".into(), args.plant_config.display().to_string()]);
    let mut daemon_args = common.clone();
    if let Some(c) = &args.daemon_config {
        daemon_args.extend(["--config".into(), c.display().to_string()]);
    }
    println!(
        "demo: Fig. 5(a): object moving at constant velocity out of the training space; prefix {}",
        conn_args.prefix
    );
    let mut children = Children::default();
    children.spawn("handeyed", &daemon_args, None)?;
    children.spawn("sim-plant", &plant_args, None)?;

    // Wait for the daemon and the plant.
    let t0 = Instant::now();
    let conn = loop {
        match Conn::open(&conn_args) {
            Ok(c) => break c,
            Err(e) if t0.elapsed() > Duration::from_secs(15) => {
                return Err(e.context("handeyed did not come up within 15 s"))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    };
    loop {
        children.check()?;
        if let Ok(r) = conn.request(Request::default()) {
            if r.status.plant_connected == 1 {
                break;
            }
        }
        if t0.elapsed() > Duration::from_secs(15) {
            bail!("the daemon never saw the plant's features within 15 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }

    let gt_svc = ipc::open_stream::<GroundTruth>(
        &conn.node,
        &conn.settings,
        service::GROUND_TRUTH,
        qos::LATEST_BUFFER,
    )?;
    let gt_sub = gt_svc
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .context("ground-truth subscriber")?;
    let f_svc = ipc::open_stream::<FeatureSample>(
        &conn.node,
        &conn.settings,
        service::FEATURES,
        qos::LATEST_BUFFER,
    )?;
    let f_sub = f_svc
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .context("feature subscriber")?;
    let c_svc = ipc::open_stream::<Command>(
        &conn.node,
        &conn.settings,
        service::COMMANDS,
        qos::LATEST_BUFFER,
    )?;
    let c_sub = c_svc
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .context("command subscriber")?;

    let r = conn.request(Request {
        kind: RequestKind::SetTarget as u32,
        target,
        ..Default::default()
    })?;
    if r.result != result::OK {
        bail!("target rejected: {}", result_message(r.result));
    }
    let mut trace = std::io::BufWriter::new(
        std::fs::File::create(&args.trace)
            .with_context(|| format!("creating {}", args.trace.display()))?,
    );
    writeln!(
        trace,
        "t,x,y,z,tx,ty,tz,error,ax,ay,az,hand_x,hand_y,hand_z,obj_x,obj_y,obj_z"
    )?;
    let start = Instant::now();
    let mut last_line = 0u64;
    let mut feature = FeatureSample::default();
    let mut cmd = Command::default();
    let mut rows: Vec<(f64, f64)> = Vec::new();
    println!(
        "{:>6}  {:>12}  {:>14}  {:>8}",
        "t [s]", "feature err", "hand-object [m]", "regime"
    );
    while start.elapsed().as_secs_f64() < args.duration {
        children.check()?;
        if let Some(f) = ipc::take_newest(&f_sub) {
            feature = f;
        }
        if let Some(c) = ipc::take_newest(&c_sub) {
            cmd = c;
        }
        while let Ok(Some(g)) = gt_sub.receive() {
            let g = *g;
            let t = start.elapsed().as_secs_f64();
            let err = norm(sub(feature.feature, target));
            rows.push((t, err));
            let s = feature.feature;
            writeln!(
                trace,
                "{t:.4},{:e},{:e},{:e},{},{},{},{err:e},{:e},{:e},{:e},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
                s[0], s[1], s[2], target[0], target[1], target[2], cmd.accel[0], cmd.accel[1], cmd.accel[2],
                g.hand_pos[0], g.hand_pos[1], g.hand_pos[2], g.object_pos[0], g.object_pos[1], g.object_pos[2]
            )?;
            let sec = t as u64;
            if sec > last_line || rows.len() == 1 {
                last_line = sec;
                let regime = conn
                    .request(Request::default())
                    .map(|r| r.status.regime)
                    .unwrap_or(0);
                println!(
                    "{t:>6.1}  {err:>12.3e}  {:>14.4}  {regime:>8}",
                    norm(sub(g.object_pos, g.hand_pos))
                );
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    trace.flush()?;
    let status = conn.request(Request::default())?.status;
    drop(children);
    let t_end = rows.last().map(|r| r.0).unwrap_or(0.0);
    let window: Vec<f64> = rows
        .iter()
        .filter(|r| r.0 >= t_end - args.window)
        .map(|r| r.1)
        .collect();
    if window.is_empty() {
        bail!("no ground truth was received: nothing to summarise");
    }
    let mean = window.iter().sum::<f64>() / window.len() as f64;
    let max = window.iter().cloned().fold(0.0, f64::max);
    let converged = max < args.bound && status.mode == Mode::Track as u32;
    println!("--- summary ---");
    println!("steady-state feature error over the final {:.1} s: mean {mean:.3e}, max {max:.3e} (bound {:.1e})", args.window, args.bound);
    println!(
        "cycles {}, deadline misses {}, rejected features {}",
        status.cycles, status.deadline_misses, status.rejected_features
    );
    println!("trace written to {}", args.trace.display());
    if converged {
        println!("result: CONVERGED");
        Ok(())
    } else {
        bail!(
            "tracking did not converge (max error {max:.3e} >= bound {:.1e}, mode {})",
            args.bound,
            Mode::name(status.mode)
        )
    }
}
