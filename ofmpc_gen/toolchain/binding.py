"""ctypes bindings of the generated C: the same code that goes to the target, driven from Python.

- :class:`CController`: a built controller folder's ``<name>_step`` behind the
  simulator's controller interface (``step(y, r) -> (u, StepInfo)``);
- :class:`CompiledQp`: the QP solver alone (:func:`build_solver` renders and compiles it),
  for certification, tests and benchmarks.

Structures and status codes come from :mod:`ofmpc_gen.codegen.abi`, the tables the
headers are rendered from.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
from typing import Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..codegen.abi import QP_INFO_FIELDS, precision_macro, symbol
from ..codegen.env import render
from ..codegen.qp import QpMethod, QpSolverSpec, Schedule
from ..codegen.render import render_solver
from ..codegen.writer import write_tree
from ..design.record import load_record
from ..design.reference import StepInfo
from ..errors import DesignError
from .compile import compile_library, load_library

PRECISIONS = {"double": (ctypes.c_double, np.float64), "float": (ctypes.c_float, np.float32)}



def _real(precision: str):
    if precision not in PRECISIONS:
        raise DesignError("precision", f"must be 'double' or 'float', got {precision!r}")
    return PRECISIONS[precision]


def info_struct(precision: str) -> type:
    """The ctypes structure of ``<name>_qp_info`` in ``precision`` (from the ABI table)."""
    real = _real(precision)[0]

    class Info(ctypes.Structure):
        _fields_ = [(n, ctypes.c_int if t == "int" else real) for n, t, _ in QP_INFO_FIELDS]
    return Info


class CController:
    """Compiled ``<name>_step`` behind the simulator's controller interface.

    Parameters
    ----------
    out_dir : str
        A generated folder that :func:`ofmpc_gen.toolchain.build.build_controller` built.
    precision : {"double", "float"}
        Which build to load.
    """

    def __init__(self, out_dir: str, precision: str = "double"):
        rec = load_record(out_dir)
        self._bind(rec, rec.name, out_dir, precision)

    def _bind(self, rec, name: str, out_dir: str, precision: str) -> None:
        """Load ``out_dir/build/<precision>/lib<name>.so`` and bind the API of ``name``
        with the sizes of the design ``rec``."""
        self.name = name
        self.nx, self.nu = rec.model.nx, rec.model.nu
        self.ny, self.nxa = rec.model.ny, rec.aug.Aaug.shape[0]
        self.nr = rec.targets.Hsel.shape[0]
        path = os.path.join(out_dir, "build", precision, f"lib{name}.so")
        if not os.path.isfile(path):
            raise DesignError("DIR", f"{path!r} not found: run 'cli.py build {out_dir}' first")
        self.lib = load_library(path)
        real, self.dtype = _real(precision)
        ptr = np.ctypeslib.ndpointer(dtype=self.dtype, flags="C_CONTIGUOUS")
        fn = lambda f: getattr(self.lib, symbol(name, f, precision))  # noqa: E731
        self._fn = fn
        size = fn("workspace_size")
        size.restype = ctypes.c_size_t
        self.ws = ctypes.create_string_buffer(int(size()))
        self._init = fn("init")
        self._init.argtypes = [ctypes.c_void_p]
        self._step = fn("step")
        self._step.argtypes = self._step_argtypes(ptr, real)
        self._step.restype = ctypes.c_int
        self._est = fn("get_estimate")
        self._est.argtypes = [ctypes.c_void_p, ptr]
        self._tgt = fn("get_targets")
        self._tgt.argtypes = [ctypes.c_void_p, ptr, ptr]
        self.statuses = []
        self.reset()

    @staticmethod
    def _step_argtypes(ptr, real) -> list:
        """ctypes arguments of ``<name>_step(ws, y, r, u)``."""
        return [ctypes.c_void_p, ptr, ctypes.c_void_p, ptr]

    def _call_step(self, y, rp, u, w) -> int:
        """``<name>_step``; ``w`` (run-time inputs) is not an argument here."""
        return int(self._step(self._wsp(), y, rp, u))

    def _wsp(self):
        return ctypes.cast(self.ws, ctypes.c_void_p)

    def reset(self):
        """``<name>_init``: estimates, targets and the previous input to zero."""
        self._init(self._wsp())
        self.statuses = []

    def estimate(self) -> np.ndarray:
        """``<name>_get_estimate``: the augmented estimate [xhat; dhat] (deviations)."""
        xa = np.zeros(self.nxa, dtype=self.dtype)
        self._est(self._wsp(), xa)
        return xa

    def targets(self) -> Tuple[np.ndarray, np.ndarray]:
        """``<name>_get_targets``: the last step's (xt, ut) (deviations)."""
        xt = np.zeros(self.nx, dtype=self.dtype)
        ut = np.zeros(self.nu, dtype=self.dtype)
        self._tgt(self._wsp(), xt, ut)
        return xt, ut

    def step(self, y, r=None, w=None):
        """One control period of the compiled controller; returns (u, StepInfo)."""
        # the estimate the controller uses this period is the one held before the step
        xa = self.estimate()
        yy = np.ascontiguousarray(np.asarray(y, dtype=self.dtype).reshape(self.ny))
        u = np.zeros(self.nu, dtype=self.dtype)
        if r is None:
            rp = None
        else:
            rr = np.ascontiguousarray(np.asarray(r, dtype=self.dtype).reshape(self.nr))
            rp = rr.ctypes.data_as(ctypes.c_void_p)
        status = self._call_step(yy, rp, u, w)
        self.statuses.append(status)
        xt, ut = self.targets()
        info = StepInfo(xhat=xa[:self.nx].astype(float), dhat=xa[self.nx:].astype(float),
                        xt=xt.astype(float), ut=ut.astype(float), qp_status=str(status),
                        z=u.astype(float))
        return u.astype(float), info


