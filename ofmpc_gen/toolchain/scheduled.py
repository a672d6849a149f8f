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

from ..codegen.abi import symbol
from ..codegen.manifest import files_of, manifest
from ..codegen.qp import get_method
from ..design.record import load_record
from ..design.reference import StepInfo
from ..design.scheduled import load_schedule
from ..errors import DesignError
from .build import ALLOWED_IMPORTS, undefined_symbols
from .compile import BuildError, compile_library, load_library


def library_sources(folder: str) -> list:
    """Every translation unit of the scheduled library: the scheduler, then each cell's."""
    settings, grid, data = load_schedule(folder)
    srcs = [os.path.join(folder, f"{settings.name}.c")]
    for cell in data["cells"]:
        entries = manifest(cell["name"], tuple(sorted(get_method(cell["method"]).files(
            cell["name"]))))
        srcs += [os.path.join(folder, cell["name"], f)
                 for f in files_of(entries, "library", compiled=True)]
    return srcs


def precision_defines(folder: str, precision: str) -> list:
    """The macros of one precision for the scheduler and every cell."""
    settings, _, data = load_schedule(folder)
    names = [settings.name] + [c["name"] for c in data["cells"]]
    return [f"{n.upper()}_USE_{precision.upper()}" for n in names]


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


class ScheduledCController:
    """The compiled scheduler (:func:`build_scheduled` first) as a simulator controller."""

    takes_schedule = True

    def __init__(self, folder: str, precision: str = "double"):
        settings, grid, data = load_schedule(folder)
        self.grid = grid
        rec = load_record(os.path.join(folder, data["cells"][0]["name"]))
        self.name = settings.name
        self.nx, self.nu, self.ny = rec.model.nx, rec.model.nu, rec.model.ny
        self.nxa, self.nr = rec.aug.Aaug.shape[0], rec.targets.Hsel.shape[0]
        path = os.path.join(folder, "build", precision, f"lib{self.name}.so")
        if not os.path.isfile(path):
            raise DesignError("DIR", f"{path!r} not found: run 'cli.py build {folder}' first")
        self.lib = load_library(path)
        real = ctypes.c_double if precision == "double" else ctypes.c_float
        self.dtype = np.float64 if precision == "double" else np.float32
        ptr = np.ctypeslib.ndpointer(dtype=self.dtype, flags="C_CONTIGUOUS")
        fn = lambda f: getattr(self.lib, symbol(self.name, f, precision))  # noqa: E731
        size = fn("workspace_size")
        size.restype = ctypes.c_size_t
        self.ws = ctypes.create_string_buffer(int(size()))
        self._init, self._step = fn("init"), fn("step")
        self._init.argtypes = [ctypes.c_void_p]
        self._step.argtypes = [ctypes.c_void_p, ptr, ctypes.c_void_p, real, ptr]
        self._step.restype = ctypes.c_int
        self._cell = fn("active_cell")
        self._cell.argtypes = [ctypes.c_void_p]
        self._cell.restype = ctypes.c_int
        self._est, self._tgt = fn("get_estimate"), fn("get_targets")
        self._est.argtypes = [ctypes.c_void_p, ptr]
        self._tgt.argtypes = [ctypes.c_void_p, ptr, ptr]
        self.reset()

    def _wsp(self):
        return ctypes.cast(self.ws, ctypes.c_void_p)

    def reset(self) -> None:
        """``<name>_init``."""
        self._init(self._wsp())
        self.statuses, self.cells = [], []

    def step(self, y, r=None, w=None):
        """One period of the compiled scheduler; returns (u, StepInfo)."""
        xa = np.zeros(self.nxa, dtype=self.dtype)
        self._est(self._wsp(), xa)
        yy = np.ascontiguousarray(np.asarray(y, dtype=self.dtype).reshape(self.ny))
        rp = None
        if r is not None:
            rr = np.ascontiguousarray(np.asarray(r, dtype=self.dtype).reshape(self.nr))
            rp = rr.ctypes.data_as(ctypes.c_void_p)
        value = float(np.asarray(w, float).reshape(-1)[self.grid.w_index])
        u = np.zeros(self.nu, dtype=self.dtype)
        self.statuses.append(int(self._step(self._wsp(), yy, rp, value, u)))
        self.cells.append(int(self._cell(self._wsp())))
        xt, ut = np.zeros(self.nx, dtype=self.dtype), np.zeros(self.nu, dtype=self.dtype)
        self._tgt(self._wsp(), xt, ut)
        return u.astype(float), StepInfo(xhat=xa[:self.nx].astype(float),
                                         dhat=xa[self.nx:].astype(float), xt=xt.astype(float),
                                         ut=ut.astype(float), qp_status=str(self.statuses[-1]),
                                         z=u.astype(float))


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
