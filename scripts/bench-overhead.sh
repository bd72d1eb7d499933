#!/usr/bin/env bash
# The cost of the per-merge heuristics over the constant-cost VCM, two ways, side by side:
#   * instructions of two iterations under `valgrind --tool=callgrind` (repeatable on a
#     shared, noisy machine);
#   * wall time of the same renders (best of 3; OVERHEAD_TIME=0 skips it).
# Same seed, so the same light and view sub-paths are sampled; only the weights differ.
# Variants: ovcm (the split evaluator at the default --ovcm-delta 0: Eq. 10 everywhere),
# ovcm-d01 (--ovcm-delta 0.01: the bands), ovcm-full (the full-path evaluator, --general-mis, as OVCM was weighed
# before the split evaluator), vcm-star, vcm-corr.
# Then (OVERHEAD_STEADY=1, the default) the steady-state wall-time ratios of vcm-split, ovcm and
# vcm-star over vcm at 128² and 512², 1 and 2 threads, interleaved: scripts/ovcm-cost.sh's
# timed rows (the difference of a 1 + K- and a 1-iteration run, so the first iteration's
# buffer growth, loading and the BVH build are left out; best of COST_REPEATS, default 3).
#   scripts/bench-overhead.sh [SCENE ...]     (default: every bundled scene; big-mesh small)
#   OVERHEAD_SIZE=128 scripts/bench-overhead.sh veach-bidir
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { echo "bench-overhead: valgrind is needed (apt-get install valgrind)" >&2; exit 1; }
cargo build --release --quiet
bin=target/release/ovcm
scenes=("$@")
[ ${#scenes[@]} -gt 0 ] || scenes=(cornell-box veach-bidir pool glossy big-mesh)
export OVCM_GENERATED_TRIANGLES=${OVCM_GENERATED_TRIANGLES:-100000}
size=${OVERHEAD_SIZE:-64}
with_time=${OVERHEAD_TIME:-1}
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
args=(--width "$size" --height "$size" --threads 1 --seed 3 --quiet)
# name=algorithm[:flag,flag…]
variants=(ovcm=ovcm ovcm-d01=ovcm:--ovcm-delta,0.01 ovcm-full=ovcm:--general-mis,--ovcm-delta,0
          vcm-star=vcm-star vcm-corr=vcm-corr)

# The command-line arguments of variant $1 (its algorithm and flags).
variant_args() {
    local spec=${1#*=} algo flags
    algo=${spec%%:*}; flags=""
    [[ $spec == *:* ]] && flags=${spec#*:}
    echo "--algo $algo ${flags//,/ }"
}

total_instructions() { # scene "variant args" spp
    # shellcheck disable=SC2086
    valgrind --tool=callgrind --callgrind-out-file="$tmp/cg" "$bin" render "$1" $2 \
        "${args[@]}" --spp "$3" -o "$tmp/o.exr" 2>&1 >/dev/null | sed -n 's/.*I *refs: *//p' | tr -d ,
}
instructions() { # scene algo: the instructions of 2 iterations, without loading, BVH build and
    # output (the difference of a 3- and a 1-iteration run), which would dilute the ratio on
    # scenes whose generated meshes take long to build.
    echo $(( $(total_instructions "$1" "$2" 3) - $(total_instructions "$1" "$2" 1) ))
}
seconds() { # scene "variant args": best of 3 wall-clock runs
    local best=""
    [ "$with_time" = 1 ] || { echo nan; return; }
    for _ in 1 2 3; do
        # shellcheck disable=SC2086
        "$bin" render "$1" $2 "${args[@]}" --spp 2 -o "$tmp/o.exr" --stats-json "$tmp/s.json" >/dev/null
        t=$(python3 -c "import json;print(json.load(open('$tmp/s.json'))['seconds'])")
        best=$(python3 -c "print(min(float('$t'), float('${best:-inf}')))")
    done
    echo "$best"
}

echo "$size², 1 thread, 2 iterations; callgrind instructions (and best-of-3 wall time) over vcm:"
header="| scene | vcm instr."; rule="|---|---"
for v in "${variants[@]}"; do header="$header | ${v%%=*}"; rule="$rule|---"; done
[ "$with_time" = 1 ] && for v in "${variants[@]}"; do header="$header | ${v%%=*} time"; rule="$rule|---"; done
echo "$header |"; echo "$rule|"
for s in "${scenes[@]}"; do
    iv=$(instructions "$s" "--algo vcm"); tv=$(seconds "$s" "--algo vcm")
    counts=(); times=()
    for v in "${variants[@]}"; do
        a=$(variant_args "$v")
        counts+=("$(instructions "$s" "$a")"); times+=("$(seconds "$s" "$a")")
    done
    python3 - "$s" "$iv" "$tv" "$with_time" "${counts[@]}" "${times[@]}" <<'PY'
import sys
s, iv, tv, with_time, *rest = sys.argv[1], *map(float, sys.argv[2:])
n = len(rest) // 2
counts, times = rest[:n], rest[n:]
cells = [f"{c/iv:.3f}" for c in counts]
if with_time:
    cells += [f"{t/tv:.3f}" for t in times]
print(f"| {s} | {iv/1e6:.0f} M | " + " | ".join(cells) + " |")
PY
done

if [ "${OVERHEAD_STEADY:-1}" = 1 ]; then
    echo
    echo "Steady state, wall time per iteration over vcm's (scripts/ovcm-cost.sh):"
    OVCM="$bin" COST_CALLGRIND=0 COST_CONFIGS="${OVERHEAD_STEADY_CONFIGS:-128 512}" \
        scripts/ovcm-cost.sh "${scenes[@]}"
fi