class CompiledQp:
    """ctypes binding of a built QP solver (shared library of :func:`build_solver`).

    Parameters
    ----------
    path : str
        The shared library.
    spec : QpSolverSpec
        The data it was generated from (sizes, name).
    precision : {"double", "float"}
        How it was compiled.
    method : QpMethod
        Its method.
    """

    def __init__(self, path: str, spec: QpSolverSpec, precision: str, method: QpMethod):
        self.spec, self.precision = spec, precision
        self.method = method
        self.lib = load_library(path)
        self.ctype, self.dtype = _real(precision)
        self.Info = info_struct(precision)
        size = getattr(self.lib, symbol(spec.name, "qp_work_size", precision))
        size.restype = ctypes.c_size_t
        self.work = ctypes.create_string_buffer(int(size()))
        entry = self.method.entry(spec.name)[len(spec.name) + 1:]
        self._solve = getattr(self.lib, symbol(spec.name, entry, precision))
        ptr = np.ctypeslib.ndpointer(dtype=self.dtype, flags="C_CONTIGUOUS")
        self._solve.argtypes = [ctypes.c_void_p, ptr] \
            + [ptr] * (int(spec.has_rate) + int(spec.has_outputs) + 1) \
            + [ctypes.POINTER(self.Info)]
        self._solve.restype = ctypes.c_int
        self._batch = getattr(self.lib, f"{spec.name}_qp_batch", None)
        if self._batch is not None:
            iptr = np.ctypeslib.ndpointer(dtype=np.intc, flags="C_CONTIGUOUS")
            self._batch.argtypes = [ctypes.c_int, ptr, ptr, iptr, iptr]
            self._batch.restype = ctypes.c_int
        self._slots = getattr(self.lib, f"{spec.name}_qp_batch_slots", None)
        if self._slots is not None:
            self._slots.argtypes = [ctypes.c_int, ptr, ptr, iptr, iptr, iptr, iptr]
            self._slots.restype = ctypes.c_int

    def set_counts(self, counts: Mapping[str, int]) -> None:
        """Set the schedule's counts of a tunable build (e.g. iterations, polish_steps)."""
        for count, value in counts.items():
            try:
                var = ctypes.c_int.in_dll(self.lib, self.method.count_variable(self.spec.name, count))
            except ValueError:
                raise DesignError("solver", "not a tunable build (build_solver(tunable=True))") \
                    from None
            var.value = int(value)

    def set_schedule(self, iterations: int, polish_steps: int) -> None:
        """Interior-point iterations and polish steps of a tunable build."""
        self.set_counts({"iterations": iterations, "polish_steps": polish_steps})

    def solve(self, g) -> Tuple[np.ndarray, int, Dict[str, float]]:
        """Run the solver on one instance ([g; u_prev; yfree], u_prev with rate rows, yfree
        with output rows: see :attr:`~ofmpc_gen.codegen.qp.QpSolverSpec.n_param`); returns
        (z as float64, status, info dict)."""
        g, s = self.spec.split(g)
        args = [np.ascontiguousarray(g, dtype=self.dtype)]
        nup = self.spec.n_uprev
        if self.spec.has_rate:
            args.append(np.ascontiguousarray(s[:nup], dtype=self.dtype))
        if self.spec.has_outputs:
            args.append(np.ascontiguousarray(s[nup:], dtype=self.dtype))
        z = np.zeros(self.spec.nv, dtype=self.dtype)
        info = self.Info()
        st = self._solve(ctypes.cast(self.work, ctypes.c_void_p), *args, z, ctypes.byref(info))
        d = {k: getattr(info, k) for k, _ in info._fields_}
        return z.astype(float), int(st), d

    def solve_many(self, gs) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Run the solver on every instance row of ``gs`` (n_param entries each): (z rows as
        float64, status, info.polished);
        one C call where the build has the batch loop (:func:`build_solver`), else one per row."""
        G, Z, st, pol = self._batch_arrays(gs)
        n = G.shape[0]
        if self._batch is None:
            res = [self.solve(g) for g in G]
            return (np.array([r[0] for r in res]).reshape(n, self.spec.nv),
                    np.array([r[1] for r in res], int), np.array([r[2]["polished"] for r in res], int))
        self._batch(n, G, Z, st, pol)
        return Z.astype(float), st.astype(int), pol.astype(int)

    def _batch_arrays(self, gs):
        """The instance rows in the build's precision and the batch loop's outputs."""
        G = np.ascontiguousarray(np.atleast_2d(np.asarray(gs, dtype=float)), dtype=self.dtype)
        n = G.shape[0]
        return G, np.zeros((n, self.spec.nv), dtype=self.dtype), np.zeros(n, np.intc), \
            np.zeros(n, np.intc)

    def solve_slots(self, gs, nsl: int) -> Tuple[np.ndarray, ...]:
        """:meth:`solve_many` and the working set every solve ends with (dual active set
        builds: :func:`build_solver` with ``slots``): (z, status, polished, row, side), row
        and side (n, ``nsl``) int arrays, per slot its row (the row count if free) and side
        (1 upper, -1 lower, 0 free)."""
        if self._slots is None:
            raise DesignError("solver", "not a build with the working-set harness "
                                        "(build_solver(slots=True), dual active set)")
        G, Z, st, pol = self._batch_arrays(gs)
        n = G.shape[0]
        row, side = np.zeros((n, nsl), np.intc), np.zeros((n, nsl), np.intc)
        self._slots(n, G, Z, st, pol, row, side)
        return Z.astype(float), st.astype(int), pol.astype(int), row.astype(int), \
            side.astype(int)


def build_solver(spec: QpSolverSpec, out_dir: str, precision: str = "double", *,
                 method: QpMethod, schedule: Optional[Schedule] = None,
                 counts: Optional[Mapping[str, int]] = None, polish: Optional[bool] = None,
                 cc: Optional[str] = None, defines: Sequence[str] = (),
                 tunable: bool = False, slots: bool = False) -> CompiledQp:
    """Render, compile (strict flags) and load the QP solver alone.

    ``counts`` override the rendered schedule with ``-D<NAME>_QP_<COUNT>`` macros,
    ``polish`` switches the interior point's polish, ``tunable`` builds with the
    method's tunable macro (counts then set at run time: :meth:`CompiledQp.set_counts`),
    ``slots`` adds the dual active set's working-set harness (:meth:`CompiledQp.solve_slots`).
    """
    _real(precision)
    src_dir = os.path.join(out_dir, "src")
    files = render_solver(spec, method, schedule)
    files[f"{spec.name}_qp_batch.c"] = render("harness/qp_batch.c.j2", {
        "name": spec.name, "NAME": spec.name.upper(), "entry": method.entry(spec.name),
        "NSHIFT": str(spec.n_shift), "uprev": _batch_shift_args(spec), "slots": slots})
    paths = write_tree(src_dir, files)
    up = spec.name.upper()
    defs = [precision_macro(up, precision)]
    defs += [f"{up}_QP_{k.upper()}={int(v)}" for k, v in sorted((counts or {}).items())]
    if polish is not None:
        defs.append(f"{up}_QP_POLISH={1 if polish else 0}")
    if tunable:
        defs.append(method.tunable_macro(spec.name))
    defs += list(defines)
    tag = "_".join("".join(ch if ch.isalnum() else "-" for ch in d) for d in defs)
    tag += "_slots" if slots else ""
    res = compile_library([p for p in paths if p.endswith(".c")], os.path.join(out_dir, tag),
                          f"{spec.name}_qp_" + hashlib.sha1(tag.encode()).hexdigest()[:10], cc=cc, defines=defs)
    return CompiledQp(res.shared_lib, spec, precision, method)


def _batch_shift_args(spec: QpSolverSpec) -> str:
    """The batch loop's u_prev and yfree arguments (pointers into the instance)."""
    nv = f"{spec.name.upper()}_QP_NV"
    out = f"pi + {nv}, " if spec.has_rate else ""
    if spec.has_outputs:
        out += f"pi + {nv} + {spec.n_uprev}, "
    return out


__all__ = ["CController", "CompiledQp", "build_solver", "info_struct"]
