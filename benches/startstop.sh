#!/usr/bin/env bash
# Where a multi-process run's start and stop go (BENCHMARKS.md, "Both cores": start-up plus stop),
# from the launcher's trace line "where the run's time went", for the default walk. With
# BASE=/path/to/iziman (a build of an earlier commit, its agent binaries beside it) the runs of
# that build are interleaved with this one's, pair by pair, and the medians and the paired ratio
# of start plus stop compare the two builds within one invocation. NEW=/path/to/iziman times
# another build than this checkout's instead (a copy: the same binaries start faster copied with
# `cp` than where the linker wrote them, BENCHMARKS.md "Smaller queues", so pair copies with
# copies). NOBUILD=1 skips the build.
#
#   RUNS=11 BASE=/tmp/base-target/release/iziman bash benches/startstop.sh
set -euo pipefail
cd "$(dirname "$0")/.."
[ -n "${NOBUILD:-}" ] || cargo build --release --quiet
runs=${RUNS:-11}
base=${BASE:-}
new=${NEW:-target/release/iziman}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# One run of build $2 labelled $1: appends "label key=ms ..." to the log.
one() {
  rm -rf "$tmp/out"
  "$2" run config/walk.toml --out "$tmp/out" --no-plots --quiet >/dev/null 2>&1
  python3 - "$1" "$tmp/out/trace/launcher.jsonl" >>"$tmp/log" <<'PY'
import json, sys
line = [json.loads(l) for l in open(sys.argv[2]) if "time went" in l][-1]["fields"]
keys = ["spawn", "services", "hellos", "walk", "reap", "files", "start", "stop"]
print(sys.argv[1], " ".join(f"{k}={line[k + '_ms']}" for k in keys))
PY
}

for _ in $(seq "$runs"); do
  [ -n "$base" ] && one base "$base"
  one new "$new"
done
python3 - "$tmp/log" <<'PY'
import collections, statistics, sys
runs = collections.defaultdict(list)
for line in open(sys.argv[1]):
    label, *kv = line.split()
    runs[label].append({k: float(v) for k, v in (x.split("=") for x in kv)})
keys = ["spawn", "services", "hellos", "walk", "reap", "files", "start", "stop"]
print("ms, medians of", len(runs["new"]), "runs")
print(f"{'':9}" + "".join(f"{l:>8}" for l in runs))
for k in keys:
    print(f"{k:9}" + "".join(f"{statistics.median(r[k] for r in rs):8.1f}" for rs in runs.values()))
total = {l: [r["start"] + r["stop"] for r in rs] for l, rs in runs.items()}
print(f"{'start+stop':9}" + "".join(f"{statistics.median(t):8.1f}" for t in total.values()))
if "base" in total:
    ratios = [n / b for n, b in zip(total["new"], total["base"])]
    print(f"paired ratio new/base of start+stop: {statistics.median(ratios):.2f}")
PY
