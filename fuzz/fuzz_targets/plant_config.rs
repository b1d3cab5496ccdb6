//! `sim-plant` config parsing (`PlantConfig::from_toml_str`): any text is either refused with an
//! error that names the file, or accepted; an accepted config printed with `to_toml` (what
//! `sim-plant --print-config` prints) parses back to the same config, the non-ideal arm's keys
//! included (`fuzz/seeds/plant-real-arm.toml` sets every one of them).

#![no_main]

use handeye_config::plant::PlantConfig;
use handeye_config::IpcOverrides;
use libfuzzer_sys::fuzz_target;

const FILE: &str = "fuzz.toml";

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let ov = IpcOverrides::default();
    match PlantConfig::from_toml_str(text, FILE, &ov) {
        Err(e) => {
            let m = e.to_string();
            assert!(m.starts_with(FILE), "error does not name the file: {m}");
        }
        Ok(cfg) => {
            assert!(cfg.physics.period_ns() > 0);
            assert!(cfg.arm.max_accel.is_finite() && cfg.arm.max_accel > 0.0);
            assert!(cfg.arm.max_speed.is_finite() && cfg.arm.max_speed > 0.0);
            // A non-ideal arm's keys (issue 12) are finite and usable as validated.
            let a = &cfg.arm;
            assert!(a.braking_rate().is_finite() && a.braking_rate() > 0.0);
            assert!(a.velocity_lag_ms.is_finite() && a.velocity_lag_ms >= 0.0);
            assert!(a.accel_gain_error.is_finite() && 1.0 + a.accel_gain_error > 0.0);
            assert!(a.command_jitter_ms.is_finite() && a.command_jitter_ms >= 0.0);
            let every = a.control_every(cfg.physics.rate_hz);
            assert!(every >= 1);
            if a.control_rate_hz > 0.0 {
                let back = every as f64 * a.control_rate_hz;
                assert!((back - cfg.physics.rate_hz).abs() <= 1e-6 * cfg.physics.rate_hz);
            }
            let stall = a.longest_stall_s();
            assert!(stall.is_finite() && (0.0..=10.0).contains(&stall));
            assert!(a.stall_rate_hz / cfg.physics.rate_hz < 1.0);
            let text2 = cfg.to_toml();
            let cfg2 = PlantConfig::from_toml_str(&text2, FILE, &ov)
                .unwrap_or_else(|e| panic!("printed config refused: {e}\n{text2}"));
            assert_eq!(cfg, cfg2, "{text2}");
        }
    }
});
