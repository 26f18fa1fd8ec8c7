#!/usr/bin/env bash
# Flux budgets of homogeneous disc-leaf canopies (docs/canopy.md): periodic 10 m plots of
# discs (radius 5 cm, uniform random orientation, centres uniform in a 0.2–2.2 m layer), LAI 1
# and 2, red-band-like optics (ρ 0.05, τ 0.015, soil 0.127), sun at 30° zenith; and the same
# plots with black leaves and soil (the direct transmittance, against Beer–Lambert for a
# spherical leaf-angle distribution, exp(−0.5 LAI / cos θ)); the red plots' BRF in the sun's
# principal plane (RAYS/10 rays per direction). Writes docs/canopy-fluxes.json and prints the
# tables. Usage: bash tools/canopy_fluxes.sh [RAYS]
set -euo pipefail
cd "$(dirname "$0")/.."
. tools/lib.sh
RAYS=${1:-600000}
T=$(mktemp -d)
cargo build --release -q
S=target/release/sylva
for LAI in 1 2; do
  python3 tools/disc_canopy.py "$T/lai$LAI.txt" "$LAI"
  for OPTICS in red black; do
    if [[ $OPTICS == red ]]; then R=0.05; TR=0.015; SOIL=0.127; else R=0; TR=0; SOIL=0; fi
    canopy_scene "$T/lai$LAI-$OPTICS.toml" "$LAI" "$SOIL" "$R" "$TR"
    $S fluxes "$T/lai$LAI-$OPTICS.toml" --rays "$RAYS" --json > "$T/lai$LAI-$OPTICS.json"
  done
  # The red canopy's BRF in the sun's principal plane (negative zenith: the forward side).
  $S brf "$T/lai$LAI-red.toml" --zenith=-75:75:15 --azimuth 0 --rays "$((RAYS / 10))" --json > "$T/lai$LAI-brf.json"
done
python3 - "$T" "$(git rev-parse --short HEAD)" <<'PY'
import json, math, sys
t, commit = sys.argv[1], sys.argv[2]
rows, out = [], {"commit": commit, "device": "CPU (sylva fluxes)", "plots": []}
for lai in (1, 2):
    red = json.load(open(f"{t}/lai{lai}-red.json")); black = json.load(open(f"{t}/lai{lai}-black.json"))
    f, b = red["fluxes"], black["fluxes"]
    beer = math.exp(-0.5 * lai / math.cos(math.radians(30)))
    g = lambda x: f"{x['value'][1]:.4f} ± {x['standard_error'][1]:.4f}"
    rows.append(f"| {lai} | {g(f['albedo'])} | {g(f['absorbed_by_leaves'])} | {g(f['absorbed_by_soil'])} | {g(f['reaching_soil'])} | {g(b['reaching_soil'])} | {beer:.4f} |")
    brf = json.load(open(f"{t}/lai{lai}-brf.json"))
    out["plots"].append({"lai": lai, "red": red, "black": black, "beer_lambert_direct": beer, "brf_principal_plane": brf})
json.dump(out, open("docs/canopy-fluxes.json", "w"), indent=1)
print(f"commit {commit}, {red['fluxes']['rays_per_channel']} rays per channel per plot (green channel shown; the optics are grey)\n")
print("| LAI | albedo | absorbed by the leaves | absorbed by the soil | reaching the soil | black canopy: reaching the soil | Beer–Lambert exp(−G·LAI/μ₀), G = ½ |")
print("|---|---|---|---|---|---|---|")
print("\n".join(rows))
print("\nBRF in the sun's principal plane (green channel; view zenith + on the sun's side, the hot spot at +30°, − on the forward side):\n")
print("| view zenith | " + " | ".join(f"LAI {p['lai']}" for p in out["plots"]) + " |")
print("|---|" + "---|" * len(out["plots"]))
dirs = out["plots"][0]["brf_principal_plane"]["brf"]
for i, d in enumerate(dirs):
    z = d["zenith_deg"] if d["azimuth_deg"] < 90 or d["azimuth_deg"] > 270 else -d["zenith_deg"]
    cells = [f"{p['brf_principal_plane']['brf'][i]['value'][1]:.4f} ± {p['brf_principal_plane']['brf'][i]['standard_error'][1]:.4f}" for p in out["plots"]]
    print(f"| {z:+.0f}° | " + " | ".join(cells) + " |")
PY
rm -rf "$T"
