"""The exact certification's polytope operations (ofmpc_gen.certify.polytope): emptiness
agrees with HiGHS's Chebyshev LP (never dropping a piece that holds a ball), boxes from
interval propagation hold the set, and row reduction keeps the set."""
import numpy as np
import pytest
from scipy.optimize import linprog

from ofmpc_gen.certify.polytope import (MIN_RADIUS, chebyshev, nonempty, propagated_box,
                                        reduce)


def _polytope(rng, n, m, shift):
    """The box [-1, 1]^n cut by m random rows a t <= shift + noise (empty for shift << 0)."""
    A = rng.standard_normal((m, n))
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    b = shift + 0.2 * rng.standard_normal(m)
    return np.vstack([np.eye(n), -np.eye(n), A]), np.concatenate([np.ones(2 * n), b])


def _highs_radius(A, b):
    An = A / np.linalg.norm(A, axis=1, keepdims=True)
    bn = b / np.linalg.norm(A, axis=1)
    n = A.shape[1]
    f = np.zeros(n + 1)
    f[-1] = -1.0
    res = linprog(f, A_ub=np.hstack([An, np.ones((len(bn), 1))]), b_ub=bn,
                  bounds=[(None, None)] * n + [(None, 1.0)], method="highs")
    return float(res.x[-1])


@pytest.mark.parametrize("n", [3, 12])
def test_emptiness_agrees_with_highs_and_a_kept_centre_checks(n):
    rng = np.random.default_rng(5)
    seen = {True: 0, False: 0}
    for trial in range(120):
        A, b = _polytope(rng, n, 3 * n, shift=rng.uniform(-0.6, 0.4))
        r_ref = _highs_radius(A, b)
        ok, c = nonempty(A, b)
        if abs(r_ref - MIN_RADIUS) > 1e-7:         # clear cases must agree
            assert ok == (r_ref > MIN_RADIUS), (trial, r_ref)
        if ok:
            An = A / np.linalg.norm(A, axis=1, keepdims=True)
            bn = b / np.linalg.norm(A, axis=1)
            assert np.min(bn - An @ c) > MIN_RADIUS          # the centre's own slack
        seen[ok] += 1
    assert seen[True] > 10 and seen[False] > 10             # both kinds were exercised


def test_a_thin_slab_is_empty_and_a_thick_one_is_not():
    n = 6
    box = (np.vstack([np.eye(n), -np.eye(n)]), np.ones(2 * n))
    a = np.ones(n) / np.sqrt(n)
    for width, expect in ((1e-12, False), (1e-6, True)):
        A = np.vstack([box[0], a, -a])
        b = np.concatenate([box[1], [0.3 + width, -0.3]])
        r, _ = chebyshev(A, b)
        assert (r > MIN_RADIUS) == expect


def test_propagated_boxes_and_reduced_rows_keep_the_set():
    rng = np.random.default_rng(8)
    n = 5
    for _ in range(20):
        A, b = _polytope(rng, n, 40, shift=0.3)
        lo, hi = propagated_box(A, b, -np.ones(n), np.ones(n))
        Ar, br = reduce(A, b, (lo, hi))
        assert Ar.shape[0] <= A.shape[0]
        t = rng.uniform(-1, 1, (4000, n))
        inside = np.all(t @ A.T <= b, axis=1)
        assert np.all((t[inside] >= lo) & (t[inside] <= hi))
        inside_r = np.all(t @ Ar.T <= br + 1e-12, axis=1)
        assert np.array_equal(inside, inside_r)
