//! Unit tests of the servo loop on a mock time line (`mock.rs`): deadlines and the skip policy,
//! late wake-ups, frame triggering with its watchdog (event and polling), lockstep answers and
//! resends, shutdown, a failing clock, requests and status hand-offs. The controller, the
//! histogram recorder and the channels are the real ones.

mod mock;

use super::*;
use crate::links::Links;
use crate::ports::WaitMode;
use handeye_config::daemon::DaemonConfig;
use handeye_config::IpcOverrides;
use handeye_contract::ipc::{trigger, Tick};
use handeye_contract::latency::{LoopPeer, LoopSet};
use handeye_control::controller::ControllerParams;
use mock::{frame, Clock, Event, Ports, Ticks, World, MS, SPIN_NS, T0};

const BUILTIN_WEIGHTS: &str = include_str!("../../../config/weights/default.json");

type Mode<'w> = WaitMode<Event<'w>, Ticks<'w>>;
type TestServo<'w> = Servo<'w, Clock<'w>, Ports<'w>, Event<'w>, Ticks<'w>>;

fn config(servo: &str) -> DaemonConfig {
    DaemonConfig::from_toml_str(servo, "t.toml", &IpcOverrides::default()).unwrap()
}

/// A loop on `w` with the built-in network, reporting intervals of an hour (no rotation), and
/// the other ends of its channels.
fn servo<'w>(w: &'w World, cfg: &DaemonConfig, wait: Mode<'w>) -> (TestServo<'w>, Links, LoopPeer) {
    let net = handeye_config::daemon::load_mapping(cfg, BUILTIN_WEIGHTS).unwrap();
    let links = Links::new();
    let (recorder, peer) = LoopRecorder::new(3_600_000 * MS, 0);
    let s = Servo::new(Parts {
        clock: Clock(w),
        ports: Ports(w),
        wait,
        controller: Controller::new(ControllerParams::from(cfg), net),
        side: links.servo_side(),
        recorder,
        stop: &w.stop,
        period_ns: cfg.period_ns,
        rt: RtStatus {
            flags: 3,
            priority: 80,
            cpu: 1,
        },
    });
    (s, links, peer)
}

fn run_cycles(s: &mut TestServo<'_>, n: usize) {
    for _ in 0..n {
        assert!(s.cycle(), "the loop ended early");
    }
}

fn statuses(links: &Links) -> Vec<Status> {
    links.status_rx.try_iter().collect()
}

/// Asserts that histogram `which` of the set holds exactly `want` (value, count), values
/// compared at the histogram's resolution.
fn assert_recorded(set: &LoopSet, which: usize, want: &[(u64, u32)]) {
    let h = &set.hist[which];
    let got: Vec<(u64, u32)> = h
        .iter_recorded()
        .map(|v| (v.value_iterated_to(), v.count_at_value()))
        .collect();
    let same = got.len() == want.len()
        && got
            .iter()
            .zip(want)
            .all(|(g, w)| g.1 == w.1 && h.equivalent(g.0, w.0));
    assert!(same, "histogram {which}: {got:?}, expected {want:?}");
}

