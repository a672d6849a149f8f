"""The speed grid of a scheduled controller, chosen from the data (docs/scheduling.md).

The generated scheduled folder is :mod:`ofmpc_gen.schedule`; its Python statement is
:mod:`.scheduled`.

The scheduling variable is a plant parameter that is also one of the plant's run-time
inputs w (on the AMB plants the spin speed ``omega``: the model is linearised at it and the
nonlinear plant takes it as w).  The range [lo, hi] is cut into cells; each cell holds one
design, made at its centre, and the controller runs the design of the cell the measured
variable lies in (selection, not interpolation: each cell's QP keeps its own certified
fixed-iteration schedule).  A cell is accepted when, over its probes (its edges widened by
the hysteresis band, the centre and the points halfway to the edges):

1. the model error is bounded: the change of the one-period model from the cell's design
   point to the probe (the exact linearisation there), measured against how fast the
   cell's state feedback moves the state,
   ``|| S^-1 (dAd - dBd K) S ||_2 / || S^-1 (Ad - Bd K - I) S ||_2 <= schedule_tol``,
   in the cell design's region scaling (S = diag of its state box): unit-free, and small
   when the model moves little against the controlled loop's own speed;
2. the closed loop of the cell's controller with the plant linearised at the probe (and,
   with unbalance rejection, its rotating states turning at the probe's speed,
   :meth:`Cell.rotation_speed`) is stable and its ISO 14839-3 sensitivity peak (largest |S_jj|, 0.1 Hz to Nyquist) stays
   below ``schedule_peak_dB`` (default 9.5 dB, zone A).

Cells that fail are halved, from the whole range down, until every cell passes; more than
``max_cells`` refuses the schedule with the cause.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Dict, List, Mapping, Tuple

import numpy as np

from .build import build_design
from .plants import get_plant
from .plants.base import PlantSpec
from .loop import diag_sensitivity, loop, spectral_radius
from .record import DesignRecord
from .region import default_region
from ..errors import DesignError

#: Lowest frequency of the sensitivity peak [Hz] (the rotor-speed scenario's).
F_MIN_HZ = 0.1
#: Frequencies of the peak search, log-spaced from F_MIN_HZ to 0.475 / Ts.
N_FREQ = 300


@dataclass(frozen=True)
class Probe:
    """One check of a cell: the plant at ``value`` against the cell's controller."""
    value: float
    model_error: float
    radius: float
    peak_dB: float


@dataclass(frozen=True)
class Cell:
    """A cell [lo, hi) of the range, designed at ``at`` (its centre).

    Attributes
    ----------
    lo, hi, at : float
        Edges and design point [units of the scheduling variable].
    probes : tuple of Probe
        The checks it passed (module docstring).
    """
    lo: float
    hi: float
    at: float
    probes: Tuple[Probe, ...] = field(default=(), compare=False)

    def rotation_speed(self, value: float) -> float:
        """The speed this cell's unbalance states turn at for a measured ``value``: the
        value, but never slower than half the design speed (at standstill the rotating
        states would duplicate the constant disturbances and the estimate lose them)."""
        floor = 0.5 * abs(self.at)
        if not math.isfinite(value) or abs(value) >= floor:   # non-finite: kept as it is
            return float(value)
        return floor if self.at >= 0.0 else -floor

    @property
    def worst_model_error(self) -> float:
        """Largest relative model error over the probes."""
        return max(p.model_error for p in self.probes)

    @property
    def worst_peak_dB(self) -> float:
        """Largest sensitivity peak over the probes [dB] (inf: unstable)."""
        return max(p.peak_dB for p in self.probes)

    @property
    def worst_radius(self) -> float:
        """Largest closed-loop spectral radius over the probes."""
        return max(p.radius for p in self.probes)

    def to_dict(self) -> dict:
        """For schedule.json."""
        return {"lo": self.lo, "hi": self.hi, "at": self.at,
                "probes": [{"value": p.value, "model_error": p.model_error,
                            "radius": p.radius, "peak_dB": p.peak_dB} for p in self.probes]}

    @classmethod
    def from_dict(cls, d: Mapping) -> "Cell":
        """Inverse of :meth:`to_dict`."""
        return cls(float(d["lo"]), float(d["hi"]), float(d["at"]),
                   tuple(Probe(float(p["value"]), float(p["model_error"]), float(p["radius"]),
                               float(p["peak_dB"])) for p in d.get("probes", ())))


