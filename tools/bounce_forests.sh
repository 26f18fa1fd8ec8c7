#!/usr/bin/env bash
# Bounces against the path tracer's multiple scattering (issue 19, item 2): on the forests of
# tools/forests.sh, the exchange with `indirect.bounces` = B (defaults otherwise: the Laplacian
# kernel, σ measured) against the path tracer's indirect image with paths of at most B + 1 segments
# (`--max-depth B+1`: light that has scattered B times before reaching the eye's surface), for
# leaf-only light (black ground) and full light (the scene's ground). Per bounce count: mean
# ratio, RMSE and SSIM (`sylva compare`), and the light each added bounce brings against what the
# path tracer's added depth brings (both in units of the path tracer's one-bounce mean); and the
# mean ratio per surface class (leaves, bark, ground: `sylva reference --classes`,
# `sylva compare --classes`).
# Writes docs/bounces.md.
# Usage: bash tools/bounce_forests.sh [WIDTH HEIGHT SPP]   (BOUNCES="1 2 3 8" to choose)
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-200}; H=${2:-150}; SPP=${3:-256}
BOUNCES=${BOUNCES:-1 2 3 8}
. tools/forests.sh
forests_init "$W" "$H"
compare() { "$S" compare "$@" --json; }
run() { # NAME DESCRIPTION [SCENE] ARGS…
  local name=$1 desc=$2; shift 2
  local scene=() lights=("leaf-only" "full")
  if [[ ${1:-} == *.toml ]]; then scene=("$1"); lights=("leaf-only"); shift; fi
  for light in "${lights[@]}"; do
    local bg=()
    [ "$light" = leaf-only ] && [ ${#scene[@]} -eq 0 ] && bg=(--set ground.albedo=[0,0,0])
    local first=""
    for b in $BOUNCES; do
      local tag="$name-$light-$b"
      "$S" reference "${scene[@]}" "${bg[@]}" "${SZ[@]}" "$@" --component indirect --max-depth $((b + 1)) \
        --spp "$SPP" --out "$T/ref-$tag.exr" --classes "$T/classes-$name.exr" -q
      "$S" render "${scene[@]}" "${bg[@]}" "${SZ[@]}" "$@" --set indirect.bounces=$b --component indirect \
        --out "$T/$tag.exr" -q --json > "$T/$tag.json"
      [ -n "$first" ] || first="$T/ref-$tag.exr"
      compare "$T/$tag.exr" "$T/ref-$tag.exr" --classes "$T/classes-$name.exr" > "$T/$tag-cmp.json"
      compare "$T/$tag.exr" "$first" > "$T/$tag-img1.json"
      compare "$T/ref-$tag.exr" "$first" > "$T/$tag-ref1.json"
      python3 - "$name" "$desc" "$light" "$b" "$T/$tag.json" "$T/$tag-cmp.json" "$T/$tag-img1.json" \
        "$T/$tag-ref1.json" >> "$ROWS" <<'PY'
import json, sys
name, desc, light, b, r, c, i1, r1 = sys.argv[1:]
r, c, i1, r1 = (json.load(open(f)) for f in (r, c, i1, r1))
print(json.dumps({"name": name, "desc": desc, "light": light, "bounces": int(b),
                  "frame_ms": r["frame_ms"], "image_mean": i1["mean_ratio"], "ref_mean": r1["mean_ratio"], **c}))
PY
    done
  done
}
forests_doc run docs/bounces.md <<'PY'
print("# Bounces against the path tracer's multiple scattering\n")
print(f"`bash tools/bounce_forests.sh` (commit {commit}, {device}; {w}×{h}): the exchange with `indirect.bounces = B` "
      "(every other setting the default: the Laplacian kernel, σ measured from the canopy) against the path tracer's "
      f"indirect image of paths of at most B + 1 segments (`sylva reference --component indirect --max-depth B+1 --spp {spp}`), "
      "on the forests of `tools/forests.sh`, with leaf-only light (black ground; the bark keeps its albedo) and full "
      "light (the scene's ground). *Mean ratio*, RMSE and SSIM are `sylva compare`'s (docs/metrics.md). *Added by "
      "bounce B* is the mean of the B-bounce image minus that of the previous row, over the same difference of the "
      "path tracer's images: 1 when the bounces the exchange adds bring what the longer paths bring. The means are in "
      "units of the path tracer's first row (one bounce). *Leaves*, *bark* and *ground* are the mean ratio of each "
      "surface class apart (`sylva compare --classes`, each pixel weighted by the fraction of the path tracer's camera "
      "rays that first hit the class; – where the class covers under 0.5 % of the image, and for the black ground of "
      "leaf-only light).\n")
print("| forest | light | bounces | mean ratio | leaves | bark | ground | RMSE | SSIM | mean (exchange) | mean (path tracer) | added by this bounce, exchange / path tracer |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|")
def shown(r, c):
    # A class under 0.5 % of the image, or the black ground of leaf-only light (its pixels hold
    # only the leaves' edges), has no mean of its own.
    return r["classes"][c]["coverage"] > 0.005 and not (c == "ground" and r["light"] == "leaf-only")
prev = {}
for r in rows:
    key = (r["name"], r["light"])
    added = ""
    if key in prev:
        p = prev[key]
        d_ref = r["ref_mean"] - p["ref_mean"]
        if abs(d_ref) > 1e-9:
            added = f"{(r['image_mean'] - p['image_mean']) / d_ref:.3f}"
    prev[key] = r
    cls = " | ".join(f"{r['classes'][c]['mean_ratio']:.3f}" if shown(r, c) else "–" for c in ("leaves", "bark", "ground"))
    print(f"| {r['desc']} | {r['light']} | {r['bounces']} | {r['mean_ratio']:.3f} | {cls} | {r['rmse']:.4f} | {r['ssim']:.3f} | "
          f"{r['image_mean']:.3f} | {r['ref_mean']:.3f} | {added} |")
print()
print("| light | bounces | mean ratio (lowest … highest) | leaves | bark | ground | RMSE (mean) | SSIM (mean) |\n|---|---|---|---|---|---|---|---|")
for key, g, ratio, errors in summary("light", "bounces"):
    def span(c):
        v = [r["classes"][c]["mean_ratio"] for r in g if shown(r, c)]
        return f"{min(v):.3f} … {max(v):.3f}" if v else "–"
    print(f"| {key[0]} | {key[1]} | {ratio} | {span('leaves')} | {span('bark')} | {span('ground')} | {errors} |")
PY
echo "wrote docs/bounces.md"
