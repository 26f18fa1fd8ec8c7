# Sourced (from the repository root) by the scripts under tools/ that share these pieces.
#   bench_init DIR     the bench scripts' common set-up (tools/bench_passes.sh, bench_relight.sh,
#                      bench_forward.sh, bench_supersample.sh, bench_elements.sh): S (sylva, $SYLVA or
#                      the release build, built when missing), XDG_RUNTIME_DIR (/tmp when unset) and
#                      OUT=DIR, created.
#   canopy_scene TOML LAI SOIL R TR [BOUNCES]  writes the scene of a homogeneous disc canopy
#                      (tools/canopy_fluxes.sh, tools/canopy_approximation.sh) into TOML: the 10 m
#                      plot of the leaf cloud laiLAI.txt beside TOML (tools/disc_canopy.py), soil
#                      albedo SOIL, leaf reflectance R and transmittance TR (grey), sun at 30° zenith,
#                      and `indirect.bounces` = BOUNCES when given.
bench_init() {
  S=${SYLVA:-target/release/sylva}
  [ -x "$S" ] || cargo build --release -q
  export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
  OUT=$1
  mkdir -p "$OUT"
}

canopy_scene() {
  local toml=$1 lai=$2 soil=$3 r=$4 tr=$5 bounces=${6:-}
  {
    cat <<TOML
[camera]
eye = [0.0, 20.0, 0.01]
target = [0.0, 0.0, 0.0]
[sun]
elevation_deg = 60.0
azimuth_deg = 0.0
irradiance = [1.0, 1.0, 1.0]
[ground]
size = 10.0
albedo = [$soil, $soil, $soil]
TOML
    if [ -n "$bounces" ]; then
      printf '[indirect]\nbounces = %s\n' "$bounces"
    fi
    cat <<TOML
[[species]]
name = "hom"
leaf_cloud = "lai$lai.txt"
leaf_reflectance = [$r, $r, $r]
leaf_transmittance = [$tr, $tr, $tr]
[[tree]]
species = "hom"
position = [0.0, 0.0, 0.0]
TOML
  } > "$toml"
}
