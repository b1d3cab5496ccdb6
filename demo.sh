#!/usr/bin/env bash
# The demo: builds the workspace, then runs the paper's Fig. 5(a) with sim-plant and handeyed
# as separate processes (see README). Extra arguments go to `handeyectl demo`.
set -euo pipefail
cd "$(dirname "$0")"
cargo build --release --workspace --quiet
exec ./target/release/handeyectl demo "$@"