#[test]
fn fixed_rate_cycles_start_on_absolute_deadlines_and_stamp_their_commands() {
    let w = World::new();
    let cfg = config("");
    let (mut s, links, _peer) = servo(&w, &cfg, WaitMode::FixedRate);
    assert!(
        links.ready.load(Ordering::SeqCst),
        "set up and marked ready"
    );
    assert_eq!(s.next_deadline(), T0 + MS);
    run_cycles(&mut s, 5);
    assert_eq!(w.send_times(), [MS, 2 * MS, 3 * MS, 4 * MS, 5 * MS]);
    let seqs: Vec<u64> = w.sent.borrow().iter().map(|c| c.seq).collect();
    assert_eq!(seqs, [1, 2, 3, 4, 5]);
    assert_eq!(s.counts().deadline_misses, 0);
    assert_eq!(links.heartbeat.load(Ordering::Relaxed), 5);
    let set = s.loop_set();
    assert_eq!(set.cycles, 5);
    assert_eq!(set.start_ns, T0);
    assert_recorded(set, histogram::WAKEUP, &[(0, 5)]);
    assert_recorded(set, histogram::PERIOD, &[(MS, 4)]);
    // 5 ms / 1 ms: one status snapshot every 5 cycles, with the loop's fields.
    let st = statuses(&links);
    assert_eq!(st.len(), 1);
    assert_eq!((st[0].cycles, st[0].trigger), (5, trigger::FIXED_RATE));
    assert_eq!(
        (st[0].rt_flags, st[0].rt_priority, st[0].rt_cpu),
        (3, 80, 1)
    );
}

#[test]
fn an_overrun_jumps_to_the_next_future_slot_and_counts_the_missed_slots() {
    let mut w = World::new();
    // The third sleep (deadline T0 + 3 ms) wakes 3.5 periods late.
    w.late = vec![(2, 3 * MS + MS / 2)];
    let cfg = config("");
    let (mut s, links, _peer) = servo(&w, &cfg, WaitMode::FixedRate);
    run_cycles(&mut s, 5);
    // Slots 4, 5 and 6 ms are skipped; the schedule goes on at 7 ms, on the original grid.
    assert_eq!(
        w.send_times(),
        [MS, 2 * MS, 6 * MS + MS / 2, 7 * MS, 8 * MS]
    );
    assert_eq!(s.counts().deadline_misses, 3);
    let set = s.loop_set();
    assert_eq!((set.deadline_misses, set.late_wakeups), (3, 1));
    assert_recorded(set, histogram::WAKEUP, &[(0, 4), (3 * MS + MS / 2, 1)]);
    // Periods: 1 ms, then 4.5 ms across the overrun, then 0.5 ms to the next slot, then 1 ms.
    assert_recorded(
        set,
        histogram::PERIOD,
        &[(MS / 2, 1), (MS, 2), (4 * MS + MS / 2, 1)],
    );
    assert_eq!(statuses(&links)[0].deadline_misses, 3);
}

#[test]
fn a_late_wake_up_within_one_period_skips_nothing() {
    let mut w = World::new();
    // The second sleep (deadline 2 ms) wakes 0.6 periods late: the next deadline stays 3 ms.
    w.late = vec![(1, 600_000)];
    let (mut s, _links, _peer) = servo(&w, &config(""), WaitMode::FixedRate);
    run_cycles(&mut s, 4);
    assert_eq!(w.send_times(), [MS, 2 * MS + 600_000, 3 * MS, 4 * MS]);
    assert_eq!(s.counts().deadline_misses, 0);
    let set = s.loop_set();
    assert_eq!((set.deadline_misses, set.late_wakeups), (0, 0));
    assert_recorded(set, histogram::WAKEUP, &[(0, 3), (600_000, 1)]);
    assert_recorded(
        set,
        histogram::PERIOD,
        &[(400_000, 1), (MS, 1), (1_600_000, 1)],
    );
}

/// Frames at 5, 12 and 30 ms, then none: three cycles started by frames, then watchdog cycles
/// one period (20 ms at 50 Hz) after the previous start, and rest once the last frame is stale.
fn frame_script(w: &World) {
    let mut f = w.frames.borrow_mut();
    for (seq, at) in [(1, 5), (2, 12), (3, 30)] {
        f.push_back((T0 + at * MS, frame(seq, T0 + (at - 2) * MS)));
    }
}

