#!/usr/bin/env bash
# The forest bench (issue 19, item 4): the approximation at its defaults against the path tracer on
# every forest of tools/forests.sh (and the default forest in the thesis's leaf-only light: black
# ground and bark), scored per component (sun, sky, indirect, total: `sylva sweep`, one point at the
# scene's own settings) and per surface class (leaves, bark, ground: `sylva compare --classes`).
# The defaults include `indirect.bounces = "auto"` (the schema's default), which the forests built
# on the embedded default scene would otherwise not take from it (it names 2 bounces, for speed);
# one more row keeps the default forest at those 2.
# Each forest's reference (every component of one path-traced run) is cached in
# target/reference/bench-NAME-WxH-SPP/ and re-used while its fingerprint (what the path tracer reads
# of the scene) matches; otherwise it is rendered again.
# Writes docs/results/forests.json and docs/results/forests.md (included in docs/results.md by
# tools/results.sh). Usage: bash tools/forest_bench.sh [WIDTH HEIGHT SPP]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-200}; H=${2:-150}; SPP=${3:-1024}
OUT=docs/results
mkdir -p "$OUT"
. tools/forests.sh
. tools/reference_cache.sh
forests_init "$W" "$H"
bench() { # NAME DESCRIPTION [SCENE] ARGS…   (BLACK="ground bark": classes shown as – )
  local name=$1 desc=$2; shift 2
  local scene=()
  if [[ ${1:-} == *.toml ]]; then scene=("$1"); shift; fi
  local ref=target/reference/bench-$name-${W}x${H}-$SPP dir="$T/$name"
  mkdir -p "$dir"
  # (the row's own `--set`s come after, and override)
  set -- --set indirect.bounces=auto "$@"
  cached_sweep "$ref" "$dir" "${scene[@]}" "${SZ[@]}" "$@" --sigma auto > /dev/null
  [ -f "$ref/classes.exr" ] ||
    "$S" reference "${scene[@]}" "${SZ[@]}" "$@" --component sun --spp 64 --out "$T/classes-sun.exr" \
      --classes "$ref/classes.exr" -q
  for c in sun sky indirect total; do
    "$S" render "${scene[@]}" "${SZ[@]}" "$@" --component $c --out "$dir/approx-$c.exr" -q
    "$S" compare "$dir/approx-$c.exr" "$ref/reference-$c.exr" --classes "$ref/classes.exr" --json > "$dir/cmp-$c.json"
  done
  "$S" render "${scene[@]}" "${SZ[@]}" "$@" --out "$dir/stamp.exr" -q --json > "$dir/render.json"
  python3 - "$name" "$desc" "$dir" "$ref" "${BLACK:-}" >> "$ROWS" <<'PY'
import json, sys
name, desc, d, ref, black = sys.argv[1:]
r = json.load(open(f"{d}/render.json"))
row = {"name": name, "desc": desc, "leaves": r["leaves"], "trees": r["trees"],
       "kernel_sigma": r["indirect"]["kernel_sigma"] if r.get("indirect") else None,
       "reference_seconds": json.load(open(f"{ref}/reference.json"))["stats"]["seconds"],
       "black_classes": black.split()}
for c in ["sun", "sky", "indirect", "total"]:
    m = json.load(open(f"{d}/cmp-{c}.json"))
    row[c] = {"rmse": m["rmse"], "ssim": m["ssim"], "mean_ratio": m["mean_ratio"],
              "classes": {k: v for k, v in m.get("classes", {}).items()}}
print(json.dumps(row))
PY
}
BLACK="ground bark" bench leaf-only "the default forest in leaf-only light (black ground and bark)" \
  --set ground.albedo=[0,0,0] --set species.0.bark_albedo=[0,0,0] --set species.1.bark_albedo=[0,0,0]
forests bench "$T"
bench two-bounces "the default forest at the embedded scene's own 2 bounces" --set indirect.bounces=2
forests_stamp "$S" "$T" "${SZ[@]}"
python3 - "$ROWS" "$W" "$H" "$SPP" "$COMMIT" "$DEVICE" "$OUT" <<'PY'
import json, sys
rows, w, h, spp, commit, device, out = sys.argv[1:]
rows = [json.loads(l) for l in open(rows)]
json.dump({"commit": commit, "device": device, "width": int(w), "height": int(h), "spp": int(spp),
           "forests": rows}, open(f"{out}/forests.json", "w"), indent=1)
md = open(f"{out}/forests.md", "w")
def p(s=""): print(s, file=md)
p(f"`bash tools/forest_bench.sh` (commit {commit}, {device}; {w}×{h}, references {spp} spp, cached in "
  "`target/reference/bench-*`): each forest of `tools/forests.sh` and the default forest in leaf-only light, the "
  "approximation at its defaults (`indirect.bounces = \"auto\"`, σ measured) against the path tracer. Per component: RMSE "
  "and SSIM (docs/metrics.md); *mean* is the mean ratio (1 = the right amount of light). Per class: the indirect "
  "component's mean ratio on the pixels of each surface class (`sylva compare --classes`; – under 0.5 % of the image "
  "or a black class). The references hold every path length; the last row keeps the two bounces the embedded "
  "default scene names (for speed). The goals (issue 19): indirect RMSE ≤ 0.02, SSIM ≥ 0.96, each class within ±5 %, total SSIM ≥ 0.98.\n")
p("| forest | sun RMSE / SSIM | sky RMSE / SSIM | indirect RMSE / SSIM / mean | leaves | bark | ground | total RMSE / SSIM |")
p("|---|---|---|---|---|---|---|---|")
def cls(r, k):
    c = r["indirect"]["classes"].get(k)
    shown = c and c["coverage"] >= 0.005 and k not in r["black_classes"]
    return f"{c['mean_ratio']:.3f}" if shown else "–"
for r in rows:
    s, k, i, t = r["sun"], r["sky"], r["indirect"], r["total"]
    p(f"| {r['desc']} | {s['rmse']:.4f} / {s['ssim']:.3f} | {k['rmse']:.4f} / {k['ssim']:.3f} | "
      f"{i['rmse']:.4f} / {i['ssim']:.3f} / {i['mean_ratio']:.3f} | {cls(r, 'leaves')} | {cls(r, 'bark')} | "
      f"{cls(r, 'ground')} | {t['rmse']:.4f} / {t['ssim']:.3f} |")
md.close()
print(open(f"{out}/forests.md").read())
PY
