//! `sim-plant` config parsing (`PlantConfig::from_toml_str`): any text is either refused with an
//! error that names the file, or accepted; an accepted config printed with `to_toml` (what
//! `sim-plant --print-config` prints) parses back to the same config.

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
            let text2 = cfg.to_toml();
            let cfg2 = PlantConfig::from_toml_str(&text2, FILE, &ov)
                .unwrap_or_else(|e| panic!("printed config refused: {e}\n{text2}"));
            assert_eq!(cfg, cfg2, "{text2}");
        }
    }
});
