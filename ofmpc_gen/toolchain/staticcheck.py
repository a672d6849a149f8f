"""Static checks of a generated controller library (``<name>.c, _data.c, _qp.c`` and headers).

``run_static_checks(dir)`` runs, in both precisions (``-D<NAME>_USE_FLOAT`` / ``_DOUBLE``):

- gcc ``-fanalyzer`` with the strict warning set, ``-Wvla`` and ``-Werror``; ``-fstack-usage``
  and ``-fcallgraph-info=su`` give the stack of every function and the worst call chain
  below each API function (a ``dynamic`` frame or a call cycle is a finding);
- clang ``-Weverything -Werror`` minus :data:`CLANG_NO_WARN`;
- cppcheck (all checks, and its MISRA C:2012 addon where it runs); MISRA rules listed in
  :data:`MISRA_DEVIATIONS` are counted as documented deviations, any other is a finding.

A tool that is not installed is reported under ``skipped``, not as a finding (every
reason is repeated in docs/static-analysis.md)."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from collections import Counter
import tempfile
from typing import Dict, List, Optional, Sequence, Tuple

from .build import folder_precisions
from .compile import STRICT_FLAGS
from ..codegen.abi import precision_macro
from ..codegen.env import templates_dir
from ..codegen.manifest import files_of, folder_manifest

#: gcc: the project's strict set plus the analyzer, no VLAs, stack reports.
GCC_FLAGS = STRICT_FLAGS + ("-O2", "-Wvla", "-fanalyzer", "-fstack-usage",
                            "-fcallgraph-info=su")

#: clang -Weverything exceptions, each with its reason (docs/static-analysis.md).
CLANG_NO_WARN: Dict[str, str] = {
    "-Wno-padded": "informational: reports the padding the compiler inserts after int "
                   "members of the QP info struct to align the reals; layout is not a defect",
    "-Wno-float-equal": "the finiteness test of <name>.c is 'x - x == 0', exact in IEEE 754 "
                        "(0 for finite x, NaN otherwise); no other exact comparison of reals",
    "-Wno-unused-macros": "each .c mirrors the header's dimension names (NX ... NV) as short "
                          "aliases; <name>.c does not use every one (NM)",
}

#: cppcheck message ids that are not findings for a library, with the reason.
CPPCHECK_SUPPRESS: Dict[str, str] = {
    "unusedFunction": "the API functions are called by the application, not by the library",
    "missingIncludeSystem": "system headers (stddef.h, float.h, math.h) are not analysed",
    "unmatchedSuppression": "bookkeeping of the two suppressions above",
    "checkersReport": "informational summary",
}

#: cppcheck style ids accepted in the files matching a pattern only: id -> (reason, pattern
#: on the file name). Counted under ``accepted``; anywhere else they are findings.
CPPCHECK_SCOPED: Dict[str, Tuple[str, str]] = {
    "bitwiseOnBoolean": ("QP solver (das): comparison results are combined with & and | on "
                         "purpose, without the short-circuit branch of && and ||: every call "
                         "must execute the same instructions", r"_qp_das\.inc$"),
    "clarifyCondition": ("QP solver (das): the same & of comparison results, e.g. "
                         "'addm & !sing'", r"_qp_das\.inc$"),
}

#: MISRA C:2012 rules the generated code deviates from: rule -> (reason, pattern). With a
#: pattern, only reports on a source line matching it are the deviation; others are findings.
MISRA_DEVIATIONS: Dict[str, Tuple[str, Optional[str]]] = {
    "2.2": ("index arithmetic 'k * NU' (or the QP solver's 'j * NNZ') is an operation "
            "without effect when the plant has one input (NU = 1) or the rows one nonzero "
            "(NNZ = 1); it stays for the general case", r"\* (NU|NNZ)\b"),
    "20.1": ("QP solver: <name>_qp.c includes the static algorithm <name>_qp_ipm.inc after its "
             "data and kernels (the algorithm is one lintable C file shared by every "
             "controller, its problem data generated)", r'#include "\w+_qp_\w+\.inc"'),
    "19.2": ("QP solver (das): a union reads the IEEE bit pattern of a real as an integer "
             "key (the branch-free argmax / argmin of the iteration); C99 6.5.2.3 defines "
             "the reinterpretation, and no memcpy call is made. Scheduler of a speed-"
             "scheduled folder: the workspace is a union of the cells' workspaces, each "
             "written and read through its own member while its cell is active (RAM of one "
             "cell)", r"\bunion\b|\bdas_bits\b|\} ws;"),
    "20.5": ("QP solver (das): <name>_qp.c includes the static algorithm once per phase of "
             "the iteration schedule with NS (slots) defined, and #undef's NS and the part "
             "selector in between; the iteration part #undef's its per-size names",
             r"#undef (NS|QP_DAS_PART|SYMV|RANK2|RATIO|VECUPD|ITER)\b"),
    "20.10": ("the ## operator in <NAME>_SYM, which gives every exported symbol its precision "
              "suffix (_f32 / _f64) so that a caller built for the other precision fails to "
              "link", r"##"),
    "2.5": ("dimension and status macros in the headers are API for the caller", None),
    "5.6": ("each .c has its own file-local 'typedef <name>_real real_t' alias", None),
    "8.9": ("constant tables used by one function stay at file scope beside their "
            "generator comment", None),
    "8.14": ("QP solver: 'restrict' on the kernels' pointer parameters; every call passes "
             "distinct arrays or non-overlapping blocks of L, and it lets the compiler keep "
             "entries in registers and vectorise (amb_cone M = 5: 238k -> 204k instructions "
             "per solve)", None),
    "10.3": ("QP solver: a comparison result (essentially Boolean) stored in an int flag "
             "(C99 code without stdbool.h)", None),
    "10.4": ("size_t loop counters compared with the signed dimension macros (small "
             "positive literals); the conversion is value-preserving; QP solver (das): an "
             "int flag combined with a comparison result by & (no short-circuit branch)",
             None),
    "10.6": ("QP solver: a conditional expression of two int status macros assigned to "
             "the int status field", None),
    "12.1": ("advisory: precedence of * over + in index arithmetic and of relational over "
             "logical operators is left implicit", None),
    "12.3": ("cppcheck reports declaration lists 'size_t i, j;' as comma operators (false "
             "positive: no comma operator is used)",
             r"^\s*(const\s+)?(size_t|int|real_t|double|float)\s+\w+(\[\w*\])?(\s*=[^,;]+)?\s*,"),
    "14.2": ("QP solver: the bad-input branch zeroes z with the enclosing loop's counter "
             "and returns at once", None),
    "14.4": ("int-valued predicates and flags (all_finite, polished) used as conditions",
             None),
    "15.5": ("early return from short helpers (finiteness and range tests, bad input)", None),
    "15.7": ("'if (non-finite) ... else if (out of range) ...' has no final else: nothing "
             "to do for a valid measurement", None),
    "17.8": ("QP solver: the info parameter is pointed at a local struct when the caller "
             "passes NULL", None),
}

_DIAG = re.compile(r"^(?P<loc>[^\s:][^:]*:\d+:\d+): (?P<kind>warning|error): (?P<msg>.*)$", re.M)
_CI_NODE = re.compile(r'node: \{ title: "(?P<fn>[^"]+)" label: "[^"]*\\n(?P<n>\d+) bytes '
                      r'\((?P<q>[^)]*)\)"')
_CI_EDGE = re.compile(r'edge: \{ sourcename: "(?P<a>[^"]+)" targetname: "(?P<b>[^"]+)"')


def library_files(out_dir: str) -> Tuple[str, List[str], List[str]]:
    """(name, C sources, headers) of the controller library in ``out_dir``."""
    name, entries = folder_manifest(out_dir)
    return (name, [os.path.join(out_dir, f) for f in files_of(entries, "library", compiled=True)],
            [os.path.join(out_dir, f) for f in files_of(entries, "library", compiled=False)])


def _defines(name: str, precision: str) -> List[str]:
    """The precision macro, explicit both ways (a --float folder's double pass needs it)."""
    return [f"-D{precision_macro(name, precision)}"]


def _run(cmd: Sequence[str], cwd: Optional[str] = None) -> Tuple[int, str]:
    proc = subprocess.run(list(cmd), capture_output=True, text=True, cwd=cwd)
    return proc.returncode, (proc.stderr or "") + (proc.stdout or "")


def _version(tool: str) -> str:
    rc, out = _run([tool, "--version"])
    return out.splitlines()[0].strip() if out else tool


def _compile_diagnostics(cmd: List[str], src: str, tag: str) -> List[str]:
    rc, out = _run(cmd)
    found = [f"{tag}: {m['loc']}: {m['kind']}: {m['msg']}" for m in _DIAG.finditer(out)]
    if rc != 0 and not found:
        found = [f"{tag}: {os.path.basename(src)}: exit {rc}: {out.strip()[:500]}"]
    return found


def _fn(title: str) -> str:
    """'path/x_qp.c:g_mul' (a static function) -> 'x_qp.c:g_mul'; API names unchanged."""
    return os.path.basename(title)


def stack_report(work: str) -> Tuple[Dict[str, dict], List[str]]:
    """Per function: own frame, qualifier and worst call chain (own + deepest callee),
    from the ``.ci`` files of ``-fcallgraph-info=su`` in ``work``."""
    frames: Dict[str, Tuple[int, str]] = {}
    calls: Dict[str, set] = {}
    for f in sorted(os.listdir(work)):
        if f.endswith(".ci"):
            with open(os.path.join(work, f), encoding="utf-8") as fh:
                text = fh.read()
            for m in _CI_NODE.finditer(text):
                frames[_fn(m["fn"])] = (int(m["n"]), m["q"])
            for m in _CI_EDGE.finditer(text):
                calls.setdefault(_fn(m["a"]), set()).add(_fn(m["b"]))
    problems: List[str] = []
    memo: Dict[str, int] = {}

    def chain(fn: str, path: Tuple[str, ...]) -> int:
        if fn in path:
            problems.append(f"stack: call cycle (recursion) {' -> '.join(path + (fn,))}")
            return 0
        if fn not in memo:
            below = [chain(c, path + (fn,)) for c in sorted(calls.get(fn, ()))]
            memo[fn] = frames.get(fn, (0, ""))[0] + max(below, default=0)
        return memo[fn]

    report = {}
    for fn, (n, q) in sorted(frames.items()):
        if q != "static":
            problems.append(f"stack: {fn} has a {q} frame ({n} bytes): variable-size stack")
        report[fn] = {"frame": n, "qualifier": q, "worst_chain": chain(fn, ())}
    externals = sorted(c for cs in calls.values() for c in cs if c not in frames)
    unknown = [c for c in externals if c not in ("sqrt", "sqrtf", "memcpy", "memset")]
    problems += [f"stack: call to {c} outside the library" for c in unknown]
    return report, sorted(set(problems))


def gcc_check(out_dir: str, precision: str, work: str, cc: str = "gcc") -> dict:
    """gcc -fanalyzer and the strict flags over the library in ``precision``; findings and stack
    use."""
    name, srcs, _ = library_files(out_dir)
    findings: List[str] = []
    cmds = []
    for src in srcs:
        obj = os.path.join(work, os.path.basename(src)[:-2] + ".o")
        cmd = [cc, *GCC_FLAGS, *_defines(name, precision), f"-I{out_dir}", "-c", src, "-o", obj]
        cmds.append(cmd)
        findings += _compile_diagnostics(cmd, src, f"gcc-analyzer[{precision}]")
    stack, problems = stack_report(work)
    return {"findings": findings + problems, "stack": stack, "commands": cmds}


def clang_check(out_dir: str, precision: str, work: str, cc: str = "clang") -> dict:
    """clang -Weverything (less the documented exceptions) over the library in ``precision``."""
    name, srcs, _ = library_files(out_dir)
    findings: List[str] = []
    cmds = []
    for src in srcs:
        cmd = [cc, "-std=c99", "-O2", "-Weverything", "-Werror", *CLANG_NO_WARN,
               *_defines(name, precision), f"-I{out_dir}", "-c", src,
               "-o", os.path.join(work, os.path.basename(src)[:-2] + ".clang.o")]
        cmds.append(cmd)
        findings += _compile_diagnostics(cmd, src, f"clang-Weverything[{precision}]")
    return {"findings": findings, "commands": cmds}


def misra_available(cppcheck: str) -> bool:
    """True if cppcheck's MISRA addon runs (it needs python3 and the addon file)."""
    with tempfile.TemporaryDirectory() as tmp:
        src = shutil.copy(templates_dir() / "harness" / "misra_probe.c", os.path.join(tmp, "t.c"))
        rc, out = _run([cppcheck, "--addon=misra", "-q", src])
        return rc == 0 and "Bailing out" not in out and "Failed to execute" not in out


def _source_line(loc: str) -> str:
    m = re.match(r"^(.*):(\d+):\d+$", loc)
    if not m or not os.path.isfile(m[1]):
        return ""
    with open(m[1], encoding="utf-8", errors="replace") as fh:
        lines = fh.read().splitlines()
    n = int(m[2])
    return lines[n - 1] if 0 < n <= len(lines) else ""


def _deviates(rule: str, loc: str) -> bool:
    """True if the MISRA report of ``rule`` at ``loc`` is a documented deviation."""
    if rule not in MISRA_DEVIATIONS:
        return False
    pattern = MISRA_DEVIATIONS[rule][1]
    return pattern is None or re.search(pattern, _source_line(loc)) is not None


_CPPCHECK_TEMPLATE = "{file}:{line}:{column}|{severity}|{id}|{message}"


def cppcheck_check(out_dir: str, precision: str, work: str, cppcheck: str = "cppcheck",
                   misra: bool = True, sources: Optional[List[str]] = None,
                   defines: Optional[List[str]] = None) -> dict:
    """cppcheck (and its MISRA addon) over the library in ``precision``; deviations counted,
    findings listed.  ``sources`` and ``defines`` (the precision's -D/-U flags) replace
    the folder's library and its precision macro (a scheduled folder's scheduler)."""
    if sources is None:
        name, srcs, _ = library_files(out_dir)
        flag = f"{name.upper()}_USE_FLOAT"
        defines = [f"-U{flag}"] if precision == "double" else []
        defines += _defines(name, precision)
        tq = [p for p in srcs if os.path.basename(p).startswith(f"{name}_tq_qp")]
        if tq:        # two das solvers: cppcheck's whole-program pass would mix their
            for part in ("main", "tq"):
                os.makedirs(os.path.join(work, part), exist_ok=True)
            tflag = f"{name.upper()}_TQ_USE_FLOAT"   # the bridge's, set like the folder's
            tdef = [f"-D{tflag}" if precision == "float" else f"-U{tflag}"]
            parts = [cppcheck_check(out_dir, precision, os.path.join(work, part), cppcheck,
                                    misra, group, defines + extra)   # file-local names
                     for part, group, extra in (("main", [p for p in srcs if p not in tq], []),
                                                ("tq", tq, tdef))]
            return _merged(parts)
    else:
        srcs, defines = list(sources), list(defines or [])
    cmd = [cppcheck, "--std=c99", "--enable=all", "--inconclusive", "--quiet",
           f"--template={_CPPCHECK_TEMPLATE}", f"-I{out_dir}",
           f"--cppcheck-build-dir={work}", "--platform=unix64", *defines,
           *[f"--suppress={s}" for s in CPPCHECK_SUPPRESS]]
    if misra:
        cmd.append("--addon=misra")
    cmd += srcs
    rc, out = _run(cmd)
    findings, deviations, accepted = [], {}, {}
    for line in out.splitlines():
        parts = line.split("|", 3)
        if len(parts) != 4:
            continue
        loc, severity, ident, msg = parts
        if ident in CPPCHECK_SUPPRESS or severity == "information":
            continue
        if ident in CPPCHECK_SCOPED and re.search(CPPCHECK_SCOPED[ident][1],
                                                  os.path.basename(loc.rsplit(":", 2)[0])):
            accepted[ident] = accepted.get(ident, 0) + 1
            continue
        rule = ident[len("misra-c2012-"):] if ident.startswith("misra-c2012-") else None
        if rule is not None and _deviates(rule, loc):
            deviations[rule] = deviations.get(rule, 0) + 1
            continue
        findings.append(f"cppcheck[{precision}]: {os.path.basename(loc)}: {severity}: "
                        f"{msg} [{ident}]")
    if rc != 0 and not findings:
        findings.append(f"cppcheck[{precision}]: exit {rc}: {out.strip()[:500]}")
    return {"findings": findings, "deviations": deviations, "accepted": accepted,
            "commands": [cmd]}


def _merged(parts: List[dict]) -> dict:
    """One :func:`cppcheck_check` result of several runs (findings, counts, commands)."""
    out: dict = {"findings": [], "deviations": Counter(), "accepted": Counter(), "commands": []}
    for r in parts:
        for key in out:
            out[key] += r[key]
    return {k: dict(v) if isinstance(v, Counter) else v for k, v in out.items()}


def _worst(stacks: Dict[str, Dict[str, dict]]) -> Dict[str, dict]:
    """Per function (precision suffix of the exported names dropped), the worst of both."""
    worst: Dict[str, dict] = {}
    for prec, report in stacks.items():
        for fn, s in report.items():
            fn = re.sub(r"_f(32|64)$", "", fn)
            w = worst.setdefault(fn, {"frame": 0, "worst_chain": 0, "precision": prec})
            if s["worst_chain"] > w["worst_chain"] or s["frame"] > w["frame"]:
                worst[fn] = {"frame": max(w["frame"], s["frame"]),
                             "worst_chain": max(w["worst_chain"], s["worst_chain"]),
                             "precision": prec}
    return worst


def run_static_checks(out_dir: str, *, work_dir: Optional[str] = None,
                      tools: Sequence[str] = ("gcc", "clang", "cppcheck")) -> dict:
    """All static checks of the controller library in ``out_dir``, in every precision its
    certificate covers (both, or double alone: precision=double).

    Returns {controller, ok, findings, skipped, deviations (MISRA rule -> count), accepted
    (cppcheck id -> count, :data:`CPPCHECK_SCOPED`),
    stack (precision -> function -> {frame, qualifier, worst_chain} bytes),
    worst_stack (function -> worst over precisions), tools (versions), commands}.
    ``ok`` is True iff no tool reported a finding.  Scratch files go to
    ``work_dir`` (default ``out_dir/build/static``).
    """
    out_dir = os.path.abspath(out_dir)
    name, srcs, hdrs = library_files(out_dir)
    missing = [f for f in srcs + hdrs if not os.path.isfile(f)]
    result = {"controller": name, "findings": [], "skipped": [], "deviations": {},
              "accepted": {}, "stack": {}, "tools": {}, "commands": []}
    if missing:
        result["findings"].append(f"missing library files: {', '.join(missing)}")
    root = work_dir or os.path.join(out_dir, "build", "static")
    exe = {t: shutil.which(t) for t in tools}
    misra = bool(exe.get("cppcheck")) and misra_available(exe["cppcheck"])
    if exe.get("cppcheck") and not misra:
        result["skipped"].append("cppcheck MISRA addon (does not run here)")
    for tool in tools:
        if exe[tool] is None:
            result["skipped"].append(f"{tool} (not installed)")
            continue
        result["tools"][tool] = _version(exe[tool])
        for prec in folder_precisions(out_dir) if not missing else ():
            work = os.path.join(root, f"{tool}-{prec}")
            if os.path.isdir(work):   # cppcheck too: its cache outlived a change of -D
                shutil.rmtree(work)
            os.makedirs(work, exist_ok=True)
            if tool == "gcc":
                r = gcc_check(out_dir, prec, work, exe[tool])
                result["stack"][prec] = r["stack"]
            elif tool == "clang":
                r = clang_check(out_dir, prec, work, exe[tool])
            else:
                r = cppcheck_check(out_dir, prec, work, exe[tool], misra=misra)
                for rule, n in r["deviations"].items():
                    result["deviations"][rule] = result["deviations"].get(rule, 0) + n
                for ident, n in r["accepted"].items():
                    result["accepted"][ident] = result["accepted"].get(ident, 0) + n
            result["findings"] += r["findings"]
            result["commands"] += [" ".join(c) for c in r["commands"]]
    result["worst_stack"] = _worst(result["stack"])
    result["ok"] = not result["findings"]
    return result


def summary(result: dict) -> str:
    """A short readable report of :func:`run_static_checks` (for ``cli.py check``)."""
    lines = [f"{result['controller']}: {'clean' if result['ok'] else 'FINDINGS'} "
             f"({', '.join(f'{k} {v}' for k, v in sorted(result['tools'].items())) or 'no tools'})"]
    lines += [f"  skipped: {s}" for s in result["skipped"]]
    lines += [f"  {f}" for f in result["findings"]]
    if result["deviations"]:
        dev = sorted(result["deviations"].items(), key=lambda kv: [int(x) for x in kv[0].split(".")])
        lines.append("  MISRA deviations (docs/static-analysis.md): " +
                     ", ".join(f"{r} x{n}" for r, n in dev))
    if result.get("accepted"):
        lines.append("  cppcheck style accepted in the das solver (docs/static-analysis.md): " +
                     ", ".join(f"{i} x{n}" for i, n in sorted(result["accepted"].items())))
    api = {f: s for f, s in result.get("worst_stack", {}).items() if ":" not in f}
    if api:
        lines.append("  stack, bytes (own frame / worst call chain):")
        lines += [f"    {f}: {s['frame']} / {s['worst_chain']}" for f, s in sorted(api.items())]
    return "\n".join(lines)
