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
# The runs alternate, ROUNDS times (this machine's run-to-run spread is ±10 %): the table gives the
# median over the rounds of each run's median frame, and each round's ratio to its own bench run.
# Writes docs/view-bench/*.json and prints a Markdown table.
# Usage: bash tools/view_bench.sh [FRAMES] [ROUNDS]
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${1:-20}
ROUNDS=${2:-3}
S=${SYLVA:-target/release/sylva}
[ -x "$S" ] || cargo build --release -q
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
OUT=docs/view-bench
rm -rf "$OUT"
mkdir -p "$OUT"
if [ -n "${DISPLAY:-}" ]; then WIN=(); else WIN=(xvfb-run -a); fi
# The light converges over the first frames (shadow, direct light, one bounce a frame): the
# window's figures are taken over the frames after it (`steady_frame_ms`), the bench's after its
# warm-up frames.
VIEW_FRAMES=$((FRAMES + 4))
for r in $(seq 1 "$ROUNDS"); do
  "$S" bench --motion camera --frames "$FRAMES" --warmup 2 --json > "$OUT/bench-camera-$r.json"
  "${WIN[@]}" "$S" view --orbit --frames "$VIEW_FRAMES" --present-mode immediate --json > "$OUT/view-orbit-$r.json"
  "${WIN[@]}" "$S" view --frames "$VIEW_FRAMES" --present-mode immediate --json > "$OUT/view-static-$r.json"
  if [ -n "${OLD:-}" ]; then
    "${WIN[@]}" "$OLD" view --frames "$VIEW_FRAMES" --present-mode immediate --json > "$OUT/view-static-old-$r.json"
  fi
done
python3 - "$OUT" "$(git rev-parse --short HEAD)" "$ROUNDS" <<'PY'
import json, os, statistics, sys
out, commit, rounds = sys.argv[1], sys.argv[2], int(sys.argv[3])
med = statistics.median
def load(name, r):
    path = f"{out}/{name}-{r}.json"
    return json.load(open(path)) if os.path.exists(path) else None
def bench(d):
    p = d["points"][0]
    return p["frame_ms"]["median"], {k: v["median"] for k, v in p["gpu_ms"].items()}
def view(d):
    s = d.get("steady_frame_ms")
    if s:
        return s["median"], d.get("steady_gpu_pass_ms", {})
    # An earlier binary reports every frame (its first frames re-light).
    return d["frame_ms"]["median"], {}
b1 = load("bench-camera", 1)
print(f"{b1['device']}, {b1['image']['width']}×{b1['image']['height']}, supersample "
      f"{b1['image']['supersample']}; {b1['frames']} frames per bench run after {b1['warmup']} warm-up, "
      f"the window's frames after the light converged; {rounds} alternating rounds, median of the "
      f"rounds' medians; commit {commit}\n")
kinds = [
    ("bench-camera", "`sylva bench --motion camera` (render, read-back)", bench),
    ("view-orbit", "`sylva view --orbit` (frames in flight, GPU copy)", view),
    ("view-static", "`sylva view`, static camera", view),
    ("view-static-old", "`sylva view`, static camera, before: one frame in flight, pixels through the host, three images (all frames)", view),
]
rows = []
for name, label, f in kinds:
    runs = [load(name, r) for r in range(1, rounds + 1)]
    if not all(runs):
        continue
    figs = [f(d) for d in runs]
    passes = {k: med([g[k] for _, g in figs if k in g]) for k in {k for _, g in figs for k in g}}
    rows.append((label, [ms for ms, _ in figs], passes))
names = sorted({k for _, _, g in rows for k in g})
print("| frame | frame ms | " + " | ".join(f"{k} ms" for k in names) + " | ratio to the bench, per round |")
print("|---|---|" + "---|" * len(names) + "---|")
base = rows[0][1]
for label, ms, g in rows:
    cells = " | ".join(f"{g[k]:.1f}" if k in g else "—" for k in names)
    ratios = ", ".join(f"{m / b:.2f}" for m, b in zip(ms, base))
    print(f"| {label} | {med(ms):.1f} | {cells} | {ratios} |")
PY
