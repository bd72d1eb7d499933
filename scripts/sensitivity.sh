#!/usr/bin/env bash
# OVCM's sensitivity to its parameters (issue 13): on veach-bidir and glossy, each of c, ϵ,
# r0 (--radius), α (--radius-alpha) and nΦ (--light-paths) varied alone around the defaults
# (c 0.5, ϵ 1e-2, r0 0.003, α 0.75, one light path per pixel), OVCM at 128², 16 iterations
# against the committed references; prints a Markdown table of s̄ and relMSE, with plain VCM
# and BPT at the defaults beside it. About 3 minutes on 2 cores.
#
# Usage: scripts/sensitivity.sh [ITERATIONS]    (OVCM=path/to/ovcm to use a given binary)
set -euo pipefail
cd "$(dirname "$0")/.."
iterations=${1:-16}
if [ -z "${OVCM:-}" ]; then
    cargo build --release --quiet
    OVCM=target/release/ovcm
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

row() { # scene label algos args...
    local scene=$1 label=$2 algos=$3
    shift 3
    "$OVCM" experiment "$scene" --algos "$algos" --iterations "$iterations" -q \
        --out "$work/out" --json "$work/n.json" "$@" >/dev/null
    python3 - "$work/n.json" "$scene" "$label" <<'PY'
import json, sys
numbers = json.load(open(sys.argv[1]))
for run in numbers["scenes"][0]["runs"]:
    s = run.get("mean_pixel_std")
    r = run.get("rel_mse")
    fmt = lambda x: "–" if x is None else f"{x:.4g}"
    print(f"| {sys.argv[2]} | {sys.argv[3]} | {run['algorithm']} | {fmt(s)} | {fmt(r)} |")
PY
}

echo "| scene | parameter | algorithm | s̄ | relMSE |"
echo "|---|---|---|---|---|"
for scene in veach-bidir glossy; do
    row "$scene" "defaults" bpt,vcm,ovcm
    for c in 0 2; do row "$scene" "c = $c" ovcm --ovcm-c "$c"; done
    for e in 1e-3 1e-1; do row "$scene" "ϵ = $e" ovcm --ovcm-eps "$e"; done
    for r in 0.001 0.01; do row "$scene" "r0 = $r" ovcm --radius "$r"; done
    for a in 0.5 1; do row "$scene" "α = $a" ovcm --radius-alpha "$a"; done
    for n in 4096 65536; do row "$scene" "nΦ = $n" ovcm --light-paths "$n"; done
done
