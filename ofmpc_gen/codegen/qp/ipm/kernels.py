"""Straight-line kernels of the generated QP solver (CVXGEN style), as template data.

The Newton matrix of every interior-point iteration and polish step is
``K = H + G' W G`` with a constant dense ``H`` and a block-diagonal ``G' W G``
whose block k depends only on the row weights of move k.  Its sparsity pattern
and every constant are known at generation time, so this module writes the
factorisation, the two triangular solves and the products with G and G' as
unrolled statements: no index arrays, no loop overhead, constants as literals,
and the compiler free to keep the iterate in registers.

Storage: L is the packed lower triangle by rows, entry (i, j) at ``i (i + 1) / 2 + j``.
Every kernel is a list of statements (:func:`_stmt`: the target, its operator and the
right-hand side; a pivot of the factorisation; an entry scaled by ``kinv``), which
``templates/qp_ipm_kernels.c.j2`` writes out.  All arithmetic on the constants is done
here, in double precision, and printed round-trip exact
(:func:`ofmpc_gen.codegen.literals.c_literal`).
"""
from __future__ import annotations

import re
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ...literals import c_literal, signed_sum

Stmt = Dict[str, object]


def packed(i: int, j: int) -> int:
    """Index of L[i][j] (i >= j) in the packed lower-triangular array."""
    return i * (i + 1) // 2 + j


def factor_work(nv: int) -> int:
    """Multiply-adds of the unrolled Cholesky of an nv x nv matrix (sum_j j (nv - j))."""
    return sum(j * (nv - j) for j in range(nv))


def _stmt(at: str, expr: str, op: str = "=", scale: Optional[int] = None,
          pivot: int = 0) -> Stmt:
    """One statement ``at op expr`` (``scale`` j: ``at = (expr) * kinv[j]``; ``pivot``
    i + 1: the guarded pivot of column i, ``d = expr``, ``at = sqrt(d)``)."""
    return {"at": at, "expr": expr, "op": op, "scale": scale, "pivot": pivot}


def _kernel(params: Sequence[str], stmts: List[Stmt]) -> Dict[str, object]:
    """A kernel's statements and its parameters they never name (``(void)p;``: size-1
    kernels compile warning-free under -Wextra)."""
    text = "\n".join(f"{s['at']} {s['expr']}" for s in stmts)
    if any(s["pivot"] or s["scale"] is not None for s in stmts):
        text += " kinv"
    return {"unused": [p for p in params if not re.search(rf"\b{p}\b", text)],
            "stmts": stmts}


def _lit(x: float) -> str:
    return f"LIT({c_literal(x)})"


def _sum(terms: List[Tuple[float, str]]) -> str:
    """'a + b - LIT(c) * d': the signed sum of (coefficient, operand) pairs, terms non-empty."""
    return signed_sum(terms)


def _cholesky(n: int, at: Callable[[int, int], str],
              start: Callable[[int, int], str]) -> List[Stmt]:
    """Unrolled in-place Cholesky: entry (i, j) is ``at(i, j)``, its value before the
    factorisation ``start(i, j)``; kinv = 1/diag. Needs ``real_t d`` in scope. A pivot not
    above ``PIVMIN`` (also NaN) becomes ``PIVMIN``, so the factor is always finite."""
    out: List[Stmt] = []
    for i in range(n):
        for j in range(i + 1):
            expr = start(i, j) + "".join(f" - {at(i, m)} * {at(j, m)}" for m in range(j))
            out.append(_stmt(at(i, j), expr, scale=j) if j < i else
                       _stmt(at(i, i), expr, pivot=i + 1))
    return out


def _trsv(n: int, at: Callable[[int, int], str], transposed: bool) -> List[Stmt]:
    """x = L^-1 x (forward) or L^-T x (backward) in place, L lower with 1/diag = kinv."""
    if not transposed:
        return [_stmt(f"x[{i}]", f"x[{i}]" + "".join(f" - {at(i, m)} * x[{m}]"
                                                     for m in range(i)), scale=i)
                for i in range(n)]
    return [_stmt(f"x[{i}]", f"x[{i}]" + "".join(f" - {at(m, i)} * x[{m}]"
                                                 for m in range(i + 1, n)), scale=i)
            for i in reversed(range(n))]


def block_terms(Ku: np.ndarray) -> Dict[Tuple[int, int], List[Tuple[float, int]]]:
    """Block Ku' diag(wc) Ku of one move: (p, q), p >= q -> [(Ku_jp Ku_jq, coil j)]."""
    n_coil, nu = Ku.shape
    out: Dict[Tuple[int, int], List[Tuple[float, int]]] = {}
    for p in range(nu):
        for q in range(p + 1):
            t = [(float(Ku[j, p] * Ku[j, q]), j) for j in range(n_coil)
                 if Ku[j, p] * Ku[j, q] != 0.0]
            if t:
                out[(p, q)] = t
    return out


def factor_kernel(H: np.ndarray, Ku: np.ndarray, M: int) -> Dict[str, object]:
    """``factor_unrolled``: L L' = H + G' W G, kinv = 1 / diag(L).

    Its statements read ``wc`` (the per-coil weight sums of every move, ``wc[k*NCOIL+j]``)
    and write ``L`` and ``kinv`` through a ``real_t d``.  A pivot not above ``PIVMIN``
    (also NaN) is replaced by ``PIVMIN``, so the factor is always finite.
    """
    n_coil, nu = Ku.shape
    blocks = block_terms(Ku)

    def start(i: int, j: int) -> str:
        if i // nu != j // nu:
            return _lit(H[i, j])
        k = i // nu               # inside a diagonal block: + Ku' diag(wc) Ku of move k
        return signed_sum([(c, f"wc[{k * n_coil + cj}]")
                           for c, cj in blocks.get((i % nu, j % nu), [])], _lit(H[i, j]))

    return _kernel(["wc"], _cholesky(nu * M, lambda i, j: f"L[{packed(i, j)}]", start))


