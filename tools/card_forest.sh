#!/usr/bin/env bash
# Regenerates docs/card-forest.md and docs/card-forest/ (issue 16): the default forest rebuilt
# from imported card trees — its oak written by `sylva export-tree` as a Z-up OBJ + MTL, its
# pine as a glTF 2.0 with KHR_materials_diffuse_transmission (3 × 3 leaves a card, textured
# bark) — scored per component against the path tracer, side by side with the procedural forest
# against its own reference at the same samples, in one run.
# Usage: bash tools/card_forest.sh [WIDTH HEIGHT SPP]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-320}; H=${2:-240}; SPP=${3:-1024}
OUT=docs/card-forest
T=target/card-forest
rm -rf "$T" "$OUT"
mkdir -p "$OUT" "$T"
cargo build --release -q
S=target/release/sylva
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
SIZE=(--set camera.width=$W --set camera.height=$H)

$S export-tree --species oak --out "$T/trees" --up z --only obj --json > "$T/oak.json"
$S export-tree --species pine --out "$T/trees" --only gltf --json > "$T/pine.json"
# The default scene with its two procedural species replaced by the files: the oak's optics
# from the scene (OBJ has no transmittance), the pine's from its glTF.
python3 - "$T" <<'PY'
import re, sys
t = sys.argv[1]
text = open("assets/default.toml").read()
blocks = re.split(r"(?=^\[\[species\]\]\n)", text, flags=re.M)
out = [blocks[0]]
for b in blocks[1:]:
    head, sep, rest = b.partition("\n[")
    lines = head.splitlines()
    name = next(l for l in lines if l.startswith("name")).split("=")[1].strip().strip('"')
    keep = [l for l in lines if l.startswith(("name", "bark_albedo"))]
    if name == "oak":
        keep += [l for l in lines if l.startswith(("leaf_reflectance", "leaf_transmittance"))]
        keep += ['obj = "trees/oak.obj"', 'up = "z"']
    else:
        keep += [f'gltf = "trees/{name}.gltf"']
    out.append("\n".join(["[[species]]"] + [l for l in keep if l != "[[species]]"]) + "\n" + (sep + rest if sep else ""))
cards = "".join(out)
open(f"{t}/card-forest.toml", "w").write(cards)
# One oak at the origin, from its card file and from the generator.
one = lambda s: re.sub(r"^\[forest\]\n(?:[^\[\n].*\n|\n)*", "", s, flags=re.M) + \
    '\n[[tree]]\nspecies = "oak"\nposition = [0.0, 0.0, 0.0]\n'
open(f"{t}/one-oak.toml", "w").write(one(cards))
open(f"{t}/one-procedural-oak.toml", "w").write(one(text))
PY

# Both forests against their own references, one sweep point each (σ measured: "auto").
$S sweep "$T/card-forest.toml" "${SIZE[@]}" --sigma auto --spp "$SPP" --frames 1 --out "$T/cards" > /dev/null
$S sweep "${SIZE[@]}" --sigma auto --spp "$SPP" --frames 1 --out "$T/procedural" > /dev/null
$S render "$T/card-forest.toml" "${SIZE[@]}" --out "$T/cards-total.exr" --json > "$T/cards-render.json"
$S compare "$T/cards-total.exr" "$T/cards/reference-total.exr" --heatmap "$OUT/heat-total.png" \
  --png-a "$OUT/cards-total.png" --png-b "$OUT/reference-total.png" > /dev/null
$S render "${SIZE[@]}" --out "$T/procedural-total.exr" --json > "$T/procedural-render.json"
$S compare "$T/procedural-total.exr" "$T/procedural/reference-total.exr" --png-a "$OUT/procedural-total.png" > /dev/null
# One tree close up: the card oak and the procedural oak it was written from.
CLOSE=(--set camera.width=480 --set camera.height=360 --set "camera.eye=[0.0, 4.5, 9.0]" --set "camera.target=[0.0, 4.0, 0.0]")
$S render "$T/one-oak.toml" "${CLOSE[@]}" --out "$OUT/oak-cards.png"
$S render "$T/one-procedural-oak.toml" "${CLOSE[@]}" --out "$OUT/oak-procedural.png"

