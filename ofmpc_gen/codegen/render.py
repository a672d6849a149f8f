"""Put a generated folder together: every file of the manifest, rendered from design.json.

:func:`render_folder` takes the design.json *text* and rebuilds the record from it, so
what is generated depends on design.json alone (plus the QP method's schedule and the
certificate that certified it).
"""
from __future__ import annotations

import hashlib
import json
from typing import Dict, Optional

from ..design.record import DesignRecord
from .controller import check_generatable, controller_context
from .region_doc import region_doc
from .env import render
from .manifest import files_of, manifest
from .plant import plant_sources
from .qp import QpMethod, Schedule, get_method, spec_from_record
from .targets import has_target_qp, render_target_solver, target_schedule

#: Steps of the generated example program, and how often it prints.
EXAMPLE_STEPS, EXAMPLE_EVERY = 2000, 200


def _example_context(record: DesignRecord) -> dict:
    """Initial state of the example (the operating point, its first state 20 % of its scale
    off), and how it prints the first output and input (metres as um, else their units)."""
    info = record.info
    x_init = [float(v) for v in info.x0]
    scale = info.output_scale
    x_init[0] += 0.2 * float(scale[0]) if scale is not None else 1e-3
    y_unit = info.output_units[0] if info.output_units else ""
    return {"x_init": [repr(v) for v in x_init],
            "init_doc": "the operating point with its first state 20 % of its scale off",
            "example_steps": EXAMPLE_STEPS, "example_every": EXAMPLE_EVERY,
            "y_print": ("um", "1e6") if y_unit == "m" else (y_unit or "-", "1.0"),
            "u_print": (info.input_units[0] if info.input_units else "") or "-"}


def render_folder(design_json: str, method: Optional[QpMethod], schedule: Optional[Schedule],
                  certificate_json: str, *, digest: str, default_float: bool = False,
                  record: Optional[DesignRecord] = None, controller: str = "mpc"
                  ) -> Dict[str, str]:
    """Every file of the folder: {name: text}, byte-for-byte deterministic.

    Parameters
    ----------
    design_json : str
        The design.json text (the record is rebuilt from it).
    method, schedule : QpMethod, Schedule
        The QP method and its certified counts (None for ``controller="pid"``).
    certificate_json : str
        certificate.json text.
    digest : str
        The certificate's input digest (printed into the solver files).
    default_float : bool
        Make float the default real type of the headers.
    record : DesignRecord, optional
        A record equal to the one ``design_json`` describes whose plant is already built
        (saves rebuilding the CasADi model); its JSON must equal ``design_json``.
    controller : {"mpc", "pid"}
        The OF-MPC with its QP solver, or the decentralised PD read off it (no QP files).
    """
    if record is None or record.to_json() != design_json:
        record = DesignRecord.from_json(design_json)
    check_generatable(record)
    pid = controller == "pid"
    if pid:
        from ..design.pid import require_pd
        require_pd(record)
        qp_files: Dict[str, str] = {}
    else:
        qp_files = method.render(spec_from_record(record), schedule, digest=digest[:16])
        qp_files.update(_target_files(record, certificate_json, digest))
    plant_files, pctx = plant_sources(record)
    entries = manifest(record.name, tuple(sorted(qp_files)))
    ctx = {**controller_context(record, design_json, pid), **pctx, **_example_context(record),
           "default_float": 1 if default_float else 0,
           "double_only": 0 if pid else int(record.options.certification.precision == "double"),
           "qp_method": "none" if pid else method.name,
           "qp_title": "" if pid else method.title,
           "qp_entry": "" if pid else method.entry(record.name),
           "lib_sources": files_of(entries, "library", compiled=True),
           "lib_headers": files_of(entries, "library", compiled=False),
           "plant_sources": files_of(entries, "plant", compiled=True),
           "region_doc": [] if pid else region_doc(record, json.loads(certificate_json))}
    out = {}
    for e in entries:
        if e.source.endswith(".j2"):
            out[e.name] = render(e.source, ctx)
    out.update(qp_files)
    out.update(plant_files)
    out["design.json"] = design_json
    out["certificate.json"] = certificate_json
    missing = {e.name for e in entries} - set(out)
    assert not missing, f"manifest entries not rendered: {sorted(missing)}"
    return out


def _target_files(record: DesignRecord, certificate_json: str, digest: str) -> Dict[str, str]:
    """The target solver's files (``target=constrained``) at the certificate's counts; its
    default counts when the certificate has none (uncertified renders)."""
    if not has_target_qp(record):
        return {}
    sched = target_schedule(json.loads(certificate_json)) if certificate_json else None
    return render_target_solver(record, sched or get_method("das").default_schedule(),
                                digest[:16])


def render_solver(spec, method: QpMethod, schedule: Optional[Schedule] = None, *,
                  digest: str = "") -> Dict[str, str]:
    """The QP solver alone (its files and the config header it includes), for builds of
    the solver without a controller (certification, tests, benchmarks)."""
    files = method.render(spec, schedule or method.default_schedule(), digest=digest)
    files[f"{spec.name}_config.h"] = render("config.h.j2", {"name": spec.name,
                                                          "NAME": spec.name.upper(),
                                                          "default_float": 0,
                                                          "double_only": 0})
    return files


def design_digest(design_json: str) -> str:
    """The 16-hex-digit digest of design.json printed into the controller files."""
    return hashlib.sha256(design_json.encode()).hexdigest()[:16]


__all__ = ["EXAMPLE_EVERY", "EXAMPLE_STEPS", "design_digest", "render_folder", "render_solver"]
