#!/usr/bin/env bash
# Measures what each skip saves (docs/PERFORMANCE.md, "What each skip saves") and the texture
# claim on every architecture. Prints scene, cycles, cycle-model seconds, unit ticks and the
# cycle image's PSNR against the float model for each run, then whether each exact skip left
# the image identical. Usage: bash tests/perf/skip_gains.sh  (from the repository root).
set -euo pipefail
cargo build --release -q -p vvsim
V=./target/release/vvsim
B=configs/arch/baseline.ron
T=$(mktemp -d)
for k in setup_culling bound_test_culling texture_bypass smart_ticking; do
  sed "s/$k: true/$k: false/" $B > "$T/no-$k.ron"
done
row() { # name scene [args...]
  local name=$1 scene=$2; shift 2
  $V run --no-truth --scene "configs/scenes/$scene.ron" --out "$T/$name" "$@" > /dev/null
  python3 -c "
import json; r = json.load(open('$T/$name/report.json'))
print('$name', '$scene', r['cycles'], round(r['host']['cycle_s'], 3), r['unit_ticks'],
      round(r['error']['cycle_vs_float']['psnr_db'], 2), sep=' | ')"
}
for s in figure4 figure4-untextured fog cloud; do row "on-$s" "$s"; done
for k in setup_culling bound_test_culling texture_bypass smart_ticking; do
  row "no-$k" figure4 --arch "$T/no-$k.ron"
  cmp -s "$T/on-figure4/image.png" "$T/no-$k/image.png" && echo "no-$k: image identical" || echo "no-$k: image DIFFERS"
done
row no-early_termination fog --no-early-termination
$V compare "$T/on-fog/image.png" "$T/no-early_termination/image.png"
row no-uniform_segments cloud --no-uniform-segments
$V compare "$T/on-cloud/image.png" "$T/no-uniform_segments/image.png"
for a in minimal wide narrow; do
  row "$a" figure4 --arch "configs/arch/$a.ron"
  row "$a-untextured" figure4-untextured --arch "configs/arch/$a.ron"
done
rm -rf "$T"
