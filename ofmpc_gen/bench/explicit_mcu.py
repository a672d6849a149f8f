"""Explicit MPC on the Cortex-M: the law of :mod:`.explicit` as C, measured like our solver.

:func:`explicit_case` enumerates a generated folder's law over its declared region,
checks it against the exact QP (uniform points of the region and the closed loop's own g),
writes a copy of the folder whose ``<name>_qp.c`` is the law (``templates/bench/
explicit_qp.c.j2``: same header, same ``<name>_qp_das_solve``) and measures that copy with
:func:`~.mcu.bench_folder` on the same calls as the generated solver: the Cortex-M4F
float build, ``step`` and ``qp_solve``, instructions, flash and RAM.
"""
from __future__ import annotations

import os
import shutil
from typing import Optional

import numpy as np

from ..codegen.env import render
from ..codegen.literals import literals
from .explicit import ExplicitLaw, enumerate_law, law_error, order_by_share
from .explicit_tree import SearchTree, build_tree, leaf_points

#: Time budget of the enumeration per folder [s]; a law not found within it is not small.
ENUMERATION_SECONDS = 120.0
#: Uniform points of the region the law is checked on.
CHECK_POINTS = 2000
#: Regions (the most frequent) tested before the search tree: 1 on amb_1dof took the
#: closed loop's median from 3,477 to 2,482 M4F instructions but the worst case from 3,477
#: to 3,586 (the region's 24 rows on every call; rolled loops); a period needs the worst.
DIRECT = 0
#: The region test's tolerance, in ulps of the build of the largest |phi| over the region.
TOL_ULPS = 64.0
#: g's distance from the range of the region's map, in ulps of max |g|, beyond which the
#: law does not answer (status NOT_CONVERGED).
RANGE_ULPS = 1024.0


