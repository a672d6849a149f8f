"""Straight-line C kernels of the generated QP solver (CVXGEN style).

The Newton matrix of every interior-point iteration and polish step is
``K = H + G' W G`` with a constant dense ``H`` and a block-diagonal ``G' W G``
whose block k depends only on the row weights of move k.  Its sparsity pattern
and every constant are known at generation time, so this module writes the
factorisation, the two triangular solves and the products with G and G' as
unrolled C statements: no index arrays, no loop overhead, constants as literals,
and the compiler free to keep the iterate in registers.

Storage: L is the packed lower triangle by rows, entry (i, j) at ``i (i + 1) / 2 + j``.
Every function returns C source text; all arithmetic on the constants is done
here, in double precision, and printed round-trip exact (:func:`ofmpc_gen.codegen.literals.c_literal`).
"""
from __future__ import annotations

import re
from typing import Callable, Dict, List, Tuple

import numpy as np

from ...literals import c_literal, signed_sum


def packed(i: int, j: int) -> int:
    """Index of L[i][j] (i >= j) in the packed lower-triangular array."""
    return i * (i + 1) // 2 + j


def factor_work(nv: int) -> int:
    """Multiply-adds of the unrolled Cholesky of an nv x nv matrix (sum_j j (nv - j))."""
    return sum(j * (nv - j) for j in range(nv))


def _lit(x: float) -> str:
    return f"LIT({c_literal(x)})"


def _sum(terms: List[Tuple[float, str]]) -> str:
    """'a + b - LIT(c) * d': the signed sum of (coefficient, operand) pairs, terms non-empty."""
    return signed_sum(terms)


def _cholesky(n: int, at: Callable[[int, int], str], start: Callable[[int, int], str]) -> List[str]:
    """Unrolled in-place Cholesky: entry (i, j) is ``at(i, j)``, its value before the
    factorisation ``start(i, j)``; kinv = 1/diag. Needs ``real_t d`` in scope. A pivot not
    above ``PIVMIN`` (also NaN) becomes ``PIVMIN``, so the factor is always finite."""
    lines: List[str] = []
    for i in range(n):
        for j in range(i + 1):
            expr = start(i, j) + "".join(f" - {at(i, m)} * {at(j, m)}" for m in range(j))
            if j < i:
                lines.append(f"{at(i, j)} = ({expr}) * kinv[{j}];")
            else:
                lines += [f"d = {expr};", "if (!(d > PIVMIN)) {", "    d = PIVMIN;", "}",
                          "d = QP_SQRT(d);", f"{at(i, i)} = d;", f"kinv[{i}] = LIT(1) / d;"]
    return lines


def _trsv(n: int, at: Callable[[int, int], str], transposed: bool) -> List[str]:
    """x = L^-1 x (forward) or L^-T x (backward) in place, L lower with 1/diag = kinv."""
    if not transposed:
        return [f"x[{i}] = (x[{i}]" + "".join(f" - {at(i, m)} * x[{m}]" for m in range(i))
                + f") * kinv[{i}];" for i in range(n)]
    return [f"x[{i}] = (x[{i}]" + "".join(f" - {at(m, i)} * x[{m}]" for m in range(i + 1, n))
            + f") * kinv[{i}];" for i in reversed(range(n))]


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


def factor_body(H: np.ndarray, Ku: np.ndarray, M: int, indent: str = "    ") -> str:
    """Statements of ``factor_unrolled``: L L' = H + G' W G, kinv = 1 / diag(L).

    Expects in scope ``wc`` (the per-coil weight sums of every move, ``wc[k*NCOIL+j]``),
    the output arrays ``L`` and ``kinv`` and a ``real_t d``.  A pivot not above
    ``PIVMIN`` (also NaN) is replaced by ``PIVMIN``, so the factor is always finite.
    """
    n_coil, nu = Ku.shape
    blocks = block_terms(Ku)

    def start(i: int, j: int) -> str:
        if i // nu != j // nu:
            return _lit(H[i, j])
        k = i // nu               # inside a diagonal block: + Ku' diag(wc) Ku of move k
        return signed_sum([(c, f"wc[{k * n_coil + cj}]")
                           for c, cj in blocks.get((i % nu, j % nu), [])], _lit(H[i, j]))

    lines = _cholesky(nu * M, lambda i, j: f"L[{packed(i, j)}]", start)
    return "\n".join(indent + s for s in _unused(["wc"], lines) + lines)


def solve_body(nv: int, indent: str = "    ") -> str:
    """Statements of ``solve_unrolled``: x = (L L')^-1 x in place (forward, then backward)."""
    at = lambda i, j: f"L[{packed(i, j)}]"  # noqa: E731
    lines = _trsv(nv, at, False) + _trsv(nv, at, True)
    return "\n".join(indent + s for s in _unused(["L"], lines) + lines)


def gmul_body(Ku: np.ndarray, has_lower: bool, indent: str = "        ") -> str:
    """Body of the per-move loop of ``g_mul``: o[] = [Ku; -Ku] zk[] (o = gz + k*NROWM)."""
    n_coil, nu = Ku.shape
    lines = []
    for j in range(n_coil):
        terms = [(float(Ku[j, p]), f"zk[{p}]") for p in range(nu) if Ku[j, p] != 0.0]
        lines.append(f"o[{j}] = {_sum(terms)};")
    if has_lower:
        lines += [f"o[{n_coil + j}] = -o[{j}];" for j in range(n_coil)]
    return "\n".join(indent + s for s in lines)


