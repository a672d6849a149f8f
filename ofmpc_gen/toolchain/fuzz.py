"""libFuzzer harness of a generated controller: render, build (clang, ASan + UBSan), run.

``render_fuzzer(dir)`` fills ``templates/fuzz_step.c.j2`` (which includes the static
``templates/fuzz_harness.c``) with the controller's names and
coil limits (read from ``dir/design.json``); ``build_fuzzer(dir, precision)`` compiles it
with the controller library into ``dir/build/fuzz-<precision>/fuzz_step``;
``run_fuzzer(dir, runs, seconds, precision)`` runs it and returns libFuzzer's statistics.
The harness aborts on any violated property (see the template's header comment), so a
finding is a crash file in ``dir/build/fuzz-<precision>/artifacts/``.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import time
from typing import Dict, Optional

import numpy as np

from .compile import BuildError, _run
from ..codegen.abi import precision_macro
from ..codegen.env import environment, static_source
from ..codegen.writer import write_file
from ..design.record import load_record
from ..errors import DesignError
from ..codegen.literals import c_literal
from .build import library_sources

#: Sanitizers and flags of the fuzz build; UBSan findings abort (no recovery).
#: trace-cmp (integer-comparison hooks) is left out: it halves the speed and the inputs
#: are reals, whose comparisons it does not trace anyway.
FUZZ_FLAGS = ("-std=c99", "-g", "-O2", "-fno-omit-frame-pointer",
              "-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all",
              "-fno-sanitize-coverage=trace-cmp", "-Wall", "-Wextra", "-Werror")
#: Longest input libFuzzer generates (bytes): a few steps or QP calls per input.
MAX_LEN = 256


def fuzz_context(design) -> dict:
    """Render context of the harness: names, whether the operating point is not zero, and
    the input rows it checks every move du = u - u0 against: the coil limits
    i_min <= i0 + Ku du <= i_max of a bearing, or generally the design's limit rows,
    -lo <= A du <= up."""
    from ..codegen.controller import has_offsets
    coil, lim = design.coil, design.limits
    if coil is not None and lim.u_min is None:
        A, i0 = coil.Ku, coil.i0
        hi = np.full(A.shape[0], coil.i_max)
        lo = None if coil.i_min is None else np.full(A.shape[0], float(coil.i_min))
    else:
        A, i0, hi = lim.A, np.zeros(lim.A.shape[0]), lim.up
        lo = None if lim.lo is None else -lim.lo
    return {"name": design.name, "NAME": design.name.upper(),
            "has_offsets": 1 if has_offsets(design) else 0,
            "has_lower": 0 if lo is None else 1,
            "Ku": [[c_literal(float(v)) for v in row] for row in A],
            "i0": [c_literal(v) for v in i0], "i_max": [c_literal(v) for v in hi],
            "i_min": [c_literal(v) for v in (np.zeros_like(hi) if lo is None else lo)],
            "has_rate": 0 if design.options.constraints.du_max is None else 1,
            "du_max": [c_literal(float(v)) for v in np.broadcast_to(
                np.asarray(design.options.constraints.du_max if design.options.constraints.du_max is not None
                           else 0.0, float), (A.shape[1],))]}


def render_fuzzer(out_dir: str) -> str:
    """The harness source for the controller in ``out_dir``."""
    return environment().get_template("fuzz_step.c.j2").render(**fuzz_context(load_record(out_dir)))


def find_clang() -> Optional[str]:
    """clang with libFuzzer, or None."""
    for cc in (os.environ.get("FUZZ_CC"), "clang", "clang-14", "clang-15", "clang-16"):
        if cc and shutil.which(cc):
            return shutil.which(cc)
    return None


def fuzzer_available(cc: Optional[str] = None) -> bool:
    """True if clang can build a libFuzzer + ASan + UBSan program here."""
    compiler = cc or find_clang()
    if compiler is None:
        return False
    with tempfile.TemporaryDirectory() as tmp:
        src = os.path.join(tmp, "t.c")
        with open(src, "w", encoding="utf-8") as fh:
            fh.write(static_source("harness/fuzz_probe.c"))
        proc = subprocess.run([compiler, *FUZZ_FLAGS, src, "-o", os.path.join(tmp, "t")],
                              capture_output=True, text=True)
        return proc.returncode == 0


def fuzz_dir(out_dir: str, precision: str) -> str:
    """Where a folder's fuzz build of ``precision`` lives."""
    return os.path.join(os.path.abspath(out_dir), "build", f"fuzz-{precision}")


def _seeds(n_step: int, n_qp: int) -> Dict[str, bytes]:
    """A few starting programs: good data, a dropout then good data, a QP call."""
    good = bytes([0] + [9, 16, 160] * n_step)               # step, every value in range
    nan = bytes([0] + [0] * n_step)                          # step, every value NaN
    qp = bytes([5] + [10, 20, 200] * n_qp)                   # qp_solve with moderate g
    return {"good": good * 4, "dropout": nan * 3 + good * 3, "qp": qp * 2 + good}