fn check_frame_schedule(w: &World, s: &mut TestServo<'_>, links: &Links, code: u32) {
    run_cycles(s, 6);
    assert_eq!(
        w.send_times(),
        [5 * MS, 12 * MS, 30 * MS, 50 * MS, 70 * MS, 90 * MS]
    );
    let seqs: Vec<u64> = w.sent.borrow().iter().map(|c| c.feature_seq).collect();
    assert_eq!(
        seqs,
        [1, 2, 3, 3, 3, 3],
        "the newest frame each command answers"
    );
    let set = s.loop_set();
    assert_eq!((set.frame_cycles, set.cycles), (3, 6));
    // Only the watchdog cycles record a wake-up latency; none was late.
    assert_recorded(set, histogram::WAKEUP, &[(0, 3)]);
    assert_recorded(
        set,
        histogram::PERIOD,
        &[(7 * MS, 1), (18 * MS, 1), (20 * MS, 3)],
    );
    assert_eq!(set.deadline_misses, 0);
    assert_eq!(s.next_deadline(), T0 + 110 * MS);
    // 50 Hz: a snapshot every cycle. At 90 ms the last frame (captured at 28 ms) is 62 ms old,
    // beyond servo.max_feature_age_ms (50): rest.
    let st = statuses(links);
    assert_eq!(st.len(), 6);
    assert!(st.iter().all(|s| s.trigger == code));
    assert_eq!(st[4].rest_reason, rest_reason::NO_TARGET);
    assert_eq!(st[5].rest_reason, rest_reason::FEATURE_STALE);
}

#[test]
fn frame_event_cycles_start_on_frames_and_the_watchdog_runs_when_they_stop() {
    let w = World::new();
    frame_script(&w);
    let cfg = config("[servo]\nrate_hz = 50.0\ntrigger = \"frame\"\nmax_feature_age_ms = 50.0\n");
    let (mut s, links, _peer) = servo(&w, &cfg, WaitMode::FrameEvent(Event(&w)));
    check_frame_schedule(&w, &mut s, &links, trigger::FRAME_EVENT);
    // Each wait is bounded by the watchdog deadline: 20 ms after the previous start.
    assert_eq!(*w.event_waits.borrow(), [20 * MS; 6]);
    assert_eq!(w.spins.get(), 0);
    assert_eq!(s.clock().now_ns(), T0 + 90 * MS);
}

#[test]
fn a_watchdog_cycle_woken_late_counts_the_missed_periods() {
    let mut w = World::new();
    // No frames; the first wait overshoots its deadline (T0 + 20 ms) by 45 ms.
    w.event_late = vec![(0, 45 * MS)];
    let cfg = config("[servo]\nrate_hz = 50.0\ntrigger = \"frame\"\nmax_feature_age_ms = 50.0\n");
    let (mut s, _links, _peer) = servo(&w, &cfg, WaitMode::FrameEvent(Event(&w)));
    run_cycles(&mut s, 2);
    // Two whole periods missed; the watchdog then runs one period after the late start.
    assert_eq!(w.send_times(), [65 * MS, 85 * MS]);
    assert_eq!(s.counts().deadline_misses, 2);
    let set = s.loop_set();
    assert_eq!(
        (set.deadline_misses, set.late_wakeups, set.frame_cycles),
        (2, 1, 0)
    );
    assert_recorded(set, histogram::WAKEUP, &[(0, 1), (45 * MS, 1)]);
}

#[test]
fn frame_poll_spins_until_a_frame_or_the_watchdog_with_the_event_modes_schedule() {
    let w = World::new();
    frame_script(&w);
    let cfg = config(
        "[servo]\nrate_hz = 50.0\ntrigger = \"frame\"\nframe_wait = \"poll\"\nmax_feature_age_ms = 50.0\n",
    );
    let (mut s, links, _peer) = servo(&w, &cfg, WaitMode::FramePoll);
    check_frame_schedule(&w, &mut s, &links, trigger::FRAME_POLL);
    // One turn per mock microsecond from each start to the frame or the deadline.
    assert_eq!(w.spins.get(), 90 * MS / SPIN_NS);
    assert!(w.event_waits.borrow().is_empty());
}

