#!/usr/bin/env bash
# Faults at random moments, counted: N single-agent SIGKILLs mid-walk, then N signals at random
# times (SIGINT or SIGTERM to the launcher, SIGSTOP then SIGCONT to an agent; a fifth of them in the
# first 100 ms, some during the stop). Every trial must end in a byte-identical walk or a clean
# interrupted run (exit 130, incomplete.json), with no process and no shared-memory file left
# (nor iceoryx2's root, if nothing else was using it);
# then N SIGKILLs of the launcher itself at random times, after which its janitor must leave no
# process and no file within 10 s.
#
#   cargo build --release && bash benches/chaos.sh [N]
set -u
cd "$(dirname "$0")/.."
N=${1:-100}
BIN=${BIN:-target/release/iziman}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
sed 's/particles = 20/particles = 100/' config/paper.toml > "$work/walk.toml"
"$BIN" run "$work/walk.toml" --out "$work/ref" --in-process --quiet --no-plots --trace off || exit 1

declare -A outcome
# iceoryx2's root goes with the last run that used it: if nothing else had it when the script
# began, every trial must leave /dev/shm without it.
root=/dev/shm/iceoryx2-iziman
[ -e "$root" ] && root_before=1 || root_before=0
left() { # prefix: processes or files of that run still there
  local p=$1
  [ -z "$p" ] && return 1
  pgrep -f -- "$p" >/dev/null && return 0
  # The data segments and iceoryx2's root (/dev/shm/iceoryx2-iziman/), and its default root.
  find /dev/shm /tmp/iceoryx2 -name "$p*" 2>/dev/null | grep -q . && return 0
  [ "$root_before" = 0 ] && [ -e "$root" ] && return 0
  return 1
}
prefix_of() {
  local d=$1
  for f in summary.json incomplete.json; do
    [ -f "$d/$f" ] && { sed -n 's/.*"prefix": "\([^"]*\)".*/\1/p' "$d/$f" | head -1; return; }
  done
}
judge() { # dir exit-code -> outcome
  local d=$1 code=$2 p
  p=$(prefix_of "$d")
  sleep 0.3
  if left "$p"; then echo leftover; return; fi
  if [ "$code" = 0 ] && cmp -s "$d/trajectory.csv" "$work/ref/trajectory.csv"; then echo identical; return; fi
  if [ "$code" = 130 ] && [ -f "$d/incomplete.json" ] && [ ! -f "$d/trajectory.csv" ]; then echo interrupted; return; fi
  echo "bad(exit $code)"
}
rand_ms() { echo $(( RANDOM % $1 )); }

for i in $(seq 1 "$N"); do
  d="$work/k$i"
  "$BIN" run "$work/walk.toml" --out "$d" --quiet --no-plots --trace off 2>/dev/null &
  l=$!
  sleep "0.$(printf '%03d' $(( 200 + $(rand_ms 700) )))"
  mapfile -t kids < <(pgrep -P "$l")
  if [ ${#kids[@]} -gt 0 ]; then kill -9 "${kids[$(( RANDOM % ${#kids[@]} ))]}" 2>/dev/null; fi
  wait "$l"; code=$?
  o=$(judge "$d" "$code"); outcome["kill $o"]=$(( ${outcome["kill $o"]:-0} + 1 ))
  rm -rf "$d"
done

for i in $(seq 1 "$N"); do
  d="$work/s$i"
  "$BIN" run "$work/walk.toml" --out "$d" --quiet --no-plots --trace off 2>/dev/null &
  l=$!
  if [ $(( RANDOM % 5 )) = 0 ]; then t=$(rand_ms 100); else t=$(( 100 + $(rand_ms 1400) )); fi
  sleep "$(printf '%d.%03d' $(( t / 1000 )) $(( t % 1000 )))"
  case $(( RANDOM % 3 )) in
    0) kill -INT "$l" 2>/dev/null; kind=int ;;
    1) kill -TERM "$l" 2>/dev/null; kind=term ;;
    2) mapfile -t kids < <(pgrep -P "$l")
       kind=stop
       if [ ${#kids[@]} -gt 0 ]; then
         k=${kids[$(( RANDOM % ${#kids[@]} ))]}
         kill -STOP "$k" 2>/dev/null; sleep 0.$(( 1 + RANDOM % 4 )); kill -CONT "$k" 2>/dev/null
       fi ;;
  esac
  wait "$l"; code=$?
  o=$(judge "$d" "$code"); outcome["$kind $o"]=$(( ${outcome["$kind $o"]:-0} + 1 ))
  rm -rf "$d"
done

for i in $(seq 1 "$N"); do
  # The launcher itself SIGKILLed, at any moment: its janitor must leave nothing within 10 s.
  d="$work/l$i"
  "$BIN" run "$work/walk.toml" --out "$d" --quiet --no-plots --trace off 2>/dev/null &
  l=$!
  t=$(rand_ms 1500)
  sleep "$(printf '%d.%03d' $(( t / 1000 )) $(( t % 1000 )))"
  kill -9 "$l" 2>/dev/null
  wait "$l" 2>/dev/null
  p=$(printf 'iziman_%x_' "$l")
  for _ in $(seq 1 100); do left "$p" || break; sleep 0.1; done
  if left "$p"; then o=leftover; else o=clean; fi
  outcome["launcher-kill $o"]=$(( ${outcome["launcher-kill $o"]:-0} + 1 ))
  rm -rf "$d"
done

for k in "${!outcome[@]}"; do echo "$k: ${outcome[$k]}"; done | sort
bad=0
for k in "${!outcome[@]}"; do case $k in *bad*|*leftover*) bad=1 ;; esac; done
exit $bad
