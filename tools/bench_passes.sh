#!/usr/bin/env bash
# Per-pass GPU times of the default forest (docs/performance.md "Per-pass times"), per-leaf against
# the thesis's per-fragment scheme, side by side in one `sylva bench` run per motion: re-lit frames
# (the sun turns) and camera-only frames (the light is cached). Like for like: leaves only in the
# exchange, one bounce, σ = 0.25 (so that the per-fragment explicit lists fit lavapipe's storage
# range); everything else at assets/default.toml's values (640×480, 4×4 supersampling).
# Writes docs/bench-passes/{relit,camera}.json and prints the Markdown table.
# Usage: bash tools/bench_passes.sh [FRAMES]
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${1:-3}
. tools/lib.sh
bench_init docs/bench-passes
LIKE=(--set indirect.kernel=gaussian --set indirect.sigma=0.25 --set indirect.bounces=1 --set indirect.ground=false --set indirect.bark=false)
for motion in light camera; do
  name=$([ $motion = light ] && echo relit || echo camera)
  "$S" -q bench --motion $motion --frames "$FRAMES" --warmup 1 "${LIKE[@]}" \
    --mode per-leaf,per-fragment --json > "$OUT/$name.json"
done
python3 - "$OUT" "$(git rev-parse --short HEAD)" <<'PY'
import json, sys
out, commit = sys.argv[1], sys.argv[2]
runs = [(n, json.load(open(f"{out}/{n}.json"))) for n in ("relit", "camera")]
d = runs[0][1]
print(f"{d['device']}, {d['image']['width']}×{d['image']['height']}, supersample {d['image']['supersample']}, "
      f"{d['frames']} frames after {d['warmup']} warm-up, medians; commit {commit}\n")
cols = [(n, p) for n, r in runs for p in r["points"]]
label = {"relit": "re-lit", "camera": "camera-only"}
print("| pass (median ms) | " + " | ".join(f"{label[n]}, {p['mode']}" for n, p in cols) + " |")
print("|---|" + "---|" * len(cols))
passes = []
for _, p in cols:
    for k in p["gpu_ms"]:
        if k not in passes:
            passes.append(k)
for k in passes:
    cells = [f"{p['gpu_ms'][k]['median']:.1f}" if k in p["gpu_ms"] else "—" for _, p in cols]
    print(f"| {k} | " + " | ".join(cells) + " |")
print("| **frame (wall)** | " + " | ".join(f"**{p['frame_ms']['median']:.0f}**" for _, p in cols) + " |")
for n, r in runs:
    a, b = r["points"]
    print(f"\n{label[n]}: per-fragment / per-leaf frame time {b['frame_ms']['median'] / a['frame_ms']['median']:.2f}× "
          f"(`frame_time_ratio_to_first` {b['frame_time_ratio_to_first']:.3f})")
PY
