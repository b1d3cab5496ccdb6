//! A collect run in one process, for measuring the drift checks without IPC: `sim-plant`'s
//! [`Plant`] and the daemon's [`Controller`] stepped in lockstep as `sim-plant --lockstep` and
//! a lockstep `handeyed` step them (per physics step: the hand state, the controller's cycle with
//! the newest frame published after the previous step, the plant's step). Deterministic.
//!
//! `cargo run --release -p sim-plant --example collect_sim -- PLANT.toml DAEMON.toml SECONDS [TRACE.csv|-] [SEED]`
//!
//! Prints when the run stopped and why, the largest true excursion, and the dead-reckoning
//! error against the truth; TRACE.csv gets one row per frame (time from the collect request,
//! the dead-reckoned and true hand velocity and position, the feature, the status's drift);
//! SEED is the exploration's seed (1, as `scenarios/real-arm/collect/run.sh` uses, by default).

use handeye_config::daemon::DaemonConfig;
use handeye_config::plant::PlantConfig;
use handeye_config::IpcOverrides;
use handeye_contract::clock::Clock;
use handeye_contract::ipc::{validity, Command, Mode};
use handeye_contract::lockstep::step_time_ns;
use handeye_contract::vec3::{norm, sub};
use handeye_control::controller::{Controller, ControllerParams};
use sim_plant::hardware::ArmSide;
use sim_plant::sim::Plant;
use std::io::Write;

struct At(u64);

