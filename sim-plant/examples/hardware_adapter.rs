//! Template of a plant for a real camera and arm: where a driver plugs into the `sim-plant`
//! library's real-time loop (`docs/plant.md` §10).
//!
//! It is compiled with the workspace (`cargo test`, `cargo clippy --all-targets`), so it cannot
//! fall behind the traits. As shipped, every device call is a stub that returns an error: run
//!
//! ```sh
//! cargo run --release -p sim-plant --example hardware_adapter -- --prefix handeye/
//! ```
//!
//! and it exits 1 with "no camera driver ..." before it opens any port or moves anything.
//!
//! To make a driver: copy this file into your own binary crate (depending on `sim-plant`,
//! `handeye-contract` and `handeye-config`), replace every function marked `DRIVER:` with calls
//! into your camera and arm SDKs, and keep everything else. What you get from the library:
//! - the iceoryx2 ports, the `frame_event` notification and the end-to-end latency reports
//!   ([`sim_plant::run::run_rig`]);
//! - the control cycle on absolute CLOCK_MONOTONIC deadlines (1 kHz here), each cycle stamped
//!   with its deadline;
//! - the command watchdog (`docs/plant.md` §5): [`ArmSide::cycle`] feeds every command to the
//!   arm's [`Watchdog`] and hands [`ArmSide::apply`] only its verdict, an acceleration or "brake";
//! - a reference model of the arm's limits and braking ([`sim_plant::arm::Arm`]) that turns the
//!   verdict into velocity and position set-points;
//! - [`ArmSide::rest`] called once whenever the loop ends, on a signal or on any error.
//!
//! Units everywhere: metres, seconds, m/s, m/s², in the arm's base frame; time stamps in ns on
//! CLOCK_MONOTONIC; image features in normalised units (focal length 1).

use anyhow::{Context, Result};
use clap::Parser;
use handeye_config::{Check, RawIpc};
use handeye_contract::ipc::{hand_valid, FeatureSample, GroundTruth, HandState};
use handeye_contract::shutdown;
use handeye_contract::vec3::V3;
use sim_plant::arm::{Arm, ArmLimits};
use sim_plant::hardware::{feature_sample, ArmSide, CameraSide, HardwareError, Rig};
use sim_plant::run::{run_rig, LoopParams};
use sim_plant::watchdog::Watchdog;
use std::process::ExitCode;

/// Control-cycle rate of the loop, Hz: the rate at which the newest command is applied.
const CONTROL_RATE_HZ: f64 = 1000.0;

/// The plant's command timeout, ns (`docs/plant.md` §5: 50 ms; it must exceed the frame interval
/// when the daemon is frame-triggered).
const COMMAND_TIMEOUT_NS: u64 = 50_000_000;

/// Template of a plant for a real camera and arm (every device call is a stub).
#[derive(Debug, Parser)]
#[command(name = "hardware-adapter", about)]
struct Args {
    /// Service-name prefix (as `sim-plant --prefix`).
    #[arg(long, value_name = "PREFIX", env = "HANDEYE_PREFIX")]
    prefix: Option<String>,
    /// iceoryx2 root directory (as `sim-plant --iox-root`).
    #[arg(long = "iox-root", value_name = "DIR", env = "HANDEYE_IOX_ROOT")]
    iox_root: Option<String>,
}

// ---------------------------------------------------------------------------------------------
// The camera side.
// ---------------------------------------------------------------------------------------------

/// Nominal pinhole values from the lens and sensor datasheets. Not a calibration: an error of
/// tens of percent only rescales the daemon's thresholds (`docs/plant.md` §3). Use the same
/// values for collecting samples and for tracking.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Nominal {
    /// Focal length, pixels.
    f_px: f64,
    /// Image centre, pixels.
    cu: f64,
    /// Image centre, pixels.
    cv: f64,
}

/// What the camera and the image processing deliver for one exposure, before conversion.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RawFrame {
    /// Exposure instant on the camera's own clock, ns (the mid-exposure time stamp of the
    /// device, or of the hardware trigger).
    exposure_device_ns: u64,
    /// The feature point (u, v) and the object's apparent size, pixels; None when the object
    /// was not found in this frame (lost, out of view, too near).
    measurement: Option<(f64, f64, f64)>,
}

/// DRIVER: the device side of [`CameraDriver::open`]; returns CLOCK_MONOTONIC − device clock,
/// ns (0 with a trigger stamped on CLOCK_MONOTONIC).
fn start_camera() -> Result<i128, HardwareError> {
    Err(HardwareError::Missing(
        "no camera driver: this is the adapter template (sim-plant/examples/\
         hardware_adapter.rs); implement start_camera and CameraDriver::acquire for your camera. \
         Nothing was moved",
    ))
}

