#!/usr/bin/env bash
# Runs every fuzz target for a bounded number of executions (default 1,000,000 each) and prints
# libFuzzer's closing line per target. Seeds each corpus from the repository's own files.
#
#   fuzz/run.sh [RUNS] [TARGET...]
#   FUZZ_SEED=N fuzz/run.sh ...    libFuzzer's random seed (default: libFuzzer picks one and
#                                  prints it), so that two runs explore differently and a run
#                                  can be repeated
#
# cargo-fuzz needs nightly compiler flags; on a stable toolchain RUSTC_BOOTSTRAP=1 enables them.
# Needs `cargo install cargo-fuzz`. A crash leaves its input in fuzz/artifacts/<target>/ and
# makes this script exit non-zero.
set -euo pipefail
cd "$(dirname "$0")"
export RUSTC_BOOTSTRAP=1
runs="${1:-1000000}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(daemon_config plant_config weights samples request recording bridge_envelope)
fi
root=..
seed() {
    local t="$1"
    mkdir -p "corpus/$t"
    case "$t" in
    daemon_config)
        cp "$root/config/handeyed.toml" "corpus/$t/handeyed.toml"
        printf '[servo]\nrate_hz = 500.0\n[limits]\nmax_accel = 1.0\n' >"corpus/$t/small.toml"
        ;;
    plant_config)
        for f in sim-plant.toml demo-fig5a.toml collect-plant.toml; do
            cp "$root/config/$f" "corpus/$t/$f"
        done
        # The input of issue 15's crash: one digit of stick_direction changed.
        cp seeds/plant-config-renormalise.toml seeds/plant-real-arm.toml "corpus/$t/"
        ;;
    weights)
        cp "$root/config/weights/default.json" "corpus/$t/default.json"
        # The input of the float-parsing crash (serde_json's fast parser, one ulp off).
        cp seeds/weights-float-roundtrip.json "corpus/$t/"
        # A 9-1-3 network, small enough for the fuzzer to mutate structurally.
        cat >"corpus/$t/tiny.json" <<'JSON'
{"format":"handeye-mlp","version":1,"inputs":9,"hidden":1,"outputs":3,"activation":"tanh",
"input_mean":[0,0,0,0,0,0,0,0,0],"input_scale":[1,1,1,1,1,1,1,1,1],
"output_scale":[1,1,1],"output_mean":[0,0,0],"w1":[[1,0,0,0,0,0,0,0,0.5]],"b1":[0.1],
"w2":[[1],[-1],[0.5]],"b2":[0,0.1,0]}
JSON
        ;;
    samples)
        head -n 20 "$root/config/weights/default-samples.csv" >"corpus/$t/default-head.csv"
        ;;
    request)
        # kind 1 (SetTarget) [0, 0, 0.1], then one flags byte.
        printf '\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x9a\x99\x99\x99\x99\x99\xb9\x3f\x0a\x00\x00\x00\x00\x00\x00\x00\x03\x00\x00\x00\x00\x00\x00\x00\x01' >"corpus/$t/target.bin"
        ;;
    recording)
        # A 50 ms recording of a tracking session (handeyectl record), committed as the seed.
        cp seeds/recording-short-session.hel "corpus/$t/"
        ;;
    bridge_envelope)
        # Type byte 0 (FeatureSample), then one envelope as handeye-bridge sends it.
        cp seeds/bridge-envelope-feature.bin "corpus/$t/"
        ;;
    esac
}
status=0
for t in "${targets[@]}"; do
    seed "$t"
    log="$(mktemp)"
    seed_arg=()
    if [ -n "${FUZZ_SEED:-}" ]; then seed_arg=(-seed="$FUZZ_SEED"); fi
    if cargo fuzz run -O "$t" "corpus/$t" -- -runs="$runs" -max_len=65536 -print_final_stats=1 \
        "${seed_arg[@]}" >"$log" 2>&1; then
        printf '%-14s ok (seed %s): %s\n' "$t" "$(grep -oE 'Seed: [0-9]+' "$log" | head -n 1 | cut -d' ' -f2)" \
            "$(grep -E '^Done [0-9]+ runs' "$log" | tail -n 1)"
    else
        printf '%-14s FAILED (log: %s)\n' "$t" "$log"
        grep -E 'panicked|ERROR|SUMMARY|Test unit written' "$log" | head -n 10 || true
        status=1
        continue
    fi
    rm -f "$log"
done
exit "$status"
