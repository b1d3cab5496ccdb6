#!/usr/bin/env bash
# The drift-without-hand-state check of docs/results.md, "Real arms" (session 8): every plant of
# plants/ (the six of scenarios/real-arm/collect/ and held-out ones, all with the hand state off)
# with exploration seeds 1, 2 and 3, a 60 s collect run each in the in-process lockstep harness
# (sim-plant/examples/collect_sim.rs) against scenarios/real-arm/collect/handeyed.toml.
#   cargo build --release -p sim-plant --example collect_sim
#   results/real-arm/drift-check/run.sh > results/real-arm/drift-check/collect_sim.txt
#   python3 results/real-arm/drift-check/table.py results/real-arm/drift-check/collect_sim.txt
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../../.."
bin="${BIN:-$root/target/release/examples/collect_sim}"
daemon="$root/scenarios/real-arm/collect/handeyed.toml"
for f in "$here"/plants/*.toml; do
    name="$(basename "$f" .toml)"
    for seed in 1 2 3; do
        echo -n "$name s$seed: "
        "$bin" "$f" "$daemon" 60 - "$seed" | sed 's/^[^:]*: //; s/largest |v_dr − v|.*first above 5 mm\/s at [^;]*; //; s/largest true excursion/exc/; s/true drift above 5 mm\/s at/true/; s/first DRIFTING/DRIFTING/'
    done
done
