//! Can this daemon config track that camera? The freshness rule, the estimator's prediction
//! uncertainty between frames, the frame trigger and the noise setting, checked against a
//! camera known in advance: stated in the daemon's config (`features.camera_rate_hz`,
//! `features.camera_latency_ms`), or a scenario's simulated camera (`[plant.camera]`).
//!
//! Used by `handeyed --check` and at start (a stated camera the daemon cannot serve is refused
//! there, see [`super::RawDaemonConfig::validate`]) and by `handeyectl scenario check`. The rules
//! follow the loop's own (`docs/method.md` §3a, "Freshness"): a frame is first seen up to one
//! servo period after it was published; the newest frame may be latency + interval +
//! `estimator.max_dropout_ms` old (measured values), capped by `servo.max_feature_age_ms`, which
//! is also the limit before the camera is measured; the loop also rests once the predicted
//! feature's standard deviation exceeds `estimator.max_uncertainty`, which is computed here by
//! running the daemon's own filter on the camera's frame times.

use super::{DaemonConfig, Trigger};
use crate::plant::{CameraConfig, FeatureUnits};
use handeye_control::estimator::FeatureFilter;

/// A camera as known before the run.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSpec {
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Capture-to-publish delay, ms.
    pub latency_ms: f64,
    /// Largest extra latency, ms (0 when unknown or fixed).
    pub latency_jitter_ms: f64,
    /// Largest shift of a frame from its nominal time, ms.
    pub frame_jitter_ms: f64,
    /// Measurement noise (standard deviation) of x, y and z, normalised image units, including
    /// quantisation; None when unknown.
    pub noise: Option<f64>,
    /// The units the camera publishes in; None when unknown.
    pub units: Option<FeatureUnits>,
    /// Focal length, pixels (what `features.unit_scale` should be for pixel features).
    pub focal_px: f64,
    /// Longest run of consecutive lost frames (random bursts), 0 if none.
    pub longest_burst_frames: u64,
    /// Longest timed dropout, ms (0 if none).
    pub longest_dropout_ms: f64,
    /// How its keys are spelled in messages.
    pub keys: CameraKeys,
}

/// The keys that state a camera, for messages.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraKeys {
    /// The rate key.
    pub rate: String,
    /// The latency key.
    pub latency: String,
    /// The noise key (empty when the noise is not stated).
    pub noise: String,
    /// Prefix of the daemon's keys (`""` for a daemon config file, `"daemon."` in a scenario).
    pub daemon: String,
}

impl CameraSpec {
    /// The camera stated by a daemon config's `features.camera_rate_hz` and
    /// `features.camera_latency_ms` (noise and units not stated).
    pub fn stated(rate_hz: f64, latency_ms: f64) -> Self {
        Self {
            rate_hz,
            latency_ms,
            latency_jitter_ms: 0.0,
            frame_jitter_ms: 0.0,
            noise: None,
            units: None,
            focal_px: 0.0,
            longest_burst_frames: 0,
            longest_dropout_ms: 0.0,
            keys: CameraKeys {
                rate: "features.camera_rate_hz".into(),
                latency: "features.camera_latency_ms".into(),
                noise: String::new(),
                daemon: String::new(),
            },
        }
    }

    /// A scenario's simulated camera (`[plant.camera]`), beside its `[daemon]`.
    pub fn from_plant(c: &CameraConfig) -> Self {
        let quantisation = if c.quantise {
            // A uniform rounding error of one pixel: 1/√12 px.
            1.0 / (12f64.sqrt() * c.focal_px)
        } else {
            0.0
        };
        Self {
            rate_hz: c.rate_hz,
            latency_ms: c.latency_ms,
            latency_jitter_ms: c.latency_jitter_ms,
            frame_jitter_ms: c.frame_jitter_ms,
            noise: Some(c.noise_std.hypot(quantisation)),
            units: Some(c.units),
            focal_px: c.focal_px,
            longest_burst_frames: if c.burst_probability > 0.0 {
                c.burst_max_frames
            } else if c.drop_probability > 0.0 {
                1
            } else {
                0
            },
            longest_dropout_ms: c.dropouts.iter().map(|d| d[1] * 1e3).fold(0.0, f64::max),
            keys: CameraKeys {
                rate: "plant.camera.rate_hz".into(),
                latency: "plant.camera.latency_ms".into(),
                noise: "plant.camera.noise_std".into(),
                daemon: "daemon.".into(),
            },
        }
    }
}

