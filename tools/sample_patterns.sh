#!/usr/bin/env bash
# What the equal-quality ratio is made of (issue 14, docs/performance.md): the approximation's
# total error against the path tracer as a function of its coverage samples per pixel and their
# pattern. One render at 16 × the image's width and height with one sample per pixel holds a
# 16 × 16 grid of samples in every pixel; `examples/sample_patterns.rs` resolves it with regular
# grids (what render.supersample does) and rank-1 lattices at equal counts; each is scored
# against the reference. Usage: bash tools/sample_patterns.sh [WIDTH HEIGHT REF.exr]
# (REF: the total component of a high-spp reference at WIDTH × HEIGHT; default the cache of
# tools/results.sh, rendered at 1024 spp when absent).
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-320}; H=${2:-240}; REF=${3:-target/reference/default-${W}x${H}-4096/reference-total.exr}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
cargo build --release -q
cargo build --release -q --example sample_patterns
S=target/release/sylva
T=target/sample-patterns
mkdir -p "$T"
if [ ! -f "$REF" ]; then
  REF="$T/reference-total.exr"
  $S reference --set camera.width=$W --set camera.height=$H --spp 1024 --seed 1 --out "$REF" -q
fi
$S render --set camera.width=$((16 * W)) --set camera.height=$((16 * H)) --set render.supersample=1 --out "$T/big.exr" -q
target/release/examples/sample_patterns "$T/big.exr" 16 "$T/patterns" > "$T/patterns.txt"
echo "| pattern | samples per pixel | total RMSE | total SSIM |"
echo "|---|---|---|---|"
while read -r name n; do
  $S compare "$T/patterns/$name.exr" "$REF" --json | python3 -c "
import json, sys; d = json.load(sys.stdin); print(f\"| $name | $n | {d['rmse']:.5f} | {d['ssim']:.4f} |\")"
done < "$T/patterns.txt"
echo
echo "llvmpipe's own $W×$H renders at render.supersample = 4 and 8, for comparison (their grid is offset from the 16 × 16 one's):"
for s in 4 8; do
  $S render --set camera.width=$W --set camera.height=$H --set render.supersample=$s --out "$T/ss$s.exr" -q
  $S compare "$T/ss$s.exr" "$REF" --json | python3 -c "
import json, sys; d = json.load(sys.stdin); print(f\"- supersample $s: total RMSE {d['rmse']:.5f}, SSIM {d['ssim']:.4f}\")"
done
echo "(commit $(git rev-parse --short HEAD), reference $REF)"
