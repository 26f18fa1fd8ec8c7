#!/usr/bin/env bash
# What the ground and the bark add to the exchange (issue 8): the indirect and total metrics against
# the path tracer with and without the ground's patches (`indirect.ground`) and the bark's vertices
# (`indirect.bark`) in the exchange, on the default
# forest (ground albedo 0.25/0.22/0.18) and on the same forest standing on a black ground (nothing
# for the ground term to add: the thesis's leaf-only setting). Writes docs/ground/ (sweep outputs
# per forest) and docs/ground.md. Usage: bash tools/ground_sweep.sh [WIDTH HEIGHT SPP]
# References are cached in target/reference/ (shared with tools/results.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-320}; H=${2:-240}; SPP=${3:-4096}
S=${SYLVA:-target/release/sylva}
[ -x "$S" ] || cargo build --release -q
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
SIZE=(--set camera.width=$W --set camera.height=$H)
. tools/reference_cache.sh
# sweep NAME CACHE ARGS…: into docs/ground/NAME against the reference cached as CACHE.
sweep() {
  cached_sweep "target/reference/$2-${W}x${H}-${SPP}" "docs/ground/$1" "${SIZE[@]}" "${@:3}"
}
sweep default default --sigma auto --ground true,false --bark true,false --ground-sigma auto,widest
sweep black-ground black-ground --set ground.albedo=[0,0,0] --sigma 1,auto,mean-free-path --bark true,false
COMMIT=$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- src glsl || echo "+changes")
python3 - "$W" "$H" "$SPP" "$COMMIT" > docs/ground.md <<'PY'
import json, sys
w, h, spp, commit = sys.argv[1:]
device = json.load(open("docs/ground/default/sweep.json"))["device"]
print("# What the ground and the bark add to the light exchange\n")
print(f"`bash tools/ground_sweep.sh` (commit {commit}, {device}; {w}×{h}, reference {spp} spp): `sylva sweep` against `sylva reference` "
      "with the ground's patches and the bark's vertices in the exchange (`indirect.ground`, `indirect.bark`: true by "
      "default) and without (both false: the thesis's leaf-only exchange), on the default forest and on the same forest "
      "on a black ground, the kernel the default's (Laplacian; σ as the rows say). Frame times are wall-clock re-lit frames on lavapipe, on 2 shared CPU cores: indicative only.\n")
for name, title in [("default", "Default forest (ground albedo 0.25, 0.22, 0.18)"),
                    ("black-ground", "The same forest on a black ground (`ground.albedo = [0, 0, 0]`)")]:
    sw = json.load(open(f"docs/ground/{name}/sweep.json"))
    print(f"## {title}\n")
    print("| σ | ground in the exchange | ground σ | bark in the exchange | frame ms | indirect RMSE | indirect SSIM | total RMSE | total SSIM |\n|---|---|---|---|---|---|---|---|---|")
    for p in sw["points"]:
        s = p["settings"]; m = p["metrics"]
        if s.get("indirect.ground") == "false" and s.get("indirect.ground_sigma") == "widest":
            continue  # the ground's σ does not apply without the ground
        gs = s.get("indirect.ground_sigma", "–") if s.get("indirect.ground") != "false" else "–"
        print(f"| {s.get('indirect.sigma')} | {s.get('indirect.ground', '(black: nothing to add)')} | {gs} | {s.get('indirect.bark')} | {p['frame_ms']:.0f} | "
              f"{m['indirect']['rmse']:.4f} | {m['indirect']['ssim']:.3f} | {m['total']['rmse']:.4f} | {m['total']['ssim']:.3f} |")
    print()
    pts = [p for p in sw["points"] if not (p["settings"].get("indirect.ground") == "false" and p["settings"].get("indirect.ground_sigma") == "widest")]
    best = min(pts, key=lambda p: p["metrics"]["indirect"]["rmse"])
    base = [p for p in pts if p["settings"].get("indirect.ground", "false") == "false" and p["settings"].get("indirect.bark") == "false"]
    desc = lambda p: ", ".join(f"{k.split('.')[-1]} = {v}" for k, v in p["settings"].items())
    print(f"Best indirect RMSE here: {best['metrics']['indirect']['rmse']:.4f} (SSIM {best['metrics']['indirect']['ssim']:.3f}) with {desc(best)}"
          + (f"; leaves only: {min(b['metrics']['indirect']['rmse'] for b in base):.4f}." if base else ".") + "\n")
PY
# The EXRs are inputs of the tables, not figures: keep the folders light.
rm -f docs/ground/*/*.exr docs/ground/*/reference.json
echo "wrote docs/ground.md"
