"""Straight-line C kernels of the dual active-set method (the products with its constants).

Every product with a constant matrix (H^-1, A, A', |A|, H) is one statement per output
entry over the nonzeros, in the order of :class:`~.model.DasModel`'s term lists, which
the Python reference (:mod:`ofmpc_gen.certify.das_reference`) evaluates in the same
order: each sum runs left to right, a coefficient +-1 is an addition or subtraction, any
other a product (a negative one printed as the subtraction of its absolute value, which
IEEE 754 rounds identically).  Every function returns C source text.
"""
from __future__ import annotations

from typing import List, Sequence, Tuple

from ...literals import c_literal, signed_sum
from .model import DasModel

Terms = Sequence[Tuple[float, int]]


def expression(terms: Terms, operand, start: str = "") -> str:
    """``start`` followed by the signed sum of ``c * operand(k)`` for (c, k) in ``terms``
    (``LIT(0)`` for no term and no start)."""
    return signed_sum(((c, operand(k)) for c, k in terms), start) or "LIT(0)"


def _fn(sig: str, body: List[str]) -> str:
    return sig + "\n{\n" + "\n".join("    " + s for s in body) + "\n}\n"


def k_hiw(model: DasModel) -> str:
    """``z = zu - H^-1 w`` (``zu = -H^-1 g`` with zu = 0, w = g)."""
    body = [f"z[{i}] = {expression(t, lambda k: f'w[{k}]', f'zu[{i}]')};"
            for i, t in enumerate(model.hiw_terms())]
    return _fn("DAS_NOINLINE static void k_hiw(const real_t *restrict zu, const real_t *restrict w, "
               "real_t *restrict z)", body)


def k_atl(model: DasModel) -> str:
    """``w = A' l`` (l: by row, l[NROW] the dummy row, unused)."""
    body = [f"w[{k}] = {expression(t, lambda r: f'l[{r}]')};"
            for k, t in enumerate(model.atl_terms())]
    return _fn("static void k_atl(const real_t *restrict l, real_t *restrict w)", body)


def k_az(model: DasModel) -> str:
    """``y = A z``."""
    body = [f"y[{r}] = {expression(t, lambda k: f'z[{k}]')};"
            for r, t in enumerate(model.az_terms())]
    return _fn("static void k_az(const real_t *restrict z, real_t *restrict y)", body)


def k_az_abs(model: DasModel) -> str:
    """``y = A z`` and ``s = |A| |z|`` (the final shrink's rounding margin)."""
    body = ["real_t a[NV];", "int i;", "for (i = 0; i < NV; ++i) {",
            "    a[i] = (z[i] < LIT(0)) ? -z[i] : z[i];", "}"]
    for r, t in enumerate(model.az_terms()):
        body.append(f"y[{r}] = {expression(t, lambda k: f'z[{k}]')};")
        body.append(f"s[{r}] = {expression([(abs(c), k) for c, k in t], lambda k: f'a[{k}]')};")
    return _fn("static void k_az_abs(const real_t *restrict z, real_t *restrict y, "
               "real_t *restrict s)", body)


def k_hz(model: DasModel) -> str:
    """``out = H z`` (the stationarity residual of the returned z)."""
    body = [f"out[{i}] = {expression(t, lambda k: f'z[{k}]')};"
            for i, t in enumerate(model.hz_terms())]
    return _fn("static void k_hz(const real_t *restrict z, real_t *restrict out)", body)


def k_bounds(model: DasModel) -> str:
    """Rows whose bounds move: the bounds of this call, ``bu = UP + o``, ``bl = LO + o``,
    ``bm = MID + o``, with ``s`` = [u_prev; f]: ``o = scale u_prev_i`` on the rate rows of
    move 0 (u_prev already inside the input rows), ``o = -scale f_i`` on the output rows,
    ``o = 0`` elsewhere.  A shifted hard bound is moved inward by 2 EPSR (|UP| + |o|), more
    than the rounding of its sum, so that a z meeting it in the build's precision meets the
    exact bound (the soft output rows need no such margin)."""
    nup = model.spec.n_uprev
    body = ["real_t o, e;" if nup else "real_t o;", "int c;", "for (c = 0; c <= NROW; ++c) {",
            "    bu[c] = UP[c];", "    bl[c] = LO[c];", "    bm[c] = MID[c];", "}"]
    for r in range(model.m):
        i = int(model.shift[r])
        if i >= model.n_shift:
            continue
        sc = float(model.scale[r]) * (1.0 if i < nup else -1.0)
        term = ("s[%d]" % i if sc == 1.0 else "-s[%d]" % i if sc == -1.0
                else "LIT(%s) * s[%d]" % (c_literal(sc), i))
        body.append(f"o = {term};")
        if i < nup:
            body += [f"e = LIT(2) * EPSR * (UP[{r}] + DAS_ABS(o));",
                     f"bu[{r}] = (UP[{r}] + o) - e;", f"bl[{r}] = (LO[{r}] + o) + e;"]
        else:
            body += [f"bu[{r}] = UP[{r}] + o;", f"bl[{r}] = LO[{r}] + o;"]
        body.append(f"bm[{r}] = MID[{r}] + o;")
    return _fn("static void k_bounds(const real_t *restrict s, real_t *restrict bu, "
               "real_t *restrict bl, real_t *restrict bm)", body)


