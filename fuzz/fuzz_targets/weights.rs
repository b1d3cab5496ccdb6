//! Weights loading (`Mlp::from_json`): any text is either refused with an error that names the
//! file, or loads a network whose document round-trips (`to_document` → `from_document`, and
//! through JSON text) and whose forward pass does not panic.

#![no_main]

use handeye_control::network::Mlp;
use libfuzzer_sys::fuzz_target;

const FILE: &str = "fuzz.json";

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match Mlp::from_json(text, FILE) {
        Err(e) => {
            let m = e.to_string();
            assert!(m.starts_with(FILE), "error does not name the file: {m}");
        }
        Ok(mut m) => {
            let doc = m.to_document();
            let back = Mlp::from_document(&doc, FILE).expect("its own document validates");
            assert_eq!(back.to_document(), doc);
            let json = serde_json::to_string(&doc).expect("serialises");
            let again = Mlp::from_json(&json, FILE).expect("its own JSON loads");
            assert_eq!(again.to_document(), doc, "{json}");
            // Inference on ordinary inputs must not panic (a non-finite output is the
            // controller's to catch: it rests and counts a fault).
            let _ = m.forward([0.0, 0.0, 0.1], [0.01, -0.02, 0.0], [0.1, 0.0, -0.1]);
        }
    }
});
