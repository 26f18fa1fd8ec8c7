#!/usr/bin/env bash
# Equal-quality comparison (issue 4): how many samples per pixel, and how much time, the path tracer
# needs to reach the error of the real-time approximation, both against one high-spp reference.
# Usage: bash tools/equal_quality.sh [WIDTH HEIGHT REF SIGMA]; REF is the reference's spp (rendered
# here) or an EXR of the total component rendered before (tools/results.sh passes its cached one).
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-320}; H=${2:-240}; REF=${3:-256}; SIGMA=${4:-1}
T=$(mktemp -d)
cargo build --release -q
S=target/release/sylva
SIZE=(--set camera.width=$W --set camera.height=$H)
if [[ "$REF" == *.exr ]]; then
  cp "$REF" "$T/ref.exr"
else
  $S reference "${SIZE[@]}" --spp "$REF" --seed 1 --out "$T/ref.exr" --json > "$T/ref.json"
fi
$S render "${SIZE[@]}" --set indirect.sigma=$SIGMA --out "$T/approx.exr" --json > "$T/approx.json"
$S compare "$T/approx.exr" "$T/ref.exr" --json > "$T/approx-cmp.json"
echo "| renderer | spp | seconds | total RMSE | total SSIM |"
echo "|---|---|---|---|---|"
python3 - "$T" approx <<'PY'
import json, sys
t = sys.argv[1]
a = json.load(open(f"{t}/approx.json")); c = json.load(open(f"{t}/approx-cmp.json"))
print(f"| render (σ = {a['indirect']['kernel_sigma'][0]}) | – | {a['total_ms']/1e3:.2f} | {c['rmse']:.4f} | {c['ssim']:.3f} |")
PY
for spp in 1 2 4 8 16 32 64; do
  $S reference "${SIZE[@]}" --spp $spp --seed 7 --out "$T/r$spp.exr" --json > "$T/r$spp.json"
  $S compare "$T/r$spp.exr" "$T/ref.exr" --json > "$T/c$spp.json"
  python3 - "$T" $spp <<'PY'
import json, sys
t, spp = sys.argv[1], sys.argv[2]
r = json.load(open(f"{t}/r{spp}.json")); c = json.load(open(f"{t}/c{spp}.json"))
print(f"| reference | {spp} | {r['stats']['seconds'] + r['stats']['build_seconds']:.2f} | {c['rmse']:.4f} | {c['ssim']:.3f} |")
PY
done
rm -rf "$T"
