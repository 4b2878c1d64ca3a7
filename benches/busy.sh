#!/usr/bin/env bash
# The test suite on a busy machine: `cargo test --release --locked` beside one busy loop per core
# at the tests' own priority; prints the suite's result and its time.
#
#   bash benches/busy.sh
set -u
cd "$(dirname "$0")/.."
for _ in $(seq "$(nproc)"); do ( while :; do :; done ) & done
trap 'kill $(jobs -p) 2>/dev/null' EXIT
start=$(date +%s)
cargo test --release --locked 2>&1 | grep -E '^test result|FAILED|panicked'
rc=${PIPESTATUS[0]}
echo "exit $rc after $(( $(date +%s) - start )) s"
exit "$rc"
