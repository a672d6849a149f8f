"""generate: design -> design.json -> certify the QP schedule -> render -> write (atomically).

The whole toolchain on one screen::

    record   = build_design(plant, settings)          # stage 1, design/
    text     = record.to_json()                       # design.json: the boundary
    cert     = run_certification(record, text)        # stage 5, certify/ (or reuse): every
                                                      # QP method, the cheapest certified one
    files    = render_folder(text, cert.method, ...)  # stage 2, codegen/ (from the text)
    write_tree(out, files)                            # one atomic writer

The checked-in controllers (``generated/``) are listed in :data:`CHECKED_IN`.  ``check``
re-renders them and compares byte for byte; it reuses each folder's certificate while it
is current (:func:`~ofmpc_gen.certify.certificate.certificate_current`: the input digest of
its method, the alternatives' solvers and the costs unchanged) and reports the folder out
of date otherwise.
"""
from __future__ import annotations

import json
import os
from typing import Callable, Dict, List, Mapping, Optional, Tuple

from .certify.certificate import Certification, certificate_current, run_certification
from .codegen.controller import check_generatable
from .codegen.render import render_folder
from .codegen.writer import check_out_dir, differences, write_tree
from .design.build import build_design
from .design.drift import adopt_kept, drift_text
from .codegen.qp import spec_from_record
from .design.record import DesignRecord
from .errors import DesignError
from .design.region import run_scale

#: name -> (plant, --set overrides) of the controllers kept in generated/.
CHECKED_IN: Dict[str, Tuple[str, Dict[str, object]]] = {
    "amb_1dof": ("amb_1dof", {}),
    "amb_cone": ("amb_cone", {}),
    "amb_cone_m5": ("amb_cone", {"M": 5, "name": "amb_cone_m5"}),
}
#: name -> time budget [s per precision] of the exact certification of the checked-in
#: controllers (run by ``generate --all`` only when the entry is not current): amb_1dof
#: finishes (about 1 min); the cone's partition has of the order of 1e10 pieces (Knuth's
#: estimate, in its certificate), out of reach at any budget: 15 min say how far it gets
#: and keep a regeneration short.
CHECKED_IN_EXACT: Dict[str, float] = {"amb_1dof": 900.0, "amb_cone": 900.0, "amb_cone_m5": 60.0}


def checked_in_root() -> str:
    """The repository's ``generated/`` folder."""
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "generated")


def _existing_certificate(out_dir: str, record: DesignRecord,
                          design_json: str) -> Optional[Certification]:
    path = os.path.join(out_dir, "certificate.json")
    if not os.path.isfile(path):
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    return Certification(data) if certificate_current(record, design_json, data) else None


def _known_certificate(out_dir: str, record: DesignRecord,
                       design_json: str) -> Optional[Certification]:
    """A current certificate of ``record``, in ``out_dir`` or in generated/<name>."""
    for folder in (out_dir, os.path.join(checked_in_root(), record.name)):
        cert = _existing_certificate(folder, record, design_json)
        if cert is not None:
            return cert
    return None


def render_all(record: DesignRecord, cert: Certification,
               default_float: bool = False) -> Dict[str, str]:
    """Every file of the folder of ``record`` with the certified schedule of ``cert``."""
    return render_folder(record.to_json(), cert.method, cert.schedule(), cert.to_json(),
                         digest=cert.digest, default_float=default_float, record=record)


def generate(plant: str, overrides: Mapping[str, object], out_dir: str, *,
             recertify: bool = False, default_float: bool = False, method: str = "auto",
             exact_seconds: float = 0.0, notice: Optional[Callable[[str], None]] = None
             ) -> Tuple[List[str], Certification]:
    """Design, certify every QP method and choose (or reuse a current certificate), render,
    write; the design's notices (defaults the user should know of) go to ``notice`` once it
    has passed every refusal.  ``method`` "das" or "ipm" certifies that method alone, uncapped (a part short of
    flash takes the interior point); "auto" keeps the certified one of least cost.
    ``exact_seconds`` > 0 adds the das solver's exact certification over the region with
    that budget per precision (:mod:`ofmpc_gen.certify.exact_cert`; kept while current).

    Every argument (the folder, the settings, that the design can be generated) is checked
    before the certification starts.
    """
    check_out_dir(out_dir)
    record = build_design(plant, overrides)
    check_generatable(record)
    # the same design kept on disk (another CPU's last bits) is rendered from its own text
    record, _, _ = adopt_kept(record, _kept_folders(out_dir, record.name))
    if default_float and record.options.certification.precision == "double":
        raise DesignError("--float", "precision=double certifies double alone: a float "
                                     "default would not compile; drop --float")
    design_json = record.to_json()
    only = None if method == "auto" else [method]
    if only is not None:
        from .certify.certificate import applicable_methods
        why = applicable_methods(spec_from_record(record)).get(method, "unknown method")
        if why is not None:
            raise DesignError("--method", f"{method} does not apply to this design: {why}")
    for text in record.notices if notice is not None else ():   # after every refusal
        notice(text)
    cert = None if recertify else _known_certificate(out_dir, record, design_json)
    if cert is not None and (cert.data.get("method_request") or None) != only:
        cert = None
    if cert is None:
        cert = run_certification(DesignRecord.from_json(design_json), design_json, only=only)
    if exact_seconds > 0:
        cert = with_exact(record, design_json, cert, exact_seconds)
    return write_tree(out_dir, render_all(record, cert, default_float)), cert


