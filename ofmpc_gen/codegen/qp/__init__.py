"""QP methods of the generated controller, behind one interface.

A method (:class:`QpMethod`) turns the constant QP data (:class:`QpSolverSpec`) and a
:class:`Schedule` (its run-time counts, per precision) into the solver's C files: a thin
generated ``<name>_qp.c`` / ``<name>_qp.h`` with the problem's data and kernels, and its
static algorithm copied verbatim.  Its certification hook lives in :mod:`ofmpc_gen.certify`
(it needs the compiler: :mod:`~ofmpc_gen.certify.schedules` for the interior point,
:mod:`~ofmpc_gen.certify.das_schedule` for the dual active set), keyed by
:attr:`QpMethod.name` in :func:`ofmpc_gen.certify.jobs.certify_counts`; its cost
model (:meth:`QpMethod.cost`) lets the toolchain pick the cheapest method that certifies.  Every method exports a C entry point ``<name>_qp_<method>_solve`` named by
:meth:`QpMethod.entry` with the same signature, the same status codes and info struct
(:mod:`ofmpc_gen.codegen.abi`).
"""
from __future__ import annotations

import hashlib
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Dict, Mapping, Optional, Tuple

from ...errors import DesignError
from .spec import QpSolverSpec, spec_from_record

#: Precisions every generated controller is built and certified in.
PRECISIONS = ("double", "float")


@dataclass(frozen=True)
class Schedule:
    """The run-time counts of a QP method, per precision.

    Attributes
    ----------
    method : str
        :attr:`QpMethod.name` of the method they belong to.
    double, float : mapping
        Count name -> value, e.g. ``{"iterations": 4, "polish_steps": 7}``.
    """

    method: str
    double: Mapping[str, int]
    float: Mapping[str, int]

    def of(self, precision: str) -> Mapping[str, int]:
        """The counts of ``precision`` ("double" or "float")."""
        if precision not in PRECISIONS:
            raise DesignError("precision", f"must be 'double' or 'float', got {precision!r}")
        return self.double if precision == "double" else self.float


class QpMethod(ABC):
    """A fixed-work QP algorithm the generator can emit.

    Subclasses set :attr:`name` (a short word, used in certificate.json), :attr:`title`
    (one line for headers and docs) and :attr:`counts` (the names of its schedule's
    counts, each a ``-D<NAME>_QP_<COUNT>`` macro of the generated header).
    """

    name: str = ""
    title: str = ""
    counts: Tuple[str, ...] = ()

    def check(self, spec: QpSolverSpec) -> None:
        """Raise DesignError when the method cannot solve this QP (default: it can)."""

    @abstractmethod
    def render(self, spec: QpSolverSpec, schedule: Optional[Schedule], *,
               digest: str = "") -> Dict[str, str]:
        """The solver's files {name: text}; ``schedule`` None renders placeholders."""

    @abstractmethod
    def files(self, name: str) -> Tuple[str, ...]:
        """Names of the files :meth:`render` writes for controller ``name``."""

    @abstractmethod
    def default_schedule(self) -> Schedule:
        """A schedule to render before a certificate exists (tests, tunable builds)."""

    @abstractmethod
    def cost(self, spec: QpSolverSpec, counts: Mapping[str, int]) -> float:
        """Estimated work of one solve with ``counts``, in a unit every method shares
        (Cortex-M4F instructions of a float solve, :mod:`.cost`): the generator picks
        the certified method of least cost."""

    def entry(self, name: str) -> str:
        """The exported solve function: ``<name>_qp_<method>_solve``."""
        return f"{name}_qp_{self.name}_solve"

    def tunable_macro(self, name: str) -> str:
        """The macro that turns the counts into run-time variables (certification builds)."""
        return f"{name.upper()}_QP_TUNABLE"

    def count_variable(self, name: str, count: str) -> str:
        """The variable of count ``count`` in a tunable build."""
        return f"{name}_qp_tune_{count}"

    def digest(self, spec: QpSolverSpec) -> str:
        """SHA-256 of the solver rendered without its counts: every constant, kernel,
        template and static source that a certificate covers, and nothing else."""
        h = hashlib.sha256(self.name.encode())
        for fname, text in sorted(self.render(spec, None).items()):
            h.update(fname.encode())
            h.update(text.encode())
        return h.hexdigest()


def methods() -> Dict[str, QpMethod]:
    """Every method by name."""
    from .das import DasMethod
    from .ipm import IpmMethod
    return {m.name: m for m in (IpmMethod(), DasMethod())}


def get_method(name: str) -> QpMethod:
    """The method called ``name``."""
    known = methods()
    if name not in known:
        raise DesignError("qp_method", f"unknown QP method {name!r}; known: {', '.join(known)}")
    return known[name]


__all__ = ["PRECISIONS", "QpMethod", "QpSolverSpec", "Schedule", "get_method", "methods",
           "spec_from_record"]
