#!/usr/bin/env bash
# What supersampling costs: camera-only frames of the default forest (the light cached, so the
# frame is the forward pass, the sky, the resolve and the tone map) at render.supersample = 1, 2, 4,
# and the per-fragment baseline beside the per-leaf exchange at each (the baseline's kernel sum runs
# per sample). Writes docs/bench-supersample/ (JSON per point) and prints a Markdown table.
# Usage: bash tools/bench_supersample.sh [WIDTH HEIGHT]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-640}; H=${2:-480}
. tools/lib.sh
bench_init docs/bench-supersample
for s in 1 2 4; do
  # σ = 0.25 and one bounce: the per-fragment baseline's lists fit and it does one bounce.
  "$S" bench --motion camera --frames 3 --warmup 1 --set indirect.kernel=gaussian --sigma 0.25 --mode per-leaf,per-fragment \
    --set indirect.bounces=1 --set render.supersample=$s \
    --set camera.width=$W --set camera.height=$H --json > "$OUT/bench-supersample-$s.json"
done
python3 - "$OUT" "$W" "$H" <<'PY'
import json, sys
out, w, h = sys.argv[1:]
print(f"| supersample | samples ({w}×{h} pixels) | mode | forward ms | resolve ms | camera-only frame ms |")
print("|---|---|---|---|---|---|")
for s in [1, 2, 4]:
    d = json.load(open(f"{out}/bench-supersample-{s}.json"))
    for p in d["points"]:
        g = p["gpu_ms"]
        res = g.get("resolve", {}).get("median")
        print(f"| {s} | {int(w)*s}×{int(h)*s} | {p['mode']} | {g['forward']['median']:.0f} | "
              f"{'–' if res is None else f'{res:.0f}'} | {p['frame_ms']['median']:.0f} |")
PY
