#!/usr/bin/env bash
# OVCM's cost over plain VCM, split into its parts (issue 23, step 1): vcm-split is plain VCM's
# uniform counts weighed by the split evaluator, so
#   vcm-split − vcm    is the split evaluator's plumbing and memory (sub-path records, walks),
#   ovcm − vcm-split   is Eq. 10 and the footprints.
# Per configuration and algorithm, steady-state iterations only (the difference of a run of
# 1 + K iterations and one of 1, so the first iteration's buffer growth, loading and the BVH
# build are left out):
#   * instructions, D1 and LL data misses of K iterations under callgrind's cache simulation,
#     1 thread (repeatable on a shared machine); COST_CALLGRIND=0 skips them;
#   * wall time per iteration, best of COST_REPEATS interleaved runs, at 1 and 2 threads
#     (COST_TIME=0 skips them).
# Configurations: 128² with one light path per pixel (r0 = 0.003 of the scene radius, the
# default), 128² with 262144 light paths (512²'s photons per merge disc), 512² (time only).
#   scripts/ovcm-cost.sh [SCENE ...]        (default: cornell-box veach-bidir glossy)
#   COST_K=2 COST_REPEATS=3 COST_CONFIGS="128 128x262144 512" scripts/ovcm-cost.sh glossy
#   COST_ALGOS="vcm ovcm" COST_THREADS=2 COST_CALLGRIND=0 COST_CONFIGS=512 scripts/ovcm-cost.sh
# The timed runs take COST_TIME_K steady-state iterations (default: 16 at 256² and below, where
# two iterations last less than the spread between runs; COST_K above).
set -euo pipefail
cd "$(dirname "$0")/.."
# OVCM=PATH measures that binary (e.g. a copy of an earlier build) instead of building this one.
[ -n "${OVCM:-}" ] || cargo build --release --quiet
bin=${OVCM:-target/release/ovcm}
scenes=("$@")
[ ${#scenes[@]} -gt 0 ] || scenes=(cornell-box veach-bidir glossy)
k=${COST_K:-2}
repeats=${COST_REPEATS:-3}
configs=(${COST_CONFIGS:-128 128x262144 512})
with_callgrind=${COST_CALLGRIND:-1}
with_time=${COST_TIME:-1}
# COST_ALGOS="vcm ovcm" measures fewer algorithms (vcm first: the ratios are to it).
algos=(${COST_ALGOS:-vcm vcm-split ovcm vcm-star})
[ "${algos[0]}" = vcm ] || { echo "ovcm-cost: COST_ALGOS must start with vcm" >&2; exit 1; }
# COST_THREADS="2" times only that thread count.
thread_counts=(${COST_THREADS:-1 2})
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
if [ "$with_callgrind" = 1 ] && ! command -v valgrind >/dev/null; then
    echo "ovcm-cost: valgrind is needed for the instruction counts (apt-get install valgrind," \
        "or COST_CALLGRIND=0)" >&2
    exit 1
fi

# The render arguments of configuration $1 (SIZE or SIZExLIGHT_PATHS).
config_args() {
    local size=${1%%x*}
    echo "--width $size --height $size --seed 3 --quiet"
    [[ $1 == *x* ]] && echo "--light-paths ${1#*x}"
    return 0
}

# Callgrind's totals of one run: "instructions D1-misses LL-misses".
callgrind_counts() { # scene algo config spp
    # shellcheck disable=SC2046
    valgrind --tool=callgrind --cache-sim=yes --callgrind-out-file="$tmp/cg" "$bin" render "$1" \
        --algo "$2" $(config_args "$3") --threads 1 --spp "$4" -o "$tmp/o.exr" >/dev/null 2>&1
    callgrind_annotate "$tmp/cg" 2>/dev/null | python3 -c '
import sys
names = None
for line in sys.stdin:
    words = [w for w in line.split() if not w.startswith("(")]
    if words[:1] == ["Ir"]:
        names = words
    elif "TOTALS" in line and names:
        v = dict(zip(names, (int(w.replace(",", "")) for w in words)))
        print(v["Ir"], v["D1mr"] + v["D1mw"], v["DLmr"] + v["DLmw"])
        break'
}

# Seconds of render time of one run (the stats record's, set-up excluded).
seconds() { # scene algo config spp threads
    # shellcheck disable=SC2046
    "$bin" render "$1" --algo "$2" $(config_args "$3") --threads "$5" --spp "$4" \
        -o "$tmp/o.exr" --stats-json "$tmp/s.json" >/dev/null 2>&1
    python3 -c "import json; print(json.load(open('$tmp/s.json'))['seconds'])"
}

for scene in "${scenes[@]}"; do
    for config in "${configs[@]}"; do
        echo "## $scene, $config (${k} steady-state iterations)"
        if [ "$with_callgrind" = 1 ] && [[ ${config%%x*} -le 128 ]]; then
            echo "| algo | instructions | D1 misses | LL misses | ratio instr. | ratio D1 | ratio LL |"
            echo "|---|---|---|---|---|---|---|"
            base=""
            for algo in "${algos[@]}"; do
                read -r i1 d1 l1 <<<"$(callgrind_counts "$scene" "$algo" "$config" 1)"
                read -r ik dk lk <<<"$(callgrind_counts "$scene" "$algo" "$config" $((k + 1)))"
                counts="$((ik - i1)) $((dk - d1)) $((lk - l1))"
                [ -n "$base" ] || base=$counts
                python3 - "$algo" $counts $base <<'PY'
import sys
algo, i, d, l, bi, bd, bl = sys.argv[1], *map(int, sys.argv[2:])
print(f"| {algo} | {i/1e6:.1f} M | {d/1e6:.2f} M | {l/1e6:.3f} M | {i/bi:.3f} | {d/bd:.3f} | {l/bl:.3f} |")
PY
            done
        fi
        [ "$with_time" = 1 ] || continue
        time_k=${COST_TIME_K:-$([[ ${config%%x*} -le 256 ]] && echo 16 || echo "$k")}
        for threads in "${thread_counts[@]}"; do
            # Interleaved: every repeat runs each algorithm once, in turn.
            declare -A best=()
            for _ in $(seq "$repeats"); do
                for algo in "${algos[@]}"; do
                    t1=$(seconds "$scene" "$algo" "$config" 1 "$threads")
                    tk=$(seconds "$scene" "$algo" "$config" $((time_k + 1)) "$threads")
                    per=$(python3 -c "print(max(($tk - $t1) / $time_k, 1e-9))")
                    best[$algo]=$(python3 -c "print(min($per, ${best[$algo]:-1e30}))")
                done
            done
            line="| $threads thread(s): seconds an iteration over $time_k, best of $repeats |"
            for algo in "${algos[@]}"; do
                line="$line $algo $(python3 -c "print(f'{${best[$algo]}:.4f} ({${best[$algo]}/${best[vcm]}:.3f})')") |"
            done
            echo "$line"
            unset best
        done
        echo
    done
done
