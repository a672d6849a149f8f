"""Build and verify a scheduled folder (``cli.py build|verify DIR`` on it).

- :func:`build_scheduled`: the scheduler and every cell in one library, one precision,
  strict flags; it may import nothing but sqrt (and the copies compilers emit);
- :class:`ScheduledCController`: the compiled ``<name>_step(ws, y, r, w, u)`` behind the
  simulator's interface;
- :func:`verify_scheduled`: every cell verified as the unscheduled folder it is
  (:func:`ofmpc_gen.certify.verify.verify`: its certificate's instances through its own
  ``_qp.c``, its closed loop against the Python reference), then a run-up over the whole
  range on the nonlinear plant, the compiled scheduler against
  :class:`~ofmpc_gen.schedule.reference.ScheduledReference`: the same cell switches at the
  same periods, the inputs within 1e-6 (double), the states within 1e-9.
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
from ..errors import DesignError
from ..sim.simulate import simulate
from ..toolchain.build import ALLOWED_IMPORTS, undefined_symbols
from ..toolchain.compile import BuildError, compile_library, load_library
from .generate import load_schedule
from .reference import ScheduledReference

#: The run-up of :func:`runup`: seconds from the bottom to the top of the range.
RUNUP_S = 1.0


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


def runup(design, controller, grid, seconds: float = RUNUP_S, seed: int = 5,
          disturbance=None, offset: float = 0.2):
    """A run-up from the bottom to the top of the range in ``seconds`` (then held for a
    tenth of it) on the nonlinear plant of ``design``: every output ``offset`` of its range
    off centre at the start (a lift-up), measurement noise 1 % of the range, the speed
    ramped linearly; ``disturbance(t)`` (e.g. an unbalance) added."""
    from ..certify.closed_loop import _offset_state
    from ..design.region import run_scale
    plant, Ts = design.plant, design.Ts
    scale = run_scale(design)
    dq = _offset_state(design, -offset * scale)
    Tx = design.info.state_transform
    x0 = plant.x0 + (np.linalg.solve(Tx, dq) if Tx is not None else dq)
    steps = int(round(1.1 * seconds / Ts))
    w0 = plant.w0.copy()

    def sched(t):
        w = w0.copy()
        w[grid.w_index] = grid.lo + (grid.hi - grid.lo) * min(1.0, t / seconds)
        return w
    y0 = design.info.y0
    return simulate(plant, controller, Ts, steps, x0=x0, schedule=sched,
                    disturbance=disturbance, noise=0.01 * float(np.min(scale)), seed=seed,
                    stop=lambda t, y, x: bool(np.any(np.abs(y - y0) > 2.0 * scale)))


def runup_agreement(folder: str, seconds: float = RUNUP_S) -> dict:
    """The compiled scheduler against the Python statement over :func:`runup`."""
    settings, grid, data = load_schedule(folder)
    records = [load_record(os.path.join(folder, c["name"])) for c in data["cells"]]
    c_ctrl = ScheduledCController(folder)
    py = ScheduledReference(grid, records)
    rc = runup(records[0], c_ctrl, grid, seconds)
    rp = runup(records[0], py, grid, seconds)
    n = min(len(rc.t), len(rp.t))
    lim = records[0].limits
    Gu, hu = lim.rows
    out = {"steps": int(n), "seconds": float(seconds), "cells_visited":
           sorted(set(c_ctrl.cells)), "switches": int(np.count_nonzero(np.diff(c_ctrl.cells))),
           "switches_python": int(py.switches),
           "max_du": float(np.max(np.abs(rc.u[:n] - rp.u[:n]))),
           "max_dx": float(np.max(np.abs(rc.x[:n] - rp.x[:n]))),
           "max_abs_y": float(np.max(np.abs(rc.y - records[0].info.y0))),
           "limit_margin": float(np.max((rc.u - records[0].info.u0) @ Gu.T - hu)),
           "held": bool(np.isnan(rc.stopped_at) and np.isnan(rp.stopped_at)),
           "not_converged": int(np.count_nonzero(rc.status & 1))}
    out["ok"] = bool(out["held"] and n == len(rc.t) == len(rp.t) and out["max_du"] <= 1e-6
                     and out["max_dx"] <= 1e-9 and out["limit_margin"] <= 1e-9
                     and out["switches"] == out["switches_python"]
                     and len(out["cells_visited"]) == len(grid.cells))
    return out


def verify_scheduled(folder: str, n: Optional[int] = None, seconds: float = RUNUP_S) -> dict:
    """Both builds, every cell's own verification, and the run-up (module docstring)."""
    from ..certify.verify import verify
    settings, grid, data = load_schedule(folder)
    for prec in ("double", "float"):
        build_scheduled(folder, prec)
    cells = {}
    for c in data["cells"]:
        rep = verify(os.path.join(folder, c["name"]), n=n)
        cells[c["name"]] = {"ok": rep["ok"], "method": rep["method"],
                            "double_max_du0": rep["double"]["max_du0_A"],
                            "float_max_du0": rep["float"]["max_du0_A"],
                            "closed_loop_max_du": rep["closed_loop"]["max_du_A"]}
    ru = runup_agreement(folder, seconds)
    return {"kind": "scheduled", "controller": settings.name, "cells": cells, "runup": ru,
            "ok": bool(all(c["ok"] for c in cells.values()) and ru["ok"])}


__all__ = ["ScheduledCController", "build_scheduled", "library_sources", "precision_defines",
           "runup", "runup_agreement", "verify_scheduled"]
