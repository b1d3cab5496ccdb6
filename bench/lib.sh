# Shared helpers of the bench/ scripts (sourced, not run).
#
# bench_machine: every bench/ script prints this line first, so that figures from two machines
# are never compared by mistake: the CPU model, its vector extensions (those the network's
# passes can use, and the rest of the SIMD family for reference), the kernel, the network path
# the binaries will take (HANDEYE_SIMD, docs/performance.md), the CPU count and the load.
bench_machine() {
    local model fms flags ext f
    model=$(awk -F': *' '/^model name/ {print $2; exit}' /proc/cpuinfo 2>/dev/null || true)
    [ -n "$model" ] || model=$(lscpu 2>/dev/null | awk -F': +' '/^Model name/ {print $2; exit}' || true)
    # Virtual machines often hide the marketing name ("Intel(R) Xeon(R) Processor"): add the
    # family, model and stepping numbers, which name the microarchitecture.
    fms=$(awk -F': *' '/^cpu family/ {f=$2} /^model\t/ {m=$2} /^stepping/ {s=$2; exit} END {if (f != "") printf "family %s model %s stepping %s", f, m, s}' /proc/cpuinfo 2>/dev/null || true)
    [ -z "$fms" ] || model="$model, $fms"
    flags=$(awk -F': *' '/^(flags|Features)/ {print $2; exit}' /proc/cpuinfo 2>/dev/null || true)
    ext=""
    for f in sse2 sse4_2 avx avx2 fma avx512f avx512dq avx512bw avx512vl asimd sve sve2; do
        case " $flags " in *" $f "*) ext="$ext $f" ;; esac
    done
    printf '# machine: %s; vector extensions:%s; kernel %s %s (%s); %s CPUs; HANDEYE_SIMD=%s; load average %s; %s\n' \
        "${model:-unknown CPU}" "${ext:- none found}" "$(uname -s)" "$(uname -r)" "$(uname -m)" \
        "$(nproc)" "${HANDEYE_SIMD:-auto}" "$(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo '?')" \
        "$(date -u +%Y-%m-%dT%H:%M:%SZ)"
}

# With BENCH_MACHINE_ONLY=1 sourcing stops here (scripts with their own work directory and
# clean-up take only bench_machine).
if [ -n "${BENCH_MACHINE_ONLY:-}" ]; then
    return 0
fi

# The runner helpers of bench/cyclictest.sh, bench/frame_e2e.sh and bench/rate_sweep.sh. Every
# run gets a private service prefix and iceoryx2 root under one work directory,
# removed on exit together with every process the script started.
#
# Environment: TARGET_DIR (default: target) is where the binaries are built and taken from
# ($TARGET_DIR/release); NO_BUILD=1 skips the cargo build.

TARGET_DIR=${TARGET_DIR:-target}
BIN="$TARGET_DIR/release"
bench_pids=()
bench_work="$(mktemp -d /tmp/handeye-bench.XXXXXX)"

bench_cleanup() {
    local p
    for p in "${bench_pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${bench_pids[@]}"; do wait "$p" 2>/dev/null || true; done
    rm -rf "$bench_work"
}
trap bench_cleanup EXIT

# Builds the binaries and the example helpers (unless NO_BUILD=1).
bench_build() {
    [ -n "${NO_BUILD:-}" ] && return 0
    CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release --quiet -p handeyed -p sim-plant -p handeyectl
    CARGO_TARGET_DIR="$TARGET_DIR" cargo build --release --quiet -p handeyed --examples
}

bench_need() {
    local t
    for t in "$@"; do
        command -v "$t" >/dev/null || { echo "$t missing (apt-get install rt-tests stress-ng)" >&2; exit 2; }
    done
}

# Starts handeyed and sim-plant with the given config files on a fresh prefix; sets
# $run_dir, $daemon_pid, $plant_pid and waits until the daemon answers. The optional third and
# fourth arguments are CPU lists for taskset: sim-plant's and the whole daemon's (empty: not
# pinned; the daemon then places its own threads by its `[rt]` section).
bench_start() {
    local dcfg="$1" pcfg="$2" plant_taskset="${3:-}" daemon_taskset="${4:-}"
    run_dir="$(mktemp -d "$bench_work/run.XXXXXX")"
    run_prefix="bench-$$-$(basename "$run_dir")/"
    mkdir -p "$run_dir/iox"
    if [ -n "$daemon_taskset" ]; then
        taskset -c "$daemon_taskset" "$BIN/handeyed" --config "$dcfg" --prefix "$run_prefix" --iox-root "$run_dir/iox" 2>"$run_dir/handeyed.log" &
    else
        "$BIN/handeyed" --config "$dcfg" --prefix "$run_prefix" --iox-root "$run_dir/iox" 2>"$run_dir/handeyed.log" &
    fi
    daemon_pid=$!
    bench_pids+=("$daemon_pid")
    if [ -n "$plant_taskset" ]; then
        taskset -c "$plant_taskset" "$BIN/sim-plant" --config "$pcfg" --prefix "$run_prefix" --iox-root "$run_dir/iox" 2>"$run_dir/sim-plant.log" &
    else
        "$BIN/sim-plant" --config "$pcfg" --prefix "$run_prefix" --iox-root "$run_dir/iox" 2>"$run_dir/sim-plant.log" &
    fi
    plant_pid=$!
    bench_pids+=("$plant_pid")
    local _
    for _ in $(seq 1 100); do bench_ctl status >/dev/null 2>&1 && return 0; sleep 0.2; done
    echo "handeyed did not answer; its log:" >&2
    cat "$run_dir/handeyed.log" >&2
    exit 1
}

bench_ctl() { timeout 30 "$BIN/handeyectl" --prefix "$run_prefix" --iox-root "$run_dir/iox" --timeout-ms 3000 "$@"; }

# Stops the daemon and plant of the current run (SIGTERM, then waits).
bench_stop() {
    kill -TERM "$daemon_pid" "$plant_pid" 2>/dev/null || true
    wait "$daemon_pid" 2>/dev/null || true
    wait "$plant_pid" 2>/dev/null || true
}

# Starts stress-ng for $1 seconds with the arguments in $STRESS; sets $stress_pid.
bench_stress() {
    # shellcheck disable=SC2086
    stress-ng $STRESS --timeout "${1}s" --quiet &
    stress_pid=$!
    bench_pids+=("$stress_pid")
}

bench_stress_stop() {
    [ -n "${stress_pid:-}" ] || return 0
    kill -TERM "$stress_pid" 2>/dev/null || true
    wait "$stress_pid" 2>/dev/null || true
    stress_pid=""
}
