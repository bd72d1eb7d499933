#!/usr/bin/env bash
# Where the gap to SmallVCM is (issue 17): ovcm's time over SmallVCM's, split into the part
# spent in Embree and the part spent in ovcm's own code, against SmallVCM's brute-force
# intersection (every primitive tested for every ray, no acceleration structure).
#
# Usage: scripts/gap-profile.sh SMALLVCM_BINARY [options]
#
#   SMALLVCM_BINARY   SmallVCM as scripts/bench-smallvcm.sh builds it (its patched main() takes
#                     -r, -n, -l, -seed), e.g. after
#                         scripts/bench-smallvcm.sh ../SmallVCM --size 16 --iterations 1 \
#                             --runs 1 --scenes 4 --algos pt --keep /tmp/svcm
#                     the binary /tmp/svcm/smallvcm (the bench's tiny run may report that its
#                     images disagree: 16² at one sample is all noise; the binary is kept)
#   --size N              image size of the instruction counts (default 64)
#   --time-size N         image size of the timed runs (default 128)
#   --time-iterations N   iterations of the timed runs (default 8)
#   --runs N              timed runs per renderer, interleaved (default 5): the best wall
#                         time (on a shared machine the least disturbed run) and the median
#                         intersection share
#   --scenes "1 4"        SmallVCM scene ids (ovcm's versions: smallvcm-1, smallvcm-4)
#   --algos "pt vcm"      any of pt lt bpt ppm bpm vcm
#   OVCM=path             the ovcm binary (default: cargo build --release, target/release/ovcm)
#
# Everything runs on one thread, longest path 10, one light sub-path per pixel.
#   * Instructions (valgrind --tool=callgrind --dump-instr=no): each renderer at 3 and at 1
#     iteration, the difference (two iterations, without start-up and output). Intersection is
#     the inclusive cost of the calls into Embree (rtcIntersect1, rtcOccluded1, the primary
#     packets' rtcIntersectN) for ovcm, of GeometryList::Intersect / IntersectP (which loop
#     over every triangle and sphere) for SmallVCM; rays are those calls (packets: lanes).
#   * Time: --runs runs of each renderer at --time-size, interleaved, for the wall time of the
#     whole process, and as many more under `perf record` (cpu-clock sampling; hardware counters
#     are not needed, and perf's start-up stays out of the wall times), for the share of
#     samples in intersection: in libembree3/4 for ovcm, in GeometryList::*,
#     Triangle::*, Sphere::* and AbstractGeometry::IntersectP for SmallVCM. The wrapper's own
#     code (building an RTCRay, reading the hit) is inlined into ovcm and counts as ovcm's.
#     `ovcm profile`'s sampled Embree share (of the thread's time on the CPU, as perf's) at
#     the same settings is printed beside it.
# The table: ovcm / SmallVCM = Embree part + ours, where the Embree part is ovcm's time in
# Embree over SmallVCM's whole time (what ovcm would take if its own code were free), and the
# cost per ray of Embree against SmallVCM's brute force.
set -euo pipefail
# shellcheck source=lib/cli.sh
. "$(dirname "$0")/lib/cli.sh"

[ $# -ge 1 ] || usage
case "$1" in -h | --help) usage ;; esac
SVCM=$1
shift
SIZE=64
TIME_SIZE=128
TIME_ITERATIONS=8
RUNS=5
SCENES="1 4"
ALGOS="pt vcm"
while [ $# -gt 0 ]; do
    [ $# -ge 2 ] || die "option $1 needs a value"
    case "$1" in
    --size) SIZE=$2 ;;
    --time-size) TIME_SIZE=$2 ;;
    --time-iterations) TIME_ITERATIONS=$2 ;;
    --runs) RUNS=$2 ;;
    --scenes) SCENES=$2 ;;
    --algos) ALGOS=$2 ;;
    *) die "unknown option '$1' (see --help)" ;;
    esac
    shift 2
done
require_positive_integers "$SIZE" "$TIME_SIZE" "$TIME_ITERATIONS" "$RUNS"
[ -x "$SVCM" ] || die "'$SVCM' is not an executable (see --help for how to build it)"
command -v valgrind >/dev/null || die "valgrind is missing (Debian: apt-get install valgrind)"
command -v perf >/dev/null || die "perf is missing (Debian: apt-get install linux-perf)"
command -v python3 >/dev/null || die "python3 is missing"

find_ovcm
WORK=$(mktemp -d "${TMPDIR:-/tmp}/gap-profile.XXXXXX")
trap 'rm -rf "$WORK"' EXIT

python3 - "$WORK" "$OVCM" "$SVCM" "$SIZE" "$TIME_SIZE" "$TIME_ITERATIONS" "$RUNS" \
    "$SCENES" "$ALGOS" <<'EOF'
import json, os, re, statistics, subprocess, sys, time

work, ovcm, svcm = sys.argv[1:4]
size, time_size, time_iterations, runs = map(int, sys.argv[4:8])
scenes, algos = sys.argv[8].split(), sys.argv[9].split()
median = statistics.median


