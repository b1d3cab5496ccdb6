//! The servo thread: real-time set-up of the thread, the iceoryx2 node and ports, the
//! controller; then the loop of `handeyed::cycle` on CLOCK_MONOTONIC until the stop flag is
//! set (`docs/architecture.md`, "One servo cycle").

use crate::rt;
use anyhow::Context;
use handeye_config::daemon::DaemonConfig;
use handeye_contract::ipc;
use handeye_contract::latency::LoopRecorder;
use handeye_control::controller::{Controller, ControllerParams};
use handeye_control::mapping::Mapping;
use handeyed::cycle::{Parts, RtStatus, Servo};
use handeyed::iox::{self, Monotonic};
use handeyed::links::ServoSide;
use std::sync::atomic::AtomicBool;

/// Runs the loop until `stop` is set. `process_rt_flags` are the process-wide real-time
/// measures in force (memory lock, DMA latency).
pub fn run(
    cfg: DaemonConfig,
    net: Option<Mapping>,
    side: ServoSide,
    rec: LoopRecorder,
    process_rt_flags: u32,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let thread_rt = rt::setup_servo_thread(&cfg.rt);
    let rt_flags = process_rt_flags | thread_rt.flags;
    eprintln!(
        "handeyed: servo thread: {}; trigger {}",
        rt::describe(rt_flags, thread_rt.priority, thread_rt.cpu),
        ipc::trigger::name(cfg.trigger.code())
    );
    let node = cfg.ipc.node("handeyed_servo").context("servo node")?;
    let (ports, wait) = iox::open(&node, &cfg)?;
    let servo = Servo::new(Parts {
        clock: Monotonic,
        ports,
        wait,
        controller: Controller::new(ControllerParams::from(&cfg), net),
        side,
        recorder: rec,
        stop,
        period_ns: cfg.period_ns,
        rt: RtStatus {
            flags: rt_flags,
            priority: thread_rt.priority,
            cpu: thread_rt.cpu,
        },
    });
    servo
        .run()
        .context("the servo loop could not wait for its next cycle; the arm was commanded to rest")
}
