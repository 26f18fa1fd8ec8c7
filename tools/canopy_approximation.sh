#!/usr/bin/env bash
# The approximation's flux budget against the path tracer's counting (docs/canopy.md "The
# approximation's flux budget"), on the homogeneous disc canopies of tools/canopy_fluxes.sh
# (periodic 10 m plots of discs of radius 5 cm with a spherical leaf-angle distribution in a
# 0.2–2.2 m layer, sun at 30° zenith): LAI 1 and 2 with red-band-like optics (ρ 0.05, τ 0.015,
# soil 0.127), the conservative canopy (ρ = τ = 0.5, white soil) and a bright one (ρ 0.4,
# τ 0.3, soil 0.3). `sylva fluxes` counts RAYS sun rays per plot; `sylva fluxes --approximation`
# (GPU) runs BOUNCES bounces (the conservative canopies CONSERVATIVE_BOUNCES) and reports every
# bounce count, with the leaves' absorption in LAYERS (env, default 5) height layers; and the BRF
# in the sun's principal plane both ways (`sylva brf`, RAYS/5 rays per
# direction, and `sylva brf --approximation`). Writes docs/canopy-approximation.json and prints
# the tables; docs/canopy/brf.svg from it (examples/brf_plot.rs).
# Usage: bash tools/canopy_approximation.sh [RAYS] [BOUNCES] [CONSERVATIVE_BOUNCES]
set -euo pipefail
cd "$(dirname "$0")/.."
. tools/lib.sh
RAYS=${1:-300000}; BOUNCES=${2:-8}; CONSERVATIVE_BOUNCES=${3:-32}; LAYERS=${LAYERS:-5}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
cargo build --release -q
S=target/release/sylva
for LAI in 1 2; do
  python3 tools/disc_canopy.py "$T/lai$LAI.txt" "$LAI"
  for OPTICS in red conservative bright; do
    case $OPTICS in
      red) R=0.05; TR=0.015; SOIL=0.127; B=$BOUNCES ;;
      conservative) R=0.5; TR=0.5; SOIL=1.0; B=$CONSERVATIVE_BOUNCES ;;
      bright) R=0.4; TR=0.3; SOIL=0.3; B=$BOUNCES ;;
    esac
    [[ $OPTICS == bright && $LAI == 2 ]] && continue
    canopy_scene "$T/lai$LAI-$OPTICS.toml" "$LAI" "$SOIL" "$R" "$TR" "$B"
    $S fluxes "$T/lai$LAI-$OPTICS.toml" --rays "$RAYS" --layers "$LAYERS" --json > "$T/lai$LAI-$OPTICS-count.json"
    $S fluxes "$T/lai$LAI-$OPTICS.toml" --approximation --layers "$LAYERS" --json > "$T/lai$LAI-$OPTICS-approx.json"
    if [[ $OPTICS != conservative ]]; then
      # The BRF in the sun's principal plane, both ways (negative zenith: the forward side).
      $S brf "$T/lai$LAI-$OPTICS.toml" --zenith=-75:75:15 --azimuth 0 --rays "$((RAYS / 5))" --json > "$T/lai$LAI-$OPTICS-brf-count.json"
      $S brf "$T/lai$LAI-$OPTICS.toml" --zenith=-75:75:15 --azimuth 0 --approximation --json > "$T/lai$LAI-$OPTICS-brf-approx.json"
    fi
  done
done
python3 - "$T" "$(git rev-parse --short HEAD)" <<'PY'
import glob, json, os, sys
t, commit = sys.argv[1], sys.argv[2]
out = {"commit": commit, "plots": []}
for lai, optics in [(1, "red"), (2, "red"), (1, "bright"), (1, "conservative"), (2, "conservative")]:
    c = json.load(open(f"{t}/lai{lai}-{optics}-count.json"))
    a = json.load(open(f"{t}/lai{lai}-{optics}-approx.json"))
    plot = {"lai": lai, "optics": optics, "counted": c, "approximation": a}
    if optics != "conservative":
        plot["brf_traced"] = json.load(open(f"{t}/lai{lai}-{optics}-brf-count.json"))
        plot["brf_approximation"] = json.load(open(f"{t}/lai{lai}-{optics}-brf-approx.json"))
    out["plots"].append(plot)
out["device"] = out["plots"][0]["approximation"]["device"]
json.dump(out, open("docs/canopy-approximation.json", "w"), indent=1)
G = 1  # green channel (the optics are grey)
print(f"commit {commit}; the approximation on {out['device']}; counts: "
      f"{out['plots'][0]['counted']['fluxes']['rays_per_channel']} rays per channel (green channel shown)\n")
