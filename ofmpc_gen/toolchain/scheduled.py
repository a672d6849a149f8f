"""Build a speed-scheduled folder (:mod:`ofmpc_gen.schedule`) and drive it from Python.

- :func:`build_scheduled`: the scheduler and every cell in one library, one precision,
  strict flags; it may import nothing but sqrt (and the copies compilers emit);
- :class:`ScheduledCController`: the compiled ``<name>_step(ws, y, r, w, u)`` behind the
  simulator's interface (``step(y, r, w)``, ``takes_schedule``).
"""
from __future__ import annotations

import ctypes
import os
from typing import Optional

import numpy as np

from ..codegen.abi import precision_macro
from ..codegen.manifest import files_of, folder_manifest
from ..design.record import load_record
from ..design.scheduled import load_schedule
from ..errors import DesignError
from .binding import CController
from .build import ALLOWED_IMPORTS, undefined_symbols
from .compile import BuildError, compile_library


def library_sources(folder: str) -> list:
    """Every translation unit of the scheduled library: the scheduler, then each cell's."""
    settings, grid, data = load_schedule(folder)
    srcs = [os.path.join(folder, f"{settings.name}.c")]
    for cell in data["cells"]:
        _, entries = folder_manifest(os.path.join(folder, cell["name"]))   # each cell a folder
        srcs += [os.path.join(folder, cell["name"], f)
                 for f in files_of(entries, "library", compiled=True)]
    return srcs


def precision_defines(folder: str, precision: str) -> list:
    """The macros of one precision for the scheduler and every cell."""
    settings, _, data = load_schedule(folder)
    names = [settings.name] + [c["name"] for c in data["cells"]]
    return [precision_macro(n, precision) for n in names]


def build_scheduled(folder: str, precision: str = "double", cc: Optional[str] = None):
    """Compile the scheduled library into ``folder/build/<precision>/`` (strict flags)."""
    if precision not in ("double", "float"):
        raise DesignError("precision", f"must be 'double' or 'float', got {precision!r}")
    settings, _, _ = load_schedule(folder)
    lib = compile_library(library_sources(folder), os.path.join(folder, "build", precision),
                          settings.name, cc=cc, defines=precision_defines(folder, precision))
    bad = [s for s in undefined_symbols(lib.static_lib) if s not in ALLOWED_IMPORTS]
    if bad:
        raise BuildError(["nm", "-u", lib.static_lib], " ".join(bad),
                         "the controller library calls functions other than sqrt")
    return lib


class ScheduledCController(CController):
    """The compiled scheduler (:func:`build_scheduled` first) as a simulator controller:
    :class:`~ofmpc_gen.toolchain.binding.CController` with the measured scheduling
    variable passed to ``<name>_step`` and the active cell recorded (``cells``)."""

    takes_schedule = True

    def __init__(self, folder: str, precision: str = "double"):
        settings, self.grid, data = load_schedule(folder)
        rec = load_record(os.path.join(folder, data["cells"][0]["name"]))
        self.cells: list = []
        self._bind(rec, settings.name, folder, precision)
        self._cell = self._fn("active_cell")
        self._cell.argtypes = [ctypes.c_void_p]
        self._cell.restype = ctypes.c_int

    @staticmethod
    def _step_argtypes(ptr, real) -> list:
        """ctypes arguments of ``<name>_step(ws, y, r, w, u)``."""
        return [ctypes.c_void_p, ptr, ctypes.c_void_p, real, ptr]

    def _call_step(self, y, rp, u, w) -> int:
        value = float(np.asarray(w, float).reshape(-1)[self.grid.w_index])
        status = int(self._step(self._wsp(), y, rp, value, u))
        self.cells.append(int(self._cell(self._wsp())))
        return status

    def reset(self) -> None:
        """``<name>_init``: no cell active."""
        super().reset()
        self.cells = []


def scheduler_static_check(folder: str, work: Optional[str] = None) -> dict:
    """gcc -fanalyzer with the strict flags, clang -Weverything (the exceptions of
    :data:`~ofmpc_gen.toolchain.staticcheck.CLANG_NO_WARN`) and cppcheck with MISRA (the
    documented deviations counted) over the scheduler's own source in both precisions; every cell is checked as the folder it is
    (:func:`~ofmpc_gen.toolchain.staticcheck.run_static_checks`)."""
    import shutil
    from .staticcheck import (CLANG_NO_WARN, GCC_FLAGS, _compile_diagnostics,
                              cppcheck_check, misra_available)
    settings, _, _ = load_schedule(folder)
    src = os.path.join(folder, f"{settings.name}.c")
    work = work or os.path.join(folder, "build", "static")
    os.makedirs(work, exist_ok=True)
    findings, tools, deviations = [], [], {}
    for prec in ("double", "float"):
        defs = [f"-D{d}" for d in precision_defines(folder, prec)]
        cmds = []
        if shutil.which("gcc"):
            cmds.append(("gcc", ["gcc", *GCC_FLAGS, *defs, f"-I{folder}", "-c", src, "-o",
                                 os.path.join(work, f"sched_{prec}.o")]))
        if shutil.which("clang"):
            cmds.append(("clang", ["clang", "-std=c99", "-O2", "-Weverything", "-Werror",
                                   *CLANG_NO_WARN, *defs, f"-I{folder}", "-c", src, "-o",
                                   os.path.join(work, f"sched_{prec}.clang.o")]))
        for tool, cmd in cmds:
            tools.append(tool)
            findings += _compile_diagnostics(cmd, src, f"{tool}[{prec}]")
        if shutil.which("cppcheck"):
            tools.append("cppcheck")
            cwork = os.path.join(work, f"cppcheck-{prec}")
            os.makedirs(cwork, exist_ok=True)
            res = cppcheck_check(folder, prec, cwork, sources=[src], defines=defs,
                                 misra=misra_available(shutil.which("cppcheck")))
            findings += res["findings"]
            for rule, n in res["deviations"].items():
                deviations[rule] = deviations.get(rule, 0) + n
    return {"source": src, "tools": sorted(set(tools)), "findings": findings,
            "deviations": deviations, "ok": not findings and bool(tools)}


__all__ = ["ScheduledCController", "build_scheduled", "library_sources", "precision_defines",
           "scheduler_static_check"]
