"""Per-category instruction counts from callgrind profiles (scripts/function-profile.sh).

Each instruction of the renderer's own binary is charged to one category by its inline chain
(llvm-addr2line --inlines over the binary's line tables): the chain is walked from the
innermost frame outwards and the first frame that a rule claims decides. Frames of helpers
that belong to whoever calls them (glam, core, std, alloc, the vector and frame helpers,
sampling warps; SmallVCM's math.hxx, frame.hxx, utils.hxx, libstdc++'s headers) are claimed
by no rule, so their instructions go to their caller's category. A frame inside a function
that holds several concerns (SmallVCM's integrator does its MIS, roulette and vertex storage
inline) is claimed by its source line's text. Calls into libc, libm, libstdc++ and libgcc_s
(malloc, memcpy, sinf, powf, ...) are charged, inclusive, to the calling instruction.
Instructions in other objects (Embree, TBB, the loader) are left out, and so is SmallVCM's
geometry.hxx (its brute-force intersection, scripts/gap-profile.sh's "intersection").
"""
import collections
import os
import re
import subprocess

CATEGORIES = [
    "camera rays",
    "BSDF set-up, eval, sample, pdf",
    "light choice and sampling",
    "Russian roulette",
    "vertex records",
    "film accumulation and splats",
    "random numbers",
    "photon build and lookup",
    "merges",
    "weights (MIS)",
    "connections and next-event glue",
    "ray set-up and hit (outside traversal)",
    "path walk (integrator loop)",
    "pixel loop, tiles, threads",
    "other",
]

# (file regex, function regex or None, category), tried in order on each frame.
OVCM_RULES = [
    (r"/src/sampling\.rs$", r"^russian_roulette$", "Russian roulette"),
    (r"/src/sampling\.rs$", r"^(mix|new|next_f32|next_2d|from_seed)$", "random numbers"),
    (r"/rand_(pcg|core)-[^/]+/", None, "random numbers"),
    (r"/src/camera\.rs$", None, "camera rays"),
    (r"/src/material/", None, "BSDF set-up, eval, sample, pdf"),
    (r"/src/light/", None, "light choice and sampling"),
    (r"/src/film\.rs$", None, "film accumulation and splats"),
    (r"/src/integrator/vcm/light_path\.rs$",
     r"^(add_splats|push|reset|band_pixels|splat_to_camera|splat_vertex_to_camera|end)$",
     "film accumulation and splats"),
    (r"/src/photon/", None, "photon build and lookup"),
    (r"/src/(mis/|footprint\.rs$)", None, "weights (MIS)"),
    (r"/src/integrator/vcm/(weights|split|partial_sums|general_path)\.rs$", None,
     "weights (MIS)"),
    (r"/src/integrator/pt\.rs$", r"^balance$", "weights (MIS)"),
    (r"/src/integrator/vcm/techniques\.rs$", r"^merge$", "merges"),
    (r"/src/integrator/vcm/techniques\.rs$", None, "connections and next-event glue"),
    (r"/src/integrator/pt\.rs$", r"^next_event$", "connections and next-event glue"),
    (r"/src/integrator/vcm/shadow_batch\.rs$", None, "connections and next-event glue"),
    (r"/src/integrator/vcm/(vertex|record)\.rs$", None, "vertex records"),
    (r"/src/(embree/|scene/)", None, "ray set-up and hit (outside traversal)"),
    (r"/src/integrator/", None, "path walk (integrator loop)"),
    (r"/src/(render|driver|runtime|timing)\.rs$", None, "pixel loop, tiles, threads"),
    (r"/(rayon|rayon-core|crossbeam-[a-z]+)-[^/]+/", None, "pixel loop, tiles, threads"),
    (r"/src/(aov|image|image_io|report|main|settings|identity|checkpoint|files)\.rs$", None,
     "other"),
]
# Source lines (of an ovcm frame in the integrator) claimed by their text.
OVCM_LINES = [
    (r"russian_roulette", "Russian roulette"),
    (r"\.vertices\.push|\bpaths\.push\(|LightVertex \{", "vertex records"),
]
# Statements over several lines claimed as a whole: (first line, category); a line belongs to
# the statement if the first line is at most 20 lines above it with no line ending in "};" or
# ";" between them.
OVCM_STATEMENTS = [(r"= LightVertex \{", "vertex records")]

