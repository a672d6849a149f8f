"""Certify the fixed iteration count of the generated QP solver against an exact reference.

The compiled solver (``qpgen`` + ``build``) is run on many QP instances --
states from the operating envelope, disturbances up to the actuator reach, and
constructed constraint-active and degenerate cases -- and compared with
:func:`ofmpc_gen.qp_exact.solve_exact`:

- ``du0``: max |z_0 - z*_0| over the first nu entries (the applied move) [A];
- ``dz``: max |z - z*| over all entries [A];
- ``violation``: max(G z - h) of the returned z, evaluated in double [A].

The smallest interior-point iteration count k for which k and the next
``confirm`` counts meet the tolerances on every instance (default 1e-6 A and
1e-9 A in double, 1e-3 A in float) is the certified count; the polish step
count is the spec's (``QpSolverSpec.polish_steps``).

Measured on 10,000 instances (``sample_instances``, seed 2020; 98 % of them with
an active constraint for the cone rig), default polish (8 steps double, 6 float):

============  =========  ===========  ==============================  ==============
controller    precision  certified k  max |du0| / max violation at k  least work
                         (default     (instances)                     (k, steps),
                         steps)                                       certify_schedule
============  =========  ===========  ==============================  ==============
amb_cone      double     4 (8)        3.0e-9 A / 0  (k = 4..15 pass)  (5, 5)
amb_cone      float      7 (6)        5.6e-5 A / 0  (k = 4..6 fail)   (7, 3)
amb_cone M=5  double     5 (8)        6.0e-9 A / 0                    (5, 7)
amb_cone M=5  float      5 (6)        5.5e-5 A / 0                    (6, 5)
amb_1dof      double     1 (8)        1.3e-9 A / 0                    (1, 4)
amb_1dof      float      1 (6)        1.2e-5 A / 0                    (2, 3)
============  =========  ===========  ==============================  ==============

Without the polish the interior point alone stalls on the degenerate instances:
3.6e-5 A in double and 0.19 A in float after 50 iterations (cone rig).
Re-run :func:`certify` for current figures; this table is a record, not an input.
"""
from __future__ import annotations

import ctypes
import os
import tempfile
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .build import compile_library, load_library
from .errors import DesignError
from .qp_exact import ExactSolution
from .qp_instances import (QpProblem, exact_solutions, problem_from_design,  # noqa: F401
                           reference_problem, sample_instances)
from .qpgen import QpSolverSpec, write_solver


# ----------------------------------------------------------------------------- compiled solver
class CompiledQp:
    """ctypes binding of a built ``<name>_qp`` shared library.

    Parameters
    ----------
    path : str
        Shared library from :func:`build_solver`.
    spec : QpSolverSpec
        The spec it was generated from (sizes, name).
    precision : {"double", "float"}
        How it was compiled.
    """

    def __init__(self, path: str, spec: QpSolverSpec, precision: str = "double"):
        self.spec = spec
        self.precision = precision
        self.lib = load_library(path)
        self.ctype = ctypes.c_float if precision == "float" else ctypes.c_double
        self.dtype = np.float32 if precision == "float" else np.float64
        real = self.ctype

        class Info(ctypes.Structure):
            _fields_ = [("status", ctypes.c_int), ("iterations", ctypes.c_int),
                        ("polished", ctypes.c_int), ("res_prim", real), ("res_dual", real),
                        ("gap", real), ("err_bound", real)]

        self.Info = Info
        n = spec.name
        size = getattr(self.lib, f"{n}_qp_work_size")
        size.restype = ctypes.c_size_t
        self.work = ctypes.create_string_buffer(int(size()))
        self._solve = getattr(self.lib, f"{n}_qp_ipm_solve")
        ptr = np.ctypeslib.ndpointer(dtype=self.dtype, flags="C_CONTIGUOUS")
        self._solve.argtypes = [ctypes.c_void_p, ptr, ptr, ctypes.POINTER(Info)]
        self._solve.restype = ctypes.c_int

    def solve(self, g) -> Tuple[np.ndarray, int, Dict[str, float]]:
        """Run the solver on g; returns (z as float64, status, info dict)."""
        gg = np.ascontiguousarray(np.asarray(g, dtype=float).reshape(-1), dtype=self.dtype)
        z = np.zeros(self.spec.nv, dtype=self.dtype)
        info = self.Info()
        st = self._solve(ctypes.cast(self.work, ctypes.c_void_p), gg, z, ctypes.byref(info))
        d = {k: getattr(info, k) for k, _ in info._fields_}
        return z.astype(float), int(st), d


