#!/usr/bin/env bash
# Starts `gridfuse serve` on a fresh data folder, uploads two simulated runs, maps them
# (one rule, and all rules at coarser cells), and takes a headless Chromium screenshot of
# the page at / into docs/service-page.png (or $1). Needs chromium (apt package
# `chromium`); without it the script says so and exits 0 (CI skips the browser).
set -euo pipefail
out=${1:-docs/service-page.png}
g=${GRIDFUSE:-target/release/gridfuse}
export NODEVICE_SELECT=${NODEVICE_SELECT:-1}
browser=$(command -v chromium || command -v chromium-browser || command -v google-chrome || true)
if [ -z "$browser" ]; then
  echo "page-screenshot: no chromium found; skipping the browser check" >&2
  exit 0
fi
tmp=$(mktemp -d)
pid=
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
"$g" simulate --stops 600 --seed 1 --out "$tmp/a.jsonl" >/dev/null
"$g" simulate --stops 300 --seed 2 --world builtin:passage --out "$tmp/b.jsonl" >/dev/null
"$g" serve --listen 127.0.0.1:0 --data "$tmp/data" >"$tmp/serve.out" 2>"$tmp/serve.err" &
pid=$!
for _ in $(seq 1 200); do grep -q http:// "$tmp/serve.out" 2>/dev/null && break; sleep 0.05; done
url=$(grep -o 'http://[0-9.:]*' "$tmp/serve.out")
id() { grep -o '"id":"[0-9a-f]*"' | cut -d'"' -f4; }
a=$(curl -sf --data-binary @"$tmp/a.jsonl" "$url/v1/runs" | id)
b=$(curl -sf --data-binary @"$tmp/b.jsonl" "$url/v1/runs" | id)
post() { curl -sf -H 'Content-Type: application/json' -d "$2" "$url/v1/runs/$1/maps" >/dev/null; }
post "$a" '{"cell_mm": 5}'
post "$a" '{"fusion": "pim-tan", "cell_mm": 10}'
post "$b" '{"cell_mm": 10, "poses": "truth"}'
post "$a" '{"fusion": "all", "cell_mm": 20}'
for _ in $(seq 1 300); do
  [ "$(curl -sf "$url/v1/maps" | { grep -oE '"state":"(done|failed)"' || true; } | wc -l)" -ge 4 ] && break
  sleep 0.1
done
"$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1400,1100 \
  --screenshot="$tmp/page.png" "$url/" >/dev/null 2>&1
mkdir -p "$(dirname "$out")"
cp "$tmp/page.png" "$out"
echo "page-screenshot: $url/ -> $out"
