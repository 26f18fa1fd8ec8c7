#!/usr/bin/env bash
# Regenerates docs/results.md and docs/results/: the thesis's Figures 5-2/5-3/5-4 redone for the
# default forest (reference vs approximation vs error heat map per component), the forest bench
# (tools/forest_bench.sh: every forest of tools/forests.sh per component and class), the sweeps over σ,
# supersampling, bounces and the far field's axes with their speed/accuracy plots, the reference's
# own noise, and the equal-quality comparison. Usage: bash tools/results.sh [WIDTH HEIGHT SPP]
# The reference (all components, one path-traced run) is cached in target/reference/ and re-used by
# every sweep here and by tools/ground_sweep.sh (`sylva sweep --reference`).
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-320}; H=${2:-240}; SPP=${3:-4096}
OUT=docs/results
mkdir -p "$OUT"
cargo build --release -q
S=target/release/sylva
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
SIZE=(--set camera.width=$W --set camera.height=$H)
REF=target/reference/default-${W}x${H}-${SPP}
. tools/reference_cache.sh
cached_sweep "$REF" "$OUT" "${SIZE[@]}" --sigma 0.25,0.5,1,auto,mean-free-path
# Figures at the defaults (Laplacian kernel, σ measured: "auto"): approximation, reference, heat map, per component.
for c in sun sky indirect total; do
  $S render "${SIZE[@]}" --component $c --out "$OUT/approx-$c.exr"
  $S compare "$OUT/approx-$c.exr" "$REF/reference-$c.exr" --heatmap "$OUT/heat-$c.png" --json > "$OUT/compare-$c.json"
  $S compare "$OUT/approx-$c.exr" "$REF/reference-$c.exr" --png-a "$OUT/approx-$c.png" --png-b "$OUT/reference-$c.png" > /dev/null
done
# The reference's own noise in the indirect component: a second, independent run at a quarter of the
# samples against it. Noise variance goes as 1/spp, so their difference holds 4 + 1 parts of the
# reference's: its own noise is that RMSE / √5.
$S reference "${SIZE[@]}" --spp $((SPP / 4)) --seed 2 --component indirect --out "$OUT/noise-indirect.exr" > /dev/null
$S compare "$OUT/noise-indirect.exr" "$REF/reference-indirect.exr" --json > "$OUT/noise-indirect.json"
# The forest bench (docs/results/forests.md, its references cached in target/reference/bench-*).
bash tools/forest_bench.sh
# What antialiasing and bounces buy, at the defaults.
$S sweep "${SIZE[@]}" --supersample 1,2,4 --reference "$REF" --frames 1 --out "$OUT/supersample"
$S sweep "${SIZE[@]}" --bounces 1,2,3 --reference "$REF" --frames 1 --out "$OUT/bounces"
python3 - "$OUT" "$W" "$H" "$SPP" "$(git rev-parse --short HEAD)" > docs/results.md <<'PY'
import json, sys
out, w, h, spp, commit = sys.argv[1:]
sw = json.load(open(f"{out}/sweep.json"))
print("# Results: the approximation against the path-traced ground truth\n")
print(f"Default forest (2 bounces, ground and bark in the exchange, 4 × 4 supersampling), {w}×{h}, reference {spp} spp "
      f"({sw['reference']['rays_per_second']/1e6:.2f} M rays/s, {sw['reference']['seconds']:.0f} s), approximation on "
      f"{sw['device']}, commit {commit}. Regenerate with `bash tools/results.sh`.\n")
print("## Per component at the defaults: Laplacian kernel, σ = \"auto\" (thesis Figures 5-2 to 5-4)\n")
print("Columns: approximation (`sylva render`), reference (`sylva reference`), error heat map (`sylva compare --heatmap`, "
      "inferno scale 0 → 0.25 of display value). Both images at the metric's exposure 0.18 / mean luminance of the reference.\n")
print("| component | approximation | reference | error | RMSE | SSIM |\n|---|---|---|---|---|---|")
for c in ["sun", "sky", "indirect", "total"]:
    m = json.load(open(f"{out}/compare-{c}.json"))
    print(f"| {c} | ![](results/approx-{c}.png) | ![](results/reference-{c}.png) | ![](results/heat-{c}.png) | {m['rmse']:.4f} | {m['ssim']:.3f} |")
n = json.load(open(f"{out}/noise-indirect.json"))
print(f"\nThesis anchor for the indirect component: RMSE 0.036, SSIM 0.82 (issue 8 asks for them with the ground "
      f"and bark light included). The reference's own noise: an independent {int(spp)//4}-spp run (seed 2) scores RMSE "
      f"{n['rmse']:.4f} against it; with noise variance ∝ 1/spp the reference's own share is ≈ {n['rmse']/5**0.5:.4f} "
      f"(RMSE / √5), in quadrature in each indirect figure here.\n")
