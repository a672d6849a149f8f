"""The scheduled controller in Python: the statement the generated scheduler is checked against.

One :class:`~ofmpc_gen.design.reference.ReferenceController` per cell.  Each period:

1. the cell is chosen from the measured scheduling variable by
   :meth:`ScheduleGrid.select <ofmpc_gen.design.speed_grid.ScheduleGrid.select>` (hysteresis
   band around the inner edges; a non-finite value keeps the cell, a value beyond the
   range takes the end cell; both set the C's BAD_SCHEDULE flag, here ``schedule_fault``); before the first period no cell is
   active and the first value picks one (:meth:`~ofmpc_gen.design.speed_grid.ScheduleGrid.start_cell`);
2. at a switch the new cell starts from the old one's estimate, previous input, last
   valid reference and derivative-filter state (every cell has the same coordinates and
   operating point: :func:`check_cells`), so the switch is bumpless in the estimate;
3. with unbalance rejection the active cell's rotating states turn at the measured value
   (``set_speed``, never slower than half the cell's design speed:
   :meth:`~ofmpc_gen.design.speed_grid.Cell.rotation_speed`; a non-finite value keeps the last
   rotation);
4. the active cell runs its period as an unscheduled controller would.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import List, Mapping, Optional, Sequence, Tuple

import numpy as np

from .record import DesignRecord
from .reference import ReferenceController
from ..errors import DesignError
from .plants import get_plant
from .speed_grid import ScheduleGrid

#: The scheduled folder's description (settings, grid, cells) beside the cell folders.
SCHEDULE_JSON = "schedule.json"


@dataclass(frozen=True)
class ScheduleSettings:
    """What a scheduled folder is generated from (schedule.json ``settings``).

    Attributes
    ----------
    plant : str
        The plant (registry name or path).
    overrides : dict
        ``--set`` values (design options and plant parameters), ``name`` included.
    variable : str
        The scheduled plant parameter.
    lo, hi : float
        Its range.
    model_tol, peak_max_dB, hysteresis : float
        The grid's acceptance limits (:func:`~ofmpc_gen.design.speed_grid.choose_grid`).
    default_float : bool
        Float is the headers' default precision (``generate --float``), every cell's too.
    """
    plant: str
    overrides: Mapping[str, object]
    variable: str
    lo: float
    hi: float
    model_tol: float = 0.1
    peak_max_dB: float = 9.5
    hysteresis: float = 0.02
    default_float: bool = False

    def __post_init__(self):
        if self.overrides.get("precision", "both") != "both":
            raise DesignError("precision", "a speed-scheduled controller is certified in both "
                                           "precisions; drop precision=double or --schedule")
        if self.overrides.get("formulation", "ofmpc") != "ofmpc":
            raise DesignError("formulation", "a speed-scheduled controller is generated for "
                                             "the OF-MPC (the delta-u form's cells hand over "
                                             "u_prev, but none certified in float to verify "
                                             "it: amb_flywheel's cell 1 does not); use "
                                             "formulation=ofmpc, or one delta-u design "
                                             "without --schedule")

    @property
    def name(self) -> str:
        """The scheduled controller's name (the C prefix of the scheduler)."""
        return str(self.overrides.get("name") or get_plant(self.plant).name)

    def cell_name(self, i: int) -> str:
        """Name (and folder) of cell ``i``."""
        return f"{self.name}_s{i}"

    def to_dict(self) -> dict:
        """For schedule.json."""
        return {"plant": self.plant, "overrides": dict(self.overrides),
                "variable": self.variable, "lo": self.lo, "hi": self.hi,
                "model_tol": self.model_tol, "peak_max_dB": self.peak_max_dB,
                "hysteresis": self.hysteresis, "default_float": self.default_float}

    @classmethod
    def from_dict(cls, d: Mapping) -> "ScheduleSettings":
        """Inverse of :meth:`to_dict`."""
        return cls(str(d["plant"]), dict(d["overrides"]), str(d["variable"]), float(d["lo"]),
                   float(d["hi"]), float(d["model_tol"]), float(d["peak_max_dB"]),
                   float(d["hysteresis"]), bool(d.get("default_float", False)))


