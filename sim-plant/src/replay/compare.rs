//! A replayed command against the recorded one (every field, floats bitwise), and what a
//! lockstep replay found.

use handeye_contract::ipc::Command;

/// The fields of `got` that differ from `want` (floats compared bitwise), as
/// "field: recorded X, replayed Y".
pub fn diff_commands(want: &Command, got: &Command) -> Vec<String> {
    let mut out = Vec::new();
    let mut int = |name: &str, a: u64, b: u64| {
        if a != b {
            out.push(format!("{name}: recorded {a}, replayed {b}"));
        }
    };
    int("seq", want.seq, got.seq);
    int("feature_seq", want.feature_seq, got.feature_seq);
    int(
        "feature_capture_time_ns",
        want.feature_capture_time_ns,
        got.feature_capture_time_ns,
    );
    int("send_time_ns", want.send_time_ns, got.send_time_ns);
    int("mode", want.mode.into(), got.mode.into());
    int("regime", want.regime.into(), got.regime.into());
    int("input_seq", want.input_seq, got.input_seq);
    int("target_set", want.target_set.into(), got.target_set.into());
    int("hand_seq", want.hand_seq.into(), got.hand_seq.into());
    let mut float = |name: &str, a: &[f64; 3], b: &[f64; 3]| {
        for i in 0..3 {
            if a[i].to_bits() != b[i].to_bits() {
                out.push(format!(
                    "{name}[{i}]: recorded {:e} ({:#018x}), replayed {:e} ({:#018x})",
                    a[i],
                    a[i].to_bits(),
                    b[i],
                    b[i].to_bits()
                ));
            }
        }
    };
    float("accel", &want.accel, &got.accel);
    float("target", &want.target, &got.target);
    out
}

/// What a lockstep replay found.
#[derive(Debug, Clone, PartialEq)]
pub struct LockstepOutcome {
    /// Commands replayed.
    pub replayed: usize,
    /// Of those, bit-identical to the recording.
    pub identical: usize,
    /// The first that differed: its seq and the differing fields.
    pub first_difference: Option<(u64, Vec<String>)>,
    /// Target changes sent to the daemon.
    pub target_requests: usize,
    /// Commands of a later daemon session in the recording, not replayed.
    pub later: usize,
}

impl LockstepOutcome {
    /// "replayed N commands: M identical[, first difference at seq K: …]".
    pub fn line(&self) -> String {
        let mut s = format!(
            "replayed {} commands: {} identical",
            self.replayed, self.identical
        );
        if let Some((seq, fields)) = &self.first_difference {
            s.push_str(&format!(
                ", first difference at seq {seq}: {}",
                fields.join("; ")
            ));
        }
        s
    }
}
