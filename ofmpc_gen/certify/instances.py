"""QP instances for certification and benchmarks: the problem data of a design and
samples of its linear term g (physical states plus constructed constraint-active and
degenerate cases), with their exact solutions.

An instance is one row p = [g; u_prev; f] of :attr:`QpSolverSpec.n_param` entries: g,
with rate rows the previous input that centres them, with output rows the free responses
that move their bounds (:func:`exact_of`, :func:`violations` read every part).  The
output rows are soft: the exact reference is the soft QP's (:func:`exact_data`)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional

import numpy as np
from scipy.optimize import linprog

from ..workers import parallel_map
from ..design.exact_qp import ExactSolution, soften, solve_soft
from ..codegen.qp import QpSolverSpec, spec_from_record
from ..design.limits import shrink_move


# ----------------------------------------------------------------------------- problems
@dataclass(frozen=True)
class QpProblem:
    """A solver spec plus what is needed to draw realistic g = F'(x - xt) - H ut_stack.

    Attributes
    ----------
    spec : QpSolverSpec
        The QP data the C solver is generated from.
    F : (nx, nv) array
        Linear-term map of the condensed QP, in the QP's units (its columns times
        :attr:`QpSolverSpec.z_scale`); ``ut`` below is in them too.
    x_box : (nx,) array
        Half-widths of the state box sampled for x - xt [the states' units].
    scale : float
        The inputs' size in the QP's units (the largest |u_i| / s_i the input limits allow;
        1 without limits): the
        certificate's tolerances are relative to it (:data:`TOL_REL`), so that a plant
        written in other units is held to the same accuracy.
    """

    spec: QpSolverSpec
    F: np.ndarray
    x_box: np.ndarray
    free: Optional[np.ndarray] = None   # (n_out, nx + nu): f = free [x; ut] (output rows)
    scale: float = 1.0

    def g(self, dx: np.ndarray, ut: np.ndarray) -> np.ndarray:
        """g = F'(x - xt) - H ut_stack for one state error and one input target."""
        return self.F.T @ dx - self.spec.H @ np.tile(ut, self.spec.M)

    def f(self, x: np.ndarray, ut: np.ndarray) -> np.ndarray:
        """The output rows' free responses of state ``x`` (no disturbance) and input target
        ``ut``; empty without output rows."""
        if self.free is None:
            return np.zeros(0)
        return self.free @ np.concatenate([x, ut])


def problem_from_design(design, *, name: Optional[str] = None, x_box=None) -> QpProblem:
    """The QpProblem of a :class:`~ofmpc_gen.design.DesignRecord`: its QP data, F, the state
    box of the physical draws (default the declared region's xhat box,
    :func:`ofmpc_gen.design.region.default_region`) and the inputs' size."""
    from ..design.region import default_region, input_box
    spec = spec_from_record(design, name=name)
    F = np.asarray(design.qp.F, float) * spec.z_scale[None, :]     # g in the QP's units
    box = np.array(default_region(design).x, float) if x_box is None \
        else np.asarray(x_box, float)
    s = spec.z_scale[:spec.nu]
    scale = float(np.max(input_box(design) / s)) if design.limits is not None else 1.0
    free = None
    if spec.has_outputs:      # f = free [x; ut], ut in the QP's units
        Fy = design.qp.free_response_map(design.model.ny)
        nx, nd, nu = F.shape[0], design.aug.nd, spec.nu
        free = np.hstack([Fy[:, :nx], Fy[:, nx + nd:nx + nd + nu] * s[None, :]])
    return QpProblem(spec=spec, F=F, x_box=box, free=free,
                     scale=scale if np.isfinite(scale) and scale > 0 else 1.0)


def reference_problem(plant: str = "amb_cone", *, M: Optional[int] = None,
                      name: Optional[str] = None, **options) -> QpProblem:
    """The QP of a built-in plant's default design (``M`` moves if given)."""
    from ..design.build import build_design
    d = build_design(plant, {} if M is None else {"M": M})
    return problem_from_design(d, name=name, **options)


# ----------------------------------------------------------------------------- instances
def _reach_direction(spec: QpSolverSpec, rng, factor: float) -> np.ndarray:
    """An input target in a random direction, scaled to ``factor`` x the actuator reach."""
    Gm, hm = spec.G_move(), spec.h()[:spec.rows_per_move]
    d = rng.standard_normal(spec.nu)
    use = Gm @ d
    t = np.min(hm[use > 0] / use[use > 0]) if np.any(use > 0) else 1.0
    return factor * t * d


def sample_u_prev(spec: QpSolverSpec, rng, n: int) -> np.ndarray:
    """``n`` previous inputs inside the input rows: a random direction at 0-100 % of the
    reach, a third of them on the boundary (rows; (n, 0) without rate rows), rounded to
    float32 so that both precisions solve the same instance."""
    if not spec.has_rate:
        return np.zeros((n, 0))
    return valid_u_prev(spec, np.array([_reach_direction(spec, rng, 1.0 if rng.random() < 1 / 3
                                                         else rng.random())
                                        for _ in range(n)]).reshape(n, spec.nu))


def valid_u_prev(spec: QpSolverSpec, us: np.ndarray) -> np.ndarray:
    """Previous inputs (rows, in the QP's units) as the certification uses them: shrunk
    toward 0 into the input
    rows with a margin of (NU + 2) float32 roundings (a point on a limit stays within
    about 1e-6 of it), then rounded toward 0 to float32 values, so that both precisions
    read the same u_prev and it still meets every row exactly."""
    eps = 4.0 * float(np.finfo(np.float32).eps)
    us = np.asarray(us, float).reshape(-1, spec.nu)
    return np.array([_float_inward(shrink_move(spec.Ku, spec.b_up, spec.b_lo, u, eps))
                     for u in us]).reshape(us.shape)


def _float_inward(u: np.ndarray) -> np.ndarray:
    """``u`` rounded toward 0 to float32 values (as float64)."""
    u = np.asarray(u, float)
    f = u.astype(np.float32)
    f = np.where(np.abs(f.astype(float)) > np.abs(u), np.nextafter(f, np.float32(0)), f)
    return f.astype(float)


def sample_instances(problem: QpProblem, n: int, seed: int = 0) -> np.ndarray:
    """Draw ``n`` instances (rows: g, and u_prev with rate rows), mixing physical and
    constructed cases.

    - 50 %: physical, x - xt uniform in the state box (the declared region's xhat box,
      what the certificate covers; the limits saturate towards its edges), input
      target ut in a random direction at 0-105 % of the actuator reach (disturbance up
      to the reach);
    - 15 %: weakly active (degenerate) -- g = -H zb with zb on the boundary of
      the polytope, so active constraints carry zero multipliers;
    - 15 %: degenerate vertices -- zb a vertex of the polytope from a random LP
      (the coil polytope has vertices with more active rows than inputs),
      g = -H zb - G_A' lam with lam >= 0 and some lam = 0 (lam exponential, of the mean
      that moves the unconstrained minimiser about the inputs' size off the vertex:
      scale / mean(diag(G H^-1 G')), free of units and of H's conditioning);
    - 10 %: strictly active, g = -H zb - G_A' lam, lam > 0;
    - 10 %: near-degenerate, the above with relative noise 1e-9 .. 1e-5.

    With rate rows every instance first draws u_prev (:func:`sample_u_prev`), and the
    constructed cases use the polytope of that u_prev (weakly active: a vertex of it).
    With output rows every instance also holds free responses f: those of its own state
    for the physical draws, of a state in the box otherwise (:func:`_sample_free`); the
    constructed cases are vertices of the hard rows (the soft ones need none).
    """
    spec = problem.spec
    rng = np.random.default_rng(seed)
    hard = spec.soft() == 0.0
    G, H = spec.G()[hard], spec.H
    nv, nc = spec.nv, G.shape[0]
    out = np.empty((n, nv))
    kinds = rng.choice(5, size=n, p=[0.5, 0.15, 0.15, 0.1, 0.1])
    # a multiplier's size: the one whose row moves the unconstrained minimiser by about the
    # inputs' size (lam s_jj with s_jj = G_j H^-1 G_j'), whatever the units and conditioning
    lam_size = problem.scale / float(np.mean(np.einsum("ij,ji->i", G, np.linalg.solve(H, G.T))))
    ups = sample_u_prev(spec, np.random.default_rng(seed + 1), n)
    fs = _sample_free(problem, np.random.default_rng(seed + 2), n)
    lp_jobs = []  # (row, kind, c, lam candidates, zero mask, noise): random draws first
    for i, kind in enumerate(kinds):
        if kind == 0:
            out[i], f = _physical(problem, rng)
            if spec.has_outputs:
                fs[i] = f
            continue
        if kind == 1 and not spec.has_rate:
            zb = np.concatenate([_reach_direction(spec, rng, 1.0) for _ in range(spec.M)])
            for k in range(spec.M):
                if rng.random() < 0.4:  # some moves strictly inside
                    zb[k * spec.nu:(k + 1) * spec.nu] *= rng.uniform(0.0, 0.99)
            out[i] = -H @ zb
            continue
        lp_jobs.append((i, kind, rng.standard_normal(nv), rng.exponential(lam_size, nc),
                        rng.random(nc) < 0.4,
                        10.0 ** rng.uniform(-9, -5) * rng.standard_normal(nv)))
    hs = [spec.h(np.concatenate([ups[job[0]], fs[job[0]]]))[hard] for job in lp_jobs]
    vertices = parallel_map(_vertex, [(job[2], h) for job, h in zip(lp_jobs, hs)], G)
    for (i, kind, _, lam_all, zero, noise), zb, h in zip(lp_jobs, vertices, hs):
        act = np.abs(G @ zb - h) <= 1e-9
        lam = np.where(act, lam_all, 0.0) if kind != 1 else np.zeros(nc)
        if kind in (2, 4):
            lam[zero] = 0.0
        gi = -H @ zb - G.T @ lam
        out[i] = gi * (1.0 + noise) if kind == 4 else gi
    return np.hstack([out, ups, fs])


def _physical(problem: QpProblem, rng):
    """(g, f) of a physical draw: x - xt in the state box, u_t in a random direction at
    0-105 % of the reach (20 %: none)."""
    spec = problem.spec
    dx = rng.uniform(-1.0, 1.0, problem.x_box.size) * problem.x_box
    ut = _reach_direction(spec, rng, rng.uniform(0.0, 1.05)) if rng.random() < 0.8 \
        else np.zeros(spec.nu)
    return problem.g(dx, ut), problem.f(dx, ut)


def _sample_free(problem: QpProblem, rng, n: int) -> np.ndarray:
    """Free responses of the output rows for ``n`` instances: those of states drawn in the
    state box; (n, 0) without output rows."""
    if problem.free is None:
        return np.zeros((n, 0))
    out = np.empty((n, problem.free.shape[0]))
    for i in range(n):
        out[i] = problem.f(rng.uniform(-1.0, 1.0, problem.x_box.size) * problem.x_box,
                           np.zeros(problem.spec.nu))
    return out


def _vertex(job, G: np.ndarray) -> np.ndarray:
    """A vertex of {G z <= h} maximising c'z for job = (c, h) (zero if the LP fails)."""
    c, h = job
    lp = linprog(-c, A_ub=G, b_ub=h, bounds=[(None, None)] * c.size, method="highs")
    return lp.x if lp.status == 0 else np.zeros(c.size)


def active_fraction(problem: QpProblem, refs: List[ExactSolution],
                    ps: Optional[np.ndarray] = None) -> float:
    """Share of the exact solutions with a constraint active (within 1e-9); ``ps`` the
    instances (needed with rate rows, whose bounds move)."""
    spec = problem.spec
    G = spec.G()
    hs = [spec.h()] * len(refs) if ps is None else [spec.rhs(p) for p in ps]
    return float(np.mean([np.any(G @ r.z - h > -1e-9) for r, h in zip(refs, hs)]))


def exact_data(spec: QpSolverSpec, p: np.ndarray, G: Optional[np.ndarray] = None):
    """(H, g, G, h) of the QP whose exact solution is instance ``p``'s: the QP itself, or
    with output rows the soft QP as a hard one in [z; t] (:func:`~ofmpc_gen.design.exact_qp.soften`:
    its first nv entries are z)."""
    g, _ = spec.split(p)
    G = spec.G() if G is None else G
    if not spec.has_outputs:
        return spec.H, g, G, spec.rhs(p)
    return soften(spec.H, g, G, spec.rhs(p), spec.soft())


def exact_of(spec: QpSolverSpec, p: np.ndarray, G: Optional[np.ndarray] = None
             ) -> ExactSolution:
    """The exact solution of instance ``p`` (the soft QP's with output rows)."""
    g, _ = spec.split(p)
    return solve_soft(spec.H, g, spec.G() if G is None else G, spec.rhs(p), spec.soft())


def violations(spec: QpSolverSpec, zs: np.ndarray, ps: np.ndarray) -> np.ndarray:
    """max(G z - h(p), 0) over the hard rows (the soft output rows may give way) of every
    row of ``zs`` for the instances ``ps`` [input units]."""
    zs, ps = np.atleast_2d(zs), np.atleast_2d(ps)
    h = spec.h()[None, :] + (ps[:, spec.nv:] @ spec.E_shift().T if spec.n_shift else 0.0)
    hard = spec.soft() == 0.0
    return np.maximum(0.0, np.max((zs @ spec.G().T - h)[:, hard], axis=1))


def exact_solutions(problem: QpProblem, gs: np.ndarray) -> List[ExactSolution]:
    """Exact reference for every instance row of ``gs``."""
    spec = problem.spec
    return parallel_map(_exact, list(gs), spec, spec.G())


def _exact(p: np.ndarray, spec: QpSolverSpec, G: np.ndarray) -> ExactSolution:
    return exact_of(spec, p, G)