fn tick(step: u64) -> Tick {
    Tick {
        step,
        time_ns: handeye_contract::lockstep::step_time_ns(step, MS),
    }
}

#[test]
fn lockstep_answers_each_tick_on_its_time_and_resends_for_a_repeated_one() {
    let w = World::new();
    {
        let mut t = w.ticks.borrow_mut();
        let f = |seq: u64| Some(frame(seq, tick(seq).time_ns));
        t.push_back((0, tick(1), f(1)));
        t.push_back((0, tick(2), f(2)));
        // The plant missed the answer to step 2 and repeats it; a stale step 1 arrives late.
        t.push_back((0, tick(2), None));
        t.push_back((0, tick(1), None));
        t.push_back((0, tick(3), f(3)));
    }
    let cfg = config("[servo]\ntrigger = \"lockstep\"\n");
    let (mut s, links, _peer) = servo(&w, &cfg, WaitMode::Lockstep(Ticks(&w)));
    links
        .req_tx
        .try_send(ServoRequest::SetTarget([0.0, 0.0, 0.1]))
        .unwrap();
    run_cycles(&mut s, 3);
    {
        let sent = w.sent.borrow();
        let times: Vec<u64> = sent.iter().map(|c| c.send_time_ns).collect();
        let t = |k| tick(k).time_ns;
        assert_eq!(times, [t(1), t(2), t(2), t(3)]);
        // The resend is the answer to step 2, bit for bit.
        assert_eq!(sent[2], sent[1]);
        let seqs: Vec<u64> = sent.iter().map(|c| c.seq).collect();
        assert_eq!(seqs, [1, 2, 2, 3]);
        let frames: Vec<u64> = sent.iter().map(|c| c.feature_seq).collect();
        assert_eq!(frames, [1, 2, 2, 3]);
        assert!(sent.iter().all(|c| c.target_set == 1));
    }
    // No tick comes any more and the stop flag is set (by the script): one rest command, on
    // the last tick's time, and the loop ends.
    assert!(!s.cycle());
    let last = *w.sent.borrow().last().unwrap();
    assert_eq!((last.seq, last.send_time_ns), (4, tick(3).time_ns));
    assert_eq!(
        (last.mode, last.accel),
        (CommandMode::Rest as u32, [0.0; 3])
    );
    assert!(w.snoozes.get() == 0, "every tick was already there");
    // No wall-clock figures on the simulated clock.
    let set = s.loop_set();
    assert_eq!(set.cycles, 4);
    for h in [histogram::WAKEUP, histogram::PERIOD] {
        assert_eq!(set.hist[h].len(), 0);
    }
    let st = statuses(&links);
    let end = st.last().unwrap();
    assert_eq!(
        (end.trigger, end.rest_reason),
        (trigger::LOCKSTEP, rest_reason::SHUTDOWN)
    );
    assert!(s.finish().is_ok());
}

#[test]
fn lockstep_waits_by_snoozing_and_retries_a_status_snapshot_that_found_the_channel_full() {
    let w = World::new();
    {
        let mut t = w.ticks.borrow_mut();
        t.push_back((0, tick(1), None));
        // The plant takes 1 ms (of the mock wall clock) to publish the next tick.
        t.push_back((T0 + MS, tick(2), None));
    }
    // 100 Hz: a snapshot every cycle.
    let cfg = config("[servo]\nrate_hz = 100.0\ntrigger = \"lockstep\"\n");
    let (mut s, links, _peer) = servo(&w, &cfg, WaitMode::Lockstep(Ticks(&w)));
    // The control thread is behind: the status channel is full.
    while links.status_tx.try_send(Status::default()).is_ok() {}
    run_cycles(&mut s, 1);
    assert_eq!(links.status_rx.len(), links.status_rx.capacity().unwrap());
    // Snapshot 1 is pending; the control thread catches up before the loop's next wait, which
    // sends it while it snoozes until tick 2 is there.
    for _ in statuses(&links) {}
    run_cycles(&mut s, 1);
    assert_eq!(w.snoozes.get(), MS / mock::SNOOZE_NS);
    assert_eq!(w.sent.borrow()[1].send_time_ns, tick(2).time_ns);
    let st = statuses(&links);
    assert_eq!(st.iter().map(|s| s.cycles).collect::<Vec<_>>(), [1, 2]);
}

