#!/usr/bin/env bash
# Exact sum vs far field (issue 9), side by side in each run, on lavapipe or any Vulkan device:
#   1. σ from 0.25 to 4 m on the default forest (62.5k leaves + 14.4k ground patches);
#   2. forest size from 2 to 160 trees (12.5k → 1M leaves) at σ = 0.5 m, no ground.
# Each point: frame time, indirect pass time, exchange memory, indirect-image error vs the exact
# sum. Writes docs/bench-far-field-sigma/ and docs/bench-far-field-scale/ (bench.md/csv/json/svg).
# Usage: tools/bench_far_field.sh [path/to/sylva]   (default: target/release/sylva)
set -euo pipefail
cd "$(dirname "$0")/.."
S=${1:-target/release/sylva}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
small=(--set camera.width=320 --set camera.height=240)
"$S" bench --motion light --frames 1 --warmup 1 --set indirect.kernel=gaussian --sigma 0.25,0.5,1,2 --near all,0.25 "${small[@]}" \
  --out docs/bench-far-field-sigma
# σ = 4 m: the exact sum takes minutes per frame here; the far field alone, and at σ = 2 for scale.
"$S" bench --motion light --frames 1 --warmup 0 --set indirect.kernel=gaussian --sigma 4 --near 0.25 "${small[@]}" \
  --out docs/bench-far-field-sigma4
"$S" bench --motion light --frames 1 --warmup 0 --set indirect.kernel=gaussian --trees 2,8,32,160 --sigma 0.5 --near all,0.25 \
  --set forest.area=[220,220] --set ground.albedo=[0,0,0] --set camera.eye=[2,30,120] "${small[@]}" \
  --out docs/bench-far-field-scale
