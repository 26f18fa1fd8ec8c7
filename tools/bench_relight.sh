#!/usr/bin/env bash
# Re-lit frames before and after the grouped exchange (issue 14), side by side in one `sylva bench`
# run per table, on this machine's device, with the device's roofline:
# - the default forest at 640×480, every frame re-lit (the sun turns): the per-receiver walk of
#   earlier versions (`indirect.receivers = "single"`, opening 0.7, aggregates of ≥ 16 senders),
#   the grouped exchange evaluating its pair weights every bounce (`indirect.cache = false`), the
#   cached pair weights with one forward image per component (`render.outputs = "components"`,
#   the previous version's defaults) and the defaults (grouped receivers, opening 1.4, aggregates
#   of ≥ 4, cached pair weights, the total drawn alone); the first three draw one image per
#   component, as earlier versions did;
# - the thesis's per-fragment scheme against per-leaf, leaves only, like for like (σ = 0.25 so
#   that its explicit lists fit, one bounce, no ground or bark in the exchange).
# Writes docs/bench-relight/{relight,per-fragment}.json and prints Markdown tables.
# Usage: bash tools/bench_relight.sh [FRAMES]
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES=${1:-2}
. tools/lib.sh
bench_init docs/bench-relight
BEFORE='before:indirect.receivers=single;indirect.opening=0.7;indirect.min_aggregate=16;render.outputs=components'
# Two warm-up frames: the first exchange writes the cached pair weights, and the first that reads
# them runs a shader variant llvmpipe compiles on its first dispatch.
"$S" bench --motion light --frames "$FRAMES" --warmup 2 --roofline --set indirect.kernel=gaussian --set indirect.sigma=1 \
  --variant "$BEFORE" --variant 'live:indirect.cache=false;render.outputs=components' \
  --variant 'cached:render.outputs=components' --variant 'after:' --json > "$OUT/relight.json"
"$S" bench --motion light --frames "$FRAMES" --warmup 2 \
  --set indirect.kernel=gaussian --set indirect.sigma=0.25 --set indirect.bounces=1 --set indirect.ground=false --set indirect.bark=false \
  --variant 'per-fragment:indirect.mode=per-fragment' --variant 'per-leaf:' --json > "$OUT/per-fragment.json"
python3 - "$OUT" "$(git rev-parse --short HEAD)" <<'PY'
import json, sys
out, commit = sys.argv[1], sys.argv[2]
def table(name):
    d = json.load(open(f"{out}/{name}.json"))
    pts = d["points"]
    passes = sorted({k for p in pts for k in p["gpu_ms"]})
    print(f"{d['device']}, {d['image']['width']}×{d['image']['height']}, supersample {d['image']['supersample']}, "
          f"{d['frames']} re-lit frames after {d['warmup']} warm-up, medians; commit {commit}\n")
    print("| | " + " | ".join(p["variant"] for p in pts) + " |")
    print("|---|" + "---|" * len(pts))
    for k in passes:
        print(f"| {k} ms | " + " | ".join(f"{p['gpu_ms'].get(k, {}).get('median', 0):.1f}" for p in pts) + " |")
    print("| **frame ms** | " + " | ".join(f"**{p['frame_ms']['median']:.0f}**" for p in pts) + " |")
    base = pts[0]["frame_ms"]["median"]
    print("| speed-up | " + " | ".join(f"{base / p['frame_ms']['median']:.2f}×" for p in pts) + " |")
    ind = [p["gpu_ms"].get("indirect", {}).get("median") for p in pts]
    if all(ind):
        print("| exchange speed-up | " + " | ".join(f"{ind[0] / i:.2f}×" for i in ind) + " |")
    def terms(p):
        x = p["exchange"]; f = x.get("far_field") or {}
        return f.get("list_terms_per_element") or x["neighbours_per_leaf"]
    print("| terms per element | " + " | ".join(f"{terms(p):.0f}" for p in pts) + " |")
    print("| shadow map texels | " + " | ".join(str(p.get("shadow_map") or "–") for p in pts) + " |")
    print("| exchange MiB | " + " | ".join(f"{p['exchange']['memory_bytes'] / 2**20:.1f}" for p in pts) + " |")
    el = [p["exchange"]["leaf_elements"] + p["exchange"]["ground_elements"] + p["exchange"]["bark_elements"] for p in pts]
    print("| exchange bytes per element | " + " | ".join(f"{p['exchange']['memory_bytes'] / e:.0f}" for p, e in zip(pts, el)) + " |")
    r = [p.get("roofline") for p in pts]
    if all(r):
        print("| exchange terms/s | " + " | ".join(f"{x['terms_per_second']:.3g}" for x in r) + " |")
        pct = lambda v: "–" if v is None else f"{100 * v:.1f} %"
        print("| fraction of the FMA peak | " + " | ".join(pct(x['fraction_of_fma_peak']) for x in r) + " |")
        print("| cached weights read, GB/s | " + " | ".join("–" if x.get('pair_cache_gbs') is None else f"{x['pair_cache_gbs']:.2f}" for x in r) + " |")
        print("| fraction of the copy bandwidth | " + " | ".join(pct(x.get('fraction_of_bandwidth')) for x in r) + " |")
        print(f"\nRoofline of {d['device']}: FMA {d['roofline']['fma_gflops']:.1f} GFLOP/s, "
              f"memory {d['roofline']['bandwidth_gbs']:.1f} GB/s (`sylva bench --roofline`).")
    print()
table("relight")
table("per-fragment")
PY
