"""The Cortex-M benchmark of a speed-scheduled folder (``bench --mcu --dir`` on it).

The replay is a run-up over the whole scheduled range
(:func:`ofmpc_gen.schedule.verify.runup` with the Python statement
:class:`~ofmpc_gen.design.scheduled.ScheduledReference`), squeezed into the requested
number of periods: its measurements y and the measured speed omega of every period form
the rows ``[y; omega]`` fed to ``<name>_step(ws, y, NULL, omega, u)``, so every cell is
run and every switch (hand-over) happens.  Only ``step`` is measured (the cells' QPs are
measured in the cell folders).

:func:`compare_with_cells` sets the scheduled step's count on the Cortex-M4F (float)
against the cells measured alone, each as the ordinary folder it is (the normal path of
:func:`ofmpc_gen.bench.mcu.bench_folder`, the same number of periods): the issue's target
is a median at most 15 % above the (last) cell's and a fixed cost, spread = (max - min) /
median <= 1 %.  The cells' own counts differ (a cell whose data has more zeros is
cheaper), so the spread is also given per period against the active cell alone
(``ratio_active``: what the scheduler adds, the hand-over at a switch included).
"""
from __future__ import annotations

import os
from typing import Dict, List

import numpy as np

from ..design.record import load_record
from ..design.scheduled import ScheduledReference, load_schedule
from ..schedule.verify import runup

#: The issue's targets: median(scheduled) / median(cell) and the scheduled spread.
TARGET_RATIO = 1.15
TARGET_SPREAD = 0.01
#: (target, precision) of the comparison.
COMPARED_BUILD = ("cortex-m4f", "float")


def cell_sequence(grid, omega) -> np.ndarray:
    """The active cell of every period, by the rule the generated scheduler implements.

    Parameters
    ----------
    grid : ScheduleGrid
        The folder's grid (:func:`~ofmpc_gen.design.scheduled.load_schedule`).
    omega : array_like, shape (n,)
        The scheduling variable per period.

    Returns
    -------
    ndarray of int, shape (n,)
        Cell per period (the first from :meth:`ScheduleGrid.start_cell`, then
        :meth:`ScheduleGrid.select` with hysteresis).
    """
    cells: List[int] = []
    for v in np.asarray(omega, float):
        cells.append(grid.start_cell(v) if not cells else grid.select(v, cells[-1])[0])
    return np.array(cells, dtype=int)


def scheduled_inputs(folder: str, steps: int, seed: int = 5) -> dict:
    """The replayed run-up of a scheduled folder: rows ``[y; omega]`` and the cells.

    Parameters
    ----------
    folder : str
        Scheduled folder (schedule.json and the cell folders).
    steps : int
        Periods: the run-up ramps the range in ``steps / 1.1`` periods and holds the top
        for the rest (:func:`~ofmpc_gen.schedule.verify.runup`).
    seed : int
        Noise seed of the run-up (5: the verification's).

    Returns
    -------
    dict
        ``name``, ``Ts``, ``rows`` (steps, NY + 1), ``cells`` and ``switches`` (periods
        whose cell differs from the previous one's), ``cell_dirs`` (the cell folders,
        the last is the headline comparison's), ``seconds`` (ramp) and ``description``.
    """
    settings, grid, data = load_schedule(folder)
    dirs = [os.path.join(folder, c["name"]) for c in data["cells"]]
    records = [load_record(d) for d in dirs]
    Ts = records[0].Ts
    seconds = steps * Ts / 1.1
    res = runup(records[0], ScheduledReference(grid, records), grid, seconds, seed=seed)
    omega = res.w[:, grid.w_index]
    cells = cell_sequence(grid, omega)
    return {"name": settings.name, "Ts": Ts, "rows": np.c_[res.y, omega], "cells": cells,
            "switches": (np.flatnonzero(np.diff(cells)) + 1).tolist(), "seconds": seconds,
            "cell_dirs": dirs,
            "description": f"runup(cell 0 design, ScheduledReference, grid, {seconds:.4g} s, "
                           f"seed={seed}): [y; omega] of {len(res.t)} periods into step"}


def _ratio(a: float, b: float) -> float:
    """a / b, NaN when b is not positive."""
    return float(a / b) if b > 0 else float("nan")


def _cell_row(case: dict) -> dict:
    """The Cortex-M4F float step row of a cell's :func:`bench_folder` case."""
    t, p = COMPARED_BUILD
    return next(r for r in case["rows"] if r["target"] == t and r["precision"] == p
                and r["function"].endswith("_step"))


def _spread(x: np.ndarray) -> float:
    """(max - min) / median."""
    return _ratio(float(x.max() - x.min()), float(np.median(x)))


def _per_cell(c: np.ndarray, cells: np.ndarray, meds: List[float], cases) -> List[dict]:
    """Per visited cell: its median alone, the scheduled median over its periods."""
    out = []
    for i, case in enumerate(cases):
        k = c[cells == i]
        if len(k):
            out.append({"cell": i, "controller": case["controller"], "periods": int(len(k)),
                        "cell_median": meds[i], "scheduled_median": float(np.median(k)),
                        "overhead_median": float(np.median(k) - meds[i]),
                        "overhead_max": float(k.max() - meds[i])})
    return out


