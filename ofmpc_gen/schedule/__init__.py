"""Speed-scheduled OF-MPC (docs/scheduling.md): a design per cell of a scheduling variable.

- :mod:`ofmpc_gen.design.speed_grid`: the cells, chosen from the data (model error and
  closed loop per cell) -- a design-stage module, re-exported here;
- :mod:`ofmpc_gen.design.scheduled`: the Python statement of the scheduled controller
  (cell selection with hysteresis, the estimate handed over at a switch), what the
  generated C is checked against;
- :mod:`.generate`: the scheduled folder (one certified controller per cell and the
  scheduler ``<name>.c``);
- :mod:`.verify`: its build and its run-up verification.
"""
from ..design.speed_grid import Cell, Probe, ScheduleGrid, choose_grid, model_error, schedule_index

__all__ = ["Cell", "Probe", "ScheduleGrid", "choose_grid", "model_error", "schedule_index"]