def ovcm_args(scene, algo, n, iterations, out):
    return [ovcm, "render", f"smallvcm-{scene}", "--algo", algo, "--width", str(n),
            "--height", str(n), "--spp", str(iterations), "--threads", "1", "--max-depth", "10",
            "--seed", "3", "--quiet", "-o", out, "--stats-json", out + ".json"]


def svcm_args(scene, algo, n, iterations, out):
    return [svcm, "-s", scene, "-a", algo, "-r", str(n), "-i", str(iterations), "-n", "1",
            "-l", "10", "-seed", "1234", "-o", out]


def callgrind(args, name):
    """Total instructions, and inclusive instructions and calls per callee."""
    out = os.path.join(work, name + ".cg")
    subprocess.run(["valgrind", "--tool=callgrind", "--dump-instr=no",
                    f"--callgrind-out-file={out}"] + args, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    names, inclusive, calls = {}, {}, {}
    total, callee, pending = 0, None, None

    def name_of(field):  # callgrind's name compression: "(id) name" once, "(id)" after
        m = re.match(r"\((\d+)\)(?: (.*))?", field)
        if not m:
            return field
        if m.group(2) is not None:
            names[m.group(1)] = m.group(2)
        return names.get(m.group(1), field)

    for line in open(out):
        if line.startswith(("summary:", "totals:")):
            total = int(line.split()[1])
        elif line.startswith("cfn="):
            callee = name_of(line[4:].strip())
        elif line.startswith("fn="):
            name_of(line[3:].strip())
        elif line.startswith("calls="):
            pending = int(line[6:].split()[0])
        elif pending is not None and line[:1] in "0123456789+-*":
            inclusive[callee] = inclusive.get(callee, 0) + int(line.split()[1])
            calls[callee] = calls.get(callee, 0) + pending
            pending = None
    return total, inclusive, calls


def ovcm_counts(scene, algo, iterations):
    total, inc, calls = callgrind(ovcm_args(scene, algo, size, iterations,
                                            os.path.join(work, "o.exr")),
                                  f"ovcm-{scene}-{algo}-{iterations}")
    c = {"total": total, "closest": [0, 0], "shadow": [0, 0], "primary": [0, 0]}
    for f, ir in inc.items():
        m = re.fullmatch(r"rtc(Intersect|Occluded)(1|4|8|16)", f)
        if not m:
            continue
        kind = "shadow" if m.group(1) == "Occluded" else (
            "closest" if m.group(2) == "1" else "primary")
        c[kind][0] += ir
        c[kind][1] += calls[f] * int(m.group(2))  # lanes (primary packets are full here)
    return c


def svcm_counts(scene, algo, iterations):
    total, inc, calls = callgrind(svcm_args(scene, algo, size, iterations,
                                            os.path.join(work, "s.exr")),
                                  f"svcm-{scene}-{algo}-{iterations}")
    c = {"total": total, "closest": [0, 0], "shadow": [0, 0], "primary": [0, 0]}
    for f, ir in inc.items():
        if f.startswith("GeometryList::Intersect("):
            c["closest"] = [ir, calls[f]]
        elif f.startswith("GeometryList::IntersectP("):
            c["shadow"] = [ir, calls[f]]
    return c


def difference(a, b):
    d = {"total": a["total"] - b["total"]}
    for k in ("closest", "shadow", "primary"):
        d[k] = [a[k][0] - b[k][0], a[k][1] - b[k][1]]
    d["isect"] = sum(d[k][0] for k in ("closest", "shadow", "primary"))
    d["rays"] = sum(d[k][1] for k in ("closest", "shadow", "primary"))
    return d


SVCM_ISECT = re.compile(r"(GeometryList|Triangle|Sphere|AbstractGeometry)::Intersect")


def wall(args):
    start = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def perf_share(args, is_isect):
    """The share of a run's samples in intersection."""
    data = os.path.join(work, "perf.data")
    subprocess.run(["perf", "record", "-q", "-e", "cpu-clock", "-o", data] + args, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    report = subprocess.run(["perf", "report", "-i", data, "--stdio", "--sort", "dso,sym",
                             "--percent-limit", "0"], check=True, capture_output=True,
                            text=True).stdout
    share = 0.0
    for line in report.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+(\S+)\s+\[.\]\s+(.*)", line)
        if m and is_isect(m.group(2), m.group(3)):
            share += float(m.group(1)) / 100
    return share


rows = []
for scene in scenes:
    for algo in algos:
        print(f"scene {scene}, {algo}: instructions ...", file=sys.stderr)
        o = difference(ovcm_counts(scene, algo, 3), ovcm_counts(scene, algo, 1))
        s = difference(svcm_counts(scene, algo, 3), svcm_counts(scene, algo, 1))
        print(f"scene {scene}, {algo}: {runs} timed runs each, interleaved ...", file=sys.stderr)
        oimg, simg = os.path.join(work, "ot.exr"), os.path.join(work, "st.exr")
        o_run = ovcm_args(scene, algo, time_size, time_iterations, oimg)
        s_run = svcm_args(scene, algo, time_size, time_iterations, simg)
        o_is = lambda dso, sym: dso.startswith("libembree")
        s_is = lambda dso, sym: bool(SVCM_ISECT.match(sym))
        ot, st, of, sf = [], [], [], []
        for r in range(runs):
            ot.append(wall(o_run))
            st.append(wall(s_run))
            of.append(perf_share(o_run, o_is))
            sf.append(perf_share(s_run, s_is))
        rays = json.load(open(oimg + ".json"))["rays"]
        o_rays = rays["primary"] + rays["bounce"] + rays["shadow"]
        # SmallVCM counts no rays: its rays per pixel and iteration from the instruction runs.
        s_rays = s["rays"] / (2 * size * size) * time_size * time_size * time_iterations
        prof = os.path.join(work, "profile.json")
        subprocess.run([ovcm, "profile", f"smallvcm-{scene}", "--algo", algo, "--width",
                        str(time_size), "--height", str(time_size), "--spp",
                        str(time_iterations), "--threads", "1", "--max-depth", "10",
                        "--seed", "3", "--json", prof], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        p = json.load(open(prof))
        kinds = dict((k, e["seconds"]) for k, e in p["kinds"])
        embree_s = sum(kinds[k] for k in ("Embree closest hit", "Embree primary packets",
                                          "Embree occlusion"))
        rows.append(dict(scene=scene, algo=algo, o=o, s=s,
                         o_sec=min(ot), o_share=median(of), s_sec=min(st),
                         s_share=median(sf),
                         o_rays=o_rays, s_rays=s_rays,
                         profile_share=embree_s / (p["cpu_seconds"] or p["render_seconds"]),
                         profile_ratio=p["render_seconds"] / sum(
                             p["replay"][k] for k in ("closest_seconds", "occlusion_seconds",
                                                      "primary_seconds"))))

M = 1e6
print(f"Instructions (callgrind, {size}², 1 thread, 2 iterations: 3 minus 1), millions:")
print()
print("| scene | algo | renderer | total | intersection | the rest | intersection share "
      "| rays | per closest-hit ray | per shadow ray | per primary ray |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    for who, c in (("ovcm (Embree)", r["o"]), ("SmallVCM (brute force)", r["s"])):
        per = lambda k: f"{c[k][0] / c[k][1]:.0f}" if c[k][1] else "–"
        print(f"| {r['scene']} | {r['algo'].upper()} | {who} | {c['total'] / M:.1f} "
              f"| {c['isect'] / M:.1f} | {(c['total'] - c['isect']) / M:.1f} "
              f"| {100 * c['isect'] / c['total']:.0f} % | {c['rays']} | {per('closest')} "
              f"| {per('shadow')} | {per('primary')} |")
print()
print(f"Time ({time_size}², {time_iterations} iterations, 1 thread, {runs} interleaved runs "
      "each: the best wall time of the process, the median share of perf's samples in "
      "intersection):")
print()
print("| scene | algo | ovcm s | SmallVCM s | ovcm in Embree (perf / ovcm profile) "
      "| SmallVCM in intersection | ns per ray, Embree / SmallVCM | render / traversal-only |")
print("|---|---|---|---|---|---|---|---|")
for r in rows:
    o_ns = r["o_sec"] * r["o_share"] / r["o_rays"] * 1e9
    s_ns = r["s_sec"] * r["s_share"] / r["s_rays"] * 1e9
    print(f"| {r['scene']} | {r['algo'].upper()} | {r['o_sec']:.3f} | {r['s_sec']:.3f} "
          f"| {100 * r['o_share']:.0f} % / {100 * r['profile_share']:.0f} % "
          f"| {100 * r['s_share']:.0f} % | {o_ns:.0f} / {s_ns:.0f} | {r['profile_ratio']:.2f} |")
print()
print("The gap: ovcm / SmallVCM = Embree part + ours (Embree part: ovcm's intersection over "
      "SmallVCM's total; ours: the rest of ovcm over SmallVCM's total):")
print()
print("| scene | algo | instructions: ratio = Embree + ours | time: ratio = Embree + ours "
      "| SmallVCM's own intersection share of its time | ovcm's rest / SmallVCM's rest (time) |")
print("|---|---|---|---|---|---|")
for r in rows:
    o, s = r["o"], r["s"]
    ie, io = o["isect"] / s["total"], (o["total"] - o["isect"]) / s["total"]
    te = r["o_sec"] * r["o_share"] / r["s_sec"]
    to = r["o_sec"] * (1 - r["o_share"]) / r["s_sec"]
    rest = r["o_sec"] * (1 - r["o_share"]) / (r["s_sec"] * (1 - r["s_share"]))
    print(f"| {r['scene']} | {r['algo'].upper()} | {ie + io:.2f} = {ie:.2f} + {io:.2f} "
          f"| {te + to:.2f} = {te:.2f} + {to:.2f} | {100 * r['s_share']:.0f} % | {rest:.2f} |")
EOF