def build_solver(spec: QpSolverSpec, out_dir: str, precision: str = "double", *,
                 iterations: Optional[int] = None, polish: Optional[bool] = None,
                 polish_steps: Optional[int] = None, cc: Optional[str] = None,
                 defines: Sequence[str] = ()) -> CompiledQp:
    """Render, compile (strict flags) and load the solver; ``iterations``/``polish``
    override the generated defaults with -D macros."""
    src_dir = os.path.join(out_dir, "src")
    paths = write_solver(spec, src_dir)
    up = spec.name.upper()
    extra = list(defines)
    defines = []
    if precision == "float":
        defines.append(f"{up}_USE_FLOAT")
    elif precision == "double":
        defines.append(f"{up}_USE_DOUBLE")
    else:
        raise DesignError("precision", f"must be 'double' or 'float', got {precision!r}")
    if iterations is not None:
        defines.append(f"{up}_QP_ITERATIONS={int(iterations)}")
    if polish is not None:
        defines.append(f"{up}_QP_POLISH={1 if polish else 0}")
    if polish_steps is not None:
        defines.append(f"{up}_QP_POLISH_STEPS={int(polish_steps)}")
    defines += extra
    tag = f"{precision}_it{iterations}_p{polish}_s{polish_steps}" + ("_" + "_".join(
        "".join(ch if ch.isalnum() else "-" for ch in d) for d in extra) if extra else "")
    res = compile_library([p for p in paths if p.endswith(".c")], os.path.join(out_dir, tag),
                          f"{spec.name}_qp_{tag}", cc=cc, defines=defines)
    return CompiledQp(res.shared_lib, spec, precision)


# ----------------------------------------------------------------------------- comparison
@dataclass(frozen=True)
class Comparison:
    """Compiled solver vs exact reference on a set of instances."""

    precision: str
    iterations: int
    polish: bool
    n: int
    max_du0: float
    max_dz: float
    max_violation: float
    n_not_ok: int
    n_polished: int
    worst_index: int
    #: max error against the exact solution of the QP with the float-rounded g
    #: (float build only; equals max_du0 in double)
    max_du0_rounded_g: float = float("nan")

    def passes(self, tol_du0: float, tol_violation: float) -> bool:
        return self.max_du0 <= tol_du0 and self.max_violation <= tol_violation


def compare(solver: CompiledQp, problem: QpProblem, gs: np.ndarray,
            refs: Sequence[ExactSolution], refs_rounded: Optional[Sequence[ExactSolution]] = None,
            *, iterations: int = -1, polish: bool = True) -> Comparison:
    """Run ``solver`` on every g and measure it against ``refs`` (solutions for the same g)."""
    spec = problem.spec
    G, h, nu = spec.G(), spec.h(), spec.nu
    du0 = np.empty(len(gs))
    dz = np.empty(len(gs))
    viol = np.empty(len(gs))
    du0r = np.full(len(gs), np.nan)
    not_ok = pol = 0
    for i, (g, ref) in enumerate(zip(gs, refs)):
        z, st, info = solver.solve(g)
        du0[i] = np.max(np.abs(z[:nu] - ref.z[:nu]))
        dz[i] = np.max(np.abs(z - ref.z))
        viol[i] = max(0.0, float(np.max(G @ z - h)))
        if refs_rounded is not None:
            du0r[i] = np.max(np.abs(z[:nu] - refs_rounded[i].z[:nu]))
        not_ok += st != 0
        pol += info["polished"]
    return Comparison(precision=solver.precision, iterations=iterations, polish=polish,
                      n=len(gs), max_du0=float(du0.max()), max_dz=float(dz.max()),
                      max_violation=float(viol.max()), n_not_ok=int(not_ok), n_polished=int(pol),
                      worst_index=int(np.argmax(du0)),
                      max_du0_rounded_g=float(np.nanmax(du0r)) if refs_rounded is not None
                      else float(du0.max()))


@dataclass(frozen=True)
class Certificate:
    """Result of :func:`certify` for one precision."""

    precision: str
    iterations: Optional[int]
    tol_du0: float
    tol_violation: float
    n: int
    scan: Tuple[Comparison, ...]
    #: equality-QP solves of the polish the scan was run with
    polish_steps: Optional[int] = None

    @property
    def certified(self) -> Optional[Comparison]:
        for c in self.scan:
            if c.iterations == self.iterations:
                return c
        return None


