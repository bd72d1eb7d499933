#!/usr/bin/env bash
# Where ovcm's own instructions go against SmallVCM's, category by category (issue 25): camera
# rays, BSDF set-up/eval/sample/pdf, light choice and sampling, Russian roulette, vertex
# records, film accumulation and splats, random numbers, photon build and lookup, merges, MIS
# weights, and the rest — ovcm's code outside Embree against SmallVCM's outside intersection
# (scripts/gap-profile.sh's "the rest"), split.
#
# Usage: scripts/function-profile.sh SMALLVCM_BINARY [options]
#
#   SMALLVCM_BINARY   SmallVCM as scripts/bench-smallvcm.sh builds it, with debug line tables;
#                     if it has none and the bench's kept src/bench_main.cxx lies beside it, a
#                     copy with -g (the same code: -g does not change g++'s output) is built
#                     here. E.g. after
#                         scripts/bench-smallvcm.sh ../SmallVCM --size 16 --iterations 1 \
#                             --runs 1 --scenes 4 --algos pt --keep /tmp/svcm
#                     pass /tmp/svcm/smallvcm.
#   --size N          image size (default 64)
#   --scenes "1 4"    SmallVCM scene ids (ovcm's versions: smallvcm-1, smallvcm-4)
#   --algos "pt vcm"  any of pt lt bpt ppm bpm vcm
#   --top N           the biggest functions listed per renderer and case (default 12)
#   --keep DIR        keep the callgrind profiles in DIR
#   OVCM=path         the ovcm binary (default: cargo build --release, target/release/ovcm;
#                     the release profile keeps line tables, which this needs)
#
# Both renderers run on one thread, longest path 10, one light sub-path per pixel, under
# valgrind --tool=callgrind --dump-instr=yes, at 3 and at 1 iteration; the tables are the
# difference (two iterations, without start-up and output). Each instruction of the renderer's
# own binary is charged to a category by its inline chain (llvm-addr2line --inlines): the
# innermost frame a rule claims decides, so inlined helpers (glam, core, SmallVCM's math.hxx)
# count for their caller; SmallVCM's integrator, which does its MIS, roulette and vertex
# storage inline, is split by the text of the source line. The rules, and what is left out
# (Embree and every other shared object for ovcm; geometry.hxx's brute-force intersection for
# SmallVCM; calls into libc/libm are charged to their caller), are in
# scripts/lib/function_profile.py.
set -euo pipefail
# shellcheck source=lib/cli.sh
. "$(dirname "$0")/lib/cli.sh"

[ $# -ge 1 ] || usage
case "$1" in -h | --help) usage ;; esac
SVCM=$1
shift
SIZE=64
SCENES="1 4"
ALGOS="pt vcm"
TOP=12
KEEP=""
while [ $# -gt 0 ]; do
    [ $# -ge 2 ] || die "option $1 needs a value"
    case "$1" in
    --size) SIZE=$2 ;;
    --scenes) SCENES=$2 ;;
    --algos) ALGOS=$2 ;;
    --top) TOP=$2 ;;
    --keep) KEEP=$2 ;;
    *) die "unknown option '$1' (see --help)" ;;
    esac
    shift 2
done
require_positive_integers "$SIZE" "$TOP"
[ -x "$SVCM" ] || die "'$SVCM' is not an executable (see --help for how to build it)"
command -v valgrind >/dev/null || die "valgrind is missing (Debian: apt-get install valgrind)"
command -v llvm-addr2line >/dev/null || die "llvm-addr2line is missing (Debian: apt-get install llvm)"
command -v python3 >/dev/null || die "python3 is missing"

find_ovcm
WORK=$(mktemp -d "${TMPDIR:-/tmp}/function-profile.XXXXXX")
cleanup() {
    if [ -n "$KEEP" ]; then
        mkdir -p "$KEEP" && cp -r "$WORK"/. "$KEEP"/ && echo "kept the profiles in $KEEP" >&2
    fi
    rm -rf "$WORK"
}
trap cleanup EXIT

