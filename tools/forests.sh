# Sourced by the scripts that score the exchange on several forests (tools/sigma_forests.sh,
# tools/bounce_forests.sh, tools/forest_bench.sh): the forests, defined once.
#   forests_init W H   the scripts' common set-up: S (sylva, $SYLVA or the release build, built when
#                      missing), XDG_RUNTIME_DIR, T (a scratch directory removed at exit), SZ (the
#                      image size as `--set`s), ROWS ($T/rows.jsonl) and the turbid ball in T;
#   forests_setup DIR  writes the turbid ball's leaf cloud and scene into DIR (ball.txt, ball.toml);
#   forests RUN DIR    calls `RUN NAME DESCRIPTION [SCENE] ARGS…` once per forest: the default forest,
#                      small trees, dense crowns, sparse crowns with large leaves, a conifer stand,
#                      the default forest under a low sun and seen from inside the stand (`--set`
#                      overrides of the default scene) and the turbid ball (DIR/ball.toml, a leaf
#                      cloud of mean free path 1 m with no ground and no bark).
#   forests_stamp SYLVA DIR ARGS…  sets COMMIT (this commit, "+changes" when src/ or glsl/ differ
#                      from it) and DEVICE (the device `SYLVA render ARGS…` runs on) for the doc.
#   forests_doc RUN DOC  (after forests_init) runs `forests RUN $T` and forests_stamp, then writes DOC
#                      by the Python on stdin, after a preamble that sets rows (the lines of ROWS,
#                      parsed), w, h, spp (the caller's W, H, SPP), commit and device, and defines
#                      summary(FIELD…): per group of rows with the same FIELD… values (in the order
#                      first met), the values, the group, its mean ratio as "lowest … highest" and its
#                      mean RMSE and SSIM as "RMSE | SSIM".
forests_stamp() {
  local s=$1 dir=$2; shift 2
  COMMIT=$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- src glsl || echo "+changes")
  DEVICE=$("$s" render "$@" --out "$dir/stamp.exr" -q --json |
    python3 -c "import json,sys; print(json.load(sys.stdin)['device'])")
}

forests_doc() {
  local run=$1 doc=$2 py
  py=$(cat) # the doc's Python, read before the forests run
  forests "$run" "$T"
  forests_stamp "$S" "$T" "${SZ[@]}"
  { cat <<'PY'; printf '%s\n' "$py"; } | python3 - "$ROWS" "$W" "$H" "$SPP" "$COMMIT" "$DEVICE" > "$doc"
import json, sys
rows, w, h, spp, commit, device = sys.argv[1:]
rows = [json.loads(l) for l in open(rows)]
def summary(*fields):
    for key in dict.fromkeys(tuple(r[f] for f in fields) for r in rows):
        g = [r for r in rows if tuple(r[f] for f in fields) == key]
        m = [r["mean_ratio"] for r in g]
        yield (key, g, f"{min(m):.3f} … {max(m):.3f}",
               f"{sum(r['rmse'] for r in g) / len(g):.4f} | {sum(r['ssim'] for r in g) / len(g):.3f}")
PY
}

forests_init() {
  S=${SYLVA:-target/release/sylva}
  [ -x "$S" ] || cargo build --release -q
  export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
  T=$(mktemp -d)
  trap 'rm -rf "$T"' EXIT
  SZ=(--set camera.width=$1 --set camera.height=$2)
  ROWS="$T/rows.jsonl"
  forests_setup "$T"
}

forests_setup() {
  # The turbid ball: 8,535 discs of radius 5 cm, uniform in a 2 m ball 4 m up, random orientations.
  python3 - "$1" <<'PY'
import math, random, sys
random.seed(3)
t = sys.argv[1]
with open(f"{t}/ball.txt", "w") as f:
    f.write("# radius x y z nx ny nz\n")
    for _ in range(8535):
        while True:
            p = [random.uniform(-2, 2) for _ in range(3)]
            if sum(x * x for x in p) <= 4: break
        while True:
            n = [random.uniform(-1, 1) for _ in range(3)]
            s = sum(x * x for x in n)
            if 0.01 < s <= 1: break
        s = math.sqrt(s)
        f.write(f"0.05 {p[0]} {p[1] + 4} {p[2]} {n[0]/s} {n[1]/s} {n[2]/s}\n")
PY
  # Its scene, shared with tests/canopy.rs.
  cp tests/data/turbid_ball.toml "$1/ball.toml"
}

forests() {
  local run=$1 dir=$2
  $run default "the default forest"
  $run small "small trees (3–4 m, leaves 7–8 cm)" --set species.0.height=3 --set species.1.height=4 \
    --set species.0.leaf_size=0.08 --set species.1.leaf_size=0.07 --set camera.eye=[1,2.5,13] \
    --set camera.target=[0,1.6,0] --set forest.area=[12,10] --set forest.min_spacing=2
  $run dense "dense crowns (20,000 / 16,000 leaves a tree, 4 trees)" --set species.0.leaves=20000 \
    --set species.1.leaves=16000 --set forest.count=4
  $run sparse "sparse crowns, large leaves (2,500 / 2,000 leaves of 25 / 22 cm)" --set species.0.leaves=2500 \
    --set species.1.leaves=2000 --set species.0.leaf_size=0.25 --set species.1.leaf_size=0.22
  $run conifer "a conifer stand (8 pines)" --set 'forest.species=["pine"]' --set forest.count=8
  $run low-sun "the default forest under a low sun (12°)" --set sun.elevation_deg=12
  $run inside "the default forest seen from inside the stand (1.6 m up, 70° field)" \
    --set camera.eye=[0,1.6,0] --set camera.target=[-6,4,-6] --set camera.vfov_deg=70
  $run ball "a turbid ball (leaf cloud, ℓ = 1 m, no bark)" "$dir/ball.toml"
}
