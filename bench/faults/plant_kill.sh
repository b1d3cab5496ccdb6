#!/usr/bin/env bash
# Bounded fault loops (issue 5): the plant SIGKILLed N times while tracking, the daemon SIGKILLed
# N times, and a client SIGKILLed mid-request N times, each against real processes over real
# iceoryx2 (tests/tests/it/faults_loop/). Default N = 50; the default test run does 5.
#
#   bench/faults/plant_kill.sh [N]
#
# Every loop checks: the daemon keeps its period, rests once the feature passes the configured
# age, reports the plant lost, picks up a fresh plant; the plant's watchdog rests the arm within
# its timeout; a restarted daemon resumes; no dead iceoryx2 node is left; files do not grow.
# Each test has its own hang guards; the whole run is bounded by `timeout`.
set -euo pipefail
cd "$(dirname "$0")/../.."
# shellcheck source=bench/lib.sh
BENCH_MACHINE_ONLY=1 . bench/lib.sh
bench_machine
n="${1:-50}"
cargo build --release --workspace --quiet
start=$(date +%s)
HANDEYE_FAULT_LOOPS="$n" timeout 3600 cargo test --release --quiet -p handeye-tests --test it -- \
    --include-ignored --exact --test-threads=1 --nocapture \
    faults_loop::kills::plant_killed_fifty_times \
    faults_loop::kills::daemon_killed_fifty_times \
    faults_loop::kills::client_killed_mid_request_leaves_the_daemon_unaffected
echo "fault loops: $n plant kills, $n daemon kills, $n client kills passed in $(($(date +%s) - start)) s"