@dataclass(frozen=True)
class ScheduleGrid:
    """The cells over the range of one scheduling variable.

    Attributes
    ----------
    variable : str
        The plant parameter scheduled on (e.g. ``omega``).
    w_index : int
        Its position in the plant's run-time inputs w.
    unit : str
        Its unit (from the plant's parameter table).
    cells : tuple of Cell
        Adjacent, ordered, covering [cells[0].lo, cells[-1].hi].
    hysteresis : float
        Half-width of the switching band around each inner edge [variable units].
    model_tol, peak_max_dB : float
        The acceptance limits the cells were chosen with.
    """
    variable: str
    w_index: int
    unit: str
    cells: Tuple[Cell, ...]
    hysteresis: float
    model_tol: float
    peak_max_dB: float

    @property
    def lo(self) -> float:
        """Bottom of the range."""
        return self.cells[0].lo

    @property
    def hi(self) -> float:
        """Top of the range."""
        return self.cells[-1].hi

    @property
    def edges(self) -> Tuple[float, ...]:
        """The inner edges, between cell i and i + 1."""
        return tuple(c.hi for c in self.cells[:-1])

    def select(self, value: float, current: int) -> Tuple[int, bool]:
        """(cell to run, value rejected): the rule the generated C implements.

        A non-finite value keeps the current cell; a value beyond the range widened by the
        band takes the end cell; both are reported as rejected.  Inside, the cell changes
        only when the value is past an edge by more than the band (hysteresis), so a
        speed that dithers on an edge does not toggle the designs."""
        if not math.isfinite(value):
            return current, True
        bad = value < self.lo - self.hysteresis or value > self.hi + self.hysteresis
        cell = current
        while cell > 0 and value < self.cells[cell].lo - self.hysteresis:
            cell -= 1
        while cell < len(self.cells) - 1 and value > self.cells[cell].hi + self.hysteresis:
            cell += 1
        return cell, bad

    def start_cell(self, value: float) -> int:
        """The cell of ``value`` with no history (nearest; the first for a non-finite one)."""
        if not math.isfinite(value):
            return 0
        for i, c in enumerate(self.cells):
            if value < c.hi:
                return i
        return len(self.cells) - 1

    def to_dict(self) -> dict:
        """For schedule.json."""
        return {"variable": self.variable, "w_index": self.w_index, "unit": self.unit,
                "hysteresis": self.hysteresis, "model_tol": self.model_tol,
                "peak_max_dB": self.peak_max_dB, "cells": [c.to_dict() for c in self.cells]}

    @classmethod
    def from_dict(cls, d: Mapping) -> "ScheduleGrid":
        """Inverse of :meth:`to_dict`."""
        return cls(str(d["variable"]), int(d["w_index"]), str(d["unit"]),
                   tuple(Cell.from_dict(c) for c in d["cells"]), float(d["hysteresis"]),
                   float(d["model_tol"]), float(d["peak_max_dB"]))


def schedule_index(spec, overrides: Mapping[str, object], variable: str) -> int:
    """The index in w that the plant parameter ``variable`` sets (DesignError if none)."""
    try:
        spec.param(variable)
    except KeyError:
        raise DesignError("--schedule", f"{variable!r} is not a parameter of plant "
                                        f"{spec.name!r}; known: "
                                        f"{', '.join(p.name for p in spec.params)}") from None
    plant_over = {k: v for k, v in overrides.items() if k in spec.defaults()}
    a = spec.instantiate({**plant_over, variable: 1.25}).w0
    b = spec.instantiate({**plant_over, variable: 2.5}).w0
    hit = [i for i in range(len(a)) if a[i] == 1.25 and b[i] == 2.5]
    if len(hit) != 1:
        raise DesignError("--schedule", f"parameter {variable!r} of plant {spec.name!r} is not "
                                        "one of its run-time inputs w: a scheduled controller "
                                        "needs a variable measured every period (such as the "
                                        "spin speed); make the plant's w carry it")
    return hit[0]


def model_error(cell_design: DesignRecord, probe_design: DesignRecord) -> float:
    """Relative error of the cell's model at the probe, measured against the speed of the
    cell's controlled loop (module docstring, 1)."""
    S = default_region(cell_design).x
    n = cell_design.model.nx
    K = cell_design.K

    def scaled(M):
        return M / S[:, None] * S[None, :]
    cm, pm = cell_design.model, probe_design.model
    delta = scaled((pm.A - cm.A) - (pm.B - cm.B) @ K)
    ref = scaled(cm.A - cm.B @ K - np.eye(n))
    return float(np.linalg.norm(delta, 2) / np.linalg.norm(ref, 2))


class _Designer:
    """Designs at values of the variable, cached (the grid search revisits them)."""

    def __init__(self, plant, overrides: Mapping[str, object], variable: str):
        self.plant, self.overrides, self.variable = plant, dict(overrides), variable
        self.cache: Dict[object, DesignRecord] = {}

    def __call__(self, value: float) -> DesignRecord:
        key = float(value)
        if key not in self.cache:
            self.cache[key] = build_design(self.plant, {**self.overrides, self.variable: key})
        return self.cache[key]

    def plant_at(self, value: float) -> DesignRecord:
        """A design at ``value`` for its linear model only (the probe's plant): without
        the unbalance states, which need a nonzero speed and do not change the model."""
        if not self.overrides.get("unbalance"):
            return self(value)
        key = ("plant", float(value))
        if key not in self.cache:
            over = {k: v for k, v in self.overrides.items() if k not in ("unbalance", "var_ws")}
            self.cache[key] = build_design(self.plant, {**over, self.variable: float(value)})
        return self.cache[key]


