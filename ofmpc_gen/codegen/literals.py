"""Numbers and arrays printed into C: round-trip exact literals, never a silent substitute."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, List, Tuple

import numpy as np

from ..errors import DesignError


def c_literal(x: float) -> str:
    """Round-trip exact C literal of a finite double (Python's repr is the shortest such).

    Raises
    ------
    DesignError
        For NaN or an infinity (nothing is replaced silently).
    """
    x = float(x)
    if not np.isfinite(x):
        raise DesignError("constant", f"cannot print non-finite value {x!r} into C")
    s = repr(x)
    if "e" not in s and "." not in s:
        s += ".0"
    return s


def signed_sum(terms: Iterable[Tuple[float, str]], start: str = "") -> str:
    """The C of ``start`` followed by the signed sum of ``c * a`` for each (coefficient,
    operand) pair: ``a``, ``-a`` and ``LIT(c) * a`` first, then `` + a``, `` - a``,
    `` - LIT(|c|) * a`` and `` + LIT(c) * a`` (an empty string for no term and no start).
    The one emitter of every constant linear combination the generator writes (the
    controller's products, the das and interior-point kernels); terms are summed left to
    right in the order given, so dropping a zero term changes no rounding."""
    out = start
    for c, a in terms:
        c = float(c)
        if not out:
            out = a if c == 1.0 else f"-{a}" if c == -1.0 else f"LIT({c_literal(c)}) * {a}"
        elif c == 1.0:
            out += f" + {a}"
        elif c == -1.0:
            out += f" - {a}"
        elif c < 0.0:
            out += f" - LIT({c_literal(-c)}) * {a}"
        else:
            out += f" + LIT({c_literal(c)}) * {a}"
    return out


def literals(values) -> List[str]:
    """:func:`c_literal` of every entry of ``values`` (flattened, row-major)."""
    return [c_literal(v) for v in np.asarray(values, float).reshape(-1)]


@dataclass(frozen=True)
class CArray:
    """A constant matrix printed for C: name, documentation, shape and literal rows."""

    name: str
    doc: str
    rows: int
    cols: int
    lines: List[List[str]]

    @property
    def size(self) -> int:
        """Number of entries (rows x cols)."""
        return self.rows * self.cols


def c_array(name: str, doc: str, m) -> CArray:
    """A :class:`CArray` of ``m`` (a vector becomes one row); refuses non-finite entries."""
    m = np.atleast_2d(np.asarray(m, dtype=float))
    if not np.all(np.isfinite(m)):
        raise DesignError(name, "is not finite; the design cannot be generated")
    return CArray(name=name, doc=doc, rows=m.shape[0], cols=m.shape[1],
                  lines=[[c_literal(v) for v in row] for row in m])


__all__ = ["CArray", "c_array", "c_literal", "literals", "signed_sum"]
