#!/usr/bin/env bash
# Bench: read latency of the service while a study runs, and the study's
# throughput against the CLI's. Uses `hey` (Debian's package) at a fixed
# rate: 200 requests/s for 8 s on GET /v1/studies/{id} and on
# GET /v1/studies/{id}/trials, one after the other, during the study.
# Prints p50/p99 and trials/s for three services in one run: the trial
# threads at the server's own priority with every page of trials read from
# the database (before both measures), at the default nice 10 without the
# page cache, and as served by default (nice 10, full pages of finished
# trials kept as sent). Run: bash benches/service.sh
set -euo pipefail
cd "$(dirname "$0")/.."
command -v hey >/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq hey >/dev/null; }
cargo build --release -q
bin=target/release/feedopt
work=$(mktemp -d)
server=
trap '[ -n "$server" ] && kill $server 2>/dev/null; rm -rf "$work"' EXIT

# The study: 1500 trials of 10 s paper-coupled runs (about 23 s on 2
# cores), long enough to outlast the 16 s of reads: the throughput under
# load is the trials done while the reads ran (a study that ended first
# would cap it at 1500 / 16 s).
cat > "$work/spec.json" <<'JSON'
{"name":"service bench","scenario":{"duration_s":10},
 "gear":{"helix_deg":{"range":[12,28]},"grade":{"range":[4,9],"int":true}},
 "objectives":[{"metric":"te_rms_um","direction":"min"}],
 "sampler":{"kind":"lhs","trials":1500,"seed":9}}
JSON

# The CLI's wall time, before and after the services (the machine's speed
# drifts; the throughput is against the mean of the two).
cli_run() {
    rm -f "$work/cli.db"
    "$bin" study run "$work/spec.json" --db "sqlite://$work/cli.db" --json > "$work/cli.json" 2>/dev/null
    python3 -c "import json;print(json.load(open('$work/cli.json'))['wall_s'])"
}
cli_a=$(cli_run)

# The service three times (label, then serve's flags).
run_service() {
    local dir="$work/$1"
    shift
    mkdir -p "$dir"
    "$bin" serve --bind 127.0.0.1:0 --db "sqlite://$dir/svc.db" "$@" > "$dir/serve.out" 2>/dev/null &
    server=$!
    for _ in $(seq 50); do grep -q http "$dir/serve.out" && break; sleep 0.1; done
    local addr
    addr=$(sed -n 's#.*http://\([^/]*\)/.*#\1#p' "$dir/serve.out")
    curl -s -X POST -H 'Content-Type: application/json' --data @"$work/spec.json" "http://$addr/v1/studies" > /dev/null
    local t0 t1
    t0=$(date +%s.%N)
    hey -z 8s -c 4 -q 50 "http://$addr/v1/studies/1" > "$dir/study.txt"
    hey -z 8s -c 4 -q 50 "http://$addr/v1/studies/1/trials?limit=100" > "$dir/trials.txt"
    t1=$(date +%s.%N)
    local done_then
    done_then=$(curl -s "http://$addr/v1/studies/1" | python3 -c "import json,sys;print(json.load(sys.stdin)['trials_done'])")
    kill $server 2>/dev/null || true
    wait $server 2>/dev/null || true
    echo "$t0 $t1 $done_then" > "$dir/times"
}
run_service before --trial-nice 0 --no-page-cache
run_service nice --no-page-cache
run_service default
cli_b=$(cli_run)
cli_s=$(python3 -c "print(($cli_a + $cli_b) / 2)")

python3 - "$work" "$cli_s" "$cli_a" "$cli_b" <<'PY'
import re, sys
work, cli_s, cli_a, cli_b = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
def pct(path, p):
    m = re.search(r"\s%d%%+ in ([0-9.]+) secs" % p, open(path).read())
    return float(m.group(1)) * 1e3 if m else float("nan")
def rate(path):
    m = re.search(r"Requests/sec:\s+([0-9.]+)", open(path).read())
    return float(m.group(1)) if m else float("nan")
n = 1500
print(f"study of {n} trials through the CLI: {n / cli_s:.1f} trials/s (before the services {n / cli_a:.1f}, after {n / cli_b:.1f})")
for label, what in (
    ("before", "trial threads at nice 0, no page cache (before)"),
    ("nice", "trial threads at nice 10, no page cache"),
    ("default", "trial threads at nice 10, pages of finished trials kept (the default)"),
):
    d = f"{work}/{label}"
    print(f"service, {what}:")
    for name in ("study", "trials"):
        f = f"{d}/{name}.txt"
        print(f"  GET /v1/studies/1{'/trials?limit=100' if name == 'trials' else ''}: {rate(f):.0f} req/s, p50 {pct(f, 50):.2f} ms, p99 {pct(f, 99):.2f} ms (goal p99 <= 10 ms)")
    t0, t1, done = map(float, open(f"{d}/times").read().split())
    rate_svc = done / (t1 - t0)
    note = "" if done < n else " (the study ended during the reads: a lower bound)"
    print(f"  study under read load: {rate_svc:.1f} trials/s, {done:.0f} trials in {t1 - t0:.1f} s ({rate_svc / (n / cli_s) * 100:.0f} % of the CLI; goal >= 90 %){note}")
PY