def _probe(designer: _Designer, cell_d: DesignRecord, value: float, f: np.ndarray,
           rot_speed: float) -> Probe:
    pd = designer.plant_at(value)
    if cell_d.sync is not None:    # the unbalance states turn at the measured speed
        cell_d = replace(cell_d, aug=cell_d.augmented_at(rot_speed))
    sys = loop(cell_d, model=pd.model)
    r = spectral_radius(sys)
    peak = float(diag_sensitivity(sys, f).max()) if r < 1.0 else math.inf
    return Probe(float(value), model_error(cell_d, pd), r, peak)


def _check_cell(designer, lo, hi, band, f, full_lo, full_hi) -> Cell:
    at = 0.5 * (lo + hi)
    cell_d = designer(at)
    pts = [max(full_lo, lo - band), 0.5 * (lo + at), at, 0.5 * (at + hi), min(full_hi, hi + band)]
    cell = Cell(lo, hi, at)
    return Cell(lo, hi, at, tuple(_probe(designer, cell_d, v, f, cell.rotation_speed(v))
                                  for v in pts))


def choose_grid(plant, overrides: Mapping[str, object], variable: str, lo: float, hi: float, *,
                model_tol: float = 0.1, peak_max_dB: float = 9.5, hysteresis: float = 0.02,
                max_cells: int = 16) -> Tuple[ScheduleGrid, List[DesignRecord]]:
    """The cells over [lo, hi] (module docstring) and each cell's design.

    ``hysteresis`` is the band as a fraction of the narrowest cell's width.

    Raises
    ------
    DesignError
        A bad range or limit, or no grid of at most ``max_cells`` cells passes (the message
        names the failing speed, what failed, and the remedies).
    """
    spec = plant if isinstance(plant, PlantSpec) else get_plant(plant)
    w_index = schedule_index(spec, overrides, variable)
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise DesignError("--schedule", f"the range of {variable} must be lo < hi, got "
                                        f"{lo:g}:{hi:g}")
    if not 0.0 < model_tol < 1.0:
        raise DesignError("schedule_tol", f"must lie in (0, 1), got {model_tol:g}")
    if not 0.0 <= hysteresis < 0.5:
        raise DesignError("schedule_hysteresis", f"must lie in [0, 0.5), got {hysteresis:g}")
    designer = _Designer(plant, overrides, variable)
    Ts = designer.plant_at(lo).Ts
    f = np.logspace(math.log10(F_MIN_HZ), math.log10(0.475 / Ts), N_FREQ)
    pending, done = [(lo, hi)], []
    while pending:
        a, b = pending.pop(0)
        band = hysteresis * (b - a)
        cell = _check_cell(designer, a, b, band, f, lo, hi)
        if cell.worst_model_error <= model_tol and cell.worst_peak_dB < peak_max_dB:
            done.append(cell)
            continue
        if len(done) + len(pending) + 2 > max_cells:
            raise DesignError("--schedule", _refusal(cell, variable, model_tol, peak_max_dB,
                                                     max_cells))
        m = 0.5 * (a + b)
        pending[:0] = [(a, m), (m, b)]
    done.sort(key=lambda c: c.lo)
    band = hysteresis * min(c.hi - c.lo for c in done)
    # the common band: a cell checked with a wider one is checked again with it
    done = [c if hysteresis * (c.hi - c.lo) == band else
            _check_cell(designer, c.lo, c.hi, band, f, lo, hi) for c in done]
    bad = [c for c in done if not (c.worst_model_error <= model_tol
                                   and c.worst_peak_dB < peak_max_dB)]
    if bad:
        raise DesignError("--schedule", _refusal(bad[0], variable, model_tol, peak_max_dB,
                                                 max_cells))
    unit = spec.param(variable).unit
    grid = ScheduleGrid(variable, w_index, unit, tuple(done), band, float(model_tol),
                        float(peak_max_dB))
    return grid, [designer(c.at) for c in done]


def _refusal(cell: Cell, variable, model_tol, peak_max_dB, max_cells) -> str:
    worst = max(cell.probes, key=lambda p: (p.peak_dB, p.model_error))
    why = (f"unstable (radius {worst.radius:.4f})" if not math.isfinite(worst.peak_dB) else
           f"sensitivity peak {worst.peak_dB:.2f} dB (limit {peak_max_dB:g})")
    return (f"no grid of at most {max_cells} cells passes: the cell [{cell.lo:g}, {cell.hi:g}] "
            f"designed at {variable} = {cell.at:g} is {why} at {worst.value:g}, model error "
            f"{cell.worst_model_error:.3g} (schedule_tol {model_tol:g}); raise schedule_tol "
            "or schedule_peak_dB, or change the design (alpha, N, rho) so that one design "
            "holds a wider band of the variable")


__all__ = ["Cell", "Probe", "ScheduleGrid", "choose_grid", "model_error", "schedule_index"]
