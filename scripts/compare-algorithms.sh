#!/usr/bin/env bash
# Renders one scene with several algorithms at equal iterations and prints a Markdown table:
# seconds, s̄ (mean per-pixel standard deviation of one iteration), and the error against the
# scene's committed reference (scenes/NAME/reference.exr, 128x128).
#   scripts/compare-algorithms.sh SCENE SPP "pt bpt vcm ovcm vcm-star" [extra render args]
# `ovcm experiment` does this for several scenes at once, with σ images, efficiency and
# Markdown/HTML/JSON reports; this script stays for its extra render arguments.
set -euo pipefail
scene=${1:?scene}; spp=${2:?spp}; algos=${3:-"pt lt bpt ppm bpm vcm ovcm vcm-star"}; shift 3 || true
cd "$(dirname "$0")/.."
cargo build --release --quiet
out=$(mktemp -d)
ref="scenes/$scene/reference.exr"
echo "| algo | seconds | s̄ | relMSE vs reference | RMSE |"
echo "|---|---|---|---|---|"
for a in $algos; do
    target/release/ovcm render "$scene" --algo "$a" --spp "$spp" --width 128 --height 128 \
        --seed 11 --quiet -o "$out/$a.exr" --stats-json "$out/$a.json" "$@" >/dev/null
    if [ -f "$ref" ]; then
        target/release/ovcm compare "$out/$a.exr" "$ref" --json > "$out/$a.cmp.json"
    else
        echo '{"rel_mse": null, "rmse": null}' > "$out/$a.cmp.json"
    fi
    python3 - "$a" "$out/$a.json" "$out/$a.cmp.json" <<'PY'
import json, sys
a, stats, cmp = sys.argv[1], json.load(open(sys.argv[2])), json.load(open(sys.argv[3]))
f = lambda x, p: "–" if x is None else f"{x:.{p}g}"
print(f"| {a} | {stats['seconds']:.2f} | {f(stats['mean_pixel_std'], 4)} | {f(cmp['rel_mse'], 3)} | {f(cmp['rmse'], 3)} |")
PY
done
rm -rf "$out"