python3 - "$T" "$W" "$H" "$SPP" "$(git rev-parse --short HEAD)" > docs/card-forest.md <<'PY'
import json, sys
t, w, h, spp, commit = sys.argv[1:]
cards = json.load(open(f"{t}/cards/sweep.json"))
proc = json.load(open(f"{t}/procedural/sweep.json"))
rj = json.load(open(f"{t}/cards-render.json"))
oak, pine = (json.load(open(f"{t}/{s}.json"))["figures"] for s in ("oak", "pine"))
proc_leaves = json.load(open(f"{t}/procedural-render.json"))["leaves"]
# A card is n leaf widths × n leaf lengths (leaf_size, width 0.6 of it), at each tree's scale 1.
import re as _re
def leaf_size(name):
    text = open("assets/default.toml").read()
    block = text.split(f'name = "{name}"')[1].split("[[")[0]
    return float(_re.search(r"leaf_size = ([0-9.]+)", block).group(1))
oak_card = (3 * 0.6 * leaf_size("oak"), 3 * leaf_size("oak"))
pine_card = (3 * 0.6 * leaf_size("pine"), 3 * leaf_size("pine"))
print("# The default forest from imported card trees\n")
print(f"Regenerate with `bash tools/card_forest.sh` (commit {commit}, {cards['device']}, {w}×{h}, "
      f"references {spp} spp, approximation at the defaults: 4 × 4 samples, σ measured). "
      "The forest's oak and pine were written by `sylva export-tree` (docs/assets.md \"Card trees from sylva\") "
      "and read back as a tree tool's files would be:\n")
print(f"- **oak**: a Z-up OBJ + MTL (`up = \"z\"`), {oak['cards']} cards of {oak['leaves_per_card']} leaves "
      f"(leaf area {oak['leaf_area']:.1f} m² a tree), the leaves found by their `map_d`, the bark's `map_Kd` texture, "
      "the leaf optics from the scene;")
print(f"- **pine**: a glTF 2.0 file, {pine['cards']} cards of {pine['leaves_per_card']} leaves "
      f"(leaf area {pine['leaf_area']:.1f} m² a tree), `alphaMode: MASK`, the leaf optics from its "
      "`KHR_materials_diffuse_transmission`, the bark's `baseColorTexture`.\n")
ks = cards["points"][0]["kernel_sigma"]
cells = {c["species"]: c["cell"] for c in rj["card_cells_m"]}
print(f"The exchange holds {rj['leaves']} leaves for the forest's {rj['trees']} trees (the procedural forest: "
      f"{proc_leaves} leaves). A card larger than its species' cells is cut into them (docs/assets.md \"Large cards "
      f"in the exchange\": a quarter of the crown's mean free path under `sigma = \"auto\"`): cells of "
      f"{cells['oak']:.2f} m (oak) and {cells['pine']:.2f} m (pine) against cards of {oak_card[0]:.2f} × "
      f"{oak_card[1]:.2f} m and {pine_card[0]:.2f} × {pine_card[1]:.2f} m; the measured σ is {ks[0]:.2f} and "
      f"{ks[1]:.2f} m.\n")
print("| forest | frame ms | sun RMSE | sun SSIM | sky RMSE | sky SSIM | indirect RMSE | indirect SSIM | total RMSE | total SSIM |")
print("|---|---|---|---|---|---|---|---|---|---|")
for label, sw in (("card trees", cards), ("procedural (the same run)", proc)):
    p = sw["points"][0]
    m = p["metrics"]
    cells = " | ".join(f"{m[c]['rmse']:.4f} | {m[c]['ssim']:.3f}" for c in ("sun", "sky", "indirect", "total"))
    print(f"| {label} | {p['frame_ms']:.0f} | {cells} |")
print(f"\nBoth against their own {spp}-spp reference, whose noise is in every figure (docs/results.md has the "
      "procedural forest against 4096 spp).\n")
print("| card forest (`sylva render`) | reference (`sylva reference`) | error (0 → 0.25 of display) | procedural forest |")
print("|---|---|---|---|")
print("| ![](card-forest/cards-total.png) | ![](card-forest/reference-total.png) | ![](card-forest/heat-total.png) | ![](card-forest/procedural-total.png) |\n")
print("One oak close up, from its card file (left) and as the generator grows it (right):\n")
print("| card oak (OBJ, Z up) | procedural oak |\n|---|---|")
print("| ![](card-forest/oak-cards.png) | ![](card-forest/oak-procedural.png) |")
PY
echo "wrote docs/card-forest.md"