SVCM_RULES = [
    (r"/geometry\.hxx$", None, None),  # intersection: left out
    (r"/camera\.hxx$", None, "camera rays"),
    (r"/bsdf\.hxx$", r"Setup$", "BSDF set-up, eval, sample, pdf"),
    (r"/(bsdf|materials)\.hxx$", None, "BSDF set-up, eval, sample, pdf"),
    (r"/lights\.hxx$", None, "light choice and sampling"),
    (r"/framebuffer\.hxx$", None, "film accumulation and splats"),
    (r"/rng\.hxx$", None, "random numbers"),
    (r"/(random\.tcc|random\.h)$", None, "random numbers"),
    (r"/hashgrid\.hxx$", None, "photon build and lookup"),
    (r"/scene\.hxx$", r"(Intersect|Occluded)$", "ray set-up and hit (outside traversal)"),
    (r"/scene\.hxx$", r"GetLight", "light choice and sampling"),
    (r"/(vertexcm|pathtracer)\.hxx$", r"RangeQuery", "merges"),
    (r"/(vertexcm|pathtracer)\.hxx$", r"Mis2?$", "weights (MIS)"),
    (r"/vertexcm\.hxx$", r"ConnectToCamera", "film accumulation and splats"),
    (r"/vertexcm\.hxx$", r"GenerateLightSample", "light choice and sampling"),
    (r"/vertexcm\.hxx$", r"GenerateCameraSample", "camera rays"),
    (r"/vertexcm\.hxx$", r"(DirectIllumination|ConnectVertices|GetLightRadiance)",
     "connections and next-event glue"),
    (r"/(vertexcm|pathtracer)\.hxx$", None, "path walk (integrator loop)"),
    (r"/(renderer|smallvcm\.cxx|bench_main\.cxx)", None, "pixel loop, tiles, threads"),
]
# Helpers kept out of line (called, not inlined) that no frame around them claims, tried on
# the outermost frame only: by what calls them in these scenes (the BSDFs' lobe densities,
# Fresnel and frames; the lights' warps).
SVCM_FALLBACK = [
    (r"/utils\.hxx$", r"PowerCos|CosHemisphere|Fresnel|Luminance|Reflect",
     "BSDF set-up, eval, sample, pdf"),
    (r"/utils\.hxx$", r"UniformTriangle|ConcentricDisc|UniformSphere|UniformCone",
     "light choice and sampling"),
    (r"/frame\.hxx$", None, "BSDF set-up, eval, sample, pdf"),
]
OVCM_FALLBACK = [
    # the kd-tree's median splits (select_nth_unstable_by) are core's sort code, not inlined
    (r"/core/src/slice/sort/", None, "photon build and lookup"),
    (r"/src/frame\.rs$", None, "BSDF set-up, eval, sample, pdf"),
    (r"/src/sampling\.rs$", None, "BSDF set-up, eval, sample, pdf"),
]

SVCM_LINES = [
    (r"\bdVCM\b|\bdVC\b|\bdVM\b|\bMis2?\(|misWeight|wLight|wCamera|PdfWtoA|mMisV"
     r"|(Dir|Rev)PdfW\s*\*=|RevPdfW\s*=|PdfA\s*\*=|emissionPdfW\s*\*=", "weights (MIS)"),
    (r"contProb|ContinuationProb|continuationProbability|cameraCont|lightCont",
     "Russian roulette"),
    (r"lightVertex\.|LightVertex\s+lightVertex|mLightVertices\.(push_back|reserve|clear)"
     r"|mPathEnds|LightVertex &lightVertex|lightVertex\.mPathLength", "vertex records"),
    (r"lightPickProb|lightCount|lightID|GetLightPtr", "light choice and sampling"),
    (r"mRng\.", "random numbers"),
    (r"mFramebuffer\.", "film accumulation and splats"),
]
# SmallVCM's roulette probability is set up with the BSDF (bsdf.hxx, "mContinuationProb").
SVCM_BSDF_LINES = [(r"mContinuationProb", "Russian roulette")]


def parse(path):
    """Exclusive Ir per (object, address) of a `--dump-instr=yes` callgrind profile; the
    inclusive cost of calls into the C and C++ runtime libraries is charged to the call."""
    names = {"ob": {}, "fl": {}, "fn": {}}
    cost = collections.Counter()
    ob = cob = fn = None
    last = [0, 0]
    pending = False
    runtime = re.compile(r"lib(c|m|stdc\+\+|gcc_s)[.-]")

    def name(kind, field):
        m = re.match(r"\((\d+)\)(?: (.*))?$", field)
        if not m:
            return field
        if m.group(2) is not None:
            names[kind][m.group(1)] = m.group(2)
        return names[kind].get(m.group(1), field)

    def position(field, i):  # callgrind's compressed positions: "+n", "-n", "*", absolute
        if field == "*":
            return last[i]
        v = last[i] + int(field, 0) if field[0] in "+-" else int(field, 0)
        last[i] = v
        return v

    for raw in open(path, errors="replace"):
        c = raw[:1]
        if c.isdigit() or c in "+-*":
            parts = raw.split()
            addr = position(parts[0], 0)
            position(parts[1], 1)
            ir = int(parts[2]) if len(parts) > 2 else 0
            if pending:
                pending = False
                if cob and runtime.search(os.path.basename(cob)) and fn != "(below main)":
                    cost[(ob, addr)] += ir
                cob = None
            else:
                cost[(ob, addr)] += ir
            continue
        key, _, val = raw.rstrip("\n").partition("=")
        if key == "ob":
            ob, cob = name("ob", val), None
        elif key in ("fl", "fi", "fe", "cfi", "cfl"):
            name("fl", val)
        elif key == "fn":
            fn, cob = name("fn", val), None
        elif key == "cob":
            cob = name("ob", val)
        elif key == "cfn":
            name("fn", val)
        elif key == "calls":
            pending = True
    return cost


