#!/usr/bin/env bash
# Every shipped scene on every shipped architecture at 256x256: prints the markdown table of
# docs/PERFORMANCE.md ("Every scene on every architecture"): cycles, fps, the unit with the
# highest work-derived bound, that bound, its occupancy, cycles / bound, bit exactness, area.
# Usage: bash tests/perf/figures.sh  (from the repository root; SIZE=64 for a quick look).
set -euo pipefail
cargo build --release -q -p vvsim
V=./target/release/vvsim
S=${SIZE:-256}
T=$(mktemp -d)
echo "| arch | scene | cycles | fps at 500 MHz | bottleneck (highest bound) | bound cycles | its occupancy | cycles ÷ bound | bit exact |"
echo "|---|---|---|---|---|---|---|---|---|"
for a in baseline narrow minimal wide; do
  for s in sphere quadrics freeform cloud figure4 figure4-untextured fog offscreen; do
    $V run --no-truth --width "$S" --height "$S" --scene "configs/scenes/$s.ron" \
      --arch "configs/arch/$a.ron" --out "$T/$a-$s" > /dev/null
    python3 - "$T/$a-$s/report.json" "$a" "$s" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); b = r['bound']
n = lambda v: f"{v:,}".replace(',', ' ')
print(f"| {sys.argv[2]} | {sys.argv[3]} | {n(r['cycles'])} | {r['fps']:.1f} | {b['unit']} ({b['work_unit']}) | "
      f"{n(b['bound_cycles'])} | {b['utilization']*100:.1f} % | {r['cycles_over_bound']:.2f} | {r['bit_exact_vs_functional']} |")
PY
  done
done
rm -rf "$T"
