#!/usr/bin/env bash
# Cross-check of `sylva reference` against Mitsuba 3 (issue 4) on the same exported scene.
#
# 1. `sylva export` of the default forest at W×H, and the conversion checks of selftest.py on it;
# 2. `sylva reference --spp SPP --json` and render_export.py at the same spp, seeds 1 and 2 of
#    each (the seed-to-seed noise floors);
# 3. HI_SPP pairs (seeds 1 and 2 of each): noise shrinks, a bias would not;
# 4. the direct sun / direct sky / indirect split of each (seeds 1, 2; direct renders with
#    --max-depth 1, indirect = total − direct at HI_SPP), and Mitsuba with the
#    export's sky image as it is (`--raw-sky`), to locate any difference;
#    then the throughput: REPS alternating pairs sylva / Mitsuba (after a 1-spp warm-up, so
#    neither JIT compilation nor the BVH builds are timed) at THROUGHPUT_SPP, back to back;
# 5. a closed-form scene: bare ground under a uniform sky and the sun, both renderers;
# 6. `sylva compare` of every pair (JSON in the run folder) and a Markdown summary on stdout.
#
# Usage: bash tools/mitsuba/compare.sh [RUN_DIR]
#   env: SYLVA=path/to/sylva (default target/release/sylva, built if missing),
#        PYTHON=python with mitsuba + numpy (default /tmp/mi-venv/bin/python from
#        tools/mitsuba/setup, else python3), W=160 H=120 SPP=64 HI_SPP=1024
#        THROUGHPUT_SPP=256 REPS=3.
# Needs only CPUs. Renders are small on purpose: the whole run takes a few minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/../.."
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
W=${W:-160}; H=${H:-120}; SPP=${SPP:-64}; HI=${HI_SPP:-1024}; TSPP=${THROUGHPUT_SPP:-256}; REPS=${REPS:-3}
RUN=${1:-$(mktemp -d /tmp/sylva-mitsuba.XXXXXX)}
mkdir -p "$RUN"
if [ -z "${SYLVA:-}" ]; then
  SYLVA=target/release/sylva
  [ -x "$SYLVA" ] || cargo build --release -q
fi
if [ -z "${PYTHON:-}" ]; then
  if [ -x /tmp/mi-venv/bin/python ]; then PYTHON=/tmp/mi-venv/bin/python; else PYTHON=python3; fi
fi
MI=tools/mitsuba/render_export.py
SIZE=(--set "camera.width=$W" --set "camera.height=$H")
log() { echo "[compare.sh] $*" >&2; }

log "run folder $RUN; sylva $SYLVA; python $PYTHON"
"$SYLVA" export "${SIZE[@]}" --out "$RUN/export" --json > "$RUN/export.json"
"$PYTHON" tools/mitsuba/selftest.py "$RUN/export" > "$RUN/selftest.txt" || { cat "$RUN/selftest.txt"; exit 1; }

ref() { # ref NAME SPP SEED [extra sylva args]
  local n=$1 spp=$2 seed=$3; shift 3
  "$SYLVA" reference "${SIZE[@]}" --spp "$spp" --seed "$seed" --out "$RUN/$n.exr" --json "$@" > "$RUN/$n.json"
}
mit() { # mit NAME SPP SEED [extra render_export args]
  local n=$1 spp=$2 seed=$3; shift 3
  "$PYTHON" "$MI" "$RUN/export" --out "$RUN/$n.exr" --spp "$spp" --seed "$seed" --warmup --json "$@" > "$RUN/$n.json"
}
cmp() { "$SYLVA" compare "$RUN/$1.exr" "$RUN/$2.exr" --json > "$RUN/cmp_$1__$2.json"; }

log "throughput pair and noise floors at $SPP spp"
for s in 1 2; do ref "ref_${SPP}_$s" "$SPP" $s; mit "mi_${SPP}_$s" "$SPP" $s; done
log "high-spp pairs at $HI spp"
for s in 1 2; do ref "ref_${HI}_$s" "$HI" $s; mit "mi_${HI}_$s" "$HI" $s; done
log "components"
# Direct light only (--max-depth 1: the first surface vertex; the sun and sky components do not
# depend on the depth): sun and sky apart at SPP, both together at HI (indirect = total − direct).
for s in 1 2; do
  for c in sun sky; do
    ref "ref_${c}_${SPP}_$s" "$SPP" $s --component $c --max-depth 1
    mit "mi_${c}_${SPP}_$s" "$SPP" $s --lights $c --max-depth 1
  done
  ref "ref_direct_${HI}_$s" "$HI" $s --max-depth 1; mit "mi_direct_${HI}_$s" "$HI" $s --max-depth 1
done
mit "mi_raw_${SPP}_1" "$SPP" 1 --raw-sky

log "throughput: $REPS alternating pairs at $TSPP spp"
for k in $(seq 1 "$REPS"); do
  ref "thr_ref_$k" "$TSPP" $((10 + k)); mit "thr_mi_$k" "$TSPP" $((10 + k))
done

log "closed form: bare ground"
G=(--set forest.count=0 --set sky.model=uniform --set "sky.radiance=[1,1,1]")
mkdir -p "$RUN/ground"
"$SYLVA" export "${SIZE[@]}" "${G[@]}" --out "$RUN/ground/export" > /dev/null
"$SYLVA" reference "${SIZE[@]}" "${G[@]}" --spp 16 --seed 1 --out "$RUN/ground/gref.exr" --json > "$RUN/ground/gref.json"
"$PYTHON" "$MI" "$RUN/ground/export" --out "$RUN/ground/gmi.exr" --spp 16 --seed 1 --json > "$RUN/ground/gmi.json"

log "metrics"
cmp "ref_${SPP}_2" "ref_${SPP}_1"; cmp "mi_${SPP}_2" "mi_${SPP}_1"
cmp "mi_${SPP}_1" "ref_${SPP}_1"; cmp "mi_${SPP}_2" "ref_${SPP}_2"; cmp "ref_${SPP}_1" "mi_${SPP}_1"
cmp "ref_${HI}_2" "ref_${HI}_1"; cmp "mi_${HI}_2" "mi_${HI}_1"
cmp "mi_${HI}_1" "ref_${HI}_1"; cmp "mi_${HI}_2" "ref_${HI}_2"; cmp "mi_${HI}_1" "ref_${HI}_2"
cmp "mi_raw_${SPP}_1" "ref_${SPP}_1"
"$SYLVA" compare "$RUN/mi_${HI}_1.exr" "$RUN/ref_${HI}_1.exr" --heatmap "$RUN/heatmap_${HI}.png" \
  --png-a "$RUN/mi_${HI}_1.png" --png-b "$RUN/ref_${HI}_1.png" > /dev/null

echo "Machine: $(nproc) CPU cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)); $(date -u +%F)"
echo
sed 's/^/    /' "$RUN/selftest.txt"
echo
"$PYTHON" tools/mitsuba/summary.py "$RUN" "$SPP" "$HI" "$TSPP" "$REPS"
echo "Files: $RUN"
