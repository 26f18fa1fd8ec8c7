#!/usr/bin/env bash
# The window's frame against the bench's camera-only frame (issue 15), side by side on this
# machine's device: the default forest at 640×480 with a static sun,
# - `sylva bench --motion camera`: the camera orbits (0.05 rad a frame), each frame rendered,
#   tone-mapped and read back to the host by `Renderer::render` (submit, wait);
# - `sylva view --orbit`: the same orbit in a window (xvfb-run where there is no display), frames
#   in flight, the tone-mapped image copied onto the swapchain on the GPU; its frame time is the
#   wall time between presents, over the frames after the light converged.
# With OLD=path/to/an/earlier/sylva, that binary's `view` (no --orbit: a static camera) and the
# new one's without --orbit run too, for the window loop before and after.
# Writes docs/view-bench/*.json and prints a Markdown table.
# Usage: bash tools/view_bench.sh [FRAMES]
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${1:-20}
S=${SYLVA:-target/release/sylva}
[ -x "$S" ] || cargo build --release -q
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
OUT=docs/view-bench
mkdir -p "$OUT"
if [ -n "${DISPLAY:-}" ]; then WIN=(); else WIN=(xvfb-run -a); fi
# The light converges over the first frames (shadow, direct light, one bounce a frame): the
# window's figures are taken over the frames after it (`steady_frame_ms`), the bench's after its
# warm-up frames.
VIEW_FRAMES=$((FRAMES + 4))
"$S" bench --motion camera --frames "$FRAMES" --warmup 2 --json > "$OUT/bench-camera.json"
"${WIN[@]}" "$S" view --orbit --frames "$VIEW_FRAMES" --present-mode immediate --json > "$OUT/view-orbit.json"
"${WIN[@]}" "$S" view --frames "$VIEW_FRAMES" --present-mode immediate --json > "$OUT/view-static.json"
if [ -n "${OLD:-}" ]; then
  "${WIN[@]}" "$OLD" view --frames "$VIEW_FRAMES" --present-mode immediate --json > "$OUT/view-static-old.json"
fi
python3 - "$OUT" "$(git rev-parse --short HEAD)" <<'PY'
import json, os, statistics, sys
out, commit = sys.argv[1], sys.argv[2]
b = json.load(open(f"{out}/bench-camera.json"))
p = b["points"][0]
print(f"{b['device']}, {b['image']['width']}×{b['image']['height']}, supersample "
      f"{b['image']['supersample']}, {b['frames']} frames (bench, after {b['warmup']} warm-up) and "
      f"the window's frames after the light converged, medians; commit {commit}\n")
rows = [("`sylva bench --motion camera` (render + read-back)", p["frame_ms"]["median"], p["gpu_ms"])]
def view(name, label):
    path = f"{out}/{name}.json"
    if not os.path.exists(path):
        return
    v = json.load(open(path))
    steady = v.get("steady_frame_ms")
    if steady:
        rows.append((label, steady["median"], {k: {"median": m} for k, m in v.get("steady_gpu_pass_ms", {}).items()}))
    else:
        # An earlier binary reports every frame (its first frames re-light).
        rows.append((label + " (all frames)", v["frame_ms"]["median"], {}))
view("view-orbit", "`sylva view --orbit` (frames in flight, GPU copy)")
view("view-static", "`sylva view`, static camera")
view("view-static-old", "`sylva view`, static camera, before (one frame, host copy)")
passes = sorted({k for _, _, g in rows for k in g})
print("| frame | frame ms | " + " | ".join(f"{k} ms" for k in passes) + " | ratio to the bench |")
print("|---|---|" + "---|" * len(passes) + "---|")
base = rows[0][1]
for label, ms, g in rows:
    cells = " | ".join(f"{g[k]['median']:.1f}" if k in g else "—" for k in passes)
    print(f"| {label} | {ms:.1f} | {cells} | {ms / base:.2f} |")
PY
