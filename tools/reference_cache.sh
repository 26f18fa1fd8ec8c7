# Sourced by the scripts that score sweeps against a path-traced reference cached in
# target/reference/ (tools/results.sh, tools/ground_sweep.sh, tools/forest_bench.sh).
#   cached_sweep REF OUT ARGS…  `$S sweep ARGS… --frames 1 --out OUT` against the reference cached
#                      in REF while its fingerprint (what the path tracer reads of the scene)
#                      matches; otherwise (no cache, a cache saved before references were
#                      fingerprinted, or another scene) the sweep renders the reference at $SPP
#                      samples per pixel (every component of one run, reference-*.exr and
#                      reference.json in OUT) and REF caches it.
cached_sweep() {
  local ref=$1 out=$2; shift 2
  if grep -qs '"fingerprint"' "$ref/reference.json" &&
    "$S" sweep "$@" --reference "$ref" --frames 1 --out "$out"; then
    return
  fi
  rm -rf "$ref"
  "$S" sweep "$@" --spp "$SPP" --frames 1 --out "$out"
  mkdir -p "$ref" && cp "$out"/reference-*.exr "$out"/reference.json "$ref"/
}