impl Clock for At {
    fn now_ns(&self) -> u64 {
        self.0
    }
}

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(
        a.len() >= 3,
        "usage: collect_sim PLANT.toml DAEMON.toml SECONDS [TRACE.csv|-] [SEED]"
    );
    let ov = IpcOverrides::default();
    let pcfg = PlantConfig::from_file(Some(a[0].as_ref()), &ov)?;
    let dcfg = DaemonConfig::load(Some(a[1].as_ref()), &ov)?;
    let secs: f64 = a[2].parse()?;
    let seed: u64 = a.get(4).map_or(Ok(1), |s| s.parse())?;
    let mut trace = a
        .get(3)
        .filter(|p| *p != "-")
        .map(std::fs::File::create)
        .transpose()?
        .map(std::io::BufWriter::new);
    let mut plant = Plant::new(&pcfg);
    let mut ctl: Controller<handeye_control::mapping::Mapping> =
        Controller::new(ControllerParams::from(&dcfg), None);
    let period = pcfg.physics.period_ns();
    anyhow::ensure!(
        period == dcfg.period_ns,
        "physics and daemon rates must agree"
    );
    let dt = period as f64 * 1e-9;
    // One second at rest (the daemon sees the camera), then the request.
    let start_step = 1_000_000_000 / period;
    let end_step = start_step + (secs * 1e9) as u64 / period;
    let mut newest = None;
    let (mut q_dr, mut q0) = ([0.0; 3], None);
    let mut max_exc = 0.0f64;
    let mut stopped = None;
    let mut max_err = (0.0f64, 0.0f64);
    let mut first_over = None;
    let mut first_report = None;
    // The true drift (docs/method.md §3b): the slope over the last second of
    // G·q_dr(t − τ) − q(t), G and τ the arm's gain and velocity lag (neither is drift).
    let gain = 1.0 + pcfg.arm.accel_gain_error;
    let lag_steps = (pcfg.arm.velocity_lag_ms * 1e6 / period as f64).round() as usize;
    let second = (1_000_000_000 / period) as usize;
    let mut qdr_hist: Vec<[f64; 3]> = Vec::new();
    let mut d_hist: Vec<[f64; 3]> = Vec::new();
    let mut first_true = None;
    // Frames without the object (out of view) while collecting.
    let mut invalid = 0u64;
    let mut first_estimate = None;
    if let Some(w) = trace.as_mut() {
        writeln!(
            w,
            "t,vdr_x,vdr_y,vdr_z,v_x,v_y,v_z,qdr_x,qdr_y,qdr_z,q_x,q_y,q_z,tcap,s_x,s_y,s_z,\
             feature_drift,sd,chi2,flags,mode,reason"
        )?;
    }
    for k in 0..end_step {
        let t = step_time_ns(k, period);
        if k == start_step {
            ctl.start_collect(3000, seed);
        }
        if let Some(h) = plant.hand_state(t) {
            ctl.hand_state(&h);
        }
        let f = newest.take();
        let out = ctl.tick(t, f.as_ref());
        let seq = k + 1;
        let cmd = Command {
            seq,
            feature_seq: out.feature_seq,
            feature_capture_time_ns: out.feature_capture_time_ns,
            send_time_ns: t,
            accel: out.accel,
            mode: out.mode as u32,
            regime: out.regime,
            input_seq: out.input_seq,
            target: [0.0; 3],
            target_set: 0,
            hand_seq: out.hand_seq,
        };
        let st = ctl.status();
        if k >= start_step {
            for (q, v) in q_dr.iter_mut().zip(st.hand_vel_estimate) {
                *q += v * dt;
            }
        }
        let gt = plant.step(&At(t), Some(&cmd));
        while let Some(f) = plant.pop_due() {
            if k >= start_step && stopped.is_none() && f.valid != validity::VALID {
                invalid += 1;
            }
            newest = Some(f);
        }
        if k < start_step {
            continue;
        }
        let tc = (k - start_step) as f64 * dt;
        let q = plant.arm.position();
        let p0 = *q0.get_or_insert(q);
        let d = sub(q, p0);
        max_exc = max_exc.max(d.iter().fold(0.0f64, |m, x| m.max(x.abs())));
        let err = norm(sub(st.hand_vel_estimate, plant.arm.velocity()));
        if err > max_err.0 {
            max_err = (err, tc);
        }
        if err > 0.005 && first_over.is_none() {
            first_over = Some(tc);
        }
        qdr_hist.push(q_dr);
        let n = qdr_hist.len();
        let lagged = qdr_hist[n.saturating_sub(1 + lag_steps)];
        d_hist.push([0, 1, 2].map(|i| gain * lagged[i] - d[i]));
        if n > second && first_true.is_none() {
            let slope = norm(sub(d_hist[n - 1], d_hist[n - 1 - second]));
            if slope > 0.005 {
                first_true = Some(tc);
            }
        }
        if st.drift_flags & handeye_contract::ipc::drift_flags::DRIFTING != 0
            && first_report.is_none()
        {
            first_report = Some((tc, st.feature_drift));
        }
        if first_estimate.is_none() && ctl.hand().feature_drift().estimate().is_some() {
            first_estimate = Some(tc);
        }
        if stopped.is_none() && k > start_step + 10 && st.mode == Mode::Rest as u32 {
            stopped = Some((tc, st.rest_reason, st.collected));
        }
        let _ = gt;
        if let Some(w) = trace.as_mut() {
            let s = f.map(|f| f.feature).unwrap_or([f64::NAN; 3]);
            let tcap = f.map_or(f64::NAN, |f| {
                (f.capture_time_ns as f64 - step_time_ns(start_step, period) as f64) * 1e-9
            });
            let v = plant.arm.velocity();
            let vd = st.hand_vel_estimate;
            writeln!(
                w,
                "{tc:.4},{},{},{},{},{},{},{},{},{},{},{},{},{tcap},{},{},{},{},{},{},{},{},{}",
                vd[0],
                vd[1],
                vd[2],
                v[0],
                v[1],
                v[2],
                q_dr[0],
                q_dr[1],
                q_dr[2],
                d[0],
                d[1],
                d[2],
                s[0],
                s[1],
                s[2],
                st.feature_drift,
                ctl.hand().feature_drift().sd(),
                ctl.hand().feature_drift().chi2(),
                st.drift_flags,
                st.mode,
                st.rest_reason
            )?;
        }
    }
    println!(
        "{}: largest true excursion {max_exc:.4} m; largest |v_dr − v| {:.4} m/s at {:.2} s; \
         first above 5 mm/s at {:?} s; true drift above 5 mm/s at {:?} s; first DRIFTING {:?}; \
         stopped {:?}; {invalid} invalid frames while collecting; first estimate at {:?} s",
        a[0], max_err.0, max_err.1, first_over, first_true, first_report, stopped, first_estimate
    );
    Ok(())
}
