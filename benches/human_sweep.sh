#!/usr/bin/env bash
# Settings of the human-like walk against likeness and the physics replay (docs/HUMAN.md, "Longer
# steps"): `config/human.toml` with each line of `gait.` settings read from standard
# input (`key=value` pairs separated by spaces), run in one process, checked, compared with the
# built-in normative reference and replayed in MuJoCo at 1×. Prints one line a setting: the
# settings, `check`'s verdict, r and range of motion of the left leg's hip, knee and ankle, the
# speed, and the replay's verdict, its loaded feet's slip, the frames whose planned motion needs
# its centre of pressure outside its support and the COM's rms distance from the plan.
#
#   printf '%s\n' "step_length_m=0.5 toe_off_share=0.7" "step_length_m=0.52" | bash benches/human_sweep.sh
set -uo pipefail
cd "$(dirname "$0")/.."
[ -n "${NOBUILD:-}" ] || cargo build --release --quiet
bin=target/release/iziman
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
while read -r combo; do
  [ -n "$combo" ] || continue
  sets=()
  for kv in $combo; do sets+=(--set "gait.$kv"); done
  d="$tmp/run"
  rm -rf "$d"
  if ! "$bin" run config/human.toml --out "$d" --in-process --no-plots --quiet --trace off "${sets[@]}" 2> "$tmp/err"; then
    echo "$combo | refused: $(grep -m1 '^error' "$tmp/err" | tr '|' ' ')"
    continue
  fi
  check=$("$bin" check "$d" > /dev/null 2>&1 && echo passes || echo FAILS)
  "$bin" compare "$d" --reference builtin --json > "$tmp/cmp.json"
  "$bin" sim "$d" --json > "$tmp/sim.json" 2> /dev/null || true
  python3 - "$combo" "$check" "$tmp/cmp.json" "$tmp/sim.json" <<'PY'
import json, sys
combo, check, cmp, sim = sys.argv[1:]
c = json.load(open(cmp))[0]["likeness"]
like = " ".join(f'{j["r"]:.2f}/{j["rom_deg"]:.0f}°' for j in c["legs"][0]["joints"])
s = json.load(open(sim))
replay = "upright" if s["upright"] else f'falls at {s["fall_time_s"]:.2f} s'
print(f'{combo} | {check} | {like} {c["gait"]["speed_m_s"]:.3f} m/s | {replay}, slip {100 * s["max_slip_foot_lengths"]:.2f} % fl, '
      f'{s["needed_cop_outside_frames"]} frames outside, COM {s["com_rms_error_m"]:.3f} m off', flush=True)
PY
done
