"""The scheduled controller in Python: the statement the generated scheduler is checked against.

One :class:`~ofmpc_gen.design.reference.ReferenceController` per cell.  Each period:

1. the cell is chosen from the measured scheduling variable by
   :meth:`ScheduleGrid.select <ofmpc_gen.schedule.grid.ScheduleGrid.select>` (hysteresis
   band around the inner edges; a non-finite value keeps the cell, a value beyond the
   range takes the end cell; both set BAD_SCHEDULE); before the first period no cell is
   active and the first value picks one (:meth:`~ofmpc_gen.schedule.grid.ScheduleGrid.start_cell`);
2. at a switch the new cell starts from the old one's estimate, previous input, last
   valid reference and derivative-filter state (every cell has the same coordinates and
   operating point: :func:`check_cells`), so the switch is bumpless in the estimate;
3. the active cell runs its period as an unscheduled controller would.
"""
from __future__ import annotations

from typing import List, Optional, Sequence

import numpy as np

from ..codegen.abi import SCHEDULE_FLAGS
from ..design.record import DesignRecord
from ..design.reference import ReferenceController
from ..errors import DesignError
from .grid import ScheduleGrid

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
                and d.options.observer == first.options.observer
                and d.options.estimator == first.options.estimator)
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
        return self.cells[self.select(value)].step(y, r)


__all__ = ["HANDOVER", "SCHEDULE_FLAGS", "ScheduledReference", "check_cells"]