def gtmul_body(Ku: np.ndarray, has_lower: bool, indent: str = "        ") -> str:
    """Body of the per-move loop of ``gt_mul``: o[] = [Ku; -Ku]' vk[] (o = out + k*NU).

    Expects ``real_t dc[NCOIL]`` in scope for the row differences."""
    n_coil, nu = Ku.shape
    lines = []
    for j in range(n_coil):
        lines.append(f"dc[{j}] = vk[{j}] - vk[{n_coil + j}];" if has_lower else f"dc[{j}] = vk[{j}];")
    for p in range(nu):
        terms = [(float(Ku[j, p]), f"dc[{j}]") for j in range(n_coil) if Ku[j, p] != 0.0]
        lines.append(f"o[{p}] = {_sum(terms) if terms else 'LIT(0)'};")
    return "\n".join(indent + s for s in lines)


def kernel_context(H: np.ndarray, Ku: np.ndarray, M: int, has_lower: bool) -> Dict[str, str]:
    """Render-context entries of the kernels (see templates/qp_solver.c.j2)."""
    return {"factor_body": factor_body(H, Ku, M), "solve_body": solve_body(H.shape[0]),
            "gmul_body": gmul_body(Ku, has_lower), "gtmul_body": gtmul_body(Ku, has_lower),
            "block_kernels": block_kernels(Ku, H.shape[0])}


# ----------------------------------------------------------------------------- block kernels
def _unused(params: List[str], lines: List[str]) -> List[str]:
    """``(void)p;`` for every parameter the statements never name (size-1 kernels), so
    that every size compiles warning-free under -Wextra."""
    text = "\n".join(lines)
    return [f"(void){p};" for p in params if not re.search(rf"\b{p}\b", text)]


def _fn(sig: str, lines: List[str]) -> str:
    params = re.findall(r"(\w+)\s*(?:,|\))", sig[sig.index("("):])
    lines = _unused(params, lines) + lines
    return sig + "\n{\n" + "\n".join("    " + s for s in lines) + "\n}\n"


def block_kernels(Ku: np.ndarray, nv: int) -> str:
    """Fixed-size kernels on NU x NU blocks of a row-major NV x NV matrix (stride nv).

    Used by the blocked factorisation (``UNROLL`` 0): the loops run over moves, every
    block operation is straight-line code, so the flash grows with NU^3, not NV^3.
    """
    n_coil, b = Ku.shape
    at = lambda a, p, q: f"{a}[{p * nv + q}]"  # noqa: E731
    out = []
    # C (diagonal block, lower) += Ku' diag(wc) Ku
    lines = [f"{at('C', p, q)} = " + signed_sum([(c, f"wc[{j}]") for c, j in terms],
                                                 at('C', p, q)) + ";"
             for (p, q), terms in block_terms(Ku).items()]
    if not lines:
        lines = ["(void)C;", "(void)wc;"]
    out.append(_fn("static void blk_addw(real_t *restrict C, const real_t *restrict wc)", lines))
    # C (lower) -= A A'
    lines = [f"{at('C', p, q)} -= " + " + ".join(f"{at('A', p, m)} * {at('A', q, m)}"
                                                for m in range(b)) + ";"
             for p in range(b) for q in range(p + 1)]
    out.append(_fn("static void blk_syrk(real_t *restrict C, const real_t *restrict A)", lines))
    # C -= A B'
    lines = [f"{at('C', p, q)} -= " + " + ".join(f"{at('A', p, m)} * {at('B', q, m)}"
                                                for m in range(b)) + ";"
             for p in range(b) for q in range(b)]
    out.append(_fn("static void blk_gemm(real_t *restrict C, const real_t *restrict A, "
                   "const real_t *restrict B)", lines))
    # in-place Cholesky of the lower of C, kinv = 1/diag
    lines = ["real_t d;"] + _cholesky(b, lambda i, j: at("C", i, j), lambda i, j: at("C", i, j))
    out.append(_fn("static void blk_potrf(real_t *restrict C, real_t *restrict kinv)", lines))
    # C = C D^-T (D lower, 1/diag(D) = kinv)
    lines = [f"{at('C', p, q)} = ({at('C', p, q)}" + "".join(
        f" - {at('C', p, m)} * {at('D', q, m)}" for m in range(q)) + f") * kinv[{q}];"
        for p in range(b) for q in range(b)]
    out.append(_fn("static void blk_trsm(real_t *restrict C, const real_t *restrict D, "
                   "const real_t *restrict kinv)", lines))
    # x -= A y ; x -= A' y
    lines = [f"x[{p}] -= " + " + ".join(f"{at('A', p, m)} * y[{m}]" for m in range(b)) + ";"
             for p in range(b)]
    out.append(_fn("static void blk_gemv(real_t *restrict x, const real_t *restrict A, "
                   "const real_t *restrict y)", lines))
    lines = [f"x[{p}] -= " + " + ".join(f"{at('A', m, p)} * y[{m}]" for m in range(b)) + ";"
             for p in range(b)]
    out.append(_fn("static void blk_gemv_t(real_t *restrict x, const real_t *restrict A, "
                   "const real_t *restrict y)", lines))
    # x = D^-1 x ; x = D^-T x
    out.append(_fn("static void blk_trsv(const real_t *restrict D, const real_t *restrict kinv, "
                   "real_t *restrict x)", _trsv(b, lambda i, j: at("D", i, j), False)))
    out.append(_fn("static void blk_trsv_t(const real_t *restrict D, const real_t *restrict kinv, "
                   "real_t *restrict x)", _trsv(b, lambda i, j: at("D", i, j), True)))
    return "\n".join(out)