/// How bad a finding is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// The loop would not track this camera at all, or rest between frames.
    CannotTrack,
    /// It tracks, but worse than it could, or rests at times the user may not expect.
    Advice,
}

/// One finding: what is wrong, with the keys involved and what to change.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraWarning {
    /// How bad.
    pub severity: Severity,
    /// The message (names the keys and says what to change).
    pub text: String,
}

impl std::fmt::Display for CameraWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = match self.severity {
            Severity::CannotTrack => "cannot track",
            Severity::Advice => "warning",
        };
        write!(f, "{what}: {}", self.text)
    }
}

fn ms(x: f64) -> String {
    if x >= 10.0 {
        format!("{x:.0} ms")
    } else {
        format!("{x:.1} ms")
    }
}

/// The predicted feature's standard deviation (feature units) `age_s` after the newest frame,
/// once the filter has settled on frames `interval_s` apart: the daemon's own filter, run on
/// the frame times alone (the covariance does not depend on what the frames measured), at the
/// largest process noise it may adapt to.
pub fn predicted_sigma(cfg: &DaemonConfig, interval_s: f64, age_s: f64) -> f64 {
    let mut p = cfg.estimator.filter;
    p.input_capacity = 64;
    // The worst case the filter may be in: its largest process noise (the adaptation's
    // ceiling when it adapts), and the noise as configured (a still scene would measure less).
    if p.adapt_process_noise {
        p.process_noise = p.process_noise.max(p.max_process_noise);
        p.adapt_process_noise = false;
    }
    p.adapt_noise = false;
    let mut f = FeatureFilter::new(p);
    let step = (interval_s * 1e9).round().max(1.0) as u64;
    // Ten seconds of frames, at least 50, at most 20000: the covariance has settled by then.
    let frames = ((10.0 / interval_s).ceil() as u64).clamp(50, 20_000);
    let z = [0.0, 0.0, 0.1 * cfg.unit_scale];
    for k in 1..=frames {
        f.update(k * step, z);
    }
    f.predict(frames * step + (age_s * 1e9) as u64).sigma
}

