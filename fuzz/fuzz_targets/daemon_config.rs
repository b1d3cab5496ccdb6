//! `handeyed` config parsing (`DaemonConfig::from_toml_str`): any text is either refused with an
//! error that names the file, or accepted as a config the loop can run with; an accepted raw
//! document serialises and parses back to the same document and the same validated config.

#![no_main]

use handeye_config::daemon::{DaemonConfig, RawDaemonConfig};
use handeye_config::{parse_toml, IpcOverrides};
use libfuzzer_sys::fuzz_target;

const FILE: &str = "fuzz.toml";

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match DaemonConfig::from_toml_str(text, FILE, &IpcOverrides::default()) {
        Err(e) => {
            let m = e.to_string();
            assert!(m.starts_with(FILE), "error does not name the file: {m}");
        }
        Ok(cfg) => {
            // What the servo loop relies on.
            assert!(cfg.period_ns >= 100_000 && cfg.period_ns <= 1_000_000_000);
            assert!(cfg.max_accel.is_finite() && cfg.max_accel > 0.0);
            assert!(cfg.max_speed.is_finite() && cfg.max_speed > 0.0);
            assert!(cfg.collect.max_accel.is_finite() && cfg.collect.max_accel > 0.0);
            assert!(cfg.collect.max_speed.is_finite() && cfg.collect.max_speed > 0.0);
            assert!(cfg.collect.max_samples >= 1);
            assert!(cfg.max_abs_xy > 0.0 && cfg.max_z > 0.0);
            for i in 0..3 {
                assert!(cfg.target_min[i] < cfg.target_max[i]);
            }
            assert!(cfg.target_min[2] > 0.0);
            assert!(cfg.generator.d2 < cfg.generator.d1);
            // Round trip of the raw document.
            let raw: RawDaemonConfig = parse_toml(text, FILE).expect("parsed once already");
            let text2 = toml::to_string(&raw).expect("a raw document serialises");
            let raw2: RawDaemonConfig =
                parse_toml(&text2, FILE).unwrap_or_else(|e| panic!("{e}\n{text2}"));
            assert_eq!(raw, raw2, "{text2}");
            let cfg2 = raw2
                .validate(FILE)
                .expect("the same document validates again");
            assert_eq!(cfg, cfg2);
        }
    }
});
