"""What a cross or host build of a generated folder needs, for either kind of folder.

An ordinary folder (MPC or PID read-off) is one controller: its manifest's library
sources, one ``-D<NAME>_USE_<PRECISION>``, ``<name>_step(ws, y, r, u)`` and
``<name>_qp_solve(ws, g, z)``.  A speed-scheduled folder (``schedule.json``,
:mod:`ofmpc_gen.toolchain.scheduled`) is the scheduler and every cell in one library:
the scheduler's source and each cell's, the precision macro of each, and one measured
function, ``<name>_step(ws, y, r, omega, u)``, whose input row is ``[y; omega]`` (omega,
the last entry, is passed by value in the FPU's first argument register).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import List

from ..codegen.abi import precision_macro
from ..codegen.manifest import folder_kind
from ..design.record import load_record
from ..design.scheduled import load_schedule
from ..errors import DesignError
from .build import controller_name, library_sources
from .scheduled import library_sources as scheduled_sources, precision_defines


@dataclass(frozen=True)
class CallShape:
    """Sizes of one measured function of a folder.

    Attributes
    ----------
    nin, nout : int
        Length of one input row and of the output vector.
    fp_arg : bool
        The last input entry is a scalar real argument (the scheduled step's omega),
        not part of the vector the function reads.
    """

    nin: int
    nout: int
    fp_arg: bool = False


def is_scheduled(folder: str) -> bool:
    """Whether ``folder`` is a speed-scheduled folder (it has a schedule.json)."""
    return folder_kind(folder) == "scheduled"


def folder_name(folder: str) -> str:
    """The C name of the folder's entry points: the controller's, or the scheduler's."""
    if is_scheduled(folder):
        return load_schedule(folder)[0].name
    return controller_name(folder)


def folder_sources(folder: str) -> List[str]:
    """Every library translation unit of one build (the scheduler's, then each cell's)."""
    if is_scheduled(folder):
        return scheduled_sources(folder)
    return library_sources(folder)


def folder_defines(folder: str, precision: str) -> List[str]:
    """The ``-D`` flags of one precision: the controller's macro, or every cell's and the
    scheduler's."""
    if is_scheduled(folder):
        return [f"-D{d}" for d in precision_defines(folder, precision)]
    return [f"-D{precision_macro(folder_name(folder), precision)}"]


def first_record(folder: str):
    """The design record of the folder, or of a scheduled folder's first cell (all cells
    share sizes, Ts and operating point)."""
    if is_scheduled(folder):
        cells = load_schedule(folder)[2]["cells"]
        return load_record(os.path.join(folder, cells[0]["name"]))
    return load_record(folder)


def call_shape(folder: str, function: str) -> CallShape:
    """Input and output lengths of ``<name>_<function>`` of the folder.

    Parameters
    ----------
    folder : str
        Generated folder.
    function : {"step", "qp_solve"}
        ``step``: y[NY] in (a scheduled folder: [y; omega]), u[NU] out; ``qp_solve``:
        g[NV] in, z[NV] out (not for a scheduled folder: each cell has its own).

    Returns
    -------
    CallShape
    """
    rec = first_record(folder)
    if function == "step":
        if is_scheduled(folder):
            return CallShape(rec.model.ny + 1, rec.model.nu, True)
        return CallShape(rec.model.ny, rec.model.nu)
    if function == "qp_solve":
        if is_scheduled(folder):
            raise DesignError("function", "a scheduled folder has no qp_solve of its own: "
                                          "measure a cell folder (DIR/<cell>)")
        return CallShape(rec.qp.nv, rec.qp.nv)
    raise DesignError("function", f"must be 'step' or 'qp_solve', got {function!r}")


__all__ = ["CallShape", "call_shape", "first_record", "folder_defines", "folder_name",
           "folder_sources", "is_scheduled"]