def build_fuzzer(out_dir: str, precision: str = "double", *, cc: Optional[str] = None,
                 qp_g_clamp: bool = False) -> str:
    """Render and compile the harness; returns the executable's path.

    ``qp_g_clamp``: clamp the g fed to ``qp_solve`` directly to +-1/(64 eps) (the known
    QP breakdown for |g| above about 1/eps; ``step`` still sees any input)."""
    if precision not in ("double", "float"):
        raise DesignError("precision", f"must be 'double' or 'float', got {precision!r}")
    from ..codegen.manifest import folder_kind
    if folder_kind(out_dir) == "pid":
        raise DesignError("DIR", f"{out_dir!r} is a PID read-off: the fuzz harness drives the "
                                 "QP solver, which it does not have (check DIR covers it)")
    from .build import folder_precisions
    if precision not in folder_precisions(out_dir):
        raise DesignError("--float", f"{out_dir!r} is certified in double only "
                                     "(precision=double): fuzz the double build")
    compiler = cc or find_clang()
    if compiler is None:
        raise BuildError(["clang"], "", "clang not found (libFuzzer needs clang)")
    design = load_record(out_dir)
    name = design.name
    fdir = fuzz_dir(out_dir, precision)
    os.makedirs(os.path.join(fdir, "corpus"), exist_ok=True)
    os.makedirs(os.path.join(fdir, "artifacts"), exist_ok=True)
    harness = write_file(os.path.join(fdir, "fuzz_step.c"), render_fuzzer(out_dir))
    write_file(os.path.join(fdir, "fuzz_harness.c"), static_source("fuzz_harness.c"))
    n_step = design.model.ny + design.targets.Hsel.shape[0]
    for seed, data in _seeds(n_step, design.qp.nv).items():
        path = os.path.join(fdir, "corpus", f"seed-{seed}")
        if not os.path.exists(path):
            with open(path, "wb") as fh:
                fh.write(data)
    defines = [f"-D{precision_macro(name, precision)}"]   # explicit: --float folders
    defines.append(f"-DQP_G_CLAMP={1 if qp_g_clamp else 0}")
    srcs = library_sources(os.path.abspath(out_dir))
    exe = os.path.join(fdir, "fuzz_step")
    _run([compiler, *FUZZ_FLAGS, *defines, f"-I{os.path.abspath(out_dir)}", harness, *srcs,
          "-lm", "-o", exe])
    return exe


_STAT = re.compile(r"^stat::(\w+):\s*(\d+)", re.M)


def run_fuzzer(out_dir: str, runs: int = 20000, seconds: int = 60, precision: str = "double",
               *, build: bool = True, seed: int = 0, max_len: int = MAX_LEN,
               qp_g_clamp: bool = False) -> dict:
    """Run the harness for ``runs`` executions or ``seconds``, whichever ends first.

    Returns {executions, crashes (list of artifact files), violations (the harness's
    messages), sanitizer (ASan/UBSan/libFuzzer summary lines), returncode, seconds,
    exec_per_sec, corpus, command, log_tail}. A crash file replays with ``fuzz_step FILE``.
    """
    fdir = fuzz_dir(out_dir, precision)
    exe = (build_fuzzer(out_dir, precision, qp_g_clamp=qp_g_clamp) if build
           else os.path.join(fdir, "fuzz_step"))
    art = os.path.join(fdir, "artifacts")
    os.makedirs(art, exist_ok=True)
    before = set(os.listdir(art))
    cmd = [exe, os.path.join(fdir, "corpus"), f"-runs={int(runs)}",
           f"-max_total_time={int(seconds)}", f"-max_len={int(max_len)}",
           f"-artifact_prefix={art}/", "-print_final_stats=1", f"-seed={int(seed)}",
           "-timeout=10", "-rss_limit_mb=1024", "-close_fd_mask=1"]
    env = dict(os.environ, ASAN_OPTIONS="abort_on_error=1:detect_leaks=1",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    elapsed = time.monotonic() - t0
    stats = {k: int(v) for k, v in _STAT.findall(proc.stderr)}
    crashes = sorted(os.path.join(art, f) for f in set(os.listdir(art)) - before)
    violations = sorted(set(re.findall(r"^fuzz_step \S+: .*$", proc.stderr, re.M)))
    sanitizer = sorted(set(re.findall(r"^SUMMARY: .*$", proc.stderr, re.M)))
    return {"executions": stats.get("number_of_executed_units", 0), "crashes": crashes,
            "violations": violations, "sanitizer": sanitizer,
            "returncode": proc.returncode, "seconds": round(elapsed, 1),
            "exec_per_sec": stats.get("average_exec_per_sec", 0),
            "corpus": len(os.listdir(os.path.join(fdir, "corpus"))),
            "command": " ".join(cmd), "log_tail": proc.stderr[-3000:] if proc.returncode else ""}


def summary(result: dict, label: str = "") -> str:
    """One readable block of :func:`run_fuzzer`'s result (for ``cli.py fuzz``)."""
    ok = result["returncode"] == 0 and not result["crashes"]
    lines = [f"{label}{'no finding' if ok else 'FINDING'}: {result['executions']} executions "
             f"in {result['seconds']} s ({result['exec_per_sec']}/s), corpus {result['corpus']}"]
    lines += [f"  {v}" for v in result["violations"] + result["sanitizer"]]
    lines += [f"  reproducer: {c}" for c in result["crashes"]]
    if not ok and not result["violations"] and not result["sanitizer"]:
        lines.append(f"  exit {result['returncode']}: {result['log_tail'][-500:]}")
    return "\n".join(lines)