def solve_kernel(nv: int) -> Dict[str, object]:
    """``solve_unrolled``: x = (L L')^-1 x in place (forward, then backward)."""
    at = lambda i, j: f"L[{packed(i, j)}]"  # noqa: E731
    return _kernel(["L"], _trsv(nv, at, False) + _trsv(nv, at, True))


def gmul_kernel(Ku: np.ndarray, has_lower: bool) -> Dict[str, object]:
    """The per-move loop of ``g_mul``: o[] = [Ku; -Ku] zk[] (o = gz + k*NROWM)."""
    n_coil, nu = Ku.shape
    stmts = [_stmt(f"o[{j}]", _sum([(float(Ku[j, p]), f"zk[{p}]") for p in range(nu)
                                     if Ku[j, p] != 0.0])) for j in range(n_coil)]
    if has_lower:
        stmts += [_stmt(f"o[{n_coil + j}]", f"-o[{j}]") for j in range(n_coil)]
    return _kernel([], stmts)


def gtmul_kernel(Ku: np.ndarray, has_lower: bool) -> Dict[str, object]:
    """The per-move loop of ``gt_mul``: o[] = [Ku; -Ku]' vk[] (o = out + k*NU), through
    the row differences ``dc[NCOIL]``."""
    n_coil, nu = Ku.shape
    stmts = [_stmt(f"dc[{j}]", f"vk[{j}] - vk[{n_coil + j}]" if has_lower else f"vk[{j}]")
             for j in range(n_coil)]
    for p in range(nu):
        terms = [(float(Ku[j, p]), f"dc[{j}]") for j in range(n_coil) if Ku[j, p] != 0.0]
        stmts.append(_stmt(f"o[{p}]", _sum(terms) if terms else "LIT(0)"))
    return _kernel([], stmts)


def kernel_context(H: np.ndarray, Ku: np.ndarray, M: int, has_lower: bool) -> Dict[str, object]:
    """Render-context entries of the kernels (``templates/qp_ipm.c.j2`` writes them
    with the macros of ``templates/qp_ipm_kernels.c.j2``)."""
    return {"factor": factor_kernel(H, Ku, M), "solve": solve_kernel(H.shape[0]),
            "gmul": gmul_kernel(Ku, has_lower), "gtmul": gtmul_kernel(Ku, has_lower),
            "blocks": block_kernels(Ku, H.shape[0])}


# ----------------------------------------------------------------------------- block kernels
def block_kernels(Ku: np.ndarray, nv: int) -> Dict[str, Dict[str, object]]:
    """Fixed-size kernels on NU x NU blocks of a row-major NV x NV matrix (stride nv).

    Used by the blocked factorisation (``UNROLL`` 0): the loops run over moves, every
    block operation is straight-line code, so the flash grows with NU^3, not NV^3.
    """
    n_coil, b = Ku.shape
    at = lambda a, p, q: f"{a}[{p * nv + q}]"  # noqa: E731
    dot = lambda x, y, p, q: " + ".join(f"{at(x, p, m)} * {at(y, q, m)}"  # noqa: E731
                                        for m in range(b))
    tri = [(p, q) for p in range(b) for q in range(p + 1)]
    sq = [(p, q) for p in range(b) for q in range(b)]
    return {
        # C (diagonal block, lower) += Ku' diag(wc) Ku
        "addw": _kernel(["C", "wc"], [
            _stmt(at("C", p, q), signed_sum([(c, f"wc[{j}]") for c, j in terms], at("C", p, q)))
            for (p, q), terms in block_terms(Ku).items()]),
        # C (lower) -= A A' ; C -= A B'
        "syrk": _kernel(["C", "A"], [_stmt(at("C", p, q), dot("A", "A", p, q), "-=")
                                     for p, q in tri]),
        "gemm": _kernel(["C", "A", "B"], [_stmt(at("C", p, q), dot("A", "B", p, q), "-=")
                                          for p, q in sq]),
        # in-place Cholesky of the lower of C, kinv = 1/diag
        "potrf": _kernel(["C", "kinv"], _cholesky(b, lambda i, j: at("C", i, j),
                                                  lambda i, j: at("C", i, j))),
        # C = C D^-T (D lower, 1/diag(D) = kinv)
        "trsm": _kernel(["C", "D", "kinv"], [
            _stmt(at("C", p, q), at("C", p, q) + "".join(
                f" - {at('C', p, m)} * {at('D', q, m)}" for m in range(q)), scale=q)
            for p, q in sq]),
        # x -= A y ; x -= A' y
        "gemv": _kernel(["x", "A", "y"], [_stmt(f"x[{p}]", " + ".join(
            f"{at('A', p, m)} * y[{m}]" for m in range(b)), "-=") for p in range(b)]),
        "gemv_t": _kernel(["x", "A", "y"], [_stmt(f"x[{p}]", " + ".join(
            f"{at('A', m, p)} * y[{m}]" for m in range(b)), "-=") for p in range(b)]),
        # x = D^-1 x ; x = D^-T x
        "trsv": _kernel(["D", "kinv", "x"], _trsv(b, lambda i, j: at("D", i, j), False)),
        "trsv_t": _kernel(["D", "kinv", "x"], _trsv(b, lambda i, j: at("D", i, j), True)),
    }


__all__ = ["block_kernels", "block_terms", "factor_kernel", "factor_work", "gmul_kernel",
           "gtmul_kernel", "kernel_context", "packed", "solve_kernel"]