print("What the ground's patches and the bark's vertices add to the exchange, on this forest and on the same forest on a "
      "black ground, with and without each: `docs/ground.md` (`bash tools/ground_sweep.sh`); how the ground terms were "
      "arrived at: `docs/indirect.md`.\n")
print("## The forest bench: every forest of `tools/forests.sh` at the defaults\n")
print(open(f"{out}/forests.md").read())
print("σ's rules (fixed, measured from the canopy, the mean free path; both kernels) on the same forests, leaf-only light "
      "against one-bounce references, with where each gathers its light from: `docs/sigma.md` "
      "(`bash tools/sigma_forests.sh`).\n")
print("The bounces on the same forests, leaf-only and full light, against the path tracer's paths of as many "
      "segments, scored per surface class (leaves, bark, ground): `docs/bounces.md` (`bash tools/bounce_forests.sh`).\n")
print("## Sweep over σ (`sylva sweep --sigma 0.25,0.5,1,auto,mean-free-path`)\n")
print(open(f"{out}/sweep.md").read())
print("\n![error against time](results/sweep.svg)\n")
pts = sw["points"]
best = min(pts, key=lambda p: p["metrics"]["total"]["rmse"])
auto = [p for p in pts if p["settings"].get("indirect.sigma") == "auto"]
if auto:
    a = auto[0]["metrics"]["total"]["rmse"]; b = best["metrics"]["total"]["rmse"]
    print(f"Auto σ ({', '.join(f'{s:.2f}' for s in auto[0]['kernel_sigma'] if s)} m; the ground's kernel is the last but "
          f"one) total RMSE {a:.4f}; best point σ = {best['settings'].get('indirect.sigma')} with {b:.4f} ({100*(a-b)/b:+.1f} %).\n")
for name, title, note in [
    ("supersample", "Supersampling (`sylva sweep --supersample 1,2,4`)",
     "`render.supersample = s` shades s × s samples per pixel and averages them (a box filter, the path tracer's pixel filter). "
     "One sample per pixel aliases every leaf edge; that, not the lighting, is most of the error of the sun component."),
    ("bounces", "Bounces (`sylva sweep --bounces 1,2,3`)",
     "Jacobi iterations of the exchange; each costs one more indirect dispatch (and far-field aggregation)."),
]:
    print(f"## {title}\n\n{note}\n")
    print(open(f"{out}/{name}/sweep.md").read())
    print(f"\n![error against time](results/{name}/sweep.svg)\n")
PY
# Equal quality: the path tracer's own error against spp, beside the approximation's.
{
  echo
  echo "## Equal quality: the approximation against the path tracer's own convergence"
  echo
  echo "\`bash tools/equal_quality.sh $W $H $REF/reference-total.exr auto\` (both against the $SPP-spp reference; the approximation at 4 × 4 and 8 × 8 samples per pixel, its other settings the defaults):"
  echo
  bash tools/equal_quality.sh "$W" "$H" "$REF/reference-total.exr" auto
  echo
  echo "Seconds are each command's wall clock, set-up included, for both renderers alike. The path tracer's time at the approximation's RMSE is interpolated between its two bracketing rows (log time against log RMSE); the last column is that time over the approximation's. On lavapipe both run on the same CPU cores."
} >> docs/results.md
# The far field's axes (issue 9): near radius and opening at σ = 1, against the path tracer and
# against the exact sum (`near = all`).
# (ground_sigma = widest, one bounce: with the ground's own σ the exact sum visits every sender per
# ground patch, more than lavapipe's 65,535 loop iterations per invocation, and would be cut short.)
$S sweep "${SIZE[@]}" --set indirect.ground_sigma=widest --set indirect.bounces=1 --sigma 1 --near all,0.25 --opening 0.5,0.7,1 --reference "$REF" --frames 1 --out "$OUT/far-field"
{
  echo
  echo "## The far field's axes (\`sylva sweep --set indirect.ground_sigma=widest --set indirect.bounces=1 --sigma 1 --near all,0.25 --opening 0.5,0.7,1\`)"
  echo
  echo "The last column is the far field's own cost in accuracy: the relative RMSE of its indirect image against the exact sum's (\`near = all\`; the opening does not apply to it). The ground gathers with the leaves' σ and one bounce here: with its default σ (twice the canopy's height) the exact sum would visit every sender for each ground patch, beyond the 65,535 loop iterations llvmpipe runs per shader invocation (it ends longer loops silently), while the far field visits a few hundred terms."
  echo
  cat "$OUT/far-field/sweep.md"
  echo
  echo "![error against time](results/far-field/sweep.svg)"
} >> docs/results.md
# The EXRs are inputs of the figures, not figures: keep the folders light (the cache keeps the reference).
rm -f "$OUT"/*.exr "$OUT"/*/*.exr "$OUT"/reference.json "$OUT"/*/reference.json
echo "wrote docs/results.md"
