#!/usr/bin/env bash
# Regenerates docs/results.md and docs/results/: the thesis's Figures 5-2/5-3/5-4 redone for the
# default forest (reference vs approximation vs error heat map per component), the sweep table and
# its speed/accuracy plot. Usage: bash tools/results.sh [WIDTH HEIGHT SPP]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-320}; H=${2:-240}; SPP=${3:-256}
OUT=docs/results
mkdir -p "$OUT"
cargo build --release -q
S=target/release/sylva
SIZE=(--set camera.width=$W --set camera.height=$H)
# The sweep renders the reference once (reference-*.exr) and every point against it.
$S sweep "${SIZE[@]}" --sigma 0.25,0.5,1,auto --spp "$SPP" --frames 1 --out "$OUT"
# Figures at σ = 1: approximation, reference, heat map, per component.
for c in sun sky indirect total; do
  $S render "${SIZE[@]}" --set indirect.sigma=1 --component $c --out "$OUT/approx-$c.exr"
  $S compare "$OUT/approx-$c.exr" "$OUT/reference-$c.exr" --heatmap "$OUT/heat-$c.png" --json > "$OUT/compare-$c.json"
  $S compare "$OUT/approx-$c.exr" "$OUT/reference-$c.exr" --png-a "$OUT/approx-$c.png" --png-b "$OUT/reference-$c.png" > /dev/null
done
python3 - "$OUT" "$W" "$H" "$SPP" > docs/results.md <<'PY'
import json, sys
out, w, h, spp = sys.argv[1:]
sw = json.load(open(f"{out}/sweep.json"))
print("# Results: the approximation against the path-traced ground truth\n")
print(f"Default forest, {w}×{h}, reference {spp} spp ({sw['reference']['rays_per_second']/1e6:.2f} M rays/s, "
      f"{sw['reference']['seconds']:.0f} s), approximation on {sw['device']}. Regenerate with `bash tools/results.sh`.\n")
print("## Per component at σ = 1 (thesis Figures 5-2 to 5-4)\n")
print("Columns: approximation (`sylva render`), reference (`sylva reference`), error heat map (`sylva compare --heatmap`, "
      "inferno scale 0 → 0.25 of display value). Both images at the metric's exposure 0.18 / mean luminance of the reference.\n")
print("| component | approximation | reference | error | RMSE | SSIM |\n|---|---|---|---|---|---|")
for c in ["sun", "sky", "indirect", "total"]:
    m = json.load(open(f"{out}/compare-{c}.json"))
    print(f"| {c} | ![](results/approx-{c}.png) | ![](results/reference-{c}.png) | ![](results/heat-{c}.png) | {m['rmse']:.4f} | {m['ssim']:.3f} |")
print("\nThesis anchor for the indirect component at σ = 1: RMSE 0.036, SSIM 0.82.\n")
print("## Sweep over σ (`sylva sweep --sigma 0.25,0.5,1,auto`)\n")
print(open(f"{out}/sweep.md").read())
print("\n![error against time](results/sweep.svg)\n")
pts = sw["points"]
best = min(pts, key=lambda p: p["metrics"]["total"]["rmse"])
auto = [p for p in pts if p["settings"].get("indirect.sigma") == "auto"]
if auto:
    a = auto[0]["metrics"]["total"]["rmse"]; b = best["metrics"]["total"]["rmse"]
    print(f"Auto σ ({', '.join(f'{s:.2f}' for s in auto[0]['kernel_sigma'] if s)} m) total RMSE {a:.4f}; "
          f"best point σ = {best['settings'].get('indirect.sigma')} with {b:.4f} ({100*(a-b)/b:+.1f} %).")
PY
# Equal quality: the path tracer's own error against spp, beside the approximation's.
{
  echo
  echo "## Equal quality: the approximation against the path tracer's own convergence"
  echo
  echo "\`bash tools/equal_quality.sh $W $H $SPP 0.25\` (both against one $SPP-spp reference; seconds include setup):"
  echo
  bash tools/equal_quality.sh "$W" "$H" "$SPP" 0.25
  echo
  echo "The row of the reference whose RMSE matches the approximation's gives the equal-quality time."
} >> docs/results.md
# The far field's axes (issue 9): near radius and opening at σ = 1, against the path tracer and
# against the exact sum (`near = all`).
# (ground_sigma = widest: with the canopy-high ground σ the exact sum visits ~96 k senders per ground
# patch, more than lavapipe's 65,535 loop iterations per invocation, and would be cut short.)
$S sweep "${SIZE[@]}" --set indirect.ground_sigma=widest --sigma 1 --near all,0.25 --opening 0.5,0.7,1 --spp "$SPP" --frames 1 --out "$OUT/far-field"
{
  echo
  echo "## The far field's axes (\`sylva sweep --set indirect.ground_sigma=widest --sigma 1 --near all,0.25 --opening 0.5,0.7,1\`)"
  echo
  echo "The last column is the far field's own cost in accuracy: the relative RMSE of its indirect image against the exact sum's (\`near = all\`; the opening does not apply to it). The ground gathers with the leaves' σ here: with its default canopy-high σ the exact sum would visit ~96 k senders per ground patch, beyond the 65,535 loop iterations llvmpipe runs per shader invocation (it ends longer loops silently), while the far field visits ~550 terms."
  echo
  cat "$OUT/far-field/sweep.md"
  echo
  echo "![error against time](results/far-field/sweep.svg)"
} >> docs/results.md
# The EXRs are inputs of the figures, not figures: keep the folders light.
rm -f "$OUT"/*.exr "$OUT"/far-field/*.exr
echo "wrote docs/results.md"
