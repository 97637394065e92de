#!/usr/bin/env bash
# The long fuzz run (outside CI): the property tests of tests/it/fuzz_parsers.rs over the
# world, run-log, model and calibration parsers and the command-line parser, with
# PROPTEST_CASES cases per format (default 1,000,000; CI runs 10,000). Stable Rust only.
#
#   scripts/fuzz.sh            # 10^6 cases per format
#   scripts/fuzz.sh 50000      # fewer
#
# A failing case is printed shrunk to a minimal input; keep it as a file under
# tests/fixtures/issue10/ with its expected error in tests/it/robustness.rs, which
# replays every file there.
set -euo pipefail
cd "$(dirname "$0")/.."
export PROPTEST_CASES="${1:-1000000}"
export NODEVICE_SELECT=1
echo "scripts/fuzz.sh: ${PROPTEST_CASES} cases per format" >&2
time cargo test --release --test it fuzz_parsers:: -- --nocapture --test-threads="${FUZZ_THREADS:-2}"
