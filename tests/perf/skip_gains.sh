#!/usr/bin/env bash
# Measures what each skip saves (docs/PERFORMANCE.md, "What each skip saves") and the texture
# claim on every architecture. For each run prints: name | scene | cycles | cycle-model seconds
# | unit ticks | evaluator quadric bounds | texture busy cycles | PSNR of the cycle image vs
# the float model; then whether each exact skip left the image identical.
# Usage: bash tests/perf/skip_gains.sh  (from the repository root; SIZE=64 for a quick look).
set -euo pipefail
cargo build --release -q -p vvsim
V=./target/release/vvsim
S=${SIZE:-256}
T=$(mktemp -d)
row() { # name scene [args...]
  local name=$1 scene=$2; shift 2
  $V run --no-truth --width "$S" --height "$S" --scene "configs/scenes/$scene.ron" --out "$T/$name" "$@" > /dev/null
  python3 -c "
import json; r = json.load(open('$T/$name/report.json'))
u = r['units']
ev = sum(v['work'] for k, v in u.items() if k.endswith('evaluator'))
tb = sum(v['busy'] for k, v in u.items() if k.endswith('texture'))
print('$name', '$scene', r['cycles'], round(r['host']['cycle_s'], 3), r['unit_ticks'], ev, tb,
      round(r['error']['cycle_vs_float']['psnr_db'], 2), sep=' | ')"
}
same() { cmp -s "$T/$1/image.png" "$T/$2/image.png" && echo "$2: image identical to $1" || echo "$2: image DIFFERS from $1"; }
for s in figure4 figure4-untextured fog cloud offscreen; do row "on-$s" "$s"; done
row no-setup_culling offscreen --set cycle.skips.setup_culling=false; same on-offscreen no-setup_culling
for k in bound_test_culling texture_bypass smart_ticking; do
  row "no-$k" figure4 --set "cycle.skips.$k=false"; same on-figure4 "no-$k"
done
row no-early_termination fog --set algorithm.early_termination=false
$V compare "$T/on-fog/image.png" "$T/no-early_termination/image.png"
row no-uniform_segments cloud --set algorithm.uniform_segments=false
$V compare "$T/on-cloud/image.png" "$T/no-uniform_segments/image.png"
for a in minimal wide narrow; do
  row "$a" figure4 --arch "configs/arch/$a.ron"
  row "$a-untextured" figure4-untextured --arch "configs/arch/$a.ron"
done
rm -rf "$T"