/// The camera driver.
struct CameraDriver {
    nominal: Nominal,
    /// CLOCK_MONOTONIC − device clock, ns, from the driver's clock synchronisation.
    offset_ns: i128,
    /// The last `seq` assigned (0: none yet).
    seq: u64,
    /// Capture time of the last frame, to refuse stamps that do not increase.
    last_capture_ns: u64,
}

impl CameraDriver {
    /// Opens the camera. DRIVER ([`start_camera`]): open the camera, start acquisition with a fixed exposure and a fixed frame rate
    /// (25 Hz or more, regular intervals: `docs/plant.md` §4), start the image processing that
    /// finds the feature point and the object's size, and measure `offset_ns` between the
    /// device clock and CLOCK_MONOTONIC (or use a hardware trigger stamped on CLOCK_MONOTONIC).
    /// Acquisition must run on its own thread and hand frames over through a preallocated
    /// queue, so that [`CameraDriver::acquire`] never blocks.
    fn open(nominal: Nominal) -> Result<Self, HardwareError> {
        let offset_ns = start_camera()?;
        Ok(Self::new(nominal, offset_ns))
    }

    fn new(nominal: Nominal, offset_ns: i128) -> Self {
        Self {
            nominal,
            offset_ns,
            seq: 0,
            last_capture_ns: 0,
        }
    }

    /// DRIVER: the next processed frame from the acquisition thread's queue, or None when none
    /// is waiting. Never wait for one. Return every frame the camera captured, including those
    /// in which the object was not found (`measurement: None`).
    fn acquire(&mut self) -> Result<Option<RawFrame>, HardwareError> {
        Err(HardwareError::Missing(
            "CameraDriver::acquire is a stub of the adapter template",
        ))
    }

    /// The exposure instant on CLOCK_MONOTONIC.
    fn to_monotonic(&self, device_ns: u64) -> u64 {
        (i128::from(device_ns) + self.offset_ns).clamp(0, i128::from(u64::MAX)) as u64
    }

    /// Pixels to normalised image units: x = (u − c_u)/f, y = (v − c_v)/f, z = size/f.
    fn normalise(&self, (u, v, size): (f64, f64, f64)) -> V3 {
        let n = self.nominal;
        [(u - n.cu) / n.f_px, (v - n.cv) / n.f_px, size / n.f_px]
    }
}

impl CameraSide for CameraDriver {
    fn next_frame(&mut self) -> Result<Option<FeatureSample>, HardwareError> {
        let Some(raw) = self.acquire()? else {
            return Ok(None);
        };
        let capture_time_ns = self.to_monotonic(raw.exposure_device_ns);
        if capture_time_ns <= self.last_capture_ns {
            // The daemon would refuse the frame; a clock that runs backwards is a fault.
            return Err(HardwareError::Fault(
                "camera capture time stamps do not increase",
            ));
        }
        self.last_capture_ns = capture_time_ns;
        // seq from 1, +1 for every captured frame, valid or not.
        self.seq += 1;
        let feature = raw.measurement.map(|m| self.normalise(m));
        Ok(Some(feature_sample(self.seq, capture_time_ns, feature)))
    }

    fn frames_captured(&self) -> u64 {
        self.seq
    }

    // DRIVER: override `frames_dropped` if the acquisition queue can overflow.
}

// ---------------------------------------------------------------------------------------------
// The arm side.
// ---------------------------------------------------------------------------------------------

/// DRIVER: the device side of [`ArmDriver::open`]; returns the measured hand position, m, base
/// frame.
fn connect_arm() -> Result<V3, HardwareError> {
    Err(HardwareError::Missing(
        "no arm driver: this is the adapter template (sim-plant/examples/hardware_adapter.rs); \
         implement connect_arm, ArmDriver::send_velocity and ArmDriver::hold for your arm. \
         Nothing was moved",
    ))
}

/// The arm driver: a velocity-controlled translating hand (a 6-DOF arm with the tool
/// orientation held fixed, driven in Cartesian velocity).
struct ArmDriver {
    watchdog: Watchdog,
    /// Reference model: integrates the watchdog's verdict within the arm's own limits, brakes at
    /// `max_accel` without one, and keeps the hand in the workspace. Its velocity is the
    /// set-point sent each cycle.
    reference: Arm,
    /// Instant of the previous cycle, ns (0: none yet).
    last_ns: u64,
    period_s: f64,
    /// The last `HandState::seq` published.
    hand_seq: u64,
}