def _lines(values, per_line: int = 6) -> list:
    vals = [f"LIT({v})," for v in literals(values)]
    return [" ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)] or ["0"]


def render_law(law: ExplicitLaw, tree: SearchTree, name: str, Gn: np.ndarray) -> str:
    """The C of ``law`` and its search ``tree`` as ``<name>_qp.c`` (rows scaled to unit
    norm in phi)."""
    rows, rhs, starts, gain, offs = [], [], [0], [], []
    for cr in law.regions:
        nrm = np.linalg.norm(cr.R, axis=1)
        rows.append(cr.R / nrm[:, None])
        rhs.append(cr.r / nrm)
        starts.append(starts[-1] + cr.R.shape[0])
        gain.append(cr.F)
        offs.append(cr.f)
    P = law.U.T @ Gn
    phi_max = float(np.linalg.norm(P, 2) * np.sqrt(Gn.shape[1]))
    tol = {p: TOL_ULPS * float(np.finfo(t).eps) * phi_max
           for p, t in (("float", np.float32), ("double", np.float64))}
    if starts[-1] > 65535 or tree.h.shape[0] > 32767:
        raise ValueError(f"the law's {starts[-1]} rows / {tree.h.shape[0]} tree nodes pass "
                         "the C tables' index types (unsigned short / short)")
    start_vals = [", ".join(str(s) for s in starts[i:i + 16]) + ","
                  for i in range(0, len(starts), 16)]
    ctx = {"name": name, "prefix": name.upper(), "nreg": len(law.regions), "nv": Gn.shape[0],
           "nphi": law.U.shape[1], "tol_float": repr(tol["float"]),
           "range_float": repr(RANGE_ULPS * float(np.finfo(np.float32).eps)),
           "range_double": repr(RANGE_ULPS * float(np.finfo(np.float64).eps)),
           "tol_double": repr(tol["double"]), "u_t": _lines(law.U.T),
           "row_start": start_vals, "rows": _lines(np.vstack(rows)),
           "rhs": _lines(np.concatenate(rhs)), "gain": _lines(np.concatenate(gain)),
           "offs": _lines(np.concatenate(offs))}
    h, c, nxt = tree.h, tree.c, np.stack([tree.left, tree.right], axis=1)
    if h.shape[0] == 0:                       # one region: one test that leads to it
        h, c, nxt = np.zeros((1, law.U.shape[1])), np.zeros(1), np.array([[-1, -1]])
    nxt = [", ".join(str(int(v)) for v in row) + "," for row in nxt.reshape(-1, 16)] \
        if nxt.size % 16 == 0 else [", ".join(str(int(v)) for v in nxt.reshape(-1)) + ","]
    ctx.update(nnode=h.shape[0], depth=tree.depth, node_h=_lines(h), node_c=_lines(c),
               node_next=nxt, ndirect=DIRECT)
    return render("bench/explicit_qp.c.j2", ctx)


def explicit_folder(ctrl_dir: str, law: ExplicitLaw, tree: SearchTree, name: str,
                    Gn: np.ndarray, out_dir: str) -> str:
    """A copy of ``ctrl_dir`` in ``out_dir`` whose QP solver is ``law``; its path."""
    dst = os.path.join(out_dir, os.path.basename(os.path.normpath(ctrl_dir)))
    if os.path.isdir(dst):
        shutil.rmtree(dst)
    shutil.copytree(ctrl_dir, dst)
    with open(os.path.join(dst, f"{name}_qp.c"), "w", encoding="utf-8") as fh:
        fh.write(render_law(law, tree, name, Gn))
    return dst


def explicit_case(ctrl_dir: str, steps: int, work: str, log=None,
                  seconds: float = ENUMERATION_SECONDS) -> dict:
    """The explicit law of one folder, its check against the exact QP and its Cortex-M4F
    rows (``{"skipped": why}`` where exact certification does not apply or the law is not
    found within ``seconds``)."""
    from ..certify.exact_cert import _region, applies
    from ..design.record import DesignRecord
    from ..codegen.manifest import folder_kind
    from .mcu import bench_folder, mcu_inputs
    if folder_kind(ctrl_dir) != "mpc":
        return {"skipped": f"explicit MPC is of one MPC folder's QP, not of a "
                           f"{folder_kind(ctrl_dir)} folder"}
    with open(os.path.join(ctrl_dir, "design.json"), encoding="utf-8") as fh:
        design_json = fh.read()
    why = applies(DesignRecord.from_json(design_json))
    if why is not None:
        return {"skipped": f"explicit MPC over the region does not apply: {why}"}
    record, model, Gt, half = _region(design_json)
    Gn = Gt * half[None, :]
    law = enumerate_law(record.name, model, Gn, seconds)
    out = {"regions": len(law.regions), "rows": int(sum(c.R.shape[0] for c in law.regions)),
           "phi": int(law.U.shape[1]), "seconds": round(law.seconds, 1),
           "facets_crossed": law.facets_crossed, "unresolved_crossings": law.unresolved}
    if not law.finished:
        return {**out, "skipped": f"no law: {law.why} ({len(law.regions)} regions in "
                                  f"{law.seconds:.0f} s)"}
    order_by_share(law, Gn)
    rng = np.random.default_rng(7)
    _, gs = mcu_inputs(ctrl_dir, steps)
    out["check_region"] = law_error(law, model, rng.uniform(-1.0, 1.0,
                                                             (CHECK_POINTS, Gn.shape[1])) @ Gn.T)
    out["check_closed_loop"] = law_error(law, model, gs)
    tree = build_tree(law, Gn, direct=DIRECT)
    out.update(nodes=int(tree.h.shape[0]), depth=int(tree.depth), leaves=len(tree.leaves))
    folder = explicit_folder(ctrl_dir, law, tree, record.name, Gn, work)
    case = bench_folder(folder, steps, builds=(("cortex-m4f", "float"),), log=log,
                        work=os.path.join(work, "mcu"))
    out["rows_mcu"] = case.get("rows", [])
    if "skipped" in case:
        out["skipped"] = case["skipped"]
    else:
        out["worst"] = _worst_case(folder, law, tree, Gn, os.path.join(work, "worst"))
    return out


def _worst_case(folder: str, law: ExplicitLaw, tree: SearchTree, Gn: np.ndarray,
                work: str) -> dict:
    """Cortex-M4F float instructions of ``qp_solve`` at the centres of the regions tested
    before the tree and at a point inside every leaf's cell: a leaf's work is the same on
    all its points, so their max is the worst case over the region (leaves without an
    interior point, reached only on a boundary, are counted)."""
    from ..toolchain.mcu import compile_objects
    from ..toolchain.qemu import measure
    pts, thin = leaf_points(law, tree, Gn)
    pts = np.vstack([law.regions[i].centre[None, :] for i in range(DIRECT)] + [pts])
    objs = compile_objects(folder, "cortex-m4f", "float", os.path.join(work, "obj"))
    c = measure(folder, objs, pts, target="cortex-m4f", precision="float",
                function="qp_solve", work=os.path.join(work, "run"))
    counts = np.asarray(c.counts)
    return {"leaves_measured": int(counts.size), "leaves_thin": len(thin),
            "max": int(counts.max()), "min": int(counts.min()),
            "status_ok": int(np.sum(np.asarray(c.status) == 0)),
            "flash_bytes": int(c.footprint["flash_bytes"])}


def add_explicit(report: dict, dirs, steps: int, work: Optional[str] = None, log=None) -> dict:
    """``report`` of :func:`~.mcu.run_mcu_bench` with an ``explicit`` entry per folder
    (:func:`explicit_case`) and ``ok`` false if an emulated output of the law differs
    from the host's."""
    from ..toolchain.emulate import work_dir
    for d, case in zip(dirs, report.get("cases", [])):
        if "skipped" in case:
            continue
        with work_dir(None if work is None else os.path.join(work, "explicit",
                                                              os.path.basename(d)),
                      "ofmpc_explicit_") as wd:
            case["explicit"] = explicit_case(d, steps, wd, log)
        rows = case["explicit"].get("rows_mcu", [])
        report["ok"] = report.get("ok", True) and all(r["host_identical"] for r in rows)
    return report


def format_explicit_lines(report: dict) -> list:
    """The lines of every folder's explicit entry, for under the MCU table."""
    return [line for case in report.get("cases", []) if "explicit" in case
            for line in format_explicit(case["controller"], case["explicit"])]


def format_explicit(controller: str, e: dict) -> list:
    """Lines of the MCU table on one folder's explicit MPC entry."""
    if "regions" not in e or "check_region" not in e:
        return [f"explicit MPC of {controller}: {e.get('skipped', 'not run')}"]
    out = [f"explicit MPC of {controller}: {e['regions']} critical regions ({e['rows']} rows "
           f"on {e['phi']} coordinates of g) in {e['seconds']:.1f} s; against the exact QP "
           f"max |z - z*| {e['check_region']['max_abs_error']:.1e} on "
           f"{e['check_region']['points']} uniform points of the region "
           f"({e['check_region']['outside']} outside every region), "
           f"{e['check_closed_loop']['max_abs_error']:.1e} on the closed loop's "
           f"{e['check_closed_loop']['points']} (double, Python)"
           + (f"; {e['unresolved_crossings']} facet crossings met only degenerate active sets"
              if e.get("unresolved_crossings") else "")]
    if "skipped" in e:
        return out + [f"  not measured: {e['skipped']}"]
    from .mcu import _table_line
    out += [_table_line(controller, r, f"{controller} (explicit)") for r in e["rows_mcu"]]
    w = e["worst"]
    out.append(f"  search tree: {e['nodes']} nodes, depth {e['depth']}, {e['leaves']} leaves; "
               f"qp_solve at a point of each of {w['leaves_measured']} leaves (M4F float): "
               f"{w['min']:,} .. {w['max']:,} instructions, the worst case over the region "
               f"({w['leaves_thin']} leaves reached only on a boundary not measured); "
               f"flash {w['flash_bytes']:,} B")
    return out


__all__ = ["ENUMERATION_SECONDS", "add_explicit", "explicit_case", "explicit_folder",
           "format_explicit", "format_explicit_lines", "render_law"]