def inline_chains(binary, addrs):
    """address -> [(function, file, line)], innermost frame first."""
    addrs = sorted(addrs)
    out = subprocess.run(
        ["llvm-addr2line", "--addresses", "--inlines", "--functions=linkage", "--demangle",
         "-e", binary], input="".join(f"0x{a:x}\n" for a in addrs), capture_output=True,
        text=True, check=True).stdout.split("\n")
    chains, cur, i = {}, None, 0
    while i < len(out):
        line = out[i]
        if line.startswith("0x"):
            cur = chains.setdefault(int(line, 16), [])
            i += 1
            continue
        if cur is not None and i + 1 < len(out):
            loc = out[i + 1]
            file, _, ln = loc.rpartition(":")
            ln = ln.split()[0] if ln else "0"
            cur.append((line, file, int(ln) if ln.isdigit() else 0))
            i += 2
            continue
        i += 1
    return chains


_source = {}


def source_line(file, line):
    if file not in _source:
        try:
            _source[file] = open(file, errors="replace").read().split("\n")
        except OSError:
            _source[file] = []
    text = _source[file]
    return text[line - 1] if 0 < line <= len(text) else ""


def in_statement(file, line, first):
    """Whether `line` of `file` is within a statement over several lines that starts with a
    line matching `first`."""
    for k in range(line, max(0, line - 20), -1):
        text = source_line(file, k)
        if re.search(first, text):
            return True
        if k < line and text.rstrip().endswith(";"):
            return False
    return False


RUST_FN = re.compile(r"^\s*(?:pub(?:\([\w:]+\))?\s+)?(?:const\s+)?(?:unsafe\s+)?fn\s+(\w+)")


def enclosing_fn(file, line):
    """The name of the `fn` a line of a Rust file is in (the nearest `fn` above it)."""
    for k in range(line, 0, -1):
        m = RUST_FN.match(source_line(file, k))
        if m:
            return m.group(1)
    return None


def strip_generics(name):
    """`a::b<c::d<e>>::f<g>` -> `a::b::f`."""
    out, depth = [], 0
    for ch in name:
        if ch == "<":
            depth += 1
        elif ch == ">" and depth:
            depth -= 1
        elif not depth:
            out.append(ch)
    return "".join(out)


def short_name(function):
    """`ovcm::material::Bsdf::sample::h0123` -> `sample`; `BSDF<false>::Evaluate(...)` ->
    `BSDF<false>::Evaluate`."""
    f = re.sub(r"::h[0-9a-f]{16}$", "", function)
    f = re.sub(r"\(.*$", "", f)
    return f


def categorise(chain, rules, lines, bsdf_lines, fallback):
    """(category, the frame that decided), or (None, frame) for left-out instructions."""
    for function, file, line in chain:
        fn = short_name(function)
        base = strip_generics(fn).rsplit("::", 1)[-1]
        if base.startswith("{closure") and file.endswith(".rs"):
            fn = base = enclosing_fn(file, line) or fn
        if re.search(r"/(vertexcm|pathtracer)\.hxx$|/src/integrator/", file):
            text = source_line(file, line)
            for pattern, category in lines:
                if re.search(pattern, text):
                    return category, (fn, file, line)
            for first, category in OVCM_STATEMENTS if file.endswith(".rs") else []:
                if in_statement(file, line, first):
                    return category, (fn, file, line)
        if re.search(r"/bsdf\.hxx$", file):
            text = source_line(file, line)
            for pattern, category in bsdf_lines:
                if re.search(pattern, text):
                    return category, (fn, file, line)
        for file_re, fn_re, category in rules:
            if re.search(file_re, file) and (fn_re is None or re.search(fn_re, base)
                                              or re.search(fn_re, fn)):
                return category, (fn, file, line)
    function, file, line = chain[-1] if chain else ("?", "?", 0)
    for file_re, fn_re, category in fallback:
        if re.search(file_re, file) and (fn_re is None or re.search(fn_re, function)):
            return category, (short_name(function), file, line)
    return "other", (short_name(function), file, line)


def profile(cg, binary, smallvcm):
    """Per category and per deciding function: instructions of `binary`'s own code."""
    cost = parse(cg)
    mine = collections.Counter()
    for (ob, addr), ir in cost.items():
        if ob and os.path.realpath(ob) == os.path.realpath(binary):
            mine[addr] += ir
    chains = inline_chains(binary, mine.keys())
    rules, lines = (SVCM_RULES, SVCM_LINES) if smallvcm else (OVCM_RULES, OVCM_LINES)
    bsdf_lines = SVCM_BSDF_LINES if smallvcm else []
    fallback = SVCM_FALLBACK if smallvcm else OVCM_FALLBACK
    per_cat, per_fn = collections.Counter(), collections.Counter()
    for addr, ir in mine.items():
        cat, (fn, file, _) = categorise(chains.get(addr, []), rules, lines, bsdf_lines, fallback)
        per_cat[cat] += ir
        where = file[file.rindex("/src/") + 5:] if "/src/" in file else os.path.basename(file)
        per_fn[(cat, where, fn)] += ir
    return per_cat, per_fn