has_lines() { readelf -S "$1" 2>/dev/null | grep -q '\.debug_line'; }
has_lines "$OVCM" || die "'$OVCM' has no line tables (build it with the release profile's debug = \"line-tables-only\")"
if ! has_lines "$SVCM"; then
    main=$(dirname "$SVCM")/src/bench_main.cxx
    [ -f "$main" ] || die "'$SVCM' has no line tables and there is no $main beside it to rebuild it with -g"
    echo "building SmallVCM with -g from $main ..." >&2
    mkdir -p "$WORK/svcm" && cp -r "$(dirname "$main")" "$WORK/svcm/src"
    g++ -O3 -g -fopenmp -std=c++11 -w -o "$WORK/svcm/smallvcm" "$WORK/svcm/src/bench_main.cxx" ||
        die "could not build SmallVCM"
    SVCM=$WORK/svcm/smallvcm
fi
COMMIT=$(git -C "$REPO" rev-parse --short HEAD 2>/dev/null || echo unknown)

for scene in $SCENES; do
    for algo in $ALGOS; do
        for it in 1 3; do
            echo "scene $scene, $algo, $it iteration(s) ..." >&2
            valgrind --tool=callgrind --dump-instr=yes \
                --callgrind-out-file="$WORK/ovcm-$scene-$algo-$it.cg" \
                "$OVCM" render "smallvcm-$scene" --algo "$algo" --width "$SIZE" --height "$SIZE" \
                --spp "$it" --threads 1 --max-depth 10 --seed 3 --quiet \
                -o "$WORK/o-$scene-$algo-$it.exr" >/dev/null 2>&1
            valgrind --tool=callgrind --dump-instr=yes \
                --callgrind-out-file="$WORK/svcm-$scene-$algo-$it.cg" \
                "$SVCM" -s "$scene" -a "$algo" -r "$SIZE" -i "$it" -n 1 -l 10 -seed 1234 \
                -o "$WORK/s-$scene-$algo-$it.exr" >/dev/null 2>&1
        done
    done
done

PYTHONPATH="$(dirname "$0")/lib" python3 - "$WORK" "$OVCM" "$SVCM" "$SIZE" "$SCENES" "$ALGOS" \
    "$TOP" "$COMMIT" <<'PY'
import collections, sys
import function_profile as fp

work, ovcm, svcm, size = sys.argv[1:5]
scenes, algos, top, commit = sys.argv[5].split(), sys.argv[6].split(), int(sys.argv[7]), sys.argv[8]


def two_iterations(who, binary, scene, algo):
    c3, f3 = fp.profile(f"{work}/{who}-{scene}-{algo}-3.cg", binary, who == "svcm")
    c1, f1 = fp.profile(f"{work}/{who}-{scene}-{algo}-1.cg", binary, who == "svcm")
    c3.subtract(c1)
    f3.subtract(f1)
    c3.pop(None, None)  # SmallVCM's intersection
    return c3, f3


cases = [(s, a) for s in scenes for a in algos]
data = {}
for scene, algo in cases:
    data[(scene, algo)] = (two_iterations("ovcm", ovcm, scene, algo),
                           two_iterations("svcm", svcm, scene, algo))

M = 1e6
print(f"Instructions outside traversal (ovcm) and outside intersection (SmallVCM), millions: "
      f"callgrind, {size}², 1 thread, longest path 10, 2 iterations (3 minus 1), ovcm at {commit}")
print()
head = " | ".join(f"{s} {a.upper()}: ovcm / SmallVCM (ratio)" for s, a in cases)
print(f"| category | {head} |")
print("|---|" + "---|" * len(cases))
for cat in fp.CATEGORIES + ["total"]:
    cells = []
    for case in cases:
        (oc, _), (sc, _) = data[case]
        o = sum(oc.values()) if cat == "total" else oc.get(cat, 0)
        s = sum(sc.values()) if cat == "total" else sc.get(cat, 0)
        ratio = f"{o / s:.2f}" if s > 0.005 * M else "–"
        cells.append(f"{o / M:.2f} / {s / M:.2f} ({ratio})")
    name = f"**{cat}**" if cat == "total" else cat
    print(f"| {name} | " + " | ".join(cells) + " |")
print()
for case in cases:
    (_, of), (_, sf) = data[case]
    for who, f in (("ovcm", of), ("SmallVCM", sf)):
        print(f"scene {case[0]}, {case[1].upper()}, {who}: the {top} biggest "
              "(category, source file, function), millions")
        for (cat, file, fn), ir in [x for x in f.most_common() if x[0][0]][:top]:
            print(f"  {ir / M:7.2f}  {cat:40s} {file:32s} {fn[:70]}")
        print()
PY