def load_schedule(folder: str) -> Tuple[ScheduleSettings, ScheduleGrid, dict]:
    """(settings, grid, raw data) of a scheduled folder's schedule.json."""
    path = os.path.join(folder, SCHEDULE_JSON)
    if not os.path.isfile(path):
        raise DesignError("DIR", f"{folder!r} has no {SCHEDULE_JSON}; generate it with "
                                 "--schedule first")
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    return (ScheduleSettings.from_dict(data["settings"]), ScheduleGrid.from_dict(data["grid"]),
            data)


#: What a cell hands to the next one at a switch (attributes of ReferenceController).
HANDOVER = ("xa", "u_prev", "r_prev", "y_prev", "v_filt")


def check_cells(designs: Sequence[DesignRecord]) -> None:
    """Refuse cells that cannot hand their state over: every cell must have the same
    sizes, coordinates, operating point and options apart from the scheduled parameter."""
    first = designs[0]
    keys = ("x0", "u0", "y0")
    for d in designs[1:]:
        same = (d.model.nx == first.model.nx and d.model.nu == first.model.nu
                and d.aug.Aaug.shape == first.aug.Aaug.shape and d.M == first.M
                and d.options.estimation.observer == first.options.estimation.observer
                and d.options.estimation.estimator == first.options.estimation.estimator)
        if not same:
            raise DesignError("--schedule", "the cells' designs differ in size or options; a "
                                            "scheduled controller needs one structure")
        for k in keys:
            if not np.array_equal(getattr(d.info, k), getattr(first.info, k)):
                raise DesignError("--schedule", f"the operating point ({k}) moves with the "
                                                "scheduled variable: the cells could not hand "
                                                "their estimates over; schedule on a variable "
                                                "that leaves the operating point in place")
        Ta, Tb = first.info.state_transform, d.info.state_transform
        if (Ta is None) != (Tb is None) or (Ta is not None and not np.array_equal(Ta, Tb)):
            raise DesignError("--schedule", "the design coordinates change with the scheduled "
                                            "variable; a scheduled controller needs one set")


class ScheduledReference:
    """The scheduled controller (module docstring) behind the simulator's interface:
    ``step(y, r, w)`` with w the plant's run-time inputs (the scheduled variable at
    ``grid.w_index``)."""

    #: The simulator passes w to ``step`` (:func:`ofmpc_gen.sim.simulate.simulate`).
    takes_schedule = True

    def __init__(self, grid: ScheduleGrid, designs: Sequence[DesignRecord]):
        if len(designs) != len(grid.cells):
            raise DesignError("--schedule", f"{len(grid.cells)} cells but {len(designs)} designs")
        check_cells(designs)
        self.grid = grid
        self.cells: List[ReferenceController] = [ReferenceController(d) for d in designs]
        self.reset()

    def reset(self) -> None:
        """No active cell, every cell at the operating point."""
        for c in self.cells:
            c.reset()
        self.active: Optional[int] = None
        self.schedule_fault = False
        self.switches = 0

    @property
    def fault(self) -> str:
        """The active cell's measurement fault ('' none), as the simulator reads it."""
        return "" if self.active is None else getattr(self.cells[self.active], "fault", "")

    def _switch(self, to: int) -> None:
        # reset() then the hand-over: the C copies only the hand-over (its other fields are
        # written by the step before they are read), the same arithmetic
        old, new = self.cells[self.active], self.cells[to]
        new.reset()
        for k in HANDOVER:
            v = getattr(old, k)
            setattr(new, k, None if v is None else np.array(v, float, copy=True))
        self.active = to
        self.switches += 1

    def select(self, value: float) -> int:
        """Choose (and switch to) the cell of ``value``; returns it."""
        if self.active is None:
            self.active = self.grid.start_cell(value)
            self.schedule_fault = not np.isfinite(value) or \
                self.grid.select(value, self.active)[1]
            return self.active
        cell, self.schedule_fault = self.grid.select(value, self.active)
        if cell != self.active:
            self._switch(cell)
        return cell

    def step(self, y, r=None, w=None):
        """One period: measured outputs y, references r, plant run-time inputs w."""
        if w is None:
            raise DesignError("w", "a scheduled controller needs the scheduling variable "
                                   "every period")
        value = float(np.asarray(w, float).reshape(-1)[self.grid.w_index])
        k = self.select(value)
        # unbalance states (if any) turn at the measured speed, floored per cell
        self.cells[k].set_speed(self.grid.cells[k].rotation_speed(value))
        return self.cells[k].step(y, r)


__all__ = ["HANDOVER", "SCHEDULE_JSON", "ScheduleSettings", "ScheduledReference", "check_cells",
           "load_schedule"]
