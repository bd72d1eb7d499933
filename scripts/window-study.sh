#!/usr/bin/env bash
# OVCM's windowed footprints against its exact ones (issue 23, step 4): each footprint restarted
# w non-delta events before the vertex it is read at (`--ovcm-window w`), so that beyond the
# window a vertex's counts are fixed by its own sub-path. The issue's rule: the windowed
# heuristic may become OVCM's default only if s̄ and relMSE stay within ±1 % of exact OVCM at
# 256² and 512² on all five scenes. Equal iterations, one seed for all (the same paths: only
# the weights differ), against references/SIZE/NAME.exr; plain VCM beside them. Prints a
# Markdown table.
#
# Usage: scripts/window-study.sh [SIZE [ITERATIONS [WINDOWS]]]
#        (defaults 256, 16, "1 2"; SCENES="..." to choose scenes; OVCM=path/to/ovcm)
set -euo pipefail
cd "$(dirname "$0")/.."
size=${1:-256}
iterations=${2:-16}
windows=${3:-1 2}
scenes=${SCENES:-veach-bidir glossy pool cornell-box cornell-blocks}
if [ -z "${OVCM:-}" ]; then
    cargo build --release --quiet
    OVCM=target/release/ovcm
fi
[ -d "references/$size" ] || {
    echo "window-study: no references/$size (scripts/make-references.sh makes them)" >&2
    exit 1
}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# One experiment row: prints "s̄ relMSE" of each algorithm run.
run() { # scene algos args...
    local scene=$1 algos=$2
    shift 2
    "$OVCM" experiment "$scene" --algos "$algos" --iterations "$iterations" -q \
        --width "$size" --height "$size" --reference-dir "references/$size" --threads 2 \
        --out "$work/out" --json "$work/n.json" "$@" >/dev/null
    python3 - "$work/n.json" <<'PY'
import json, sys
for run in json.load(open(sys.argv[1]))["scenes"][0]["runs"]:
    print(run["algorithm"], run["mean_pixel_std"], run["rel_mse"])
PY
}

echo "| scene | heuristic | s̄ | relMSE | s̄ vs exact | relMSE vs exact |"
echo "|---|---|---|---|---|---|"
for scene in $scenes; do
    run "$scene" vcm,ovcm > "$work/exact"
    read -r _ s_vcm r_vcm < <(sed -n 1p "$work/exact")
    read -r _ s_ovcm r_ovcm < <(sed -n 2p "$work/exact")
    row() { # label s r
        python3 -c "
s, r, s0, r0 = $2, $3, $s_ovcm, $r_ovcm
print(f'| $scene | $1 | {s:.5g} | {r:.5g} | {100 * (s / s0 - 1):+.2f} % | {100 * (r / r0 - 1):+.2f} % |')"
    }
    row "vcm" "$s_vcm" "$r_vcm"
    row "ovcm (exact)" "$s_ovcm" "$r_ovcm"
    for w in $windows; do
        read -r _ s r < <(run "$scene" ovcm --ovcm-window "$w")
        row "ovcm, window $w" "$s" "$r"
    done
done
