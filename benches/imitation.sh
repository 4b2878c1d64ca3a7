#!/usr/bin/env bash
# The imitation weight's trade-off (docs/HUMAN.md): config/human.toml at weights W, seed
# 1, with the joint limits every weight can walk at (SET, below), each run checked, compared with
# the built-in normative reference and replayed in MuJoCo at 1×. Prints one markdown row a weight:
# r and range of motion of the left leg's hip, knee and ankle, speed, the minimum ZMP margin, the
# replay's verdict (with its loaded feet's slip when upright), its torque energy (to the fall when it falls, and per simulated second) and the frames whose planned
# motion needs a centre of pressure outside its support.
#
#   WEIGHTS="0 0.25 0.5 0.75 1" bash benches/imitation.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=target/release/iziman
weights=${WEIGHTS:-0 0.25 0.5 0.75 1}
set_limits=(--set gait.max_joint_speed_deg_s=1600 --set "walker.limits.ankle_pitch=[-50.0, 45.0]")
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

echo "| w | hip r / ROM | knee r / ROM | ankle r / ROM | speed m/s | min ZMP margin m | check | replay at 1× | energy (per simulated s) | frames needing CoP outside |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for w in $weights; do
  d="$tmp/w$w"
  if ! "$bin" run config/human.toml --out "$d" --in-process --no-plots --quiet --trace off \
    --set gait.imitation="$w" "${set_limits[@]}" 2> "$tmp/err"; then
    echo "| $w | — | — | — | — | — | — | $(tail -c 160 "$tmp/err" | tr '\n|' '  ') | — | — |"
    continue
  fi
  check=$("$bin" check "$d" > /dev/null 2>&1 && echo passes || echo FAILS)
  "$bin" compare "$d" --reference builtin --json > "$tmp/cmp.json"
  "$bin" sim "$d" --json > "$tmp/sim.json" || true
  python3 - "$w" "$check" "$tmp/cmp.json" "$tmp/sim.json" "$d/summary.json" <<'PY'
import json, sys
w, check, cmp, sim, summary = sys.argv[1:]
c = json.load(open(cmp))[0]
s = json.load(open(sim))
m = json.load(open(summary))
left = c["likeness"]["legs"][0]["joints"]
cell = lambda j: f'{j["r"]:.2f} / {j["rom_deg"]:.1f}° (ref {j["reference_rom_deg"]:.1f}°)'
replay = f'upright, slip {100 * s["max_slip_foot_lengths"]:.1f} % fl' if s["upright"] else f'falls at {s["fall_time_s"]:.2f} s of {s["planned_s"]:.2f} s'
print(f'| {w} | {cell(left[0])} | {cell(left[1])} | {cell(left[2])} | {c["likeness"]["gait"]["speed_m_s"]:.3f} '
      f'| {m["min_zmp_margin_m"]:.4f} | {check} | {replay} | {s["torque_energy"]:.3g} ({s["torque_energy"] / s["simulated_s"]:.3g}) '
      f'| {s["needed_cop_outside_frames"]} |')
PY
done
