#!/usr/bin/env bash
# Equal-noise speed of `sylva reference` against Mitsuba 3 (issue 18), each with each of its
# samplers, on the same export of the default forest, in one run (docs/mitsuba.md "Equal
# noise"). For every renderer/sampler: seeds 1 and 2 at SPP spp, the render times (sylva's
# `seconds` without its BVH build; Mitsuba's `mi.render` after a 1-spp warm-up, so neither the
# JIT nor a BVH build is timed) and the seed-to-seed RMSE (`sylva compare`, the display metric of
# docs/metrics.md). Noise variance falls as 1/spp, so the time to reach a given noise is
# ∝ seconds × RMSE²; the ratio of those costs is the speed at equal noise. The runs alternate
# renderers so that the machine's load falls on both alike.
#
# Usage: bash tools/mitsuba/equal_noise.sh [RUN_DIR]
#   env: W=256 H=192 SPP=64 (a square: Mitsuba's stratified samplers round to one) ROUNDS=2,
#        SYLVA=target/release/sylva, PYTHON=/tmp/mi-venv/bin/python (tools/mitsuba/setup),
#        SUMMARY_ONLY=1 to summarise RUN_DIR's renders again without rendering.
set -euo pipefail
cd "$(dirname "$0")/../.."
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
W=${W:-256}; H=${H:-192}; SPP=${SPP:-64}; ROUNDS=${ROUNDS:-2}
RUN=${1:-$(mktemp -d /tmp/sylva-equal-noise.XXXXXX)}
mkdir -p "$RUN"
SYLVA=${SYLVA:-target/release/sylva}
[ -x "$SYLVA" ] || cargo build --release -q
PYTHON=${PYTHON:-/tmp/mi-venv/bin/python}
SIZE=(--set "camera.width=$W" --set "camera.height=$H")
if [ -z "${SUMMARY_ONLY:-}" ]; then
"$SYLVA" export "${SIZE[@]}" --out "$RUN/export" > /dev/null
for r in $(seq 1 "$ROUNDS"); do
  for s in 1 2; do
    seed=$((10 * r + s))
    for k in sobol independent; do
      "$SYLVA" reference "${SIZE[@]}" --spp "$SPP" --seed "$seed" --sampler "$k" \
        --out "$RUN/sylva-$k-$r-$s.exr" --json > "$RUN/sylva-$k-$r-$s.json"
    done
    for k in independent multijitter ldsampler; do
      "$PYTHON" tools/mitsuba/render_export.py "$RUN/export" --spp "$SPP" --seed "$seed" \
        --sampler "$k" --warmup --out "$RUN/mitsuba-$k-$r-$s.exr" --json > "$RUN/mitsuba-$k-$r-$s.json"
    done
  done
done
for f in "$RUN"/*-1.exr; do
  b=${f%-1.exr}
  "$SYLVA" compare "$b-1.exr" "$b-2.exr" --json > "$b-noise.json"
done
fi
python3 - "$RUN" "$W" "$H" "$SPP" "$ROUNDS" "$(git rev-parse --short HEAD)" <<'PY'
import glob, json, os, statistics, sys
run, w, h, spp, rounds, commit = sys.argv[1:]
def load(path):
    """A JSON file, past any log line Mitsuba printed before it (its warm-up's sample count)."""
    text = open(path).read()
    return json.loads(text[text.index("{"):])

rows = {}
for name in ["sylva-sobol", "sylva-independent", "mitsuba-independent", "mitsuba-multijitter", "mitsuba-ldsampler"]:
    secs, rmses = [], []
    for r in range(1, int(rounds) + 1):
        for s in (1, 2):
            j = load(f"{run}/{name}-{r}-{s}.json")
            secs.append(j["stats"]["seconds"] if "stats" in j else j["seconds"])
        rmses.append(load(f"{run}/{name}-{r}-noise.json")["rmse"])
    # Seed-to-seed RMSE is √2 × one render's noise; the cost to unit noise is ∝ seconds × RMSE².
    t, e = statistics.median(secs), statistics.mean(rmses)
    rows[name] = {"seconds_median": t, "seconds": secs, "seed_to_seed_rmse": rmses, "rmse": e, "cost": t * e * e}
base = rows["sylva-sobol"]["cost"]
print(f"default forest {w}×{h}, {spp} spp, {rounds} rounds of seed pairs; commit {commit}; CPU, 2 cores\n")
print("| renderer, sampler | render s (median) | seed-to-seed RMSE | time × RMSE² | sylva (Sobol) at equal noise |")
print("|---|---|---|---|---|")
for name, r in rows.items():
    print(f"| {name.replace('-', ', ', 1)} | {r['seconds_median']:.2f} | {r['rmse']:.4f} | {r['cost']:.2e} | **{r['cost'] / base:.2f}×** |")
json.dump({"commit": commit, "width": int(w), "height": int(h), "spp": int(spp), "rows": rows},
          open(f"{run}/equal-noise.json", "w"), indent=1)
print(f"\n(JSON and images in {run})")
PY
