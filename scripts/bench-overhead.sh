#!/usr/bin/env bash
# OVCM's and VCM*'s cost over the constant-cost VCM, two ways, side by side:
#   * instructions of two iterations under `valgrind --tool=callgrind` (repeatable on a
#     shared, noisy machine);
#   * wall time of the same renders (hyperfine-free: best of 3).
# Same seed, so the same light and view sub-paths are sampled; only the weights differ.
#   scripts/bench-overhead.sh [SCENE ...]     (default: every bundled scene; big-mesh small)
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { echo "bench-overhead: valgrind is needed (apt-get install valgrind)" >&2; exit 1; }
cargo build --release --quiet
bin=target/release/ovcm
scenes=("$@")
[ ${#scenes[@]} -gt 0 ] || scenes=(cornell-box veach-bidir pool glossy big-mesh)
export OVCM_GENERATED_TRIANGLES=${OVCM_GENERATED_TRIANGLES:-100000}
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
args=(--width 64 --height 64 --threads 1 --seed 3 --quiet)

total_instructions() { # scene algo spp
    valgrind --tool=callgrind --callgrind-out-file="$tmp/cg" "$bin" render "$1" --algo "$2" \
        "${args[@]}" --spp "$3" -o "$tmp/$2.exr" 2>&1 >/dev/null | sed -n 's/.*I *refs: *//p' | tr -d ,
}
instructions() { # scene algo: the instructions of 2 iterations, without loading, BVH build and
    # output (the difference of a 3- and a 1-iteration run), which would dilute the ratio on
    # scenes whose generated meshes take long to build.
    echo $(( $(total_instructions "$1" "$2" 3) - $(total_instructions "$1" "$2" 1) ))
}
seconds() { # scene algo: best of 3 wall-clock runs
    local best=""
    for _ in 1 2 3; do
        "$bin" render "$1" --algo "$2" "${args[@]}" --spp 2 -o "$tmp/$2.exr" --stats-json "$tmp/s.json" >/dev/null
        t=$(python3 -c "import json;print(json.load(open('$tmp/s.json'))['seconds'])")
        best=$(python3 -c "print(min(float('$t'), float('${best:-inf}')))")
    done
    echo "$best"
}

echo "| scene | vcm instr. | ovcm/vcm instr. | vcm-star/vcm instr. | ovcm/vcm time | vcm-star/vcm time |"
echo "|---|---|---|---|---|---|"
for s in "${scenes[@]}"; do
    iv=$(instructions "$s" vcm); io=$(instructions "$s" ovcm); is=$(instructions "$s" vcm-star)
    tv=$(seconds "$s" vcm); to=$(seconds "$s" ovcm); ts=$(seconds "$s" vcm-star)
    python3 - "$s" "$iv" "$io" "$is" "$tv" "$to" "$ts" <<'PY'
import sys
s, iv, io, i_s, tv, to, ts = sys.argv[1], *map(float, sys.argv[2:])
print(f"| {s} | {iv/1e6:.0f} M | {io/iv:.3f} | {i_s/iv:.3f} | {to/tv:.3f} | {ts/tv:.3f} |")
PY
done
