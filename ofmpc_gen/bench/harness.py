"""The C side of the benchmark: one driver, per-solver adapters, timing and callgrind.

Every C solver (ours, DAQP, OSQP's generated code) is linked against the same
driver (``templates/harness/bench_driver.c``), which reads the instances from a binary
file, calls the adapter's ``bench_prepare`` (load instance i; not measured), ``bench_solve``
(measured) and ``bench_result`` (copy out; not measured), and writes per
instance the solution, the iteration count and the median / max wall-clock time
over the repetitions.  Run as ``prog in out 1 cg`` under callgrind it instead
zeroes the counters before and dumps them after each solve (client requests,
no-ops outside valgrind), so the instruction count of every single solve is read
back from one combined callgrind file.
"""
from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np

from ..codegen.env import static_source
from ..toolchain.compile import BuildError, find_compiler

#: Flags of every x86 build in the benchmark (instruction counts and timing alike).
#: x86-64-v3 (AVX2, FMA): valgrind 3.19 cannot run AVX-512.
HOST_FLAGS = ("-O3", "-march=x86-64-v3")



@dataclass
class RunResult:
    """What the driver measured: per instance the output, iterations, times [ns]."""

    out: np.ndarray
    iterations: np.ndarray
    t_median: np.ndarray
    t_max: np.ndarray
    instructions: Optional[np.ndarray] = None


@dataclass(frozen=True)
class CProgram:
    """A compiled benchmark program (timing and, if valgrind is there, callgrind)."""

    name: str
    exe: str
    exe_cg: Optional[str]   # the same program when valgrind is there (run with "cg")
    nout: int
    flags: tuple


def _run(cmd: Sequence[str], cwd: Optional[str] = None, timeout: float = 3600) -> str:
    proc = subprocess.run(list(cmd), cwd=cwd, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise BuildError(cmd, proc.stderr + proc.stdout, f"exit status {proc.returncode}")
    return proc.stdout


def compile_program(name: str, work: str, sources: Sequence[str], nout: int, *,
                    includes: Sequence[str] = (), defines: Sequence[str] = (),
                    cc: Optional[str] = None, flags: Sequence[str] = HOST_FLAGS) -> CProgram:
    """Compile the driver with ``sources`` (adapter + solver) into ``work/name``."""
    os.makedirs(work, exist_ok=True)
    drv = os.path.join(work, "bench_driver.c")
    with open(drv, "w", encoding="utf-8") as fh:
        fh.write(static_source("harness/bench_driver.c"))
    comp = shlex.split(find_compiler(cc))
    cg = bool(shutil.which("valgrind")) and os.path.isfile("/usr/include/valgrind/callgrind.h")
    exe = os.path.join(work, name)
    _run(comp + ["-std=gnu99", *flags, *[f"-I{d}" for d in includes],
                 *[f"-D{d}" for d in defines], *(["-DBENCH_CALLGRIND"] if cg else []),
                 "-o", exe, drv, *sources, "-lm"])
    exe_cg = exe if cg else None
    return CProgram(name=name, exe=exe, exe_cg=exe_cg, nout=nout, flags=tuple(flags))


def _write_input(path: str, rows: np.ndarray, nout: int) -> None:
    rows = np.ascontiguousarray(np.atleast_2d(rows), dtype=np.float64)
    with open(path, "wb") as fh:
        fh.write(np.array([rows.shape[0], rows.shape[1], nout], dtype=np.int32).tobytes())
        fh.write(rows.tobytes())


def _read_output(path: str, n: int, nout: int) -> RunResult:
    data = np.fromfile(path, dtype=np.float64).reshape(n, nout + 3)
    return RunResult(out=data[:, :nout].copy(), iterations=data[:, nout].copy(),
                     t_median=data[:, nout + 1].copy(), t_max=data[:, nout + 2].copy())


def pin_prefix() -> List[str]:
    """``taskset -c <last core>`` when taskset exists (the benchmark's pinned core)."""
    if shutil.which("taskset") is None:
        return []
    core = max(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 0
    return ["taskset", "-c", str(core)]


def run_timing(prog: CProgram, rows: np.ndarray, reps: int, work: str) -> RunResult:
    """Run every instance ``reps`` times on the pinned core; per-instance median and max."""
    os.makedirs(work, exist_ok=True)
    inp, outp = os.path.join(work, f"{prog.name}.in"), os.path.join(work, f"{prog.name}.out")
    _write_input(inp, rows, prog.nout)
    _run(pin_prefix() + [prog.exe, inp, outp, str(int(reps))])
    return _read_output(outp, len(rows), prog.nout)


_SUMMARY = re.compile(r"^(?:summary|totals):\s*(\d+)", re.M)


def run_callgrind(prog: CProgram, rows: np.ndarray, work: str) -> Optional[np.ndarray]:
    """Instructions (Ir) of every solve under callgrind; None without valgrind."""
    if prog.exe_cg is None:
        return None
    os.makedirs(work, exist_ok=True)
    inp = os.path.join(work, f"{prog.name}_cg.in")
    outp, cgf = inp[:-3] + ".out", inp[:-3] + ".callgrind"
    _write_input(inp, rows, prog.nout)
    if os.path.exists(cgf):
        os.remove(cgf)
    _run(["valgrind", "--tool=callgrind", "--combine-dumps=yes", "--dump-instr=no",
          "--compress-strings=no", "--compress-pos=no", f"--callgrind-out-file={cgf}",
          prog.exe_cg, inp, outp, "1", "cg"])
    with open(cgf, encoding="utf-8", errors="replace") as fh:
        text = fh.read()
    parts = re.split(r"^part:\s*\d+\s*$", text, flags=re.M)
    counts = []
    for p in parts:
        m = re.search(r"^summary:\s*(\d+)", p, re.M) or re.search(r"^totals:\s*(\d+)", p, re.M)
        if m and "Trigger: Client Request" in p:
            counts.append(int(m.group(1)))
    if len(counts) != len(rows):
        raise BuildError(["callgrind", cgf], f"{len(counts)} dumps for {len(rows)} solves",
                         "unexpected callgrind output")
    return np.array(counts, dtype=float)
