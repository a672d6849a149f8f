"""Verify a scheduled folder (``cli.py verify DIR`` on it).

- the build and the ctypes binding are :mod:`ofmpc_gen.toolchain.scheduled`;
- :func:`verify_scheduled`: every cell verified as the unscheduled folder it is
  (:func:`ofmpc_gen.certify.verify.verify`: its certificate's instances through its own
  ``_qp.c``, its closed loop against the Python reference), then a run-up over the whole
  range on the nonlinear plant, the compiled scheduler against
  :class:`~ofmpc_gen.design.scheduled.ScheduledReference`: the same cell switches at the
  same periods, the inputs within 1e-6 (double), the states within 1e-9; with unbalance
  rejection a force turning at the ramped speed acts on every synchronous pair.
"""
from __future__ import annotations

import os
from typing import Optional

import numpy as np

from ..certify.closed_loop import NOISE_SHARE, lost_limit
from ..design.record import load_record
from ..design.scheduled import ScheduledReference, load_schedule
from ..sim.simulate import simulate
from ..toolchain.scheduled import ScheduledCController, build_scheduled

#: The run-up of :func:`runup`: seconds from the bottom to the top of the range.
RUNUP_S = 1.0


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
    limit = lost_limit(design)
    return simulate(plant, controller, Ts, steps, x0=x0, schedule=sched,
                    disturbance=disturbance, noise=NOISE_SHARE * np.asarray(scale, float),
                    seed=seed, stop=lambda t, y, x: bool(np.any(np.abs(y - y0) > limit)))


#: The synchronous disturbance of the run-up with unbalance rejection: on each rotating
#: pair, this fraction of the channel's static reach at the top speed, growing with speed^2.
UNBALANCE_SHARE = 0.1


def synchronous_disturbance(design, grid, seconds: float):
    """d(t) of the run-up for a design with rotating states (None without them): a force
    turning at the ramped speed on each of the plant's synchronous pairs
    (:data:`UNBALANCE_SHARE` of the reach at the top, m e omega^2 like an unbalance)."""
    if design.sync is None:
        return None
    from ..design.region import disturbance_reach
    reach = UNBALANCE_SHARE * disturbance_reach(design)
    lo, hi = grid.lo, grid.hi

    def d(t):
        tt = min(t, seconds)
        w = lo + (hi - lo) * tt / seconds
        ph = lo * t + 0.5 * (hi - lo) * tt * tt / seconds + hi * max(t - seconds, 0.0)
        out = np.zeros(design.model.nd)
        for i, j in design.sync.pairs:
            out[i] += reach[i] * (w / hi) ** 2 * np.cos(ph)
            out[j] += reach[j] * (w / hi) ** 2 * np.sin(ph)
        return out
    return d


def runup_agreement(folder: str, seconds: float = RUNUP_S) -> dict:
    """The compiled scheduler against the Python statement over :func:`runup` (with a
    turning disturbance when the cells reject unbalance)."""
    settings, grid, data = load_schedule(folder)
    records = [load_record(os.path.join(folder, c["name"])) for c in data["cells"]]
    c_ctrl = ScheduledCController(folder)
    py = ScheduledReference(grid, records)
    dist = synchronous_disturbance(records[0], grid, seconds)
    rc = runup(records[0], c_ctrl, grid, seconds, disturbance=dist)
    rp = runup(records[0], py, grid, seconds, disturbance=dist)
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
           "not_converged": int(np.count_nonzero(rc.status & 1)),
           "in_region": _in_region(folder, data, rc, c_ctrl.cells)}
    out["ok"] = bool(out["held"] and n == len(rc.t) == len(rp.t) and out["max_du"] <= 1e-6
                     and out["max_dx"] <= 1e-9 and out["limit_margin"] <= 1e-9
                     and out["switches"] == out["switches_python"]
                     and len(out["cells_visited"]) == len(grid.cells))
    return out


def _in_region(folder: str, data: dict, res, cells) -> float:
    """Share of the run's periods whose estimate (xhat, dhat) lies in the declared region
    of the cell that ran them (its certificate.json ``region``): where the cell's QP
    certificate speaks for the answer."""
    import json
    boxes = []
    for c in data["cells"]:
        with open(os.path.join(folder, c["name"], "certificate.json"), encoding="utf-8") as fh:
            reg = json.load(fh)["region"]
        boxes.append(np.concatenate([reg["xhat"], reg["dhat"]]))
    theta = np.hstack([res.xhat, res.dhat])
    inside = [bool(np.all(np.abs(th) <= boxes[k] * (1 + 1e-12))) for th, k in zip(theta, cells)]
    return float(np.mean(inside)) if inside else 0.0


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
                            "double_max_du0": rep["double"]["max_du0"],
                            "float_max_du0": rep["float"]["max_du0"],
                            "closed_loop_max_du": rep["closed_loop"]["max_du"]}
    ru = runup_agreement(folder, seconds)
    return {"kind": "scheduled", "controller": settings.name, "cells": cells, "runup": ru,
            "ok": bool(all(c["ok"] for c in cells.values()) and ru["ok"])}


__all__ = ["RUNUP_S", "runup", "runup_agreement", "verify_scheduled"]