impl ArmDriver {
    /// Connects to the arm. DRIVER ([`connect_arm`]): connect to the arm controller, switch it to Cartesian velocity control with the
    /// tool orientation locked, and set **its own** set-point timeout (a few control periods) so
    /// that the arm stops by itself if this process dies or stalls: the watchdog here cannot act
    /// then. Read the measured hand position as the reference's start.
    fn open(limits: ArmLimits) -> Result<Self, HardwareError> {
        let measured_start = connect_arm()?;
        Ok(Self::new(limits, measured_start))
    }

    fn new(limits: ArmLimits, measured_start: V3) -> Self {
        Self {
            watchdog: Watchdog::new(COMMAND_TIMEOUT_NS),
            reference: Arm {
                p: measured_start,
                v: [0.0; 3],
                limits,
            },
            last_ns: 0,
            period_s: 1.0 / CONTROL_RATE_HZ,
            hand_seq: 0,
        }
    }

    /// DRIVER: send the Cartesian velocity set-point `v` (m/s, base frame) to the arm controller
    /// without blocking (a non-blocking write, or a preallocated queue to a driver thread).
    /// Return an error if the controller reports a fault or the link is down: the loop then
    /// stops and calls `rest`.
    fn send_velocity(&mut self, _v: V3) -> Result<(), HardwareError> {
        Err(HardwareError::Missing(
            "ArmDriver::send_velocity is a stub of the adapter template",
        ))
    }

    /// DRIVER: the newest state the arm controller has reported since the last call, or None:
    /// `(t_ns, pos, vel)`, the hand position (m) and velocity (m/s) in the base frame as the
    /// controller measured them (encoders and forward kinematics), and the CLOCK_MONOTONIC
    /// instant of that measurement (convert the controller's own stamp; never the time it was
    /// read here). Never block: read what a driver thread left in a preallocated slot. Returning
    /// None (the stub) publishes no hand state, and the daemon dead-reckons; publishing it is
    /// what keeps an arm that does not follow the commands exactly in its collect box
    /// (`docs/plant.md` §5, `docs/ipc.md` §4.6).
    fn read_state(&mut self) -> Option<(u64, V3, V3)> {
        None
    }

    /// DRIVER: stop the hand and hold it: a zero velocity set-point ramped at no less than the
    /// daemon's `limits.max_accel` (2 m/s²), or the controller's own controlled stop; then
    /// engage the brakes if the arm has them. Must work after any error, including a failed
    /// `send_velocity`; block at most a few hundred milliseconds.
    fn hold(&mut self) -> Result<(), HardwareError> {
        Err(HardwareError::Missing(
            "ArmDriver::hold is a stub of the adapter template: make sure the arm is stopped",
        ))
    }
}

impl ArmSide for ArmDriver {
    fn watchdog(&self) -> &Watchdog {
        &self.watchdog
    }

    fn watchdog_mut(&mut self) -> &mut Watchdog {
        &mut self.watchdog
    }

    /// `accel` is the watchdog's verdict: a fresh, finite Track or Collect acceleration, or None
    /// to brake. The reference model applies the arm's own limits (acceleration and speed norms,
    /// workspace box) and brakes at `max_accel` along the current motion, never coasting.
    fn apply(
        &mut self,
        now_ns: u64,
        accel: Option<V3>,
    ) -> Result<Option<GroundTruth>, HardwareError> {
        // The time since the previous cycle (one period after a late wake-up skipped slots).
        let dt = if self.last_ns == 0 {
            self.period_s
        } else {
            (now_ns.saturating_sub(self.last_ns) as f64 * 1e-9).min(10.0 * self.period_s)
        };
        self.last_ns = now_ns;
        // DRIVER: with a position sensor, set `self.reference.p` to the measured hand position
        // here (keep `v`), so that the workspace limits act on the real hand.
        self.reference.step(dt, accel);
        self.send_velocity(self.reference.v)?;
        // Ground truth only from measurements; the object's position is not measured here, so
        // none is published (`docs/plant.md` §3). Never invent values.
        Ok(None)
    }

    fn rest(&mut self) -> Result<(), HardwareError> {
        self.hold()
    }