def certify(problem: QpProblem, *, n: int = 10000, seed: int = 0,
            iterations: Sequence[int] = tuple(range(1, 31)), precision: str = "double",
            polish: bool = True, tol_du0: Optional[float] = None, tol_violation: float = 1e-9,
            workdir: Optional[str] = None, gs: Optional[np.ndarray] = None,
            refs: Optional[Sequence[ExactSolution]] = None, confirm: int = 2,
            stop: bool = True, polish_steps: Optional[int] = None,
            refs_rounded: Optional[Sequence[ExactSolution]] = None) -> Certificate:
    """Smallest fixed iteration count that meets the tolerances on ``n`` instances.

    The count k is certified when k and the next ``confirm`` counts all pass
    (the error is not monotone in k near convergence, so a lone pass is not
    trusted).  ``tol_du0`` defaults to 1e-6 A (double) / 1e-3 A (float).
    ``polish_steps`` overrides the spec's count for this precision;
    ``refs_rounded`` (float only) are the references for the float-rounded g.
    """
    if tol_du0 is None:
        tol_du0 = 1e-6 if precision == "double" else 1e-3
    if gs is None:
        gs = sample_instances(problem, n, seed)
    if refs is None:
        refs = exact_solutions(problem, gs)
    refs_r = refs_rounded
    if precision == "float" and refs_r is None:
        refs_r = exact_solutions(problem, gs.astype(np.float32).astype(float))
    steps = polish_steps if polish_steps is not None else (
        problem.spec.polish_steps if precision == "double" else problem.spec.polish_steps_float)
    tmp = tempfile.TemporaryDirectory() if workdir is None else None
    wd = tmp.name if tmp is not None else workdir
    scan: List[Comparison] = []
    chosen = None
    try:
        for k in iterations:
            solver = build_solver(problem.spec, wd, precision, iterations=k, polish=polish,
                                  polish_steps=steps)
            c = compare(solver, problem, gs, refs, refs_r, iterations=k, polish=polish)
            scan.append(c)
            passing = [s.passes(tol_du0, tol_violation) for s in scan]
            for j in range(len(scan)):
                if all(passing[j:j + confirm + 1]) and len(passing[j:]) >= confirm + 1:
                    chosen = scan[j].iterations
                    break
            if chosen is not None and stop:
                break
    finally:
        if tmp is not None:
            tmp.cleanup()
    return Certificate(precision=precision, iterations=chosen, tol_du0=tol_du0,
                       tol_violation=tol_violation, n=len(gs), scan=tuple(scan),
                       polish_steps=steps if polish else 0)


#: Work of one polish step relative to one interior-point iteration (callgrind, cone rig,
#: x86-64 -O2: 13.3k vs 12.4k instructions).
POLISH_STEP_COST = 1.07


def certify_schedule(problem: QpProblem, *, steps: Sequence[int] = tuple(range(1, 11)),
                     iterations: Sequence[int] = tuple(range(1, 21)),
                     precision: str = "double", gs: Optional[np.ndarray] = None,
                     refs: Optional[Sequence[ExactSolution]] = None, n: int = 10000,
                     seed: int = 0, **kwargs) -> Certificate:
    """Certify (iterations, polish steps) jointly: the certified pair of least work.

    For each polish step count s the smallest certified k is found (as in
    :func:`certify`); the pair minimising k + POLISH_STEP_COST s wins (ties: fewer
    steps).  The pair is certified only if s + 1 steps also certify at that k.
    """
    if gs is None:
        gs = sample_instances(problem, n, seed)
    if refs is None:
        refs = exact_solutions(problem, gs)
    refs_r = None
    if precision == "float":
        refs_r = exact_solutions(problem, gs.astype(np.float32).astype(float))
    certs = {}
    for s in steps:
        certs[s] = certify(problem, gs=gs, refs=refs, refs_rounded=refs_r, precision=precision,
                           iterations=iterations, polish_steps=s, **kwargs)
    ok = [s for s in steps if certs[s].iterations is not None]
    ok.sort(key=lambda s: (certs[s].iterations + POLISH_STEP_COST * s, s))
    for s in ok:
        nxt = certs.get(s + 1)
        if nxt is None or (nxt.iterations is not None and nxt.iterations <= certs[s].iterations):
            return certs[s]
    return certs[steps[-1]]
