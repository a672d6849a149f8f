"""Linear algebra whose results depend on the inputs' bits only, on every CPU.

numpy's ``@``, ``linalg`` and transcendental functions call OpenBLAS / LAPACK or SIMD
kernels that the library picks per CPU (or from ``OPENBLAS_CORETYPE``), and the kernels
round differently in the last bits.  What is *rendered* from a design.json (the C, the
digests of certificate.json) must not change with the machine, so the render stage does
its arithmetic here instead:

- every product is one IEEE multiplication and every sum of products is
  :func:`math.fsum` (the correctly rounded sum), so the order of the terms cannot matter;
- divisions and square roots are IEEE operations (correctly rounded everywhere);
- there are no fused multiply-adds, no BLAS calls and no libm calls.

The results are as accurate as numpy's (the sums are better), but not bit-equal to them.
The sizes met at render time (at most a few hundred rows) keep this fast enough.
"""
from __future__ import annotations

import math
from operator import mul
from typing import List

import numpy as np

#: Sweeps of the cyclic Jacobi eigenvalue method after which :func:`eigvalsh` gives up.
JACOBI_SWEEPS = 60


def _rows(a) -> List[List[float]]:
    return np.asarray(a, dtype=float).tolist()


def dot(x, y) -> float:
    """sum_i x_i y_i, correctly rounded from the rounded products."""
    return math.fsum(map(mul, np.asarray(x, float).ravel().tolist(),
                         np.asarray(y, float).ravel().tolist()))