def k_primal(model: DasModel, precision: str) -> str:
    """``z = zu - H^-1 A' lc`` and the most violated row (see the C comment); with rate
    rows the mids of move 0's rate rows come from ``bm`` (this call's bounds)."""
    mid = model.prec[precision].mid
    body = [f"const real_t w{k} = {expression(t, lambda r: f'lc[{r}]')};"
            for k, t in enumerate(model.atl_terms())]
    body += [f"const real_t z{i} = {expression(t, lambda k: f'w{k}', f'zu[{i}]')};"
             for i, t in enumerate(model.hiw_terms())]
    uses_d = model.m2 > 0
    body += ["das_key kb;", "das_key kc;", "int j = 0, bt, q;" if model.m > 1 else "int j = 0, q;",
             "real_t y, d, yj = LIT(0);" if uses_d else "real_t y, yj = LIT(0);",
             "const unsigned char *col;", "const real_t *val;"]
    for r, t in enumerate(model.az_terms()):
        body.append(f"y = {expression(t, lambda k: f'z{k}')};")
        if r < model.m2:
            md = float(mid[r])
            body.append(f"d = y - bm[{r}];" if int(model.shift[r]) < model.n_shift else
                        f"d = y - LIT({c_literal(md)});" if md != 0.0 else "d = y;")
            body.append(f"kc = das_fkey(DAS_ABS(d) - thr[{r}]);")
        else:
            body.append(f"kc = das_fkey(y - thr[{r}]);")
        body.append("DAS_OPAQUE_I(kc);")
        # row 0: kb = max(min key, kc) = kc, j = 0 either way
        body += ["kb = kc;"] if r == 0 else ["bt = kc > kb;", "kb = bt ? kc : kb;",
                                             f"j = bt ? {r} : j;"]
    body += [f"z[{i}] = z{i};" for i in range(model.nv)]
    body += ["col = ACOL + j * NNZ;", "val = AVAL + j * NNZ;", "for (q = 0; q < NNZ; ++q) {",
             "    yj += val[q] * z[col[q]];", "}",
             ("out[1] = yj - bm[j]; /* one-sided rows: bm = -1e30, side > 0 */"
              if model.n_shift else
              "*side_out = yj - MID[j]; /* one-sided rows: MID = -1e30, side > 0 */"),
             "out[0] = das_fval(kb);" if model.n_shift else "*best_out = das_fval(kb);",
             "return j;"]
    doc = ("/* z = zu - H^-1 A' lc; returns the most violated row j (max of |y - mid| - thr for\n"
           " * two-sided rows, y - thr for one-sided; first on ties), its violation in *best_out,\n"
           " * and y_j - mid_j in *side_out. The max is taken on the IEEE bit patterns as signed\n"
           " * integers (exact for the positive values that matter; no data-dependent branch). */\n")
    if not model.n_shift:
        return doc + _fn("DAS_NOINLINE static int k_primal(const real_t *restrict lc, "
                         "const real_t *restrict zu, const real_t *restrict thr, "
                         "real_t *restrict z, real_t *best_out, real_t *side_out)", body)
    # with this call's mids: six arguments (a seventh goes on the stack: a dynamic frame)
    wrap = _fn("static int das_primal(const QP_WORK *restrict st, real_t *restrict z, "
               "real_t *best_out, real_t *side_out)",
               ["real_t out[2];", "int j = k_primal(st->lc, st->zu, st->thr, st->bm, z, out);",
                "*best_out = out[0];", "*side_out = out[1];", "return j;"])
    return doc.replace("*best_out, ", "out[0], ").replace("*side_out", "out[1]") + _fn(
        "DAS_NOINLINE static int k_primal(const real_t *restrict lc, const real_t *restrict zu, "
        "const real_t *restrict thr, const real_t *restrict bm, real_t *restrict z, "
        "real_t *restrict out)", body) + \
        "/* k_primal on the workspace (K_PRIMAL of the rate-limited build) */\n" + wrap


__all__ = ["expression", "k_atl", "k_az", "k_az_abs", "k_bounds", "k_hiw", "k_hz", "k_primal"]
