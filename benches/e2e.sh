#!/usr/bin/env bash
# End-to-end benchmark (BENCHMARKS.md): frames per second of the default walk in one process and
# in eight (on one core, and placed by the kernel), then the cost per frame as particles
# per swarm and iterations per frame grow. Every figure is the median of RUNS runs, all in this
# one invocation, so compare them as ratios.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=target/release/iziman
runs=${RUNS:-5}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# Prints "frames walk_s evaluations" for one run.
one() {
  local cfg=$1; shift
  "$bin" run "$cfg" --out "$tmp/out" --quiet --no-plots "$@" 2>/dev/null
  python3 - "$tmp/out/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(s["frames"], s["walk_s"], s["evaluations"])
PY
}

# Median over $runs of seconds per frame; prints "frames s_per_frame evaluations_per_frame".
median() {
  local cfg=$1; shift
  for _ in $(seq "$runs"); do one "$cfg" "$@"; done | python3 -c '
import sys, statistics
rows = [list(map(float, l.split())) for l in sys.stdin]
spf = statistics.median(r[1] / r[0] for r in rows)
print(int(rows[0][0]), spf, rows[0][2] / rows[0][0])'
}

with() { # with KEY VALUE...: the default walk with [swarm] values replaced, and [launch] appended
  local out=$tmp/cfg_$RANDOM.toml
  cp config/paper.toml "$out"
  while [ $# -ge 2 ]; do
    case $1 in
      pin) printf '\n[launch]\npin = "%s"\n' "$2" >> "$out" ;;
      *) sed -i "s/^$1 = .*/$1 = $2/" "$out" ;;
    esac
    shift 2
  done
  echo "$out"
}

echo "## default walk: frames per second (median of $runs)"
read -r f1 s1 _ < <(median config/paper.toml --in-process)
read -r f2 s2 _ < <(median "$(with pin one-core)")
read -r f3 s3 _ < <(median "$(with pin none)")
python3 -c "
one, pinned, free = 1/$s1, 1/$s2, 1/$s3
print(f'| in-process | {one:.0f} | 1.00 |')
print(f'| 8 processes, one core | {pinned:.0f} | {pinned/one:.2f} |')
print(f'| 8 processes, placed by the kernel | {free:.0f} | {free/one:.2f} |')"

echo "## tracing at the default level (median of $runs; 8 processes, automatic placement)"
read -r _ s_on _ < <(median config/paper.toml --trace info)
read -r _ s_off _ < <(median config/paper.toml --trace off)
python3 -c "print(f'| --trace info (default) | {1/$s_on:.0f} fps | --trace off | {1/$s_off:.0f} fps | cost {($s_on/$s_off - 1)*100:+.1f} % |')"

echo "## cost per frame against particles per swarm (iterations 20, 8 processes, automatic placement)"
for p in 10 30 100 300 1000; do
  read -r f s e < <(RUNS=$(( p >= 300 ? 1 : runs )) median "$(with particles "$p")")
  printf '| %s | %s | %.3f ms | %.0f | %.2f µs |\n' "$p" "$f" "$(python3 -c "print($s*1e3)")" "$e" "$(python3 -c "print($s*1e6/$e)")"
done

echo "## cost per frame against iterations per frame (particles 20, 8 processes, automatic placement)"
for it in 20 40 80 160; do
  read -r f s e < <(median "$(with iterations "$it")")
  printf '| %s | %s | %.3f ms | %.0f | %.2f µs |\n' "$it" "$f" "$(python3 -c "print($s*1e3)")" "$e" "$(python3 -c "print($s*1e6/$e)")"
done

echo "## controllers: cost per frame with arbitration (median of $runs; 8 to 11 processes, automatic placement)"
read -r fw sw _ < <(median config/paper.toml)
read -r fc sc _ < <(median config/classical.toml)
cargo build --release --quiet --workspace
read -r fd sd _ < <(median config/plugin-demo.toml)
python3 -c "
for name, f, s in [('swarms alone (walk.toml, 8 processes)', $fw, $sw), ('+ classical on the walker (classical.toml, 9)', $fc, $sc), ('+ 2 classical + knee damper (plugin-demo.toml, 11)', $fd, $sd)]:
    print(f'| {name} | {int(f)} | {s*1e3:.3f} ms | {s/$sw:.2f} |')"