#[test]
fn stop_commands_rest_for_twenty_cycles_then_ends_and_hands_the_last_set_over() {
    let w = World::new();
    let cfg = config("");
    let (mut s, links, peer) = servo(&w, &cfg, WaitMode::FixedRate);
    links
        .req_tx
        .try_send(ServoRequest::SetTarget([0.0, 0.0, 0.1]))
        .unwrap();
    run_cycles(&mut s, 3);
    assert!(w.sent.borrow().iter().all(|c| c.target_set == 1));
    w.stop.store(true, Ordering::Relaxed);
    let mut more = 0;
    while s.cycle() {
        more += 1;
    }
    assert_eq!(more, SHUTDOWN_CYCLES - 1);
    let sent = w.sent.borrow();
    assert_eq!(sent.len(), 3 + SHUTDOWN_CYCLES as usize);
    assert!(sent[3..]
        .iter()
        .all(|c| c.mode == CommandMode::Rest as u32 && c.accel == [0.0; 3]));
    drop(sent);
    let st = statuses(&links);
    assert_eq!(st.len(), SHUTDOWN_CYCLES as usize, "one per shutdown cycle");
    assert!(st.iter().all(|s| s.rest_reason == rest_reason::SHUTDOWN));
    s.finish().unwrap();
    let last = peer.rotor.full.try_recv().unwrap();
    assert_eq!(last.cycles, 23);
    assert_eq!(last.end_ns, T0 + 23 * MS);
}

#[test]
fn a_failing_sleep_rests_the_arm_and_ends_the_loop_with_the_error() {
    let mut w = World::new();
    w.sleep_fails_from = Some(2);
    let (s, _links, _peer) = servo(&w, &config(""), WaitMode::FixedRate);
    let e = s.run().unwrap_err();
    assert_eq!(e.raw_os_error(), Some(libc::EINVAL));
    let sent = w.sent.borrow();
    assert_eq!(sent.len(), 2 + SHUTDOWN_CYCLES as usize);
    assert!(sent[2..].iter().all(|c| c.mode == CommandMode::Rest as u32));
}

#[test]
fn stop_and_collect_requests_apply_between_cycles() {
    let w = World::new();
    {
        let mut f = w.frames.borrow_mut();
        for k in 1..=40u64 {
            f.push_back((T0 + k * MS, frame(k, T0 + k * MS)));
        }
    }
    let (mut s, links, _peer) = servo(&w, &config(""), WaitMode::FixedRate);
    links
        .req_tx
        .try_send(ServoRequest::Collect {
            count: 1_000,
            seed: 7,
        })
        .unwrap();
    run_cycles(&mut s, 20);
    let collect = *w.sent.borrow().last().unwrap();
    assert_eq!(collect.mode, CommandMode::Collect as u32);
    assert!(collect.accel != [0.0; 3]);
    // The training samples go to the control thread.
    let sample = links.sample_rx.try_recv().unwrap();
    assert!(sample.time_ns > T0);
    assert_eq!(s.counts().dropped_samples, 0);
    links.req_tx.try_send(ServoRequest::Stop).unwrap();
    run_cycles(&mut s, 5);
    let last = *w.sent.borrow().last().unwrap();
    assert_eq!(
        (last.mode, last.accel),
        (CommandMode::Rest as u32, [0.0; 3])
    );
    let st = statuses(&links);
    let end = st.last().unwrap();
    assert_eq!((end.cycles, end.rest_reason), (25, rest_reason::STOPPED));
}
