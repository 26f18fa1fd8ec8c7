#!/usr/bin/env bash
# σ's rules on several forests (issue 19): the leaf-only exchange (black ground, one bounce) of
# `indirect.sigma` = 1, auto (measured from the canopy, src/indirect/visibility.rs) and
# mean-free-path, each against a one-bounce path-traced indirect image (`--max-depth 2`) of the
# same forest: RMSE, SSIM, relative RMSE and the mean ratio (`sylva compare`). Forests: the
# default one, small trees, dense crowns, sparse crowns with large leaves, and a turbid ball of
# random leaves (a leaf cloud, mean free path 1 m). Writes docs/sigma.md.
# Usage: bash tools/sigma_forests.sh [WIDTH HEIGHT SPP]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-200}; H=${2:-150}; SPP=${3:-256}
BG=(--set ground.albedo=[0,0,0])
. tools/forests.sh
forests_init "$W" "$H"
# kernel:σ pairs compared (RULES="gaussian:1 laplacian:auto" to choose).
RULES=${RULES:-gaussian:1 gaussian:auto laplacian:auto gaussian:mean-free-path laplacian:mean-free-path}
run() { # NAME DESCRIPTION [SCENE] ARGS…
  local name=$1 desc=$2; shift 2
  local scene=("${BG[@]}")
  if [[ ${1:-} == *.toml ]]; then scene=("$1"); shift; fi
  "$S" reference "${scene[@]}" "${SZ[@]}" "$@" --component indirect --max-depth 2 --spp "$SPP" --out "$T/ref-$name.exr" -q
  for rule in $RULES; do
    local kernel=${rule%%:*} sg=${rule#*:}
    "$S" render "${scene[@]}" "${SZ[@]}" "$@" --set indirect.bounces=1 --set indirect.kernel=$kernel \
      --set indirect.sigma=$sg --component indirect --out "$T/$name.exr" -q --json > "$T/$name.json"
    "$S" compare "$T/$name.exr" "$T/ref-$name.exr" --json > "$T/$name-cmp.json"
    python3 - "$name" "$desc" "$kernel" "$sg" "$T/$name.json" "$T/$name-cmp.json" >> "$ROWS" <<'PY'
import json, sys
name, desc, kernel, sg, r, c = sys.argv[1:]
r = json.load(open(r)); c = json.load(open(c))
ind = r["indirect"]
fit = ind.get("kernel_fit") or []
def fit_ms(spans):
    # The measurement's BVH has its own span (shared with the measured sky view).
    k = spans.get("exchange kernel")
    return None if k is None else k + spans.get("scene BVH", 0.0)
leaves = [f for f in fit if f.get("class", "leaves") == "leaves"]
# The profile of the first species with leaves (a forest may leave a species out).
shown = next((f for f in leaves if f["sigma"] is not None and f["profile"]), None)
print(json.dumps({"name": name, "desc": desc, "kernel": kernel, "sigma": sg, "kernel_sigma": ind["kernel_sigma"][:len(leaves) or 2],
                  "profile": shown["profile"] if shown else None,
                  "profile_sigma": shown["sigma"] if shown else None,
                  "fit_ms": fit_ms(r["cpu_ms"]), "leaves": r["leaves"], **c}))
PY
  done
}
forests_doc run docs/sigma.md <<'PY'
print("# σ on several forests\n")
print(f"`bash tools/sigma_forests.sh` (commit {commit}, {device}; {w}×{h}): the leaf-to-leaf light alone — black ground, "
      "one bounce (`indirect.bounces = 1`) — of each rule for `indirect.sigma`, against the path tracer's one-bounce "
      f"indirect image of the same forest (`sylva reference --component indirect --max-depth 2 --spp {spp}`). "
      "*Mean ratio* is the image's mean luminance over the reference's (1 = the right amount of light; "
      "docs/metrics.md); the others are docs/metrics.md's. `auto` measures σ from the canopy "
      "(docs/lighting.md \"Choosing σ\"); `mean-free-path` is the crown's `1/(G u_L)`. The defaults are the Laplacian kernel with `auto`; the Gaussian at σ = 1 m was the default before it.\n")
print("| forest | kernel | σ rule | σ per species (m) | mean ratio | RMSE | SSIM | relative RMSE | σ measured in (ms) |")
print("|---|---|---|---|---|---|---|---|---|")
for r in rows:
    ks = ", ".join(f"{s:.2f}" if s else "–" for s in r["kernel_sigma"])
    ms = f"{r['fit_ms']:.0f}" if r["sigma"] == "auto" and r["fit_ms"] else ""
    print(f"| {r['desc']} | {r['kernel']} | {r['sigma']} | {ks} | {r['mean_ratio']:.3f} | {r['rmse']:.4f} | {r['ssim']:.3f} | "
          f"{r['relative_rmse']:.3f} | {ms} |")
print()
print("| kernel | σ rule | mean ratio (lowest … highest) | RMSE (mean) | SSIM (mean) |\n|---|---|---|---|---|")
for rule, _, ratio, errors in summary("kernel", "sigma"):
    print(f"| {rule[0]} | {rule[1]} | {ratio} | {errors} |")
print("\nThe σ measured in: the `scene BVH` and `exchange kernel` spans of `sylva render --json` (the BVH build, which the measured sky view shares, and the rays).")
# Where the gathered form factor comes from, by distance (the first species): traced, and as the
# exchange gathers it at each kernel's measured σ (`indirect.kernel_fit`'s profile).
import math, os
os.makedirs("docs/sigma", exist_ok=True)
print("\n## Where the light is gathered from\n")
print("Per receiving face, the form factor of the leaves first hit at each distance (traced: *measured*) and the "
      "exchange's `Σ F k` from there at the measured σ, for the first species with leaves, both kernels "
      "(`render --json`'s `indirect.kernel_fit[s].profile`; log-spaced bins, so a bin's height is its share of the "
      "gather). The traced curve's first bin, the leaves closer than about a leaf's size, holds about twice what the "
      "disk form factor gives them, which the matched mean makes up for by gathering too much from a few tenths of a "
      "metre to a metre; past the cutoff (3σ) the kernels gather nothing of the light the rays still find there "
      "(other trees). The Laplacian's tail reaches further; neither has the traced curve's shape.\n")
names = list(dict.fromkeys(r["name"] for r in rows))
for name in names:
    by = {r["kernel"]: r for r in rows if r["name"] == name and r["sigma"] == "auto" and r["profile"]}
    if not by:
        continue
    first = next(iter(by.values()))
    bins = first["profile"]
    xs = [math.log10(math.sqrt(b["d_min"] * b["d_max"])) for b in bins]
    series = [("measured", "#000000", [b["measured"] for b in bins])]
    series += [(f"{k} at σ = {by[k]['profile_sigma']:.2f} m", c, [b["kernel"] for b in by[k]["profile"]])
               for k, c in [("laplacian", "#1f77b4"), ("gaussian", "#ff7f0e")] if k in by]
    W, H, L, B = 520, 300, 60, 40
    x0, x1 = min(xs), max(xs)
    y1 = max(max(v) for _, _, v in series) * 1.1 or 1.0
    px = lambda x: L + (x - x0) / (x1 - x0 or 1) * (W - L - 20)
    py = lambda y: H - B - y / y1 * (H - B - 20)
    svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="11">',
           f'<rect width="{W}" height="{H}" fill="white"/>',
           f'<line x1="{L}" y1="{H-B}" x2="{W-20}" y2="{H-B}" stroke="black"/>',
           f'<line x1="{L}" y1="{H-B}" x2="{L}" y2="20" stroke="black"/>']
    for e in range(math.floor(x0), math.ceil(x1) + 1):
        for m in [1, 2, 5]:
            x = e + math.log10(m)
            if x0 <= x <= x1:
                svg.append(f'<line x1="{px(x):.1f}" y1="{H-B}" x2="{px(x):.1f}" y2="{H-B+4}" stroke="black"/>'
                           f'<text x="{px(x):.1f}" y="{H-B+16}" text-anchor="middle">{10**x:g}</text>')
    for k in range(5):
        y = y1 * k / 4
        svg.append(f'<text x="{L-6}" y="{py(y)+4:.1f}" text-anchor="end">{y:.3f}</text>')
    svg.append(f'<text x="{(L+W-20)/2}" y="{H-6}" text-anchor="middle">distance (m)</text>')
    svg.append(f'<text x="14" y="{(H-B)/2}" text-anchor="middle" transform="rotate(-90 14 {(H-B)/2})">form factor per face in the bin</text>')
    for i, (label, colour, ys) in enumerate(series):
        pts = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in zip(xs, ys))
        svg.append(f'<polyline points="{pts}" fill="none" stroke="{colour}" stroke-width="{2.5 if i == 0 else 1.5}"/>')
        svg.append(f'<text x="{W-30}" y="{34 + 14*i}" text-anchor="end" fill="{colour}">{label}</text>')
    svg.append(f'<text x="{L+6}" y="14">{first["desc"]}</text></svg>')
    open(f"docs/sigma/{name}.svg", "w").write("\n".join(svg))
    print(f"![{first['desc']}](sigma/{name}.svg)\n")
PY
echo "wrote docs/sigma.md"
