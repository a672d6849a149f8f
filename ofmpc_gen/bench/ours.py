"""Adapters of the generated controller for the benchmark driver: the QP alone and the
whole ``step`` (estimator + targets + QP), double and float.

The controller folder is rendered with :func:`ofmpc_gen.pipeline.render_all`, using
the certified iteration counts of ``generated/<name>/certificate.json`` when that
certificate's input digest matches the design (else the counts passed in).
"""
from __future__ import annotations

import json
import os
from typing import Dict, Optional, Tuple

from ..certify.certificate import Certification, certificate_current, fixed_schedule
from ..pipeline import checked_in_root, render_all
from ..codegen.writer import write_tree
from .harness import CProgram, compile_program
from ..codegen.env import render
from ..toolchain.build import library_sources

#: Iteration counts used when no matching certificate exists.
DEFAULT_ITERATIONS = 14


def certified_iterations(design, fallback: int = DEFAULT_ITERATIONS, stale_ok: bool = False
                         ) -> Tuple[Certification, str]:
    """(Certification, where it came from): the checked-in certificate if its digest
    matches this design (or, with ``stale_ok``, any certificate of that controller
    name), else ``fallback`` iterations in both precisions."""
    path = os.path.join(checked_in_root(), design.name, "certificate.json")
    if os.path.isfile(path):
        try:
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
            if certificate_current(design, design.to_json(), data):
                return Certification(data), path
            stale = Certification(data), f"{path} (stale: design or solver templates changed)"
            if stale_ok:
                return stale
        except (OSError, ValueError):
            pass
    return (fixed_schedule(design, fallback, method="ipm"),
            f"fixed {fallback} (no matching certificate)")


def write_controller(design, out_dir: str, cert: Optional[Certification] = None) -> str:
    """Render the controller folder of ``design`` into ``out_dir``; returns out_dir."""
    cert = cert if cert is not None else certified_iterations(design)[0]
    write_tree(out_dir, render_all(design, cert))
    return out_dir


def _adapter(template: str, name: str, path: str) -> str:
    """Write ``templates/harness/<template>`` for controller ``name`` to ``path``."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(render(f"harness/{template}", {"name": name, "NAME": name.upper()}))
    return path


def build_ours(ctrl_dir: str, name: str, work: str, nv: int, nu: int,
               cc: Optional[str] = None) -> Dict[str, CProgram]:
    """Programs ``qp_double, qp_float, step_double, step_float`` for one controller."""
    os.makedirs(work, exist_ok=True)
    srcs = library_sources(ctrl_dir)
    progs = {}
    for kind, tpl, nout in (("qp", "ours_qp_adapter.c.j2", nv),
                            ("step", "ours_step_adapter.c.j2", nu)):
        adapter = _adapter(tpl, name, os.path.join(work, f"adapter_{kind}.c"))
        for prec in ("double", "float"):
            defs = [f"{name.upper()}_USE_FLOAT"] if prec == "float" else []
            progs[f"{kind}_{prec}"] = compile_program(
                f"ours_{kind}_{prec}", work, [adapter, *srcs], nout, includes=[ctrl_dir],
                defines=defs, cc=cc)
    return progs
