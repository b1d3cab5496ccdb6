#!/usr/bin/env bash
# Issue 15: the plant SIGKILLed N times at random moments of its start-up while a daemon runs,
# then the daemon N times during its start-up while a plant runs (tests/tests/it/faults_loop/
# startup_kills.rs). Each passes only if, once the survivor's periodic housekeeping has run,
# no dead node is listed and the instance has no more iceoryx2 files than before the loop (a
# failure names the files left). Default N = 1000; the whole run is bounded by `timeout`.
#
#   bench/faults/startup_kill.sh [N]
set -euo pipefail
cd "$(dirname "$0")/../.."
n="${1:-1000}"
cargo build --release --workspace --quiet
start=$(date +%s)
HANDEYE_STARTUP_KILLS="$n" timeout 3600 cargo test --release --quiet -p handeye-tests --test it -- \
    --include-ignored --exact --test-threads=1 --nocapture \
    faults_loop::startup_kills::plant_killed_during_startup_leaves_no_file \
    faults_loop::startup_kills::daemon_killed_during_startup_leaves_no_file
echo "start-up kill loops: $n plant kills, $n daemon kills passed in $(($(date +%s) - start)) s"
