#!/usr/bin/env bash
# Scaling tables for docs/results.md, as Markdown on stdout:
#   1. time per iteration against triangle count (big-mesh, OVCM_GENERATED_TRIANGLES);
#   2. time per iteration against resolution (cornell-box);
#   3. photon-map build and query time against photon count (`ovcm profile --light-paths`).
# Each number is the best of 3 runs (the machines are shared). Ratios between rows of one run
# are the point, not the absolute times.
#   scripts/scaling.sh [ALGO]        (default: vcm)
set -euo pipefail
cd "$(dirname "$0")/.."
algo=${1:-vcm}
cargo build --release --quiet
bin=target/release/ovcm
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT

best_of_3() { # command… → best "seconds/iteration mrays" from --stats-json
    local best=""
    for _ in 1 2 3; do
        "$@" --stats-json "$tmp/s.json" --quiet -o "$tmp/o.exr" >/dev/null
        best=$(python3 - "$tmp/s.json" "$best" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
rays = sum(s["rays"].values()) if isinstance(s["rays"], dict) else s["rays"]
now = (s["seconds"] / s["spp"], rays / s["seconds"] / 1e6)
old = sys.argv[2].split()
print(*(now if not old or now[0] < float(old[0]) else old))
PY
)
    done
    echo "$best"
}

echo "### Time per iteration against triangle count ($algo, big-mesh, 128², 4 iterations)"
echo
echo "| triangles | s / iteration | Mrays/s | × the 10k row |"
echo "|---|---|---|---|"
base=""
for n in 10000 100000 1000000 3000000; do
    read -r t m < <(OVCM_GENERATED_TRIANGLES=$n best_of_3 "$bin" render big-mesh --algo "$algo" \
        --spp 4 --width 128 --height 128)
    base=${base:-$t}
    python3 -c "print(f'| {$n:,} | {$t:.4f} | {$m:.2f} | {$t/$base:.2f} |')"
done

echo
echo "### Time per iteration against resolution ($algo, cornell-box, 4 iterations)"
echo
echo "| resolution | s / iteration | µs / pixel | Mrays/s |"
echo "|---|---|---|---|"
for r in 32 64 128 256 512; do
    read -r t m < <(best_of_3 "$bin" render cornell-box --algo "$algo" --spp 4 --width $r --height $r)
    python3 -c "print(f'| {$r}² | {$t:.4f} | {$t / ($r*$r) * 1e6:.2f} | {$m:.2f} |')"
done

echo
echo "### Photon map against photon count (vcm, cornell-box 128², 4 iterations, \`ovcm profile --light-paths\`)"
echo
echo "| light paths | photons a build | build ms | build ns / photon | queries | query µs (incl. merges) |"
echo "|---|---|---|---|---|---|"
for lp in 4096 16384 65536 262144 1048576; do
    "$bin" profile cornell-box --algo vcm --spp 4 --width 128 --height 128 --light-paths $lp \
        --json "$tmp/p.json" >/dev/null
    python3 - "$tmp/p.json" $lp <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
k = {name: e for name, e in r["kinds"]}
b, q = k["photon-map build"], k["photon-map queries + merges"]
photons = b["items"] / max(b["calls"], 1)
build = b["seconds"] / max(b["calls"], 1)
print(f"| {int(sys.argv[2]):,} | {photons:,.0f} | {build*1e3:.2f} | {build/max(photons,1)*1e9:.1f} | "
      f"{q['calls']:,} | {q['seconds']/max(q['calls'],1)*1e6:.2f} |")
PY
done