    /// The hand state for `hand_state` (contract 6), from [`ArmDriver::read_state`].
    fn hand_state(&mut self, _now_ns: u64) -> Option<HandState> {
        let (t, pos, vel) = self.read_state()?;
        self.hand_seq += 1;
        Some(HandState {
            seq: self.hand_seq,
            vel_time_ns: t,
            pos_time_ns: t,
            vel,
            pos,
            valid: hand_valid::VELOCITY | hand_valid::POSITION,
            reserved: 0,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// The process.
// ---------------------------------------------------------------------------------------------

fn real_main(args: Args) -> Result<()> {
    let mut raw = RawIpc::default();
    if let Some(p) = args.prefix {
        raw.service_prefix = p;
    }
    if let Some(r) = args.iox_root {
        raw.iceoryx2_root = r;
    }
    let settings = raw.validate(&Check::new("<command line>"))?;
    shutdown::install().context("installing signal handlers")?;

    // DRIVER: your lens and sensor, and your arm's limits: acceleration ≥ the daemon's
    // `limits.max_accel` (2 m/s²) and `collect.max_accel`, speed ≥ `limits.max_speed` (0.2 m/s)
    // and `collect.max_speed` (0.25 m/s), a workspace holding the ±0.2 m collect box around the
    // start pose with margin (`docs/plant.md` §5, §6). Or lower the daemon's limits to the arm's.
    let nominal = Nominal {
        f_px: 500.0,
        cu: 320.0,
        cv: 240.0,
    };
    let limits = ArmLimits {
        max_accel: 3.0,
        max_speed: 0.5,
        workspace_min: [-0.5; 3],
        workspace_max: [0.5; 3],
    };
    // The camera first: if the arm then fails to open, nothing has moved.
    let camera = CameraDriver::open(nominal).context("opening the camera")?;
    let arm = ArmDriver::open(limits).context("opening the arm")?;
    let mut rig = Rig { camera, arm };

    let params = LoopParams {
        period_ns: (1e9 / CONTROL_RATE_HZ).round() as u64,
        // A real rig does not catch up missed cycles: it applies the newest command once.
        max_catch_up: 0,
        duration_ns: None,
        answer_probe_ns: None,
    };
    let stats = run_rig(
        &mut rig,
        &settings,
        "hardware-adapter",
        &params,
        shutdown::flag(),
        || {
            eprintln!(
                "hardware-adapter: serving on prefix {} at {CONTROL_RATE_HZ} Hz control",
                settings.service_prefix
            )
        },
    )?;
    eprintln!(
        "hardware-adapter: stopped after {} cycles, {} frames, {} deadline misses, {} malformed \
         commands",
        stats.steps, stats.frames, stats.deadline_misses, stats.rejected_commands
    );
    Ok(())
}

fn main() -> ExitCode {
    match real_main(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hardware-adapter: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handeye_contract::ipc::{validity, Command, CommandMode};

    const NOMINAL: Nominal = Nominal {
        f_px: 500.0,
        cu: 320.0,
        cv: 240.0,
    };

    fn limits() -> ArmLimits {
        ArmLimits {
            max_accel: 3.0,
            max_speed: 0.5,
            workspace_min: [-0.5; 3],
            workspace_max: [0.5; 3],
        }
    }

    #[test]
    fn the_stubs_fail_plainly_before_anything_moves() {
        let e = CameraDriver::open(NOMINAL).err().unwrap().to_string();
        assert!(
            e.contains("no camera driver") && e.contains("Nothing was moved"),
            "{e}"
        );
        let e = ArmDriver::open(limits()).err().unwrap().to_string();
        assert!(e.contains("no arm driver"), "{e}");
        let mut rig = Rig {
            camera: CameraDriver::new(NOMINAL, 0),
            arm: ArmDriver::new(limits(), [0.0; 3]),
        };
        assert!(rig.next_frame().is_err());
        assert!(rig.rest().is_err());
    }

    #[test]
    fn the_arm_sees_only_the_watchdog_verdict() {
        let mut arm = ArmDriver::new(limits(), [0.0; 3]);
        let cmd = Command {
            seq: 1,
            accel: [1.0, 0.0, 0.0],
            mode: CommandMode::Track as u32,
            ..Default::default()
        };
        // The stubbed send fails, after the reference has integrated the fresh command.
        assert!(arm.cycle(1_000_000, Some(&cmd)).is_err());
        assert_eq!(arm.watchdog.last_applied_seq(), 1);
        assert!(
            (arm.reference.v[0] - 1e-3).abs() < 1e-12,
            "{:?}",
            arm.reference.v
        );
        // 60 ms later, without a new command: stale, so the reference brakes.
        assert!(arm.cycle(61_000_000, None).is_err());
        assert_eq!(arm.reference.v, [0.0; 3]);
        // The stub reads no arm state: no hand state is published (the daemon dead-reckons).
        assert_eq!(arm.hand_state(61_000_000), None);
    }

    #[test]
    fn frames_are_converted_to_the_contract() {
        let cam = CameraDriver::new(NOMINAL, 1_000);
        assert_eq!(cam.to_monotonic(5), 1_005);
        assert_eq!(cam.normalise((570.0, 190.0, 50.0)), [0.5, -0.1, 0.1]);
        let s = feature_sample(1, 1_005, None);
        assert_eq!((s.valid, s.feature), (validity::INVALID, [0.0; 3]));
    }
}
