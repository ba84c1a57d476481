#!/usr/bin/env bash
# Cost and memory against the number of trials (issue 14, item 6).
#
#  1. target/release/feedopt (built with cargo only when it is missing);
#  2. studies of SIZES trials (default 100 1000 10000; 100000 took 14 min
#     on 2 cores and 190 MB of database) of a short scenario: 100
#     mm/s, the 1 s start-up and one pinion revolution (3.1 s simulated),
#     helix x grade, random sampler, two objectives, through
#     `feedopt study run` on THREADS threads (default 2): wall time, ms a
#     trial (per core), trials/s, the process's peak RSS (`/usr/bin/time`)
#     and the database's bytes a trial;
#  3. `feedopt serve` on the largest study's database: RSS when it is up,
#     the first and the second GET /v1/studies/1, GET .../pareto and the
#     dashboard page /studies/1 (time and size), and the RSS after each.
#
# Linear cost means a constant ms a trial across sizes; the memory goal is
# 200 MiB RSS for a 100 000-trial study (reached since issue 17's storage:
# plot data only for the trials that lead; see the README).
# Run: bash benches/scale.sh   (SIZES="100 1000" THREADS=1 to change)
set -euo pipefail

cd "$(dirname "$0")/.."
SIZES=${SIZES:-"100 1000 10000"}
THREADS=${THREADS:-2}
bin=target/release/feedopt
[ -x "$bin" ] || cargo build --release -q
work=$(mktemp -d)
trap 'kill $server 2>/dev/null || true; rm -rf "$work"' EXIT
server=

spec() {
    cat <<JSON
{"name":"scale $1","scenario":{"feed_mm_s":100,"revolutions":1},
 "gear":{"helix_deg":{"range":[12,28]},"grade":{"range":[4,9],"int":true}},
 "objectives":[{"metric":"te_rms_um","direction":"min"},
               {"metric":"mesh_line_um","direction":"min"}],
 "sampler":{"kind":"random","trials":$1,"seed":3}}
JSON
}

rss_kib() { awk '/VmRSS/ {print $2}' "/proc/$1/status"; }

echo "studies through the CLI ($THREADS threads; 3.1 s simulated a trial):"
printf "  %8s %9s %12s %9s %14s %14s\n" trials "wall s" "ms a trial" trials/s "peak RSS MiB" "db kB a trial"
last=
for n in $SIZES; do
    spec "$n" > "$work/spec-$n.json"
    db="$work/scale-$n.db"
    /usr/bin/time -f "%e %M" -o "$work/time-$n" \
        "$bin" study run "$work/spec-$n.json" --db "sqlite://$db" --threads "$THREADS" --json \
        > "$work/out-$n.json" 2>/dev/null
    read -r wall peak_kib < "$work/time-$n"
    bytes=$(($(stat -c %s "$db") + $(stat -c %s "$db-wal" 2>/dev/null || echo 0)))
    python3 - "$n" "$wall" "$peak_kib" "$bytes" "$THREADS" "$work/out-$n.json" <<'PY'
import json, sys
n, wall, peak, size, threads, out = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
s = json.load(open(out))
done = s["completed"] + s["failed"]
assert done == n, f"{done} of {n} trials ended"
print(f"  {n:>8} {wall:>9.1f} {wall / n * 1e3 * threads:>12.2f} {n / wall:>9.1f} {peak / 1024:>14.1f} {size / n / 1e3:>14.1f}"
      + (f"  ({s['failed']} failed)" if s["failed"] else ""))
PY
    last=$n
done

db="$work/scale-$last.db"
"$bin" serve --bind 127.0.0.1:0 --db "sqlite://$db" --no-local-workers > "$work/serve.out" 2>/dev/null &
server=$!
for _ in $(seq 100); do grep -q http "$work/serve.out" && break; sleep 0.1; done
addr=$(sed -n 's#.*http://\([^/]*\)/.*#\1#p' "$work/serve.out")
echo "feedopt serve on the $last-trial study's database:"
echo "  RSS when up: $(($(rss_kib $server) / 1024)) MiB"
python3 - "$db" <<'PY'
import sqlite3, sys
c = sqlite3.connect(sys.argv[1])
n, mean, top = c.execute("SELECT COUNT(*), AVG(LENGTH(order_amplitudes)), MAX(LENGTH(order_amplitudes)) FROM trials WHERE order_amplitudes IS NOT NULL").fetchone()
kept = c.execute("SELECT COUNT(*) FROM artifacts").fetchone()[0]
print(f"  order amplitudes stored for {n} trials, {mean or 0:.0f} bytes a trial (at most {top or 0}); plot data kept for {kept}")
PY
# A trial that did not lead is recomputed on its first read, then kept.
other=$(python3 - "$db" <<'PY'
import sqlite3, sys
c = sqlite3.connect(sys.argv[1])
row = c.execute("SELECT number FROM trials WHERE state = 'COMPLETE' AND id NOT IN (SELECT trial_id FROM artifacts) ORDER BY number DESC LIMIT 1").fetchone()
print(row[0] if row else 0)
PY
)
for path in /v1/studies/1 /v1/studies/1 /v1/studies/1/pareto "/v1/studies/1/trials?limit=100" \
    "/v1/studies/1/trials?sort=te_rms_um&limit=100" /v1/studies/1/trials/$other /v1/studies/1/trials/$other \
    /studies/1 /studies/1 /v1/studies/1/trials.csv; do
    read -r code secs size < <(curl -s -o /dev/null -w "%{http_code} %{time_total} %{size_download}\n" "http://$addr$path")
    echo "  GET $path: $code in $(python3 -c "print(f'{$secs * 1e3:.1f}')") ms, $(python3 -c "print(f'{$size / 1e3:.1f}')") kB; RSS after: $(($(rss_kib $server) / 1024)) MiB"
done
