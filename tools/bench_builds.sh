#!/usr/bin/env bash
# Two builds of sylva side by side (issue 14): what a change that is not a setting costs or saves.
# Builds the commits A and B (git worktrees and cargo target directories of their own under
# target/bench-builds/, built from scratch: cargo's fingerprints do not name the worktree, so a
# target directory shared with, or copied from, another checkout can keep another commit's binary
# and call it fresh), then runs them in turn, ROUNDS times, on the
# same machine so that its drift weighs on both alike:
#   - a one-shot render of the default forest at 320×240 (wall clock of the whole command: process
#     start, set-up, the frame, the EXR written; and `sylva render --json`'s frame and passes);
#   - re-lit frames at 640×480 (`sylva bench --motion light --frames 2 --warmup 2`: the sun turns
#     every frame; the first warm-up frame writes the cached pair weights).
# Prints a Markdown table of the medians over the rounds, B's over A's, and the device. Also checks
# that the two builds' one-shot images agree (`sylva compare`: relative RMSE).
# Usage: bash tools/bench_builds.sh A B [ROUNDS]   (A, B: anything `git rev-parse` takes)
# The worktrees and builds stay for a later run (`rm -rf target/bench-builds && git worktree
# prune` removes them).
set -euo pipefail
cd "$(dirname "$0")/.."
A=$(git rev-parse --short "${1:?usage: bench_builds.sh A B [ROUNDS]}")
B=$(git rev-parse --short "${2:?usage: bench_builds.sh A B [ROUNDS]}")
ROUNDS=${3:-4}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
DIR=target/bench-builds
mkdir -p "$DIR"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
for rev in "$A" "$B"; do
  wt="$DIR/src-$rev"
  [ -d "$wt" ] || git worktree add -q --detach "$wt" "$rev"
  target=$(realpath -m "$DIR/target-$rev")
  (cd "$wt" && CARGO_TARGET_DIR="$target" cargo build --release -q)
  cp "$target/release/sylva" "$DIR/sylva-$rev"
done
python3 - "$T" "$A" "$B" "$ROUNDS" "$DIR" <<'PY'
import json, statistics, subprocess, sys, time
t, a, b, rounds, d = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5]
size = lambda w, h: ["--set", f"camera.width={w}", "--set", f"camera.height={h}"]
rows = {}  # (build, measure) -> [values]
device = None

def add(build, key, value):
    rows.setdefault((build, key), []).append(value)

for r in range(rounds):
    for build in (a, b):
        exe = f"{d}/sylva-{build}"
        start = time.perf_counter()
        out = subprocess.run([exe, "render", *size(320, 240), "--out", f"{t}/{build}.exr",
                              "--json", "-q"], check=True, stdout=subprocess.PIPE).stdout
        wall = time.perf_counter() - start
        add(build, "one-shot 320×240: wall clock s", wall)
        j = json.loads(out)
        device = j["device"]
        # (the set-up's spans differ between builds; what lies outside the frame does not)
        add(build, "one-shot: outside the frame (set-up, compiles, output) s",
            wall - j["frame_ms"] / 1e3)
        add(build, "one-shot: frame ms", j["frame_ms"])
        for k, v in j["gpu_ms"].items():
            if v >= 1.0:
                add(build, f"one-shot: {k} ms", v)
        out = subprocess.run([exe, "bench", "--motion", "light", "--frames", "2", "--warmup", "2",
                              "--json", "-q"], check=True, stdout=subprocess.PIPE).stdout
        p = json.loads(out)["points"][0]
        add(build, "re-lit 640×480: frame ms", p["frame_ms"]["median"])
        for k, v in p["gpu_ms"].items():
            if v["median"] >= 1.0:
                add(build, f"re-lit: {k} ms", v["median"])
cmp = json.loads(subprocess.run([f"{d}/sylva-{b}", "compare", f"{t}/{b}.exr", f"{t}/{a}.exr",
                                 "--json"], check=True, stdout=subprocess.PIPE).stdout)
keys = []
for (build, key) in rows:
    if key not in keys:
        keys.append(key)
print(f"{device}; builds {a} (A) and {b} (B) run in turn, {rounds} rounds, medians")
print()
print(f"| | A {a} | B {b} | B / A |")
print("|---|---|---|---|")
for k in keys:
    va, vb = rows.get((a, k)), rows.get((b, k))
    if not va or not vb:
        continue
    ma, mb = statistics.median(va), statistics.median(vb)
    fmt = (lambda x: f"{x:.2f}") if k.endswith(" s") else (lambda x: f"{x:.0f}")
    print(f"| {k} | {fmt(ma)} | {fmt(mb)} | {mb / ma:.2f} |")
print()
print(f"One-shot total images, B against A: relative RMSE {cmp['relative_rmse']:.2g}, "
      f"mean ratio {cmp['mean_ratio']:.6f}.")
PY