def with_exact(record: DesignRecord, design_json: str, cert: Certification,
               seconds: float) -> Certification:
    """``cert`` with a current exact certification of its das solver (run now with
    ``seconds`` per precision unless it has one); other methods unchanged."""
    from .certify.exact_cert import apply_exact, exact_certificate, exact_current
    from .certify.certificate import precisions_of
    if cert.method.name != "das" or exact_current(cert.data):
        return cert
    precs = precisions_of(record)
    exact = exact_certificate(record, design_json, cert.digest, precs, seconds)
    return Certification(apply_exact(cert.data, exact, precs))


def generate_pid(plant: str, overrides: Mapping[str, object], out_dir: str, *,
                 default_float: bool = False,
                 notice: Optional[Callable[[str], None]] = None) -> Tuple[List[str], dict]:
    """The decentralised PD read off the design (``generate --controller pid``): no QP, so
    nothing to certify; the certification run (lift-up and impacts on the nonlinear plant)
    with the Python statement of the C must hold the plant, else the design is refused.
    The design's notices go to ``notice`` once it has passed every refusal."""
    import numpy as np
    from .certify.closed_loop import envelope_run
    from .design.pid import PidController, require_pd
    check_out_dir(out_dir)
    record = build_design(plant, overrides)
    check_generatable(record)
    require_pd(record)
    if record.options.certification.precision != "both":
        raise DesignError("precision", "the PID read-off has no QP to certify: it is built in "
                                       "both precisions; drop precision=double")
    for text in record.notices if notice is not None else ():   # after every refusal
        notice(text)
    run = envelope_run(record, PidController(record))
    scale = run_scale(record)
    info = {"controller": record.name, "kind": "pid", "method": "none",
            "qp": "none: the decentralised PD read off the OF-MPC's first-move gain "
                  "(seed 4.6.3), command shrunk into the input limits; nothing to certify",
            "Kp": record.pd.Kp.tolist(), "Kd": record.pd.Kd.tolist(),
            "tau_inv": record.pd.tau_inv.tolist(),
            "certification_run": {
                "steps": int(len(run.t)),
                "max_abs_y_over_range": float(np.max(np.abs(run.y - record.info.y0) / scale)),
                "rms_y_over_range_second_half": float(np.sqrt(np.mean(
                    ((run.y - record.info.y0) / scale)[len(run.t) // 2:] ** 2)))}}
    text = json.dumps(info, indent=1, sort_keys=True) + "\n"
    files = render_folder(record.to_json(), None, None, text, digest="0" * 16,
                          default_float=default_float, record=record, controller="pid")
    return write_tree(out_dir, files), info


def _kept_folders(out_dir: str, name: str) -> List[str]:
    """Where a kept design.json of the controller ``name`` may be: the output folder, then
    generated/<name>."""
    return [out_dir, os.path.join(checked_in_root(), name)]


def check(root: str) -> List[str]:
    """Problems with the checked-in controllers under ``root`` (empty: up to date).

    Each design is built anew and compared with the checked-in design.json within
    :data:`~ofmpc_gen.design.drift.DESIGN_RTOL` (the last bits of the design stage depend
    on the CPU's BLAS kernel); the certificate and the C must then be exactly what the
    checked-in design.json gives (a function of that text alone, on every machine).
    """
    problems = []
    for name, (plant, sets) in CHECKED_IN.items():
        out_dir = os.path.join(root, name)
        record, text, drifts = adopt_kept(build_design(plant, sets), [out_dir])
        if drifts:
            problems.append(f"{name}: {drift_text(drifts)}")
            continue
        cert = _existing_certificate(out_dir, record, text)
        if cert is None:
            problems.append(f"{name}: certificate.json missing or out of date")
            continue
        if name in CHECKED_IN_EXACT and cert.method.name == "das":
            from .certify.exact_cert import exact_current
            if not exact_current(cert.data):
                problems.append(f"{name}: certificate.json has no current exact certification")
                continue
        problems += [f"{name}/{d}" for d in differences(out_dir, render_all(record, cert))]
    return problems


__all__ = ["CHECKED_IN", "CHECKED_IN_EXACT", "check", "checked_in_root", "generate",
           "generate_pid", "render_all", "with_exact"]
