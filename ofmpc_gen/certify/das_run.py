"""The dual active-set solver's iterations as the generated C executes them.

Certification needs more of the das solver than its answer: the exact certifier's sample
points are re-checked by the number of working-set changes the solver makes there, and an
unfinished certificate counts the distinct working-set histories of uniform parameters.
:class:`DasRun` reads both from the solver itself: the C that ``generate`` writes,
compiled for this host with its iteration count set at run time and a harness that hands
back the working set a solve ends with (``templates/harness/qp_batch.c.j2``).  So there is
one implementation of the method, the C; nothing here restates its arithmetic.

A history is read step by step: the solve with k iterations ends in the working set of
iteration k (the iterations do not depend on the count; the final refinement leaves the
working set alone), so K solves with 1..K iterations give each instance's sequence of
working sets, and each step is one of the method's modes: an added row (a free slot
taken), a removed slot (a taken slot freed), an exchange (a taken slot given another row)
or nothing.
"""
from __future__ import annotations

import atexit
import hashlib
import os
import pickle
import shutil
import tempfile
from dataclasses import dataclass
from typing import Dict, Optional, Tuple

import numpy as np

from ..codegen.qp import QpSolverSpec, get_method
from ..codegen.qp.das.model import build_model
from ..errors import DesignError

#: Status values (those of ofmpc_gen.codegen.abi.QP_STATUS).
OK, NOT_CONVERGED, BAD_INPUT = 0, 1, 2
#: Iteration modes of a history.
ADD, REMOVE, EXCHANGE, NOTHING = 0, 1, 2, 3

_BUILDS: Dict[Tuple[str, str], object] = {}
_ROOT: Optional[str] = None


@dataclass(frozen=True)
class DasResult:
    """What :meth:`DasRun.solve` returns, one row per instance.

    Attributes
    ----------
    z : (n, nv) array
        The returned z (in the precision of the build, as float64).
    status : (n,) int array
        QP status.
    work : (n,) int array
        Iterations that changed the working set (the C's ``info.polished``).
    modes, rows : (n, K) int arrays or None
        With ``histories``: per iteration the mode (:data:`ADD`, :data:`REMOVE`,
        :data:`EXCHANGE`, :data:`NOTHING`) and the row added (add) or the slot changed
        (remove, exchange; -1 for nothing).
    """

    z: np.ndarray
    status: np.ndarray
    work: np.ndarray
    modes: Optional[np.ndarray] = None
    rows: Optional[np.ndarray] = None


def _build_dir() -> str:
    """One folder per process for the host builds (removed with the temporary files)."""
    global _ROOT
    if _ROOT is None:
        _ROOT = tempfile.mkdtemp(prefix="ofmpc_das_run_")
        atexit.register(shutil.rmtree, _ROOT, True)
    return _ROOT


def compiled_das(spec: QpSolverSpec, precision: str):
    """The spec's das solver built for this host (tunable iterations, working-set harness),
    once per process and spec."""
    if precision not in ("double", "float"):
        raise DesignError("precision", f"must be 'double' or 'float', got {precision!r}")
    key = (hashlib.sha1(pickle.dumps(spec)).hexdigest(), precision)
    if key not in _BUILDS:
        from ..toolchain.binding import build_solver
        out = os.path.join(_build_dir(), f"{spec.name}_{key[0][:12]}")
        _BUILDS[key] = build_solver(spec, out, precision, method=get_method("das"),
                                    tunable=True, slots=True)
    return _BUILDS[key]


def step_of(before: Tuple[np.ndarray, np.ndarray], after: Tuple[np.ndarray, np.ndarray],
            free_row: int) -> Tuple[np.ndarray, np.ndarray]:
    """(mode, row) of one iteration per instance, from the working sets (row, side per
    slot) before and after it."""
    r0, s0 = before
    r1, s1 = after
    changed = (r0 != r1) | (s0 != s1)
    any_change = changed.any(axis=1)
    slot = np.argmax(changed, axis=1)
    n = np.arange(r0.shape[0])
    was_free, now_free = r0[n, slot] == free_row, r1[n, slot] == free_row
    mode = np.where(~any_change, NOTHING,
                    np.where(was_free, ADD, np.where(now_free, REMOVE, EXCHANGE)))
    row = np.where(mode == ADD, r1[n, slot], np.where(mode == NOTHING, -1, slot))
    if np.any(changed.sum(axis=1) > 1):
        raise DesignError("solver", "an iteration changed two slots of the working set; "
                                    "the das harness and this reading disagree")
    return mode.astype(int), row.astype(int)


class DasRun:
    """The das solver of one QP in one precision with K iterations, run on many instances.

    Parameters
    ----------
    spec : QpSolverSpec
        The QP (its solver is rendered as ``generate`` renders it).
    precision : {"double", "float"}
    iterations : int
        The fixed count K.
    """

    def __init__(self, spec: QpSolverSpec, precision: str = "double", iterations: int = 24):
        self.spec, self.precision, self.K = spec, precision, int(iterations)
        self.solver = compiled_das(spec, precision)
        model = build_model(spec)
        self.nsl, self.free_row = model.nsl, int(model.m)

    def _run(self, G: np.ndarray, k: int):
        self.solver.set_counts({"iterations": k})
        return self.solver.solve_slots(G, self.nsl)

    def solve(self, gs, histories: bool = False) -> DasResult:
        """Run the solver on every instance row of ``gs`` ([g; u_prev; yfree]); with
        ``histories`` also each iteration's mode and row (one solve per instance and
        iteration that changes its working set)."""
        G = np.atleast_2d(np.asarray(gs, float))
        z, status, work, row, side = self._run(G, self.K)
        if not histories:
            return DasResult(z=z, status=status, work=work)
        free_row, n = self.free_row, G.shape[0]
        modes, rows = np.full((n, self.K), NOTHING), np.full((n, self.K), -1)
        before = (np.full((n, self.nsl), free_row), np.zeros((n, self.nsl), int))
        for k in range(1, int(work.max(initial=0)) + 1):
            # an instance changes its working set in its first `work` iterations only
            # (an iteration that changes nothing leaves the whole state as it was)
            after = (row.copy(), side.copy())
            busy = np.flatnonzero(work > k)
            if busy.size:
                after[0][busy], after[1][busy] = self._run(G[busy], k)[3:]
            modes[:, k - 1], rows[:, k - 1] = step_of(before, after, free_row)
            before = after
        return DasResult(z=z, status=status, work=work, modes=modes, rows=rows)


__all__ = ["ADD", "BAD_INPUT", "DasResult", "DasRun", "EXCHANGE", "NOTHING", "NOT_CONVERGED",
           "OK", "REMOVE", "compiled_das", "step_of"]
