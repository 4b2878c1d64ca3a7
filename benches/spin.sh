#!/usr/bin/env bash
# Frames per second of the default walk (config/walk.toml) across processes with the agents
# polling their inboxes before they sleep (`launch.spin_us`, default 1000) and sleeping at once
# (`launch.spin_us=0`), beside the one-process figure, in each placement (BENCHMARKS.md, "Polling
# before sleeping"). BUSY=N runs N busy loops beside every run (a loaded machine).
#
#   RUNS=3 PARTICLES="20 100" PINS="auto one-core none" BUSY=0 bash benches/spin.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=target/release/iziman
runs=${RUNS:-3}
particles=${PARTICLES:-20 100}
pins=${PINS:-auto one-core none}
busy=${BUSY:-0}
tmp=$(mktemp -d)
hogs=()
cleanup() {
  for h in "${hogs[@]}"; do kill "$h" 2>/dev/null || true; done
  rm -rf "$tmp"
}
trap cleanup EXIT
for _ in $(seq "$busy"); do
  (while :; do :; done) &
  hogs+=("$!")
done

# One run: prints its frames per second (frames / walk_s of summary.json).
one() {
  "$bin" run config/walk.toml --out "$tmp/out" --quiet --no-plots --trace off "$@" 2>/dev/null
  python3 -c 'import json, sys; s = json.load(open(sys.argv[1])); print(round(s["frames"] / s["walk_s"]))' "$tmp/out/summary.json"
}

echo "| particles | run | frames per second (median of $runs) | runs |"
echo "| --- | --- | --- | --- |"
for p in $particles; do
  declare -A fps=()
  names=("one process")
  for pin in $pins; do names+=("8 processes, $pin, polling" "8 processes, $pin, sleeping at once"); done
  for _ in $(seq "$runs"); do
    fps["one process"]+=" $(one --in-process --set swarm.particles="$p")"
    for pin in $pins; do
      fps["8 processes, $pin, polling"]+=" $(one --set swarm.particles="$p" --set "launch.pin=\"$pin\"")"
      fps["8 processes, $pin, sleeping at once"]+=" $(one --set swarm.particles="$p" --set "launch.pin=\"$pin\"" --set launch.spin_us=0)"
    done
  done
  for n in "${names[@]}"; do
    python3 -c '
import statistics, sys
v = list(map(int, sys.argv[3].split()))
print(f"| {sys.argv[1]} | {sys.argv[2]} | {statistics.median(v):.0f} | {v} |")' "$p" "$n" "${fps[$n]}"
  done
  unset fps
done
