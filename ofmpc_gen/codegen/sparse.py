"""Constant matrix-vector products as straight-line C with the structural zeros skipped.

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

from typing import Dict, List, Sequence, Tuple

import numpy as np

from .literals import signed_sum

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


__all__ = ["NOISE", "nonzeros", "product_body", "row_expression", "significant"]
