#!/usr/bin/env bash
# Renders pbrt-v4 scenes from copies of the pbrt-v4-scenes collection (github:mmp/pbrt-v4-
# scenes; its files are not in this repository, for their licences) and prints the rows of
# docs/scenes.md's table: warnings, triangles stored (and placed by instances), instances,
# load and BVH time, peak memory, time per iteration of each algorithm, and a small picture
# per algorithm in OUT_DIR.
#
#   scripts/pbrt/real-scenes.sh COLLECTION_DIR [OUT_DIR] [SCENE.pbrt ...]
#
# Without scene names it renders killeroos/killeroo-simple.pbrt (which Includes
# killeroos/geometry/killeroo.pbrt, a loopsubdiv mesh). SIZE (default 256) is the images'
# width (the height keeps the file's aspect), SPP (default 16) the iterations, ALGOS
# (default "pt vcm ovcm") the algorithms, SEED (default 1) the seed. OVCM may name the
# binary (default: built here).
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
. "$repo/scripts/lib/cli.sh"
[ $# -ge 1 ] || die "usage: $0 COLLECTION_DIR [OUT_DIR] [SCENE.pbrt ...]"
collection=$1
out=${2:-renders/pbrt-scenes}
shift $(( $# >= 2 ? 2 : 1 ))
scenes=("$@")
[ ${#scenes[@]} -gt 0 ] || scenes=(killeroos/killeroo-simple.pbrt)
size=${SIZE:-256}
spp=${SPP:-16}
seed=${SEED:-1}
read -r -a algos <<<"${ALGOS:-pt vcm ovcm}"
require_positive_integers "$size" "$spp"
[ -x /usr/bin/time ] || die "/usr/bin/time (GNU time, for the peak memory) is missing"
if [ -z "${OVCM:-}" ]; then
  (cd "$repo" && cargo build --release --quiet)
  OVCM=${CARGO_TARGET_DIR:-$repo/target}/release/ovcm
fi
[ -x "$OVCM" ] || die "ovcm binary '$OVCM' is not executable"
mkdir -p "$out"

header="| scene | warnings | triangles stored (placed) | instances | load + BVH | peak memory"
rule="|---|---|---|---|---|---"
for algo in "${algos[@]}"; do
  header+=" | ${algo^^} s/it"
  rule+="|---"
done
echo "$header |"
echo "$rule|"
for scene in "${scenes[@]}"; do
  file="$collection/$scene"
  [ -f "$file" ] || die "$file: no such file"
  name=$(basename "$scene" .pbrt)
  times=()
  memories=()
  for algo in "${algos[@]}"; do
    log="$out/$name-$algo.log"
    if ! /usr/bin/time -v "$OVCM" render "$file" --algo "$algo" --iterations "$spp" \
      --seed "$seed" --width "$size" -o "$out/$name-$algo.exr" >"$log" 2>&1; then
      echo "| $scene | failed ($algo): $(grep -m1 '^error' "$log" || tail -1 "$log") |"
      continue 2
    fi
    seconds=$(sed -n "s/.* spp of $algo in \([0-9.]*\) s.*/\1/p" "$log")
    [ -n "$seconds" ] || die "$log: no render time in the log"
    times+=("$(awk -v s="$seconds" -v n="$spp" 'BEGIN { printf "%.3f", s / n }')")
    memories+=("$(awk '/Maximum resident/ { printf "%.0f", $6 / 1024 }' "$log")")
  done
  log="$out/$name-${algos[0]}.log"
  warnings=$(grep -c '^warning:' "$log" || true)
  # "NAME: loaded in L s (T triangles, S spheres[, I instances placing P triangles]), scene
  # hashed in H s, Embree BVH built in B s"
  setup=$(grep -m1 ': loaded in ' "$log")
  triangles=$(sed -n 's/.*(\([0-9]*\) triangles.*/\1/p' <<<"$setup")
  instances=$(sed -n 's/.*, \([0-9]*\) instances placing \([0-9]*\) triangles.*/\1 \2/p' <<<"$setup")
  if [ -n "$instances" ]; then
    read -r count placed <<<"$instances"
    triangles="$triangles ($placed)"
  else
    count=0
  fi
  load=$(sed -n 's/.*loaded in \([0-9.]*\) s.*/\1/p' <<<"$setup")
  bvh=$(sed -n 's/.*BVH built in \([0-9.]*\) s.*/\1/p' <<<"$setup")
  memory=$(IFS=/; echo "${memories[*]}")
  row="| $scene | $warnings | $triangles | $count | $load s + $bvh s | $memory MB"
  for t in "${times[@]}"; do
    row+=" | $t"
  done
  echo "$row |"
done
echo "(peak memory per algorithm, in the order of the columns; pictures and each run's" \
  "warnings: $out/NAME-ALGO.{png,log})"
