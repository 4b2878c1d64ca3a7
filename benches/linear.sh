#!/usr/bin/env bash
# Cost per frame of the default walk (config/walk.toml) against the size of the search
# (BENCHMARKS.md, "Cost per frame against the size of the search"): particles per swarm, then
# iterations per frame, in one process (MODE=in-process, the default) or in eight (MODE=processes);
# medians of RUNS runs, `walk_s` and `evaluations` from summary.json. Prints markdown rows. The
# search runs in full (every iteration and round, SEARCH=full, the default): the planned rule's
# default ends it once it has stalled or settled (SEARCH=ended), and then the evaluations per
# frame no longer follow particles × iterations.
#
#   RUNS=3 MODE=in-process bash benches/linear.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=target/release/iziman
runs=${RUNS:-3}
mode=${MODE:-in-process}
case $mode in
  in-process) how=(--in-process) ;;
  processes) how=() ;;
  *) echo "MODE must be in-process or processes, not $mode" >&2; exit 2 ;;
esac
. benches/search.sh
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# One row: the median seconds per frame over $runs runs of the default walk with these --set values.
row() {
  local label=$1; shift
  for _ in $(seq "$runs"); do
    rm -rf "$tmp/out"
    "$bin" run config/walk.toml --out "$tmp/out" --quiet --no-plots --trace off "${how[@]}" "${search[@]}" "$@" 2>/dev/null
    python3 -c 'import json,sys; s=json.load(open(sys.argv[1])); print(s["frames"], s["walk_s"], s["evaluations"])' "$tmp/out/summary.json"
  done | python3 -c '
import sys, statistics
label = sys.argv[1]
rows = [list(map(float, l.split())) for l in sys.stdin]
spf = statistics.median(r[1] / r[0] for r in rows)
epf = rows[0][2] / rows[0][0]
print(f"| {label} | {int(rows[0][0])} | {spf * 1e3:.3f} | {epf:.0f} | {spf * 1e6 / epf:.3f} |")' "$label"
}

echo "| particles per swarm ($mode) | frames | ms per frame | evaluations per frame | µs per evaluation |"
echo "| --- | --- | --- | --- | --- |"
for p in 10 20 40 100 300; do row "$p" --set swarm.particles="$p"; done
echo
echo "| iterations per frame, 20 particles ($mode) | frames | ms per frame | evaluations per frame | µs per evaluation |"
echo "| --- | --- | --- | --- | --- |"
for it in 20 40 80 160; do row "$it" --set swarm.iterations="$it"; done
