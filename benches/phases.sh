#!/usr/bin/env bash
# Where the default walk's eight processes lose time against one (BENCHMARKS.md, "Where the
# eight processes' walk time goes"): pairs of `iziman run config/walk.toml` in one process and in
# eight, the order alternating pair by pair, each with only the coordinator's journal traced
# (one line per committed frame, with its time). The time between consecutive commits is the
# frame's cost; summed per run over the frames of each kind (double or single support; the first
# frame of a phase apart from the rest: across processes it asks a swarm that slept through the
# phase before and moves cores), the medians over the runs, and what eight processes spend more.
# NOBUILD=1 skips the build.
#
#   PAIRS=11 bash benches/phases.sh
set -euo pipefail
cd "$(dirname "$0")/.."
[ -n "${NOBUILD:-}" ] || cargo build --release --quiet
bin=target/release/iziman
pairs=${PAIRS:-11}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
filter='off,iziman::agents::coordinator::journal=info'

# One run in mode $1 (one or eight), pair $2: its trace and trajectory kept for the summary.
one() {
  local dir="$tmp/$1-$2"
  if [ "$1" = one ]; then
    "$bin" run config/walk.toml --out "$dir" --quiet --no-plots --trace "$filter" --in-process >/dev/null
  else
    "$bin" run config/walk.toml --out "$dir" --quiet --no-plots --trace "$filter" >/dev/null
  fi
}

for i in $(seq "$pairs"); do
  if [ $((i % 2)) = 1 ]; then one one "$i"; one eight "$i"; else one eight "$i"; one one "$i"; fi
done

python3 - "$tmp" "$pairs" <<'PY'
import csv, glob, json, statistics, sys
from datetime import datetime

tmp, pairs = sys.argv[1], int(sys.argv[2])
KINDS = [("double", "first"), ("double", "rest"), ("single", "first"), ("single", "rest")]

def costs(d):
    """Per kind of frame, the summed time between its commit and the one before, ms."""
    commits = {}
    for f in glob.glob(f"{d}/trace/*.jsonl"):
        for line in open(f):
            j = json.loads(line)
            if j["fields"].get("message") == "commit":
                t = datetime.fromisoformat(j["timestamp"].replace("Z", "+00:00")).timestamp()
                commits[j["fields"]["frame"]] = t
    rows = list(csv.DictReader(open(f"{d}/trajectory.csv")))
    out = {k: [0, 0.0] for k in KINDS}
    for k in range(1, len(rows)):
        first = (rows[k]["phase"], rows[k]["support"]) != (rows[k - 1]["phase"], rows[k - 1]["support"])
        kind = (rows[k]["phase"], "first" if first else "rest")
        out[kind][0] += 1
        out[kind][1] += (commits[k] - commits[k - 1]) * 1e3
    walk = json.load(open(f"{d}/summary.json"))["walk_s"] * 1e3
    return out, walk

runs = {m: [costs(f"{tmp}/{m}-{i}") for i in range(1, pairs + 1)] for m in ("one", "eight")}
print(f"ms summed over the frames of each kind, medians of {pairs} runs a mode")
print("| frames | count | one process | eight processes | eight spend more |")
print("| --- | --- | --- | --- | --- |")
for k in KINDS:
    n = runs["one"][0][0][k][0]
    a = statistics.median(r[0][k][1] for r in runs["one"])
    b = statistics.median(r[0][k][1] for r in runs["eight"])
    print(f"| {k[0]} support, {'first of its phase' if k[1] == 'first' else 'the others'} | {n} | {a:.2f} | {b:.2f} | {b - a:+.2f} |")
a = statistics.median(r[1] for r in runs["one"])
b = statistics.median(r[1] for r in runs["eight"])
ratio = statistics.median(o[1] / e[1] for o, e in zip(runs["one"], runs["eight"]))
print(f"walk_s medians: one process {a:.1f} ms, eight {b:.1f} ms; paired throughput ratio {ratio:.3f}")
PY
