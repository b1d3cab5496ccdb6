#!/usr/bin/env bash
# Inference of the 9-40-3 (and 9-16-3) network on every code path this CPU runs, against tract
# 0.21 (f64 and f32) on the same network, in one criterion run (bench/inference/, a crate
# outside the workspace so that the project's tests never build tract).
#   bench/inference.sh [CRITERION ARGS...]     e.g. bench/inference.sh --measurement-time 3
# The criterion ids: inference/9-40-3/{avx512,avx2,portable,auto (...),tract-f64,tract-f32}.
# `avx2` on an AVX-512 CPU is the AVX2 + FMA kernel forced on that CPU (same instructions an
# AVX2-only CPU runs, not an AVX2-only CPU's timing). TARGET_DIR (default:
# target/bench-inference) is the cargo target directory.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=bench/lib.sh
BENCH_MACHINE_ONLY=1 . bench/lib.sh
bench_machine
TARGET_DIR=$(realpath -m "${TARGET_DIR:-target/bench-inference}")
CARGO_TARGET_DIR="$TARGET_DIR" cargo bench --manifest-path bench/inference/Cargo.toml \
    --bench inference -- inference "$@"