print("| canopy | bounces | albedo: counted | approximation | absorbed by the leaves: counted | approximation | absorbed by the soil: counted | approximation | in flight | albedo through the sky view | approximation s |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for p in out["plots"]:
    f, a = p["counted"]["fluxes"], p["approximation"]["approximation"]
    last = a["budgets"][-1]
    v = lambda x: f"{x['value'][G]:.4f} ± {x['standard_error'][G]:.4f}"
    rel = lambda x, y: f"{x:.4f} ({100 * (x / y - 1):+.1f} %)" if y > 0 else f"{x:.4f}"
    print(f"| LAI {p['lai']} {p['optics']} (tiled {a['tiles']} × {a['tiles']}) | {last['bounces']} | {v(f['albedo'])} | "
          f"{rel(last['escaped'][G], f['albedo']['value'][G])} | {v(f['absorbed_by_leaves'])} | "
          f"{rel(last['absorbed_by_leaves'][G], f['absorbed_by_leaves']['value'][G])} | {v(f['absorbed_by_soil'])} | "
          f"{rel(last['absorbed_by_soil'][G], f['absorbed_by_soil']['value'][G])} | {last['in_flight'][G]:.4f} | "
          f"{last['reflected'][G]:.4f} | {p['approximation']['seconds']:.1f} |")
print("\nThe conservative canopies' albedo by the approximation against its bounces (the count is 1 exactly):\n")
cons = [p for p in out["plots"] if p["optics"] == "conservative"]
print("| bounces | " + " | ".join(f"LAI {p['lai']}: albedo | in flight" for p in cons) + " |")
print("|---|" + "---|---|" * len(cons))
n = len(cons[0]["approximation"]["approximation"]["budgets"])
for k in [1, 2, 4, 8, 12, 16, 24, 32]:
    if k >= n:
        continue
    cells = []
    for p in cons:
        b = p["approximation"]["approximation"]["budgets"][k]
        cells.append(f"{b['escaped'][G]:.4f} | {b['in_flight'][G]:.4f}")
    print(f"| {k} | " + " | ".join(cells) + " |")
for p in cons:
    b = p["approximation"]["approximation"]["budgets"]
    inter = b[-1]["intercepted"][G]
    first = next((x["bounces"] for x in b if x["escaped"][G] >= 0.95), None)
    print(f"\nLAI {p['lai']}: intercepted {inter:.4f}; albedo ≥ 0.95 from {first} bounces; after {b[-1]['bounces']}: {b[-1]['escaped'][G]:.4f}")
print("\nThe leaves' absorption per height layer (fraction of the incident sun flux; counted ± its standard error, the approximation by the leaves' centres):\n")
absorbing = [p for p in out["plots"] if p["optics"] != "conservative"]
print("| layer (m) | " + " | ".join(f"LAI {p['lai']} {p['optics']}: counted | approximation" for p in absorbing) + " |")
print("|---|" + "---|---|" * len(absorbing))
for i in reversed(range(len(absorbing[0]["counted"]["fluxes"]["absorbed_by_layer"]))):
    l = absorbing[0]["counted"]["fluxes"]["absorbed_by_layer"][i]
    cells = []
    for p in absorbing:
        c = p["counted"]["fluxes"]["absorbed_by_layer"][i]["absorbed"]
        a = p["approximation"]["approximation"]["absorbed_by_layer"][i]["absorbed"][G]
        cells.append(f"{c['value'][G]:.4f} ± {c['standard_error'][G]:.4f} | {a:.4f} ({100 * (a / c['value'][G] - 1):+.1f} %)")
    print(f"| {l['bottom']:.1f}–{l['top']:.1f} | " + " | ".join(cells) + " |")

brfs = [p for p in out["plots"] if "brf_traced" in p]
print("\nBRF in the sun's principal plane (green channel; view zenith + on the sun's side, the hot spot at +30°, − on the forward side): the path tracer ± its standard error, the approximation and its relative difference\n")
print("| view zenith | " + " | ".join(f"LAI {p['lai']} {p['optics']}: traced | approximation" for p in brfs) + " |")
print("|---|" + "---|---|" * len(brfs))
for i, d in enumerate(brfs[0]["brf_traced"]["brf"]):
    z = d["zenith_deg"] if d["azimuth_deg"] < 90 or d["azimuth_deg"] > 270 else -d["zenith_deg"]
    cells = []
    for p in brfs:
        t = p["brf_traced"]["brf"][i]; a = p["brf_approximation"]["approximation"]["brf"][i]
        cells.append(f"{t['value'][G]:.4f} ± {t['standard_error'][G]:.4f} | {a['value'][G]:.4f} ({100 * (a['value'][G] / t['value'][G] - 1):+.1f} %)")
    print(f"| {z:+.0f}° | " + " | ".join(cells) + " |")
worst = max(abs(p["brf_approximation"]["approximation"]["brf"][i]["value"][G] / p["brf_traced"]["brf"][i]["value"][G] - 1)
            for p in brfs for i in range(len(p["brf_traced"]["brf"])))
print(f"\nLargest difference over every direction and canopy: {100 * worst:.1f} %; the approximation's BRF takes "
      + ", ".join(f"{p['brf_approximation']['seconds']:.1f} s" for p in brfs) + " for the 11 directions (set-up, the light, 11 camera-only frames).")
PY
mkdir -p docs/canopy
cargo run --release -q --example brf_plot -- docs/canopy-approximation.json docs/canopy/brf.svg
