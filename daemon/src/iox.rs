//! The daemon's implementations of the servo loop's traits (`crate::ports`): CLOCK_MONOTONIC
//! ([`Monotonic`]), the iceoryx2 feature, hand-state and command ports ([`IoxPorts`]), the
//! `frame_event` listener ([`FrameListener`]) and the `lockstep_tick` subscriber ([`Ticks`]);
//! and [`open`], which creates them for the configured trigger on the servo thread's node.

use crate::ports::{FrameEvent, ServoClock, ServoPorts, TickSource, WaitMode};
use anyhow::Context;
use handeye_config::daemon::{DaemonConfig, Trigger};
use handeye_contract::clock::{monotonic_ns, poll_readable, sleep_until_ns};
use handeye_contract::ipc::{
    self, qos, service, Command, FeatureSample, HandState, IoxService, Tick,
};
use handeye_contract::lockstep::Backoff;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::io;
use std::os::fd::BorrowedFd;

/// CLOCK_MONOTONIC: `clock_nanosleep(TIMER_ABSTIME)`, a spin-loop hint, [`Backoff`].
#[derive(Debug, Clone, Copy, Default)]
pub struct Monotonic;

impl ServoClock for Monotonic {
    #[inline]
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
    #[inline]
    fn sleep_until(&self, deadline_ns: u64) -> io::Result<()> {
        sleep_until_ns(deadline_ns)
    }
    #[inline]
    fn spin(&self) {
        std::hint::spin_loop();
    }
    #[inline]
    fn snooze(&self, backoff: &mut Backoff) {
        backoff.snooze();
    }
}

/// The feature subscriber, the command publisher and (with `hand_state.enable`) the hand-state
/// subscriber.
pub struct IoxPorts {
    sub: Subscriber<IoxService, FeatureSample, ()>,
    publisher: Publisher<IoxService, Command, ()>,
    hand: Option<Subscriber<IoxService, HandState, ()>>,
}

impl ServoPorts for IoxPorts {
    #[inline]
    fn take_feature(&mut self) -> Option<FeatureSample> {
        ipc::take_newest(&self.sub)
    }
    #[inline]
    fn send(&mut self, cmd: &Command) {
        let _ = self.publisher.send_copy(*cmd);
    }
    #[inline]
    fn take_hand_state(&mut self) -> Option<HandState> {
        self.hand.as_ref().and_then(ipc::take_newest)
    }
}

/// The `frame_event` listener, waited on through its file descriptor.
pub struct FrameListener {
    listener: Listener<IoxService>,
    /// The listener's descriptor, valid while `listener` lives (in this struct).
    fd: i32,
}

impl FrameEvent for FrameListener {
    fn wait(&mut self, timeout_ns: u64) -> io::Result<()> {
        // SAFETY: `fd` is the listener's descriptor, open while `self.listener` lives, and the
        // borrow ends with this call.
        let fd = unsafe { BorrowedFd::borrow_raw(self.fd) };
        if poll_readable(fd, timeout_ns)? {
            // Drain the notifications; the sample itself is taken by the loop.
            let _ = self.listener.try_wait(|_| {});
        }
        Ok(())
    }
}

/// The `lockstep_tick` subscriber.
pub struct Ticks(Subscriber<IoxService, Tick, ()>);

impl TickSource for Ticks {
    #[inline]
    fn next_tick(&mut self) -> Option<Tick> {
        match self.0.receive() {
            Ok(Some(t)) => Some(*t),
            _ => None,
        }
    }
}

/// The servo loop's wait mode in the daemon.
pub type DaemonWait = WaitMode<FrameListener, Ticks>;

/// Creates the ports on `node` and the wait mode of `cfg.trigger`, with what it waits on.
pub fn open(node: &Node<IoxService>, cfg: &DaemonConfig) -> anyhow::Result<(IoxPorts, DaemonWait)> {
    let features =
        ipc::open_stream::<FeatureSample>(node, &cfg.ipc, service::FEATURES, qos::LATEST_BUFFER)?;
    let commands =
        ipc::open_stream::<Command>(node, &cfg.ipc, service::COMMANDS, qos::LATEST_BUFFER)?;
    let sub = features
        .subscriber_builder()
        .buffer_size(qos::LATEST_BUFFER)
        .create()
        .context("feature subscriber")?;
    let publisher = commands
        .publisher_builder()
        .create()
        .context("command publisher")?;
    let hand = if cfg.hand.enabled {
        Some(
            ipc::open_stream::<HandState>(node, &cfg.ipc, service::HAND_STATE, qos::LATEST_BUFFER)?
                .subscriber_builder()
                .buffer_size(qos::LATEST_BUFFER)
                .create()
                .context("hand state subscriber")?,
        )
    } else {
        None
    };
    let wait = match cfg.trigger {
        Trigger::FixedRate => WaitMode::FixedRate,
        Trigger::FramePoll => WaitMode::FramePoll,
        Trigger::FrameEvent => {
            let listener = ipc::open_frame_event(node, &cfg.ipc)?
                .listener_builder()
                .create()
                .context("frame event listener")?;
            // SAFETY: the descriptor stays valid while the listener lives; both are kept
            // together in FrameListener.
            let fd = unsafe { listener.file_descriptor().native_handle() };
            WaitMode::FrameEvent(FrameListener { listener, fd })
        }
        Trigger::Lockstep => WaitMode::Lockstep(Ticks(
            ipc::open_stream::<Tick>(node, &cfg.ipc, service::LOCKSTEP_TICK, qos::LATEST_BUFFER)?
                .subscriber_builder()
                .buffer_size(qos::OBSERVER_BUFFER)
                .create()
                .context("lockstep tick subscriber")?,
        )),
    };
    Ok((
        IoxPorts {
            sub,
            publisher,
            hand,
        },
        wait,
    ))
}
