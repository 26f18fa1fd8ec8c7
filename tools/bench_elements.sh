#!/usr/bin/env bash
# What the ground's patches and the bark's vertices cost in the exchange (issue 8): the default forest
# re-lit with leaves only, + ground, + bark, + both, side by side in one run of this script. Per
# point: elements per class, exchange memory, the setup they add (elements: the canopy views of the
# ground; octree), the per-leaf passes' GPU times and the frame. Writes docs/bench-elements/
# (bench-*.json) and prints a Markdown table. Usage: bash tools/bench_elements.sh [WIDTH HEIGHT]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-320}; H=${2:-240}
. tools/lib.sh
bench_init docs/bench-elements
for g in false true; do
  for b in false true; do
    "$S" bench --motion light --frames 3 --warmup 1 --set camera.width=$W --set camera.height=$H \
      --set indirect.kernel=gaussian --set indirect.sigma=1 --set indirect.ground=$g --set indirect.bark=$b --json > "$OUT/bench-ground-$g-bark-$b.json"
  done
done
python3 - "$OUT" <<'PY'
import json, sys
out = sys.argv[1]
print("| ground | bark | leaf / ground / bark elements | exchange MiB | setup: elements ms | setup: octree ms | leaf-direct ms | indirect ms | frame ms |")
print("|---|---|---|---|---|---|---|---|---|")
for g in ["false", "true"]:
    for b in ["false", "true"]:
        d = json.load(open(f"{out}/bench-ground-{g}-bark-{b}.json"))
        p = d["points"][0]; x = p["exchange"]; gm = p["gpu_ms"]; cm = p["cpu_ms"]
        print(f"| {g} | {b} | {x['leaf_elements']:,} / {x['ground_elements']:,} / {x['bark_elements']:,} | "
              f"{p['exchange_bytes']/2**20:.1f} | {cm.get('exchange elements', 0):.0f} | {cm.get('far-field octree', 0):.0f} | "
              f"{gm['leaf-direct']['median']:.1f} | {gm['indirect']['median']:.0f} | {p['frame_ms']['median']:.0f} |")
PY
