#!/usr/bin/env bash
# Frames per second of the default walk (config/walk.toml) as the search grows, in one process
# and in many, in every placement (BENCHMARKS.md, "Both cores"). With BASE=/path/to/iziman (a build
# of an earlier commit, its agent binaries beside it) the same runs of that build are interleaved
# with this one's, so the ratios compare two builds within one invocation. This build runs the
# full search (every iteration and round: SEARCH=full, the default), as builds before 2026-12-21
# did, so that the frames compared are the same work; SEARCH=ended measures the planned rule's
# default, which ends a frame's search once it has stalled or settled.
#
#   RUNS=5 PARTICLES="20 100 300" BASE=/tmp/base-target/release/iziman bash benches/parallel.sh
set -euo pipefail
cd "$(dirname "$0")/.."
[ -n "${NOBUILD:-}" ] || cargo build --release --quiet
bin=target/release/iziman
runs=${RUNS:-5}
particles=${PARTICLES:-20 100 300}
base=${BASE:-}
. benches/search.sh
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# One run: prints "frames walk_s start_s stop_s" from summary.json (the last two 0 in one process,
# and absent from builds before they were written).
one() {
  local exe=$1; shift
  "$exe" run config/walk.toml --out "$tmp/out" --quiet --no-plots --trace off "$@" 2>/dev/null
  python3 - "$tmp/out/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(s["frames"], s["walk_s"], s.get("start_s", 0.0), s.get("stop_s", 0.0))
PY
}

for p in $particles; do
  declare -A rows=()
  names=()
  add() { names+=("$1"); }
  add "this, one process, auto"; add "this, one process, one-core"
  add "this, 8 processes, auto"; add "this, 8 processes, one-core"; add "this, 8 processes, legs"
  if [ -n "$base" ]; then add "base, one process"; add "base, 8 processes (one-core)"; fi
  for _ in $(seq "$runs"); do
    rows["this, one process, auto"]+="$(one "$bin" --in-process "${search[@]}" --set swarm.particles="$p")"$'\n'
    rows["this, one process, one-core"]+="$(one "$bin" --in-process "${search[@]}" --set swarm.particles="$p" --set 'launch.pin="one-core"')"$'\n'
    rows["this, 8 processes, auto"]+="$(one "$bin" "${search[@]}" --set swarm.particles="$p")"$'\n'
    rows["this, 8 processes, one-core"]+="$(one "$bin" "${search[@]}" --set swarm.particles="$p" --set 'launch.pin="one-core"')"$'\n'
    rows["this, 8 processes, legs"]+="$(one "$bin" "${search[@]}" --set swarm.particles="$p" --set 'launch.pin="legs"')"$'\n'
    if [ -n "$base" ]; then
      rows["base, one process"]+="$(one "$base" --in-process --set swarm.particles="$p")"$'\n'
      rows["base, 8 processes (one-core)"]+="$(one "$base" --set swarm.particles="$p")"$'\n'
    fi
  done
  echo "## $p particles per swarm (median of $runs)"
  echo "| run | frames | frames per second | start ms | stop ms |"
  for n in "${names[@]}"; do
    printf '%s' "${rows[$n]}" | python3 -c '
import sys, statistics
name = sys.argv[1]
rows = [list(map(float, l.split())) for l in sys.stdin if l.strip()]
fps = statistics.median(r[0] / r[1] for r in rows)
st = statistics.median(r[2] for r in rows) * 1e3
sp = statistics.median(r[3] for r in rows) * 1e3
print(f"| {name} | {int(rows[0][0])} | {fps:.0f} | {st:.0f} | {sp:.0f} |")' "$n"
  done
  unset rows
done
