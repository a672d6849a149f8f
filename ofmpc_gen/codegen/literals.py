"""Numbers, arrays and constant products printed into C: round-trip exact literals, never a
silent substitute, and the one emitter of every matrix that becomes C.

Constant matrix-vector products are straight-line C with the structural zeros skipped.

The controller's constant maps (the augmented model, the estimator gains, the target map,
F' and H) are known at generation time, most of them sparse, so each product is emitted
as one statement per output entry with the nonzero coefficients as literals (CVXGEN's
idea): no index arithmetic, no loads of zeros, and the compiler free to keep the vector in
registers.  Each row is summed left to right in the column order of its terms, the order
of a dense loop: skipping a zero term changes no rounding.

Coefficients that are rounding noise of the design's linear algebra (``1.2e-26`` where
symmetry makes an entry zero) are structural zeros too: an entry at most :data:`NOISE`
times the largest of its matrix is dropped, a multiply-add less per step.  (A term so
dropped matters only where its operand's unit is 1e14 times smaller than the others'.)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Iterable, List, Sequence, Tuple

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


#: (matrix, name of the input vector in C) of one term block of a product.
Block = Tuple[np.ndarray, str]
#: A coefficient at most this times its matrix's largest is a structural zero.
NOISE = 1e-14


def significant(m: np.ndarray) -> np.ndarray:
    """``m`` with its rounding-noise entries (:data:`NOISE`) set to exact zeros."""
    m = np.asarray(m, float)
    a = np.abs(m)
    if a.size == 0:
        return m.copy()
    return np.where(a > NOISE * a.max(), m, 0.0)


def row_expression(blocks: Sequence[Block], i: int, start: str = "") -> str:
    """The sum of the nonzero terms of row ``i`` of every block, after ``start`` (the
    blocks as given: :func:`product_body` drops their noise first)."""
    return signed_sum([(float(m[i, j]), f"{vec}[{j}]") for m, vec in blocks
                       for j in np.nonzero(m[i])[0]], start)


def product_body(out: str, blocks: Sequence[Block], *,
                 accumulate: bool = False) -> List[Dict[str, str]]:
    """Statements ``out[i] = sum_b M_b[i, :] v_b`` (``accumulate``: ``out[i] = out[i] +
    ...``, rows without a term left out) as ``{"at", "op", "expr"}`` for the templates'
    ``body`` macro (``templates/kernel_macros.j2``)."""
    rows = blocks[0][0].shape[0]
    blocks = [(significant(m), vec) for m, vec in blocks]
    out_stmts = []
    for i in range(rows):
        start = f"{out}[{i}]" if accumulate else ""
        expr = row_expression(blocks, i, start)
        if accumulate and expr == f"{out}[{i}]":
            continue
        out_stmts.append({"at": f"{out}[{i}]", "op": "=", "expr": expr or "LIT(0)"})
    return out_stmts


def nonzeros(*matrices: np.ndarray) -> int:
    """Number of nonzero coefficients (multiply-adds of the products)."""
    return int(sum(np.count_nonzero(significant(m)) for m in matrices))


__all__ = ["CArray", "NOISE", "c_array", "c_literal", "literals", "nonzeros", "product_body",
           "row_expression", "significant", "signed_sum"]
