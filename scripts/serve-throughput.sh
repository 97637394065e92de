#!/usr/bin/env bash
# Maps per second through `gridfuse serve` against `gridfuse batch` (one process, one
# manifest) and `gridfuse fuse` (one process per map) on the same runs and options. Usage: scripts/serve-throughput.sh [RUNS] [STOPS] [CELL_MM]
# (defaults 20 runs of 1000 stops at 5 mm cells); BACKEND=gpu|cpu|auto (default auto);
# GRIDFUSE=path/to/gridfuse (default target/release/gridfuse).
set -euo pipefail
runs=${1:-20}
stops=${2:-1000}
cell=${3:-5}
backend=${BACKEND:-auto}
g=${GRIDFUSE:-target/release/gridfuse}
export NODEVICE_SELECT=${NODEVICE_SELECT:-1}
tmp=$(mktemp -d)
pid=
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
now() { date +%s.%N; }
rate() { python3 -c "import sys; n,a,b=map(float,sys.argv[1:]); print(f'{n/(b-a):.2f} maps/s ({b-a:.2f} s for {int(n)} maps)')" "$@"; }

for i in $(seq 1 "$runs"); do
  "$g" simulate --stops "$stops" --seed "$i" --out "$tmp/r$i.jsonl" >/dev/null
done
echo "runs: $runs x $stops stops (four_boxes, seeds 1..$runs), cell_mm $cell, backend $backend"

t0=$(now)
for i in $(seq 1 "$runs"); do
  "$g" fuse --log "$tmp/r$i.jsonl" --cell-mm "$cell" --backend "$backend" --quiet --out "$tmp/fuse$i" >/dev/null 2>&1
done
t1=$(now)
echo "gridfuse fuse, one process per map: $(rate "$runs" "$t0" "$t1")"

{
  for i in $(seq 1 "$runs"); do
    echo "{\"id\": \"r$i\", \"log\": \"r$i.jsonl\", \"world\": \"builtin:four_boxes\", \"variants\": [{\"cell_mm\": $cell}]}"
  done
} >"$tmp/manifest.jsonl"
t0=$(now)
"$g" batch --manifest "$tmp/manifest.jsonl" --out "$tmp/batch" --backend "$backend" --quiet >/dev/null 2>&1
t1=$(now)
echo "gridfuse batch, one process: $(rate "$runs" "$t0" "$t1")"

"$g" serve --listen 127.0.0.1:0 --data "$tmp/data" --backend "$backend" >"$tmp/serve.out" 2>"$tmp/serve.err" &
pid=$!
for _ in $(seq 1 200); do grep -q http:// "$tmp/serve.out" 2>/dev/null && break; sleep 0.05; done
url=$(grep -o 'http://[0-9.:]*' "$tmp/serve.out")
ids=()
for i in $(seq 1 "$runs"); do
  ids+=("$(curl -sf --data-binary @"$tmp/r$i.jsonl" "$url/v1/runs" | grep -o '"id":"[0-9a-f]*"' | cut -d'"' -f4)")
done
# Timed: the map requests (the runs are on the server, as the logs are on disk for fuse)
# until every map is done.
t0=$(now)
for run in "${ids[@]}"; do
  curl -sf -H 'Content-Type: application/json' -d "{\"cell_mm\": $cell}" "$url/v1/runs/$run/maps" >/dev/null
done
while :; do
  done_n=$(curl -sf "$url/v1/maps" | { grep -oE '"state":"(done|failed)"' || true; } | wc -l)
  [ "$done_n" -ge "$runs" ] && break
  sleep 0.05
done
t1=$(now)
echo "gridfuse serve, map requests over HTTP until all done: $(rate "$runs" "$t0" "$t1")"
curl -sf "$url/metrics" | grep -E '^gridfuse_(maps_per_second|cell_updates_per_second|jobs\{state="failed"\}) '
