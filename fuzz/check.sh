#!/usr/bin/env bash
# CI check for the fuzz targets, cheap: builds every target against the current library crates
# (plain cargo, stable toolchain, no sanitizer, no cargo-fuzz needed) and runs each binary once
# over the repository's own files as inputs. Fuzzing itself is `fuzz/run.sh` (cargo-fuzz).
set -euo pipefail
cd "$(dirname "$0")"
# The main workspace's target directory: dependencies built for `cargo test --release` are reused.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-../target}"
cargo build --release --bins --quiet
bin="$CARGO_TARGET_DIR/release"
root=..
"$bin/daemon_config" "$root/config/handeyed.toml"
"$bin/plant_config" "$root/config/sim-plant.toml" "$root/config/demo-fig5a.toml" \
    "$root/config/collect-plant.toml" seeds/plant-real-arm.toml \
    seeds/plant-config-renormalise.toml "$root"/scenarios/real-arm/collect/*.plant.toml
"$bin/weights" "$root/config/weights/default.json" seeds/weights-float-roundtrip.json
"$bin/samples" "$root/config/weights/default-samples.csv"
"$bin/request" "$root/config/handeyed.toml"
"$bin/recording" seeds/recording-short-session.hel "$root/config/handeyed.toml"
"$bin/bridge_envelope" seeds/bridge-envelope-feature.bin "$root/config/bridge-plant.toml"
echo "fuzz targets: 7 built, each ran over the repository's files"
