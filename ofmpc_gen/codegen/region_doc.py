"""The header's statement of the certified region and of what its validation found
(``<name>.h``, from certificate.json)."""
from __future__ import annotations

from typing import List

import numpy as np

from ..design.region import qp_input_scale
from .qp import PRECISIONS


def region_doc(record, certificate: dict) -> List[str]:
    """Header lines: the region the certificate covers and what its validation found.

    Empty for a certificate without a region (uncertified, forced counts)."""
    reg = certificate.get("region")
    if not reg:
        return ["Certified region: none (this folder's counts are not certified)."]
    info, m = record.info, record.model
    unit = info.input_unit()
    nr = len(reg["r"])
    ctrl = list(np.array(info.output_names)[np.argmax(record.targets.Hsel, axis=1)])[:nr]
    parts = ([f"{n} {v:.3g}" for n, v in zip(m.state_names, reg["xhat"])],
             [f"{n} {v:.3g}" for n, v in zip(record.disturbance_state_names, reg["dhat"])],
             [f"{n} {v:.3g}" for n, v in zip(ctrl, reg["r"])],
             [f"{n} {v:.3g}" for n, v in zip(info.input_names, reg.get("u_prev", ()))])
    lines = ["Certified region (certificate.json \"region\"; deviations from the operating "
             "point):"]
    labels = ("|xhat| <=", "|dhat| <=", "|r - r0| <=", "|u_prev - u0| <= (inside the limits)")
    for label, items in zip(labels, parts):
        if not items:
            continue
        line = f"  {label} "
        for k, it in enumerate(items):
            piece = it + (", " if k + 1 < len(items) else "")
            if len(line) + len(piece) > 86:
                lines.append(line.rstrip())
                line = "      "
            line += piece
        lines.append(line.rstrip())
    precs = [p for p in PRECISIONS if p in certificate]
    v = {p: certificate[p].get("validation") for p in precs}
    if precs and all(v.values()):
        lines.append(f"Validation: {' / '.join(str(v[p]['failures']) for p in precs)} "
                     f"({' / '.join(precs)}) of {v[precs[0]]['draws']} fresh region draws "
                     "beyond tolerance")
        tol = f"({_tolerance_text(record, certificate, precs, unit)});"
        rest = "outside the region u is still inside the limits but its accuracy is not"
        lines += [f"{tol} {rest}"] if len(tol) + len(rest) < 100 else [tol, rest]
        lines.append("certified: the status NOT_CONVERGED says when the solver cannot vouch "
                     "for it.")
    if precs == ["double"]:
        lines.append("Certified in double only (precision=double): a float build stops with "
                     "#error.")
    lines += _count_lines(certificate, precs)
    t = certificate.get("targets")
    if t:
        tv = {p: t[p]["validation"] for p in precs}
        lines.append(f"Target QP (target=constrained, {record.name}_tq_qp.h): certified over the "
                     f"same dhat and r boxes,")
        lines.append(f"{' / '.join(str(t[p]['iterations']) for p in precs)} iterations "
                     f"({' / '.join(precs)}); {' / '.join(str(tv[p]['failures']) for p in precs)} "
                     f"of {tv[precs[0]]['draws']} fresh draws beyond tolerance.")
    return lines


def _tolerance_text(record, certificate: dict, precs, unit: str) -> str:
    """The first move's tolerance per precision in the design's units: as certified where
    the inputs keep their units, else times the QP's unit of the inputs
    (:func:`~ofmpc_gen.design.region.qp_input_scale`)."""
    tol = [float(certificate[p].get("tol_du0", 1e-6 if p == "double" else 1e-3))
           for p in precs]
    s = qp_input_scale(record)
    if np.all(s == s[0]):
        return f"{' / '.join(format(t * s[0], '.3g') for t in tol)} {unit}"
    units = record.info.input_units or ("",) * s.size
    each = ", ".join(f"{n} {' / '.join(format(t * si, '.3g') for t in tol)}"
                     f"{' ' + u if u else ''}"
                     for n, si, u in zip(record.info.input_names, s, units))
    return f"each input's own: {each}"


def _count_lines(certificate: dict, precs) -> List[str]:
    """Whether the QP's iteration count is proven over the region or sampled."""
    e = certificate.get("exact")
    proven = [p for p in precs if e and e.get("applies") and (e.get(p) or {}).get("proven")]
    if proven and len(proven) == len(precs):
        k = " / ".join(str(e[p]["iterations"]) for p in precs)
        pieces = " / ".join(str(e[p]["pieces"]) for p in precs)
        return [f"QP iteration count: PROVEN over the region (exact certification: {k} "
                f"working-set", f"changes at most, {' / '.join(precs)}, {pieces} pieces; "
                "float rounding is covered by the sampled check).",
                ]
    return ["QP iteration count: SAMPLED (the worst of the certification's instances and a "
            "search),", "not a proven bound on the worst case."]


__all__ = ["region_doc"]
