#!/usr/bin/env bash
# The forward pass's sampling (issue 14, item 2): camera-only frames of the default forest (the
# light cached: the frame is the forward pass, the sky, the resolve and the tone map) for
# render.supersample × render.msaa = 4×1 (the default, 16 shaded samples per pixel), 2×4 (16
# coverage samples, 4 shaded), 1×4, 2×1 and 1×1, side by side in one `sylva bench` run; then each
# variant's total image against the 4×4 one (same size), and against the 4096-spp reference at
# 320×240 when tools/results.sh has cached it.
# Writes docs/bench-forward/ (bench JSON, comparisons JSON) and prints a Markdown table.
# Usage: bash tools/bench_forward.sh [WIDTH HEIGHT]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-640}; H=${2:-480}
. tools/lib.sh
bench_init docs/bench-forward
REF=target/reference/default-320x240-4096/reference-total.exr
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
VARIANTS=("4 1" "2 4" "1 4" "2 1" "1 1")
args=()
for v in "${VARIANTS[@]}"; do
  set -- $v
  args+=(--variant "s$1-msaa$2:render.supersample=$1;render.msaa=$2")
done
"$S" bench --motion camera --frames 3 --warmup 1 --set camera.width=$W --set camera.height=$H \
  "${args[@]}" --json > "$OUT/forward.json"
echo "[" > "$OUT/compare.json"
first=1
for v in "${VARIANTS[@]}"; do
  set -- $v
  name="s$1-msaa$2"
  "$S" render --set camera.width=$W --set camera.height=$H --set render.supersample=$1 \
    --set render.msaa=$2 --out "$T/$name.exr" 2>/dev/null
  if [ -f "$REF" ]; then
    "$S" render --set camera.width=320 --set camera.height=240 --set render.supersample=$1 \
      --set render.msaa=$2 --out "$T/$name-320.exr" 2>/dev/null
  fi
done
for v in "${VARIANTS[@]}"; do
  set -- $v
  name="s$1-msaa$2"
  vs44=$("$S" compare "$T/$name.exr" "$T/s4-msaa1.exr" --json)
  vsref=null
  [ -f "$REF" ] && vsref=$("$S" compare "$T/$name-320.exr" "$REF" --json)
  [ $first = 1 ] || echo "," >> "$OUT/compare.json"
  first=0
  echo "{\"variant\": \"$name\", \"against_4x4\": $vs44, \"against_reference_320x240\": $vsref}" >> "$OUT/compare.json"
done
echo "]" >> "$OUT/compare.json"
python3 - "$OUT" "$(git rev-parse --short HEAD)" <<'PY'
import json, sys
out, commit = sys.argv[1], sys.argv[2]
b = json.load(open(f"{out}/forward.json"))
c = {x["variant"]: x for x in json.load(open(f"{out}/compare.json"))}
print(f"{b['device']}, {b['image']['width']}×{b['image']['height']}, {b['frames']} camera-only frames after "
      f"{b['warmup']} warm-up, medians; commit {commit}\n")
print("| supersample × msaa | shaded / coverage samples per pixel | forward ms | frame ms | total SSIM vs 4×4 | total RMSE vs 4×4 | total SSIM vs reference (320×240) |")
print("|---|---|---|---|---|---|---|")
for p in b["points"]:
    v = p["variant"]; s, m = v[1:].split("-msaa")
    s, m = int(s), int(m)
    x = c[v]; r = x["against_reference_320x240"]
    ref = "–" if r is None else f"{r['ssim']:.4f}"
    print(f"| {s} × {m} | {s*s} / {s*s*m} | {p['gpu_ms']['forward']['median']:.0f} | {p['frame_ms']['median']:.0f} | "
          f"{x['against_4x4']['ssim']:.4f} | {x['against_4x4']['rmse']:.4f} | {ref} |")
PY
