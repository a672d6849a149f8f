"""``generate PLANT --schedule VAR[=LO:HI]``: the speed-scheduled folder.

The folder holds one complete generated controller per cell (``<name>_s<i>/``, each its
own design.json, certificate.json and C, certified on its own and verifiable alone with
``verify DIR/<name>_s<i>``), the scheduler (``<name>.c``, ``<name>.h``,
``<name>_config.h``), a Makefile and a CMake snippet that build all of it with one
precision, and ``schedule.json`` (the settings, the grid with every probe it passed, and
each cell's QP method).  What a cell's folder holds is exactly what ``generate`` writes for
that design, so every check of an unscheduled folder applies to each cell.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from typing import Dict, List, Tuple

from ..certify.certificate import COST_PRECISION
from ..codegen.abi import SCHEDULE_FLAGS
from ..codegen.controller import check_generatable
from ..codegen.env import render
from ..codegen.literals import c_literal
from ..codegen.manifest import files_of, manifest, qp_files
from ..codegen.qp import PRECISIONS, get_method, spec_from_record
from ..codegen.writer import check_out_dir, write_tree
from ..design.build import build_design
from ..design.plants import get_plant
from ..design.record import DesignRecord
from ..errors import DesignError
from ..design.speed_grid import ScheduleGrid, choose_grid, schedule_index
from ..design.scheduled import SCHEDULE_JSON, ScheduleSettings, check_cells


#: name -> (plant, --set overrides, variable) of the speed-scheduled controllers kept in
#: generated/ beside :data:`ofmpc_gen.pipeline.CHECKED_IN` (the range is the plant's
#: declared one): the flywheel with unbalance rejection.  Its cells certify a recovery from
#: 20 % of the gap: at 13,125 rpm a lift-up from 30-40 % is lost even with the exact QP
#: (docs/scheduling.md); a lift-up happens at standstill.
CHECKED_IN_SCHEDULED: Dict[str, Tuple[str, Dict[str, object], str]] = {
    "amb_flywheel": ("amb_flywheel", {"cert_offset": 0.2, "unbalance": True}, "omega"),
}


def parse_schedule(spec_name: str, text: str) -> Tuple[str, float, float]:
    """``VAR`` (the plant's declared range) or ``VAR=LO:HI`` -> (variable, lo, hi)."""
    var, _, rng = text.partition("=")
    var = var.strip()
    spec = get_plant(spec_name)
    schedule_index(spec, {}, var)            # a parameter that is a run-time input w
    if not rng:
        ranges = getattr(spec, "schedule_ranges", {}) or {}
        if var not in ranges:
            raise DesignError("--schedule", f"plant {spec.name!r} declares no range for "
                                            f"{var!r}: give it as {var}=LO:HI")
        lo, hi = ranges[var]
        return var, float(lo), float(hi)
    try:
        lo_s, hi_s = rng.split(":")
        return var, float(lo_s), float(hi_s)
    except ValueError:
        raise DesignError("--schedule", f"expected VAR or VAR=LO:HI, got {text!r}") from None


def _cell_records(settings: ScheduleSettings, grid: ScheduleGrid) -> List[DesignRecord]:
    base = {k: v for k, v in settings.overrides.items() if k != "name"}
    return [build_design(settings.plant, {**base, settings.variable: c.at,
                                          "name": settings.cell_name(i)})
            for i, c in enumerate(grid.cells)]


def _num(v: float) -> str:
    return c_literal(float(v))


def _rows(values, per_row: int = 3) -> str:
    """LIT(v) entries, ``per_row`` to a line (indented for an initialiser)."""
    items = [f"LIT({c_literal(v)})" for v in values]
    return ",\n    ".join(", ".join(items[i:i + per_row]) for i in range(0, len(items), per_row))


def _rpm(unit: str, v: float) -> str:
    return f" ({v * 30.0 / math.pi:.0f} rpm)" if unit == "rad/s" else ""


def scheduler_files(settings: ScheduleSettings, grid: ScheduleGrid,
                    records: List[DesignRecord], cell_methods: List[str],
                    schedule_json: str) -> Dict[str, str]:
    """The scheduler's own files (module docstring), from the grid and the cells' records."""
    name, first = settings.name, records[0]
    digest = hashlib.sha256(schedule_json.encode()).hexdigest()[:16]
    lib_sources = [f"{name}.c"]
    for rec, meth in zip(records, cell_methods):
        entries = manifest(rec.name, qp_files(rec, meth))
        lib_sources += [f"{rec.name}/{f}" for f in files_of(entries, "library", compiled=True)]
    reduced = first.options.estimation.observer == "reduced"
    info = first.info
    cells = [{"name": r.name, "NAME": r.name.upper(), "lo": f"{c.lo:.6g}", "hi": f"{c.hi:.6g}",
              "at": f"{c.at:.6g}", "rpm": _rpm(grid.unit, c.at)}
             for r, c in zip(records, grid.cells)]
    units = lambda us: (sorted(set(us))[0] if len(set(us)) == 1 else ", ".join(us)) or "-"  # noqa: E731
    ctx = {"name": name, "NAME": name.upper(), "plant": first.info.name,
           "default_float": 1 if settings.default_float else 0,
           "digest": digest, "Ts": _num(first.Ts), "rate_hz": f"{1.0 / first.Ts:g}",
           "variable": settings.variable, "unit": grid.unit, "cells": cells,
           "NCELL": len(cells), "NAME_CELL0": cells[0]["NAME"],
           "lo": _num(grid.lo), "hi": _num(grid.hi), "band": _num(grid.hysteresis),
           "edges": " \\\n    ".join(_num(e) + "," for e in grid.edges).rstrip(",") or "0.0",
           "cell_lo": _rows([c.lo for c in grid.cells]),
           "cell_hi": _rows([c.hi for c in grid.cells]),
           "nx": first.model.nx, "ny": first.model.ny, "nu": first.model.nu,
           "nr": first.targets.Hsel.shape[0], "nxa": first.aug.Aaug.shape[0],
           "y_unit": units(info.output_units), "u_unit": units(info.input_units),
           "y_names": ", ".join(info.output_names), "u_names": ", ".join(info.input_names),
           "r_names": ", ".join(info.output_names[i] for i in
                                [int(j) for j in first.targets.Hsel.argmax(axis=1)]),
           "flags": SCHEDULE_FLAGS, "reduced": reduced, "sync": first.sync is not None,
           "rot_floor": _rows([0.5 * abs(c.at) for c in grid.cells]),
           "at_neg": ", ".join("1" if c.at < 0 else "0" for c in grid.cells),
           "exports": ("workspace_size", "init", "step", "active_cell", "get_estimate",
                       "get_targets"),
           "pad": " " * (len(name) + 9), "lib_sources": lib_sources}
    return {f"{name}.h": render("schedule/sched.h.j2", ctx),
            f"{name}_config.h": render("schedule/sched_config.h.j2", ctx),
            f"{name}.c": render("schedule/sched.c.j2", ctx),
            "Makefile": render("schedule/sched_Makefile.j2", ctx),
            f"{name}.cmake": render("schedule/sched_cmake.j2", ctx)}


def _cell_certificate(folders: List[str], record: DesignRecord, design_json: str):
    from ..pipeline import _existing_certificate
    for folder in folders:
        cert = _existing_certificate(folder, record, design_json)
        if cert is not None and not cert.data.get("method_request"):
            return cert
    return None


def _certificates(settings: ScheduleSettings, grid: ScheduleGrid, records, *,
                  recertify: bool, search: Tuple[str, ...], progress, reuse_only: bool) -> list:
    """Each cell's certificate: a current one from ``search``, else certified now."""
    from ..certify.certificate import run_certification
    out = []
    for i, rec in enumerate(records):
        text = rec.to_json()
        cert = None if recertify else _cell_certificate(
            [os.path.join(s, rec.name) for s in search], rec, text)
        if cert is None:
            if reuse_only:
                raise DesignError("certificate", f"{rec.name}: certificate.json missing or out "
                                                 "of date")
            if progress:
                progress(f"{rec.name}: certifying (cell {i + 1} of {len(records)})")
            try:
                cert = run_certification(DesignRecord.from_json(text), text)
            except DesignError as exc:   # name the cell: its speed is part of the cause
                at = grid.cells[i].at
                raise DesignError(exc.field, f"cell {rec.name} ({settings.variable} = "
                                             f"{at:g}{_rpm(grid.unit, at)}): {exc.message}"
                                  ) from None
        out.append(cert)
    return out


#: certificate.json key of a cell's own certified count when the schedule raised it.
OWN_COUNT = "certified_iterations"


def common_counts(certs: list, records: List[DesignRecord]) -> list:
    """The cells' certificates with every dual active-set cell at the largest count of all
    cells, per precision, so that every period costs the same whichever cell runs (fixed
    cost).  A count is raised only where the cell's own certificate scanned it and it met
    the tolerances there (the das certificate passes every larger count it scans); else,
    and with mixed methods, the certificates are returned unchanged."""
    from ..certify.certificate import Certification
    if any(c.method.name != "das" for c in certs):
        return certs
    own = [{p: int(c.data[p].get(OWN_COUNT, c.data[p]["iterations"])) for p in PRECISIONS}
           for c in certs]
    top = {p: max(o[p] for o in own) for p in PRECISIONS}
    out = []
    for cert, rec, o in zip(certs, records, own):
        data = json.loads(json.dumps(cert.data))
        for p in PRECISIONS:
            entry = data[p]
            ok = [s for s in entry["scan"] if s["iterations"] == top[p]
                  and s["max_du0"] <= entry["tol_du0"]
                  and s["max_violation"] <= entry["tol_violation"]]
            if top[p] != o[p] and not ok:
                return certs
            entry["iterations"] = top[p]
            if top[p] != o[p]:
                entry[OWN_COUNT] = o[p]
            else:
                entry.pop(OWN_COUNT, None)
        method = get_method("das")
        data["cost"] = method.cost(spec_from_record(rec),
                                   {"iterations": data[COST_PRECISION]["iterations"]})
        out.append(Certification(data))
    return out


def _adopt_kept(grid: ScheduleGrid, records: List[DesignRecord], search: Tuple[str, ...],
                reuse_only: bool) -> Tuple[ScheduleGrid, List[DesignRecord]]:
    """The grid and cell designs to render: those kept in the first of ``search`` where
    they are the same as the ones built now (within the design tolerance: the last bits
    depend on the CPU's BLAS kernel), else the ones built now (``reuse_only``: a
    DesignError naming what moved)."""
    from ..design.drift import adopt_kept, drift, drift_text
    for folder in search[:1]:
        try:
            with open(os.path.join(folder, SCHEDULE_JSON), encoding="utf-8") as fh:
                kept = json.load(fh)["grid"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        moved = drift(grid.to_dict(), kept)
        if not moved:
            grid = ScheduleGrid.from_dict(kept)
        elif reuse_only:
            raise DesignError("schedule", drift_text(moved, "schedule.json's grid"))
    out = []
    for rec in records:
        adopted, _, moved = adopt_kept(rec, [os.path.join(s, rec.name) for s in search])
        if moved and reuse_only:
            raise DesignError("design", f"{rec.name}: {drift_text(moved)}")
        out.append(adopted)
    return grid, out


def render_scheduled(settings: ScheduleSettings, *, recertify: bool = False,
                     search: Tuple[str, ...] = (), progress=None,
                     reuse_only: bool = False) -> Tuple[Dict[str, str], dict]:
    """Every file of the scheduled folder, and schedule.json's content.

    ``search`` are folders whose cell certificates may be reused when current;
    ``reuse_only`` reports a missing or stale certificate instead of certifying.
    """
    from ..pipeline import render_all
    grid, _ = choose_grid(settings.plant, {k: v for k, v in settings.overrides.items()
                                           if k != "name"}, settings.variable, settings.lo,
                          settings.hi, model_tol=settings.model_tol,
                          peak_max_dB=settings.peak_max_dB, hysteresis=settings.hysteresis)
    records = _cell_records(settings, grid)
    check_cells(records)
    for r in records:
        check_generatable(r)
    grid, records = _adopt_kept(grid, records, search, reuse_only)
    certs = common_counts(_certificates(settings, grid, records, recertify=recertify,
                                        search=search, progress=progress,
                                        reuse_only=reuse_only), records)
    files: Dict[str, str] = {}
    cells_info = []
    for rec, cert in zip(records, certs):
        for fname, body in render_all(rec, cert, settings.default_float).items():
            files[f"{rec.name}/{fname}"] = body
        cells_info.append({"name": rec.name, "method": cert.method.name,
                           "counts": {p: dict(cert.schedule().of(p)) for p in PRECISIONS}})
    data = {"kind": "scheduled", "name": settings.name, "settings": settings.to_dict(),
            "grid": grid.to_dict(), "cells": cells_info,
            "common_counts": all(c.method.name == "das" for c in certs) and len(
                {c.data["float"]["iterations"] for c in certs}) == 1}
    text = json.dumps(data, indent=1, sort_keys=True) + "\n"
    files[SCHEDULE_JSON] = text
    files.update(scheduler_files(settings, grid, records,
                                 [c["method"] for c in cells_info], text))
    return files, data


def generate_scheduled(settings: ScheduleSettings, out_dir: str, *, recertify: bool = False,
                       progress=None) -> Tuple[List[str], dict]:
    """Choose the grid, design and certify every cell (or reuse current certificates in
    ``out_dir``), render and write the scheduled folder."""
    from ..pipeline import checked_in_root
    check_out_dir(out_dir)
    files, data = render_scheduled(settings, recertify=recertify, progress=progress,
                                   search=(out_dir, os.path.join(checked_in_root(),
                                                                 settings.name)))
    return write_tree(out_dir, files), data


def checked_in_settings(name: str) -> "ScheduleSettings":
    """The settings of the checked-in scheduled controller ``name``."""
    plant, sets, var = CHECKED_IN_SCHEDULED[name]
    _, lo, hi = parse_schedule(plant, var)
    return ScheduleSettings(plant, dict(sets), var, lo, hi)


def check_scheduled(root: str) -> List[str]:
    """Problems with the checked-in scheduled controllers under ``root`` (empty: current);
    certificates are reused, never re-run."""
    from ..codegen.writer import differences
    problems = []
    for name in CHECKED_IN_SCHEDULED:
        out_dir = os.path.join(root, name)
        try:
            files, _ = render_scheduled(checked_in_settings(name), search=(out_dir,),
                                        reuse_only=True)
        except DesignError as exc:
            problems.append(f"{name}: {exc.message}")
            continue
        problems += [f"{name}/{d}" for d in differences(out_dir, files)]
    return problems


__all__ = ["CHECKED_IN_SCHEDULED", "check_scheduled", "checked_in_settings",
           "generate_scheduled", "parse_schedule", "render_scheduled", "scheduler_files"]
