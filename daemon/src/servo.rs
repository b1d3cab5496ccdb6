//! The servo thread: the fixed-rate loop on absolute CLOCK_MONOTONIC deadlines.
//!
//! Setup (node, ports, controller) happens before the loop. Each cycle then only: sleeps until
//! the next absolute deadline (`clock_nanosleep` TIMER_ABSTIME), drains client requests from a
//! bounded channel, takes the newest feature, ticks the controller, sends the command, and
//! hands status and samples to the control thread through bounded channels (`try_send`, drops
//! counted). Overruns use the skip policy: jump to the next future slot, count the misses.

use crate::control::{ServoRequest, ServoSide};
use anyhow::Context;
use handeye_core::clock::monotonic_ns;
use handeye_core::config::daemon::DaemonConfig;
use handeye_core::controller::{Controller, ControllerParams};
use handeye_core::ipc::{self, qos, rest_reason, service, Command, CommandMode, FeatureSample};
use handeye_core::network::Mlp;
use handeye_core::shutdown as signals;

/// Sleeps until the absolute CLOCK_MONOTONIC time `t_ns`.
fn sleep_until(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            break;
        }
    }
}

/// Runs the loop until shutdown is requested.
pub fn run(cfg: DaemonConfig, net: Option<Mlp>, side: ServoSide) -> anyhow::Result<()> {
    let node = cfg.ipc.node("handeyed_servo").context("servo node")?;
    let features =
        ipc::open_stream::<FeatureSample>(&node, &cfg.ipc, service::FEATURES, qos::LATEST_BUFFER)?;
    let commands =
        ipc::open_stream::<Command>(&node, &cfg.ipc, service::COMMANDS, qos::LATEST_BUFFER)?;
    let sub = features
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .map_err(|e| anyhow::anyhow!("feature subscriber: {e:?}"))?;
    let publisher = commands
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("command publisher: {e:?}"))?;
    let mut ctl = Controller::new(ControllerParams::from(&cfg), net);
    let period = cfg.period_ns;
    // Snapshots to the control thread every ~5 ms (it publishes the status topic at its own rate).
    let status_every = (5_000_000 / period).max(1);
    let mut cycles: u64 = 0;
    let mut misses: u64 = 0;
    let mut seq: u64 = 0;
    let mut dropped: u64 = 0;
    let mut shutdown_cycles: u32 = 0;
    side.ready();
    let mut next = monotonic_ns() + period;
    loop {
        sleep_until(next);
        let woke = monotonic_ns();
        if woke > next + period {
            let late = (woke - next) / period;
            misses += late;
            next += late * period;
        }
        next += period;

        while let Ok(req) = side.requests.try_recv() {
            match req {
                ServoRequest::SetTarget(t) => ctl.set_target(t),
                ServoRequest::Stop => ctl.stop(),
                ServoRequest::Collect { count, seed } => ctl.start_collect(count, seed),
            }
        }
        let shutting_down = signals::requested();
        if shutting_down {
            ctl.stop();
        }
        let newest = ipc::take_newest(&sub);
        let now = monotonic_ns();
        let out = ctl.tick(now, newest.as_ref());
        seq += 1;
        let (accel, mode) = if shutting_down {
            ([0.0; 3], CommandMode::Rest)
        } else {
            (out.accel, out.mode)
        };
        let cmd = Command {
            seq,
            feature_seq: out.feature_seq,
            feature_capture_time_ns: out.feature_capture_time_ns,
            send_time_ns: monotonic_ns(),
            accel,
            mode: mode as u32,
            reserved: 0,
        };
        // A failed send (no room) is not retried: the next cycle sends a newer command.
        let _ = publisher.send_copy(cmd);
        cycles += 1;
        if let Some(s) = out.sample {
            if side.samples.try_send(s).is_err() {
                dropped += 1;
            }
        }
        if cycles.is_multiple_of(status_every) || shutting_down {
            let mut st = ctl.status();
            st.cycles = cycles;
            st.deadline_misses = misses;
            if shutting_down {
                st.rest_reason = rest_reason::SHUTDOWN;
            }
            let _ = side.status.try_send(st);
        }
        if shutting_down {
            shutdown_cycles += 1;
            if shutdown_cycles >= 20 {
                break;
            }
        }
    }
    let _ = dropped;
    Ok(())
}
