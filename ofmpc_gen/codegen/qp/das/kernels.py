"""The straight-line kernels of the dual active-set method as template data.

Every product with a constant matrix (H^-1, A, A', |A|, H) is one statement per output
entry over the nonzeros, in the order of :class:`~.model.DasModel`'s term lists: each sum
runs left to right, a coefficient +-1 is an addition or subtraction, any
other a product (a negative one printed as the subtraction of its absolute value, which
IEEE 754 rounds identically).  :func:`kernel_context` prints those sums (the one literal
emitter, :func:`ofmpc_gen.codegen.literals.signed_sum`); the C around them is
``templates/qp_das_kernels.c.j2``.
"""
from __future__ import annotations

from typing import Dict, List, Sequence, Tuple

from ...literals import c_literal, signed_sum
from .model import DasModel

Terms = Sequence[Tuple[float, int]]


def expression(terms: Terms, operand, start: str = "") -> str:
    """``start`` followed by the signed sum of ``c * operand(k)`` for (c, k) in ``terms``
    (``LIT(0)`` for no term and no start)."""
    return signed_sum(((c, operand(k)) for c, k in terms), start) or "LIT(0)"


def _bounds(model: DasModel) -> List[Dict[str, object]]:
    """Rows whose bounds move (``k_bounds``): ``o = scale u_prev_i`` on the rate rows of
    move 0 (``rate``: the shifted hard bound is moved inward by 2 EPSR (|UP| + |o|), more
    than the rounding of its sum), ``o = -scale f_i`` on the output rows (soft: no margin)."""
    nup, out = model.spec.n_uprev, []
    for r in range(model.m):
        i = int(model.shift[r])
        if i >= model.n_shift:
            continue
        sc = float(model.scale[r]) * (1.0 if i < nup else -1.0)
        out.append({"r": r, "term": signed_sum([(sc, f"s[{i}]")]), "rate": i < nup})
    return out


def _primal(model: DasModel, precision: str) -> Dict[str, object]:
    """``k_primal`` of ``precision``: ``z = zu - H^-1 A' lc`` and each row's violation key
    (two-sided rows about their mid: this call's ``bm`` on shifted rows, else the constant)."""
    mid = model.prec[precision].mid
    rows = []
    for r, t in enumerate(model.az_terms()):
        md = float(mid[r]) if r < model.m2 else 0.0
        rows.append({"y": expression(t, lambda k: f"z{k}"), "two": r < model.m2,
                     "shifted": int(model.shift[r]) < model.n_shift,
                     "mid": c_literal(md) if md != 0.0 else ""})
    return {"w": [expression(t, lambda r: f"lc[{r}]") for t in model.atl_terms()],
            "z": [expression(t, lambda k: f"w{k}", f"zu[{i}]")
                  for i, t in enumerate(model.hiw_terms())],
            "rows": rows}


def kernel_context(model: DasModel) -> Dict[str, object]:
    """The sums of every kernel of ``templates/qp_das_kernels.c.j2`` (``k`` there)."""
    az = model.az_terms()
    return {
        "hiw": [expression(t, lambda k: f"w[{k}]", f"zu[{i}]")
                for i, t in enumerate(model.hiw_terms())],
        "atl": [expression(t, lambda r: f"l[{r}]") for t in model.atl_terms()],
        "az": [expression(t, lambda k: f"z[{k}]") for t in az],
        "az_abs": [(expression(t, lambda k: f"z[{k}]"),
                    expression([(abs(c), k) for c, k in t], lambda k: f"a[{k}]")) for t in az],
        "hz": [expression(t, lambda k: f"z[{k}]") for t in model.hz_terms()],
        "nshift": model.n_shift, "nuprev": model.spec.n_uprev,
        "bounds": _bounds(model) if model.n_shift else [],
        "m": model.m, "m2": model.m2,
        "double": _primal(model, "double"), "float": _primal(model, "float"),
    }


__all__ = ["expression", "kernel_context"]