def compare_with_cells(counts, sched: dict, cell_cases: List[dict]) -> dict:
    """The scheduled step's Cortex-M4F float counts against the cells measured alone.

    Parameters
    ----------
    counts : array_like of int
        Instructions per scheduled step call (the replay of :func:`scheduled_inputs`).
    sched : dict
        :func:`scheduled_inputs` (its ``cells`` and ``switches``).
    cell_cases : list of dict
        :func:`ofmpc_gen.bench.mcu.bench_folder` of every cell, in cell order (their M4F
        float step rows); the last is the headline comparison's.

    Returns
    -------
    dict
        ``cell_dir``, ``cell_controller`` and ``cell_row`` (the last cell), ``median`` /
        ``cell_median`` = ``ratio_median``, ``max`` (``argmax``, ``argmax_is_switch``) /
        ``cell_median`` = ``ratio_max``, ``spread`` (all periods), ``spread_holding``
        (without the switch periods), ``ratio_active`` (per period against the active
        cell alone: median, max, spread), ``per_cell``, ``switch_max``, ``switches``,
        ``cells_visited``, the targets and ``meets_ratio`` / ``meets_spread``.
    """
    c = np.asarray(counts, dtype=np.int64)
    cells = np.asarray(sched["cells"][:len(c)], dtype=int)
    sw = [k for k in sched["switches"] if k < len(c)]
    meds = [float(_cell_row(case)["median"]) for case in cell_cases]
    last, cmed = cell_cases[-1], meds[-1]
    act = c / np.array(meds)[cells]
    med = float(np.median(c))
    out = {"cell_dir": last["dir"], "cell_controller": last["controller"],
           "cell_row": _cell_row(last),
           "target": COMPARED_BUILD[0], "precision": COMPARED_BUILD[1], "calls": int(len(c)),
           "median": med, "cell_median": cmed, "ratio_median": _ratio(med, cmed),
           "min": int(c.min()), "max": int(c.max()), "argmax": int(np.argmax(c)),
           "argmax_is_switch": int(np.argmax(c)) in sw, "ratio_max": _ratio(c.max(), cmed),
           "spread": _spread(c), "spread_holding": _spread(np.delete(c, sw)),
           "ratio_active": {"median": float(np.median(act)), "max": float(act.max()),
                            "spread": _spread(act),
                            "spread_holding": _spread(np.delete(act, sw))},
           "per_cell": _per_cell(c, cells, meds, cell_cases),
           "switches": sw, "switch_max": int(c[sw].max()) if sw else None,
           "cells_visited": sorted({int(k) for k in cells}),
           "target_ratio": TARGET_RATIO, "target_spread": TARGET_SPREAD}
    out["cell_spread"] = float(out["cell_row"]["spread"])
    out["meets_ratio"] = bool(out["ratio_median"] <= TARGET_RATIO)
    out["meets_spread"] = bool(out["spread"] <= TARGET_SPREAD)
    return out


def format_comparison(controller: str, s: Dict) -> str:
    """The text lines of :func:`compare_with_cells` (or why it was skipped)."""
    if "skipped" in s:
        return f"{controller} against one cell: skipped ({s['skipped']})"
    ok = {True: "met", False: "NOT met"}
    where = "a switch" if s["argmax_is_switch"] else "no switch"
    sw_max = "-" if s["switch_max"] is None else f"{s['switch_max']:,}"
    a = s["ratio_active"]
    cells = ", ".join(f"{p['cell']}: {p['cell_median']:,.0f} alone, +{p['overhead_median']:,.0f}"
                      f" (max +{p['overhead_max']:,.0f})" for p in s["per_cell"])
    return (f"{controller} (scheduled) against {s['cell_controller']} alone, M4F float step: "
            f"median {s['median']:,.0f} / {s['cell_median']:,.0f} = {s['ratio_median']:.4f} "
            f"(target <= {s['target_ratio']:.2f}: {ok[s['meets_ratio']]}); spread "
            f"{100 * s['spread']:.2f} % (target <= {100 * s['target_spread']:.0f} %: "
            f"{ok[s['meets_spread']]}; without the switch periods "
            f"{100 * s['spread_holding']:.2f} %; the cell alone {100 * s['cell_spread']:.2f} %)"
            f"\n  worst period {s['max']:,} (period {s['argmax']}, {where}) = "
            f"{s['ratio_max']:.4f} x the cell's median; {len(s['switches'])} switches at "
            f"periods {s['switches']}, worst switch period {sw_max}; cells visited "
            f"{s['cells_visited']}"
            f"\n  per period against the active cell alone: median {a['median']:.4f}, max "
            f"{a['max']:.4f}, spread {100 * a['spread']:.2f} % (without the switch periods "
            f"{100 * a['spread_holding']:.2f} %); per cell [instructions]: {cells}")


__all__ = ["COMPARED_BUILD", "TARGET_RATIO", "TARGET_SPREAD", "cell_sequence",
           "compare_with_cells", "format_comparison", "scheduled_inputs"]
