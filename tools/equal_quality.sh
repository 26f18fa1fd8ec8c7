#!/usr/bin/env bash
# Equal-quality comparison (issue 4, issue 14): how much time the path tracer needs to reach the
# error of the real-time approximation, both against one high-spp reference, in one run.
# Usage: bash tools/equal_quality.sh [WIDTH HEIGHT REF SIGMA SUPERSAMPLES]; REF is the reference's
# spp (rendered here) or an EXR of the total component rendered before (tools/results.sh passes
# its cached one); SUPERSAMPLES the approximation's `render.supersample` values (default "4 8").
#
# Every time is the wall clock of the whole command (process start, scene, forest, device and
# shader set-up, the frame or the samples, the EXR written), for both renderers alike. For each
# approximation point the path tracer's time at the same total RMSE is interpolated between its
# two bracketing spp rows (log time against log RMSE); the ratio is that time over the
# approximation's. Prints a Markdown table and the ratios; `EQ_JSON=file` also writes them as JSON.
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-320}; H=${2:-240}; REF=${3:-256}; SIGMA=${4:-auto}; SUPERSAMPLES=${5:-4 8}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
cargo build --release -q
python3 - "$T" "$W" "$H" "$REF" "$SIGMA" "$SUPERSAMPLES" "${EQ_JSON:-}" <<'PY'
import json, math, subprocess, sys, time
t, w, h, ref, sigma, supersamples, out_json = sys.argv[1:]
S = "target/release/sylva"
size = ["--set", f"camera.width={w}", "--set", f"camera.height={h}"]

def run(args):
    start = time.perf_counter()
    subprocess.run([S] + args, check=True, stdout=subprocess.PIPE)
    return time.perf_counter() - start

def compare(img):
    c = subprocess.run([S, "compare", img, f"{t}/ref.exr", "--json"], check=True,
                       stdout=subprocess.PIPE).stdout
    c = json.loads(c)
    return c["rmse"], c["ssim"]

if ref.endswith(".exr"):
    subprocess.run(["cp", ref, f"{t}/ref.exr"], check=True)
else:
    run(["reference", *size, "--spp", ref, "--seed", "1", "--out", f"{t}/ref.exr", "-q"])

approx = []
for ss in supersamples.split():
    secs = run(["render", *size, "--set", f"indirect.sigma={sigma}", "--set",
                f"render.supersample={ss}", "--out", f"{t}/a{ss}.exr", "-q"])
    r, s = compare(f"{t}/a{ss}.exr")
    approx.append({"supersample": int(ss), "seconds": secs, "rmse": r, "ssim": s})
paths = []
for spp in [1, 2, 4, 8, 16, 32, 64, 128]:
    secs = run(["reference", *size, "--spp", str(spp), "--seed", "7", "--out", f"{t}/r{spp}.exr", "-q"])
    r, s = compare(f"{t}/r{spp}.exr")
    paths.append({"spp": spp, "seconds": secs, "rmse": r, "ssim": s})

def reference_time(rmse):
    """The path tracer's seconds and spp at this RMSE (log-log between the bracketing rows), or
    None outside its rows."""
    for a, b in zip(paths, paths[1:]):
        if a["rmse"] >= rmse >= b["rmse"]:
            f = math.log(a["rmse"] / rmse) / math.log(a["rmse"] / b["rmse"])
            return math.exp(math.log(a["seconds"]) + f * math.log(b["seconds"] / a["seconds"])), \
                a["spp"] * (b["spp"] / a["spp"]) ** f
    return None

print("| renderer | supersample / spp | seconds | total RMSE | total SSIM | path tracer at this RMSE | speed at equal quality |")
print("|---|---|---|---|---|---|---|")
for a in approx:
    eq = reference_time(a["rmse"])
    if eq:
        a["reference_seconds"], a["reference_spp"] = eq
        a["ratio"] = eq[0] / a["seconds"]
        at = f"{eq[0]:.2f} s ({eq[1]:.0f} spp)"
        ratio = f"**{a['ratio']:.1f}×**"
    elif a["rmse"] > paths[0]["rmse"]:
        at, ratio = f"below {paths[0]['spp']} spp", f"< {paths[0]['seconds'] / a['seconds']:.1f}×"
    else:
        at, ratio = f"beyond {paths[-1]['spp']} spp", f"> {paths[-1]['seconds'] / a['seconds']:.1f}×"
    print(f"| render (σ = {sigma}) | {a['supersample']} × {a['supersample']} | {a['seconds']:.2f} | "
          f"{a['rmse']:.4f} | {a['ssim']:.3f} | {at} | {ratio} |")
for p in paths:
    print(f"| reference | {p['spp']} spp | {p['seconds']:.2f} | {p['rmse']:.4f} | {p['ssim']:.3f} | | |")
if out_json:
    json.dump({"width": int(w), "height": int(h), "sigma": sigma, "approximation": approx,
               "reference": paths}, open(out_json, "w"), indent=1)
PY
