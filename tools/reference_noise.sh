#!/usr/bin/env bash
# The path tracer's samplers side by side (docs/reference.md "Sampling"): the default forest at
# W×H, for each sample count, two seeds of each sampler (`--sampler sobol | independent`), run in
# turn (sobol, independent, sobol, independent) so that the machine's drift weighs on both alike.
# Noise = the seed-to-seed RMSE / √2 of the total image (`sylva compare`, display metric), time =
# the path tracer's own seconds (BVH build excluded). Equal-noise speed of Sobol over independent
# = (noise_independent / noise_sobol)² × time_independent / time_sobol (variance ∝ 1/time).
# Writes docs/reference-noise.json and prints a Markdown table.
# Usage: bash tools/reference_noise.sh [W H "SPP..."]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-256}
H=${2:-192}
SPPS=${3:-"16 64 256"}
S=${SYLVA:-target/release/sylva}
[ -x "$S" ] || cargo build --release -q
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
OUT=docs/reference-noise.json
echo "[" > "$T/rows.json"
first=1
for spp in $SPPS; do
  for seed in 1 2; do
    for k in sobol independent; do
      "$S" -q reference --set camera.width="$W" --set camera.height="$H" --spp "$spp" \
        --seed "$seed" --sampler "$k" --out "$T/$k-$spp-$seed.exr" --json > "$T/$k-$spp-$seed.json"
    done
  done
  for k in sobol independent; do
    "$S" -q compare "$T/$k-$spp-1.exr" "$T/$k-$spp-2.exr" --json > "$T/$k-$spp-cmp.json"
    [ $first = 1 ] || echo "," >> "$T/rows.json"
    first=0
    python3 - "$T" "$k" "$spp" >> "$T/rows.json" <<'PY'
import json, sys
t, k, spp = sys.argv[1], sys.argv[2], sys.argv[3]
runs = [json.load(open(f"{t}/{k}-{spp}-{s}.json")) for s in (1, 2)]
cmp = json.load(open(f"{t}/{k}-{spp}-cmp.json"))
print(json.dumps({
    "sampler": k, "spp": int(spp),
    "seconds": [r["stats"]["seconds"] for r in runs],
    "seed_rmse": cmp["rmse"], "seed_ssim": cmp["ssim"],
}))
PY
  done
done
echo "]" >> "$T/rows.json"
python3 - "$T/rows.json" "$OUT" "$W" "$H" "$(git rev-parse --short HEAD)" "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)" <<'PY'
import json, sys, math, os
rows = json.load(open(sys.argv[1]))
out, w, h, commit, cpu = sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5], sys.argv[6]
cores = os.cpu_count()
doc = {"scene": "default forest", "width": int(w), "height": int(h), "commit": commit,
       "cpu": cpu, "cpu_threads": cores, "rows": rows}
json.dump(doc, open(out, "w"), indent=1)
print(f"default forest, {w}×{h}, total image; {cpu}, {cores} threads; commit {commit}\n")
print("| spp | sampler | seconds (mean of 2) | noise (seed RMSE / √2) | seed SSIM | variance vs independent | equal-noise speed vs independent |")
print("|---|---|---|---|---|---|---|")
by = {(r["sampler"], r["spp"]): r for r in rows}
for spp in sorted({r["spp"] for r in rows}):
    ind = by[("independent", spp)]
    for k in ("independent", "sobol"):
        r = by[(k, spp)]
        t = sum(r["seconds"]) / 2
        ti = sum(ind["seconds"]) / 2
        noise = r["seed_rmse"] / math.sqrt(2)
        var = (r["seed_rmse"] / ind["seed_rmse"]) ** 2
        speed = (1 / var) * ti / t
        print(f"| {spp} | {k} | {t:.2f} | {noise:.4f} | {r['seed_ssim']:.4f} | {var:.3f} | {speed:.2f}× |")
PY