def matmul(a, b) -> np.ndarray:
    """``a @ b`` for 2-D ``a`` and 1-D or 2-D ``b``: each entry an fsum of products."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 2 or b.ndim not in (1, 2) or a.shape[1] != b.shape[0]:
        raise ValueError(f"matmul: shapes {a.shape} and {b.shape} do not align")
    rows = a.tolist()
    if b.ndim == 1:
        v = b.tolist()
        return np.array([math.fsum(map(mul, r, v)) for r in rows], dtype=float)
    cols = b.T.tolist()
    out = np.array([[math.fsum(map(mul, r, c)) for c in cols] for r in rows], dtype=float)
    return out.reshape(a.shape[0], b.shape[1])


def row_norms(a) -> np.ndarray:
    """The Euclidean norm of every row of ``a``."""
    return np.array([math.sqrt(math.fsum(v * v for v in r)) for r in _rows(a)], dtype=float)


def cholesky(a) -> np.ndarray:
    """Lower-triangular L with L L' = a (``a`` symmetric positive definite; its lower
    triangle is read).

    Raises
    ------
    numpy.linalg.LinAlgError
        When a pivot is not positive (``a`` is not positive definite).
    """
    A = _rows(a)
    n = len(A)
    L = [[0.0] * n for _ in range(n)]
    for j in range(n):
        Lj = L[j]
        piv = math.fsum([A[j][j]] + [-v * v for v in Lj[:j]])
        if not piv > 0.0:
            raise np.linalg.LinAlgError("cholesky: the matrix is not positive definite")
        d = math.sqrt(piv)
        Lj[j] = d
        for i in range(j + 1, n):
            Li = L[i]
            Li[j] = math.fsum([A[i][j]] + [-p for p in map(mul, Li[:j], Lj[:j])]) / d
    return np.array(L, dtype=float).reshape(n, n)


def solve_lower(L, b) -> np.ndarray:
    """x with L x = b, L lower triangular, b a vector or a matrix of columns."""
    Lr = _rows(L)
    B = np.asarray(b, dtype=float)
    cols = B.reshape(B.shape[0], -1).T.tolist()
    out = []
    for c in cols:
        x: List[float] = []
        for i, r in enumerate(Lr):
            x.append(math.fsum([c[i]] + [-p for p in map(mul, r[:i], x)]) / r[i])
        out.append(x)
    return np.array(out, dtype=float).T.reshape(B.shape)


def solve_upper(U, b) -> np.ndarray:
    """x with U x = b, U upper triangular, b a vector or a matrix of columns."""
    Ur = _rows(U)
    n = len(Ur)
    B = np.asarray(b, dtype=float)
    cols = B.reshape(n, -1).T.tolist()
    out = []
    for c in cols:
        x = [0.0] * n
        for i in range(n - 1, -1, -1):
            r = Ur[i]
            x[i] = math.fsum([c[i]] + [-p for p in map(mul, r[i + 1:], x[i + 1:])]) / r[i]
        out.append(x)
    return np.array(out, dtype=float).T.reshape(B.shape)


def spd_solve(a, b) -> np.ndarray:
    """x with a x = b for symmetric positive definite ``a`` (by its Cholesky factor)."""
    L = cholesky(a)
    return solve_upper(L.T, solve_lower(L, b))


def solve(a, b) -> np.ndarray:
    """x with a x = b for square ``a`` (Gaussian elimination with partial pivoting; the
    first row of largest magnitude is the pivot), b a vector or a matrix of columns.

    Raises
    ------
    numpy.linalg.LinAlgError
        When a pivot is zero (``a`` is singular).
    """
    A = _rows(a)
    n = len(A)
    B = np.asarray(b, dtype=float)
    rhs = B.reshape(n, -1).tolist()
    U = [row[:] for row in A]
    Lm = [[0.0] * n for _ in range(n)]
    perm = list(range(n))
    for k in range(n):
        p = max(range(k, n), key=lambda i: (abs(U[i][k]), -i))
        if U[p][k] == 0.0:
            raise np.linalg.LinAlgError("solve: the matrix is singular")
        U[k], U[p] = U[p], U[k]
        Lm[k], Lm[p] = Lm[p], Lm[k]
        perm[k], perm[p] = perm[p], perm[k]
        for i in range(k + 1, n):
            f = U[i][k] / U[k][k]
            Lm[i][k] = f
            U[i] = U[i][:k] + [0.0] + [u - f * v for u, v in zip(U[i][k + 1:], U[k][k + 1:])]
    for i in range(n):
        Lm[i][i] = 1.0
    y = solve_lower(np.array(Lm).reshape(n, n), np.array([rhs[i] for i in perm]).reshape(n, -1))
    return solve_upper(np.array(U).reshape(n, n), y).reshape(B.shape)


def spd_inverse(a) -> np.ndarray:
    """The inverse of a symmetric positive definite ``a``, made exactly symmetric."""
    n = np.asarray(a).shape[0]
    X = spd_solve(a, np.eye(n))
    return 0.5 * (X + X.T)


def eigvalsh(a) -> np.ndarray:
    """The eigenvalues of symmetric ``a`` in ascending order (cyclic Jacobi rotations;
    only IEEE operations, each rotation applied in a fixed order).

    Raises
    ------
    numpy.linalg.LinAlgError
        When the off-diagonal part does not vanish within :data:`JACOBI_SWEEPS` sweeps.
    """
    A = np.array(a, dtype=float)
    A = 0.5 * (A + A.T)
    n = A.shape[0]
    scale = float(np.abs(A).max(initial=0.0))
    if n <= 1 or scale == 0.0:
        return np.sort(np.diagonal(A).copy())
    offdiag = ~np.eye(n, dtype=bool)
    for _ in range(JACOBI_SWEEPS):
        off = math.fsum((A * A)[offdiag].tolist())
        if off <= (1e-17 * scale) ** 2:
            return np.sort(np.diagonal(A).copy())
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = float(A[p, q])
                if apq == 0.0:
                    continue
                app, aqq = float(A[p, p]), float(A[q, q])
                theta = (aqq - app) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                rp, rq = A[p, :].copy(), A[q, :].copy()
                A[p, :] = c * rp - s * rq
                A[q, :] = s * rp + c * rq
                cp, cq = A[:, p].copy(), A[:, q].copy()
                A[:, p] = c * cp - s * cq
                A[:, q] = s * cp + c * cq
                A[p, q] = A[q, p] = 0.0
    raise np.linalg.LinAlgError("eigvalsh: Jacobi rotations did not converge")


def spd_condition(a) -> float:
    """The 2-norm condition number of symmetric positive definite ``a`` (inf when it is
    singular)."""
    ev = eigvalsh(a)
    return float(ev[-1] / ev[0]) if ev[0] > 0.0 else math.inf


__all__ = ["JACOBI_SWEEPS", "cholesky", "dot", "eigvalsh", "matmul", "row_norms", "solve",
           "solve_lower", "solve_upper", "spd_condition", "spd_inverse", "spd_solve"]
