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
from scipy.optimize import linprog

from .build import compile_library, load_library
from .errors import DesignError
from .qp_exact import ExactSolution, solve_exact
from .qpgen import QpSolverSpec, spec_from_design, write_solver


# ----------------------------------------------------------------------------- problems
@dataclass(frozen=True)
class QpProblem:
    """A solver spec plus what is needed to draw realistic g = F'(x - xt) - H ut_stack.

    Attributes
    ----------
    spec : QpSolverSpec
        The QP data the C solver is generated from.
    F : (nx, nv) array
        Linear-term map of the condensed QP.
    x_box : (nx,) array
        Half-widths of the state box sampled for x - xt [m, m/s, ...].
    """

    spec: QpSolverSpec
    F: np.ndarray
    x_box: np.ndarray

    def g(self, dx: np.ndarray, ut: np.ndarray) -> np.ndarray:
        """g = F'(x - xt) - H ut_stack for one state error and one input target."""
        return self.F.T @ dx - self.spec.H @ np.tile(ut, self.spec.M)


def _default_box(nx: int, npos: Optional[int] = None) -> np.ndarray:
    npos = nx // 2 if npos is None else npos
    box = np.full(nx, 0.05)
    box[:npos] = 0.3e-3
    return box


def problem_from_design(design, *, name: Optional[str] = None, x_box=None,
                        **options) -> QpProblem:
    """QpProblem from the lead's ``ControllerDesign`` (fields qp.H, qp.F, coil, M, model)."""
    spec = spec_from_design(design, name=name, **options)
    F = np.asarray(design.qp.F, float)
    ny = int(np.asarray(design.model.C).shape[0]) if hasattr(design, "model") else None
    box = _default_box(F.shape[0], ny) if x_box is None else np.asarray(x_box, float)
    return QpProblem(spec=spec, F=F, x_box=box)


