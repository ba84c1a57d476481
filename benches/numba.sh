#!/usr/bin/env bash
# feedopt's coupled simulation against a compiled (numba) Python RK4 of the
# same model, side by side, and a check that the Python model reproduces
# feedopt's transmission error.
#
#  1. a venv under target/bench-venv-numba with PyPI's numba and numpy
#     (created and installed when missing; a benchmark-only environment,
#     never a dependency of feedopt);
#  2. target/release/feedopt (built with cargo only when it is missing);
#  3. `feedopt simulate --scenario paper-coupled --dead-time-v 6.2 --json
#     --model-json ...` timed as a whole process RUNS times (median and
#     fastest: the machine is a noisy shared VM);
#  4. benches/numba_drive.py on the model JSON and feedopt's JSON: the same
#     right-hand side in numba, RK4 at 5 us, after a timed JIT warm-up,
#     NUMBA_RUNS timed runs; it prints the comparison block and exits 1 when
#     the TE RMS differs from feedopt's by more than 0.1 %.
#
# Run: bash benches/numba.sh
# Environment (optional): RUNS=7 (feedopt runs), NUMBA_RUNS=5 (numba runs
# after the warm-up), NUMBA_STEP_US=5 (the RK4 step; unstable above ~6.9 us).
set -euo pipefail

cd "$(dirname "$0")/.."

RUNS=${RUNS:-7}
NUMBA_RUNS=${NUMBA_RUNS:-5}
NUMBA_STEP_US=${NUMBA_STEP_US:-5}
venv=target/bench-venv-numba
feedopt=target/release/feedopt
export PIP_DISABLE_PIP_VERSION_CHECK=1 PYTHONDONTWRITEBYTECODE=1 LC_ALL=C

# ------------------------------------------------------------------ venv
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
py="$venv/bin/python"
if ! "$py" -c 'import numba, numpy' 2>/dev/null; then
    "$py" -m pip install -q numba numpy
fi

# ------------------------------------------------------------------ feedopt
if [ ! -x "$feedopt" ]; then
    cargo build --release -q
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Wall time of the whole process; EPOCHREALTIME (bash 5) needs no fork,
# date +%s.%N is the fallback.
times_ms=()
for ((k = 0; k < RUNS; k++)); do
    start=${EPOCHREALTIME:-$(date +%s.%N)}
    "$feedopt" simulate --scenario paper-coupled --dead-time-v 6.2 --json \
        --model-json "$work/model.json" >"$work/feedopt.json"
    end=${EPOCHREALTIME:-$(date +%s.%N)}
    times_ms+=("$(awk -v a="$start" -v b="$end" 'BEGIN { printf "%.3f", (b - a) * 1e3 }')")
    # The run is deterministic: every run must write the same model numbers.
    if ((k == 0)); then
        cp "$work/model.json" "$work/model-first.json"
    elif ! cmp -s "$work/model.json" "$work/model-first.json"; then
        echo "numba.sh: feedopt run $((k + 1)) wrote different model numbers from run 1" >&2
        exit 1
    fi
done
feedopt_ms=$(IFS=,; echo "${times_ms[*]}")

# ------------------------------------------------------------------ numba
"$py" benches/numba_drive.py "$work/model.json" "$work/feedopt.json" \
    --runs "$NUMBA_RUNS" --step-us "$NUMBA_STEP_US" --feedopt-ms "$feedopt_ms"