impl DaemonConfig {
    /// What keeps this config from tracking `cam` well, worst first; empty when nothing does.
    pub fn camera_warnings(&self, cam: &CameraSpec) -> Vec<CameraWarning> {
        let mut out = Vec::new();
        let k = &cam.keys;
        let d = &k.daemon;
        let mut say = |severity, text: String| out.push(CameraWarning { severity, text });
        let interval = 1e3 / cam.rate_hz;
        let period = self.period_s() * 1e3;
        let cap = self.max_feature_age_ns as f64 / 1e6;
        let dropout = self.estimator.max_dropout_ns as f64 / 1e6;
        // A frame is first seen up to one servo period after it is published (fixed rate), or
        // at once (frame trigger, lockstep).
        let wait = match self.trigger {
            Trigger::FixedRate => period,
            _ => 0.0,
        };
        let latest = cam.latency_ms + cam.latency_jitter_ms + wait;
        let gap = interval + 2.0 * cam.frame_jitter_ms;
        let camera = format!(
            "a {} Hz camera ({}) with {} latency ({})",
            cam.rate_hz,
            k.rate,
            ms(cam.latency_ms),
            k.latency
        );
        // 1. Every frame older than the cap when first seen: rejected as `old`, never measured.
        if latest > cap {
            say(
                Severity::CannotTrack,
                format!(
                    "{camera}: a frame is up to {} old when the loop first sees it, above \
                     {d}servo.max_feature_age_ms = {}: every frame would be rejected as old and \
                     the arm would never move. Raise {d}servo.max_feature_age_ms above {}.",
                    ms(latest),
                    ms(cap),
                    ms(latest + gap)
                ),
            );
        } else if latest + gap > cap {
            // 2. The cap shorter than latency + interval: stale before the next frame.
            say(
                Severity::CannotTrack,
                format!(
                    "{camera}: just before the next frame is seen the newest one is up to {} \
                     old, above the freshness limit ({d}servo.max_feature_age_ms = {} caps \
                     latency + interval + {d}estimator.max_dropout_ms = {}): the arm would rest \
                     between frames. Raise {d}servo.max_feature_age_ms above {}.",
                    ms(latest + gap),
                    ms(cap),
                    ms(cam.latency_ms + interval + dropout),
                    ms(latest + gap)
                ),
            );
        } else if latest + gap > (cam.latency_ms + interval + dropout).min(cap) {
            // 3. Jitter beyond the allowed dropout: occasional rests.
            say(
                Severity::Advice,
                format!(
                    "{camera}: with its jitter and the servo period a frame's successor can \
                     arrive {} after it, beyond latency + interval + \
                     {d}estimator.max_dropout_ms = {}: the loop would rest at times. Raise \
                     {d}estimator.max_dropout_ms to at least {}.",
                    ms(latest + gap),
                    ms(cam.latency_ms + interval + dropout),
                    ms(latest + gap - cam.latency_ms - interval + 1.0)
                ),
            );
        }
        // 4. The prediction's uncertainty between two frames.
        let sigma = predicted_sigma(self, interval * 1e-3, (latest + gap) * 1e-3);
        if sigma > self.estimator.max_uncertainty {
            let s = self.unit_scale;
            say(
                Severity::CannotTrack,
                format!(
                    "{camera}: the estimator's predicted feature has a standard deviation of \
                     {:.2e} (normalised) {} after a frame, above {d}estimator.max_uncertainty = \
                     {:.2e}: the arm would rest (prediction-uncertain) between frames. Raise \
                     {d}estimator.max_uncertainty above {:.2e}, or lower \
                     {d}estimator.process_noise.",
                    sigma / s,
                    ms(latest + gap),
                    self.estimator.max_uncertainty / s,
                    2.0 * sigma / s
                ),
            );
        }
        // 5. The frame trigger: the watchdog period should be longer than the frame interval.
        if matches!(self.trigger, Trigger::FrameEvent | Trigger::FramePoll)
            && 1.0 / self.period_s() > cam.rate_hz
        {
            say(
                Severity::Advice,
                format!(
                    "{d}servo.trigger = \"frame\" with {d}servo.rate_hz = {} above the frame rate \
                     of {camera}: the camera cannot feed that rate, so the watchdog, not the frames, \
                     starts most cycles. Set {d}servo.rate_hz below the camera's rate (e.g. {}), \
                     or use servo.trigger = \"fixed-rate\".",
                    1.0 / self.period_s(),
                    (cam.rate_hz / 2.0).floor().max(1.0)
                ),
            );
        }
        // 6. Noise (not when the estimator measures it itself).
        if let Some(noise) = cam.noise.filter(|_| !self.estimator.filter.adapt_noise) {
            let s = self.unit_scale;
            let (xy, z) = (
                self.estimator.filter.noise[0] / s,
                self.estimator.filter.noise[2] / s,
            );
            if noise > 0.0 && xy.min(z) * 10.0 < noise {
                say(
                    Severity::Advice,
                    format!(
                        "the camera's noise ({} = {noise:.3e} normalised) is {:.0} times the \
                         estimator's ({d}estimator.noise_xy = {xy:.1e}, noise_z = {z:.1e}): the \
                         filter would follow the noise and the commands chatter. Set \
                         {d}estimator.noise_xy and noise_z to {noise:.3e} (`handeyectl noise` \
                         measures a real camera).",
                        k.noise,
                        noise / xy.min(z)
                    ),
                );
            } else if xy.max(z) > 10.0 * noise.max(1e-6) {
                say(
                    Severity::Advice,
                    format!(
                        "{d}estimator.noise_xy = {xy:.1e} / noise_z = {z:.1e} is more than ten \
                         times the camera's noise ({} = {noise:.1e}): the filter smooths for \
                         noise that is not there and lags a moving object. Set them to the \
                         camera's noise (1e-7 for an ideal camera).",
                        k.noise
                    ),
                );
            }
        }
        // 7. Units.
        match cam.units {
            Some(FeatureUnits::Pixels) => {
                let ratio = self.unit_scale / cam.focal_px;
                if !(0.5..=2.0).contains(&ratio) {
                    say(
                        Severity::Advice,
                        format!(
                            "the camera publishes pixels at a focal length of {} px, but \
                             {d}features.unit_scale = {}: every feature-unit setting is off by \
                             {ratio:.3}×. Set {d}features.unit_scale = {}.",
                            cam.focal_px, self.unit_scale, cam.focal_px
                        ),
                    );
                }
            }
            Some(FeatureUnits::Normalised) if self.unit_scale != 1.0 => say(
                Severity::Advice,
                format!(
                    "the camera publishes normalised features, but {d}features.unit_scale = {}: \
                     set it to 1.",
                    self.unit_scale
                ),
            ),
            _ => {}
        }
        // 8. Dropouts the loop will rest through (by design, but say so).
        let lost = (cam.longest_burst_frames as f64 * interval).max(cam.longest_dropout_ms);
        if lost > dropout {
            say(
                Severity::Advice,
                format!(
                    "the camera loses up to {} of frames at once, longer than \
                     {d}estimator.max_dropout_ms = {}: the arm rests (feature-stale) through \
                     those; raise {d}estimator.max_dropout_ms to bridge them on the prediction.",
                    ms(lost),
                    ms(dropout)
                ),
            );
        }
        out.sort_by_key(|w| w.severity != Severity::CannotTrack);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::IpcOverrides;

    fn cfg(text: &str) -> DaemonConfig {
        DaemonConfig::from_toml_str(text, "d.toml", &IpcOverrides::default()).unwrap()
    }

    fn cam(rate_hz: f64, latency_ms: f64) -> CameraSpec {
        CameraSpec::stated(rate_hz, latency_ms)
    }

    fn texts(w: &[CameraWarning]) -> String {
        w.iter().map(|w| format!("{w}\n")).collect()
    }

    /// The issue's cameras (15, 30, 60 Hz up to 100 ms, 50 Hz 15 ms) track with the defaults.
    #[test]
    fn the_issues_cameras_pass_the_defaults() {
        let d = cfg("");
        for (rate, lat) in [(15.0, 100.0), (30.0, 40.0), (60.0, 100.0), (50.0, 15.0)] {
            let w = d.camera_warnings(&cam(rate, lat));
            assert!(w.is_empty(), "{rate} Hz {lat} ms: {}", texts(&w));
        }
    }

    #[test]
    fn a_late_camera_beyond_the_age_cap_cannot_track() {
        // Issue 11's symptom, the 30 Hz / 30 ms camera that never moved the arm, with the old
        // 25 ms limit.
        let w = cfg("[servo]\nmax_feature_age_ms = 25.0\n").camera_warnings(&cam(30.0, 30.0));
        assert_eq!(w[0].severity, Severity::CannotTrack, "{}", texts(&w));
        assert!(
            w[0].text.contains("rejected as old")
                && w[0].text.contains("servo.max_feature_age_ms")
                && w[0].text.contains("features.camera_rate_hz"),
            "{}",
            w[0]
        );
        // Latency below the cap, but latency + interval above it: rests between frames.
        let w = cfg("[servo]\nmax_feature_age_ms = 50.0\n").camera_warnings(&cam(30.0, 30.0));
        assert_eq!(w[0].severity, Severity::CannotTrack, "{}", texts(&w));
        assert!(w[0].text.contains("rest between frames"), "{}", w[0]);
        assert!(w[0]
            .text
            .contains("Raise servo.max_feature_age_ms above 64 ms"));
    }

    #[test]
    fn jitter_beyond_the_allowed_dropout_is_advice() {
        let mut c = cam(30.0, 30.0);
        c.latency_jitter_ms = 10.0;
        let w = cfg("[estimator]\nmax_dropout_ms = 5.0\n").camera_warnings(&c);
        assert_eq!(w.len(), 1, "{}", texts(&w));
        assert_eq!(w[0].severity, Severity::Advice);
        assert!(w[0].text.contains("estimator.max_dropout_ms"), "{}", w[0]);
        assert!(cfg("").camera_warnings(&c).is_empty());
    }

    #[test]
    fn an_uncertain_prediction_between_slow_frames_cannot_track() {
        // A large process noise lets the prediction spread fast: at 15 Hz it passes the limit
        // before the next frame. The default process noise (and its ceiling) does not.
        let noisy = cfg("[estimator]\nprocess_noise = 1e5\n");
        let w = noisy.camera_warnings(&cam(15.0, 100.0));
        assert!(
            w.iter().any(|w| w.severity == Severity::CannotTrack
                && w.text.contains("estimator.max_uncertainty")),
            "{}",
            texts(&w)
        );
        let d = cfg("");
        // At the adaptation's ceiling (max_process_noise), 200 ms after a frame: within half
        // the limit.
        let sigma = predicted_sigma(&d, 1.0 / 15.0, 0.2);
        assert!(sigma < d.estimator.max_uncertainty / 2.0, "{sigma}");
        // The spread grows with the age of the newest frame.
        assert!(predicted_sigma(&d, 1.0 / 15.0, 0.4) > sigma);
    }

    #[test]
    fn a_frame_trigger_faster_than_the_camera_is_advice() {
        let w = cfg("[servo]\ntrigger = \"frame\"\nrate_hz = 100.0\n")
            .camera_warnings(&cam(30.0, 10.0));
        assert_eq!(w.len(), 1, "{}", texts(&w));
        assert!(
            w[0].text.contains("servo.rate_hz = 100") && w[0].text.contains("(e.g. 15)"),
            "{}",
            w[0]
        );
        assert!(cfg("[servo]\ntrigger = \"frame\"\nrate_hz = 20.0\n")
            .camera_warnings(&cam(30.0, 10.0))
            .is_empty());
    }

    fn plant(text: &str) -> CameraSpec {
        let p = crate::plant::PlantConfig::from_toml_str(text, "p.toml", &IpcOverrides::default())
            .unwrap();
        CameraSpec::from_plant(&p.camera)
    }

    #[test]
    fn a_noise_setting_far_below_the_cameras_is_advice() {
        let c = plant("[camera]\nrate_hz = 50.0\nlatency_ms = 15.0\nnoise_std = 6.25e-4\n");
        assert_eq!(c.keys.rate, "plant.camera.rate_hz");
        // The default measures the noise itself: nothing to advise.
        assert!(cfg("").camera_warnings(&c).is_empty());
        let w = cfg("[estimator]\nadapt_noise = false\n").camera_warnings(&c);
        assert_eq!(w.len(), 1, "{}", texts(&w));
        assert!(
            w[0].text.contains("daemon.estimator.noise_xy")
                && w[0].text.contains("plant.camera.noise_std")
                && w[0]
                    .text
                    .contains("Set daemon.estimator.noise_xy and noise_z to 6.250e-4"),
            "{}",
            w[0]
        );
        let ok = cfg("[estimator]\nadapt_noise = false\nnoise_xy = 6.25e-4\nnoise_z = 6.25e-4\n");
        assert!(ok.camera_warnings(&c).is_empty());
        // Far above an ideal camera's noise: also advice.
        let w = ok.camera_warnings(&plant(""));
        assert_eq!(w.len(), 1, "{}", texts(&w));
        assert!(w[0].text.contains("more than ten"), "{}", w[0]);
        // Quantisation counts as noise: 1/√12 px.
        let q = plant("[camera]\nquantise = true\nfocal_px = 800.0\n");
        assert!((q.noise.unwrap() - 1.0 / (12f64.sqrt() * 800.0)).abs() < 1e-15);
    }

    #[test]
    fn pixel_units_need_the_focal_length_as_unit_scale() {
        let c = plant("[camera]\nunits = \"pixels\"\nfocal_px = 800.0\n");
        let w = cfg("").camera_warnings(&c);
        assert_eq!(w.len(), 1, "{}", texts(&w));
        assert!(w[0].text.contains("Set daemon.features.unit_scale = 800"));
        // A unit, not a calibration: 2× off is accepted silently.
        assert!(cfg("[features]\nunit_scale = 400.0\n")
            .camera_warnings(&c)
            .is_empty());
        let w = cfg("[features]\nunit_scale = 800.0\n").camera_warnings(&plant(""));
        assert!(w[0].text.contains("set it to 1"), "{}", texts(&w));
    }

    #[test]
    fn dropouts_longer_than_the_bridge_are_advice() {
        let c = plant("[camera]\ndropouts = [[6.0, 0.15], [12.0, 0.3]]\n");
        assert_eq!(c.longest_dropout_ms, 300.0);
        let w = cfg("").camera_warnings(&c);
        assert_eq!(w.len(), 1, "{}", texts(&w));
        assert!(w[0].text.contains("300 ms"), "{}", w[0]);
        assert!(cfg("[estimator]\nmax_dropout_ms = 400.0\n")
            .camera_warnings(&c)
            .is_empty());
    }
}
