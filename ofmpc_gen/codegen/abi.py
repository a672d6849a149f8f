"""The binary interface of a generated controller, defined once.

Status codes and the QP info struct are written into the generated headers from these
tables, and the ctypes bindings (:mod:`ofmpc_gen.toolchain.binding`) build their
structures and constants from the same tables, so the C and the Python side cannot
disagree.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple

from ..errors import DesignError


@dataclass(frozen=True)
class Code:
    """One status code (or flag) of the generated C.

    Attributes
    ----------
    name : str
        Macro suffix: ``<NAME>_<name>`` (step) or ``<NAME>_QP_<name>`` (QP).
    value : int
        Its value (the step's flags are OR-ed bits).
    meaning : str
        What happened.
    response : str
        What the firmware should do about it (the header says so).
    """

    name: str
    value: int
    meaning: str
    response: str = ""


#: Status of ``<name>_qp_solve`` (one value, not flags).
QP_STATUS: Tuple[Code, ...] = (
    Code("OK", 0, "the returned z meets the optimality tolerances of the certificate"),
    Code("NOT_CONVERGED", 1, "the fixed schedule ended above the tolerances; z is still feasible",
         "use z (it is inside the limits); count the event"),
    Code("BAD_INPUT", 2, "g was not finite; z = 0 (feasible) returned",
         "check the estimator and the measurements"),
)

#: Status of ``<name>_step``: 0, or the OR of these flags.
STEP_FLAGS: Tuple[Code, ...] = (
    Code("OK", 0, "QP solved to tolerance, inputs valid"),
    Code("NOT_CONVERGED", 1, "QP above tolerance after the fixed schedule: u is the fallback, "
                             "the lower-cost of the solver's feasible iterate and the "
                             "unconstrained plan shrunk into the limits; feasible",
         "apply u; a long run of this flag means the state is outside the certified region"),
    Code("BAD_MEASUREMENT", 2, "y missing or not finite: measurement update skipped, the "
                               "estimator predicts", "apply u; after a few periods in a row, "
                                                     "stop (sensor lost)"),
    Code("BAD_REFERENCE", 4, "r not finite or beyond the physical range: the previous valid "
                             "reference is used", "fix the reference source"),
    Code("OUT_OF_RANGE", 8, "some |y_i| beyond the physical range: measurement update skipped, "
                            "the estimator predicts", "apply u; persistent: sensor fault or "
                                                      "touchdown, stop"),
)

#: The scheduler's own step flag (a speed-scheduled folder, :mod:`ofmpc_gen.schedule`),
#: OR-ed with the active cell's :data:`STEP_FLAGS`.
SCHEDULE_FLAGS: Tuple[Code, ...] = (
    Code("BAD_SCHEDULE", 16, "the scheduling variable is not finite (the active cell is kept) "
                             "or outside the scheduled range (the end cell runs)",
         "apply u; check the speed sensor, and keep the machine inside the range"),
)

#: Fields of ``<name>_qp_info`` in order: (name, C type: "int" or "real", meaning).
QP_INFO_FIELDS: Tuple[Tuple[str, str, str], ...] = (
    ("status", "int", "one of the QP status codes"),
    ("iterations", "int", "iterations run (the fixed count)"),
    ("polished", "int", "interior point: polish step (1-based) whose candidate was taken, "
                        "0 none"),
    ("res_prim", "real", "max(G z - h, 0) of the returned z [input units]"),
    ("res_dual", "real", "max |H z + g + G' lam|"),
    ("gap", "real", "lam' (h - G z)"),
    ("err_bound", "real", "bound on |z - z*|_2 from gap and res_dual [input units]"),
)

#: Where a QP method's meaning of an info field differs from :data:`QP_INFO_FIELDS`:
#: method name -> {field: meaning} (the method's header prints its own meaning).
QP_INFO_METHOD_DOCS: Dict[str, Dict[str, str]] = {
    "das": {"polished": "dual active set: iterations that changed the working set (the "
                        "others found it optimal); equal to iterations: the schedule may "
                        "have ended before the working set settled"},
}


def info_fields(method: str) -> Tuple[Tuple[str, str, str], ...]:
    """:data:`QP_INFO_FIELDS` with the meanings of QP method ``method``."""
    docs = QP_INFO_METHOD_DOCS.get(method, {})
    return tuple((n, t, docs.get(n, d)) for n, t, d in QP_INFO_FIELDS)


#: Suffix of the exported symbols per precision (<name>_step_f32 / _f64): a caller compiled
#: for the other precision fails to link instead of corrupting the workspace.
SUFFIX = {"float": "_f32", "double": "_f64"}


def precision_macro(name: str, precision: str) -> str:
    """``<NAME>_USE_FLOAT`` or ``<NAME>_USE_DOUBLE``: the macro that picks the precision of
    controller (or solver, or cell) ``name``, explicit both ways."""
    if precision not in SUFFIX:
        raise DesignError("precision", f"must be 'float' or 'double', got {precision!r}")
    return f"{name.upper()}_USE_{precision.upper()}"


def symbol(name: str, function: str, precision: str) -> str:
    """The exported C symbol of ``<name>_<function>`` in ``precision``."""
    return f"{name}_{function}{SUFFIX[precision]}"


def codes(table: Tuple[Code, ...]) -> Dict[str, int]:
    """{name: value} of a status table."""
    return {c.name: c.value for c in table}


__all__ = ["Code", "QP_INFO_FIELDS", "QP_INFO_METHOD_DOCS", "QP_STATUS", "SCHEDULE_FLAGS",
           "STEP_FLAGS", "SUFFIX",
           "codes", "info_fields", "precision_macro", "symbol"]