def reference_problem(plant: str = "amb_cone", *, M: Optional[int] = None,
                      name: Optional[str] = None, **options) -> QpProblem:
    """A realistic QP for a built-in plant.

    Uses the lead's ``ofmpc_gen.design.build_design`` when it is importable;
    otherwise condenses the plant here with the seed's defaults (stand-in:
    alpha = 0.5 weights of eq. 4.22 / Table 3.3 weights, P = Q, blocked moves
    frozen at the target after move M-1).
    """
    try:
        from .design import build_design  # type: ignore
    except ImportError:
        build_design = None
    if build_design is not None:
        d = build_design(plant, {} if M is None else {"M": M})
        return problem_from_design(d, name=name, **options)
    from .model import plant_discrete_model
    from .plants import get_plant
    spec = get_plant(plant)
    dflt = dict(spec.design_defaults)
    pm = spec.instantiate({})
    N = int(dflt["N"])
    M = int(dflt["M"]) if M is None else int(M)
    dm = plant_discrete_model(pm, float(dflt["Ts"]))
    A, B, C = dm.A, dm.B, dm.C
    nx, nu = dm.nx, dm.nu
    if "Q" in dflt:
        Q, R = np.array(dflt["Q"], float), np.array(dflt["R"], float)
    else:
        alpha, g0 = float(dflt["alpha"]), float(pm.params["g0"])
        Q = C.T @ (alpha * np.eye(C.shape[0])) @ C / (0.25 * g0) ** 2
        R = (1.0 - alpha) / (0.5 * float(dflt["u_max"])) ** 2 * np.eye(nu)
    Su = np.zeros((N * nx, M * nu))
    Sx = np.zeros((N * nx, nx))
    powers = [np.eye(nx)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    for k in range(N):
        Sx[k * nx:(k + 1) * nx] = powers[k + 1]
        for j in range(min(k + 1, M)):
            Su[k * nx:(k + 1) * nx, j * nu:(j + 1) * nu] = powers[k - j] @ B
    QQ = np.kron(np.eye(N), Q)
    H = 2.0 * (Su.T @ QQ @ Su + np.kron(np.eye(M), R))
    F = 2.0 * Sx.T @ QQ @ Su
    coil = pm.coil
    qs = QpSolverSpec(name=name or plant, H=H, Ku=coil.Ku, i0=coil.i0, i_max=coil.i_max,
                      i_min=coil.i_min, M=M, **options)
    return QpProblem(spec=qs, F=F, x_box=_default_box(nx, C.shape[0]))


# ----------------------------------------------------------------------------- instances
def _reach_direction(spec: QpSolverSpec, rng, factor: float) -> np.ndarray:
    """An input target in a random direction, scaled to ``factor`` x the actuator reach."""
    Gm, hm = spec.G_move(), spec.h()[:spec.rows_per_move]
    d = rng.standard_normal(spec.nu)
    use = Gm @ d
    t = np.min(hm[use > 0] / use[use > 0]) if np.any(use > 0) else 1.0
    return factor * t * d


def sample_instances(problem: QpProblem, n: int, seed: int = 0) -> np.ndarray:
    """Draw ``n`` linear terms g (rows), mixing physical and constructed cases.

    - 50 %: physical, x - xt uniform in the state box (25 % of them in a box three
      times larger, which saturates), input target ut in a random direction at
      0-105 % of the actuator reach (disturbance up to the reach);
    - 15 %: weakly active (degenerate) -- g = -H zb with zb on the boundary of
      the polytope, so active constraints carry zero multipliers;
    - 15 %: degenerate vertices -- zb a vertex of the polytope from a random LP
      (the coil polytope has vertices with more active rows than inputs),
      g = -H zb - G_A' lam with lam >= 0 and some lam = 0;
    - 10 %: strictly active, g = -H zb - G_A' lam, lam > 0;
    - 10 %: near-degenerate, the above with relative noise 1e-9 .. 1e-5.
    """
    spec = problem.spec
    rng = np.random.default_rng(seed)
    G, h, H = spec.G(), spec.h(), spec.H
    nv = spec.nv
    out = np.empty((n, nv))
    kinds = rng.choice(5, size=n, p=[0.5, 0.15, 0.15, 0.1, 0.1])
    for i, kind in enumerate(kinds):
        if kind == 0:
            box = problem.x_box * (3.0 if rng.random() < 0.25 else 1.0)
            dx = rng.uniform(-1.0, 1.0, box.size) * box
            ut = _reach_direction(spec, rng, rng.uniform(0.0, 1.05)) if rng.random() < 0.8 \
                else np.zeros(spec.nu)
            out[i] = problem.g(dx, ut)
            continue
        if kind == 1:
            zb = np.concatenate([_reach_direction(spec, rng, 1.0) for _ in range(spec.M)])
            for k in range(spec.M):
                if rng.random() < 0.4:  # some moves strictly inside
                    zb[k * spec.nu:(k + 1) * spec.nu] *= rng.uniform(0.0, 0.99)
            out[i] = -H @ zb
            continue
        c = rng.standard_normal(nv)
        lp = linprog(-c, A_ub=G, b_ub=h, bounds=[(None, None)] * nv, method="highs")
        zb = lp.x if lp.status == 0 else np.zeros(nv)
        act = np.abs(G @ zb - h) <= 1e-9
        lam = np.zeros(G.shape[0])
        lam[act] = rng.exponential(1.0, int(act.sum()))
        if kind in (2, 4):
            lam[act & (rng.random(G.shape[0]) < 0.4)] = 0.0
        gi = -H @ zb - G.T @ lam
        if kind == 4:
            gi = gi * (1.0 + 10.0 ** rng.uniform(-9, -5) * rng.standard_normal(nv))
        out[i] = gi
    return out


def exact_solutions(problem: QpProblem, gs: np.ndarray) -> List[ExactSolution]:
    """Exact reference for every row of ``gs``."""
    G, h, H = problem.spec.G(), problem.spec.h(), problem.spec.H
    return [solve_exact(H, g, G, h) for g in gs]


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
