"""Run the benchmark for one controller: every solver on the same instances.

Rows (dicts) per solver: instructions per solve (callgrind, median / p99 / max),
wall-clock per solve (per-instance median over the repetitions on a pinned core;
median / p99 / max over instances), iterations, max |du_0| against the exact
reference.  Ours: the QP alone and the whole ``step``, double and float.
"""
from __future__ import annotations

import os
import platform
from dataclasses import dataclass
from typing import Dict, List, Optional

import numpy as np

from ..certify.schedules import certify_schedule
from ..certify.certificate import CERT_ITERATIONS, CERT_STEPS, Certification
from .harness import HOST_FLAGS, run_callgrind, run_timing
from .instances import InstanceSet
from ..codegen.qp import Schedule
from ..certify.certificate import fixed_schedule
from .ours import build_ours, certified_iterations, write_controller
from .peers_c import build_daqp, build_osqp_codegen
from .peers_py import PEERS, run_peer


@dataclass
class BenchOptions:
    """How much to measure."""

    reps_c: int = 50          # repetitions per instance, C solvers
    reps_py: int = 5          # repetitions per instance, Python solvers
    cg_instances: int = 1000  # instances run under callgrind (evenly spaced subset)
    certify: bool = True      # certify on the bench instances when no certificate matches
    iterations: Optional[int] = None  # force this count (both precisions)
    python_peers: bool = True
    c_peers: bool = True
    cc: Optional[str] = None


def _stats(x) -> Dict[str, Optional[float]]:
    if x is None or len(x) == 0:
        return {"min": None, "median": None, "p99": None, "max": None}
    x = np.asarray(x, float)
    return {"min": float(np.min(x)), "median": float(np.median(x)),
            "p99": float(np.percentile(x, 99)), "max": float(np.max(x))}


def _row(solver: str, lang: str, inst: InstanceSet, z, iters, tmed, instr=None,
         note: str = "", du0: bool = True) -> dict:
    nu = inst.nu
    err = float(np.max(np.abs(np.asarray(z)[:, :nu] - inst.z_ref[:, :nu]))) if du0 else None
    it = np.abs(np.asarray(iters, float))
    return {"solver": solver, "lang": lang, "instructions": _stats(instr),
            "time_us": {k: (v / 1e3 if v is not None else None)
                        for k, v in _stats(tmed).items()},
            "iterations": {"median": float(np.median(it)), "max": float(np.max(it))},
            "failed": int(np.sum(np.asarray(iters) < 0)), "max_du0": err, "note": note}


def _subset(n: int, k: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, k)).round().astype(int))


def choose_iterations(inst: InstanceSet, do_certify: bool, work: str,
                      forced: Optional[int] = None):
    """(Certification, source text): ``forced``, else the checked-in certificate, else
    certified on the bench instances (certify_schedule, k <= 20, s <= 10), else 14;
    without ``do_certify`` a stale certificate of the same name is used before 14."""
    if forced is not None:
        k = int(forced)
        return fixed_schedule(inst.design, k, method="ipm"), f"fixed {k} (--iterations)"
    cert, src = certified_iterations(inst.design, stale_ok=not do_certify)
    if not src.startswith("fixed") or not do_certify:
        return cert, src
    counts, notes = {}, []
    for prec in ("double", "float"):
        c = certify_schedule(inst.problem, gs=inst.gs, refs=inst.extra["refs"], precision=prec,
                             workdir=os.path.join(work, f"certify_{prec}"),
                             iterations=CERT_ITERATIONS, steps=CERT_STEPS)
        k = c.iterations if c.iterations is not None else 14
        counts[prec] = {"iterations": int(k), "polish_steps": int(c.polish_steps)}
        notes.append(f"{prec} ({k}, {c.polish_steps})" + ("" if c.iterations is not None
                                                          else " (none certified)"))
    cert = Certification.uncertified(inst.design, Schedule("ipm", counts["double"], counts["float"]),
                                     "certified on the bench instances only")
    return cert, "certified on the bench instances: " + ", ".join(notes)


def _c_rows(progs: Dict[str, object], inst: InstanceSet, opts: BenchOptions, work: str,
            labels: Dict[str, str]) -> List[dict]:
    rows, cg = [], _subset(len(inst.gs), opts.cg_instances)
    for key, prog in progs.items():
        step = key.startswith("ours_step")
        data = inst.ys if step else inst.gs
        sub = np.arange(len(data)) if step else cg
        r = run_timing(prog, data, opts.reps_c, work)
        ic = run_callgrind(prog, data[sub] if not step else data[:min(len(data),
                                                                     opts.cg_instances)], work)
        rows.append(_row(labels[key], "C", inst, r.out, r.iterations, r.t_median, ic,
                         du0=not step))
    return rows


def bench_case(inst: InstanceSet, work: str, opts: BenchOptions) -> dict:
    """All rows for one controller, plus what was skipped and why."""
    os.makedirs(work, exist_ok=True)
    d, spec = inst.design, inst.problem.spec
    cert, src = choose_iterations(inst, opts.certify, work, opts.iterations)
    ctrl = write_controller(d, os.path.join(work, "controller"), cert)
    sched = cert.schedule()
    ours = build_ours(ctrl, d.name, os.path.join(work, "ours"), spec.nv, spec.nu, opts.cc)
    progs = {f"ours_{k}": v for k, v in ours.items()}
    labels = {"ours_qp_double": "ours QP (double)", "ours_qp_float": "ours QP (float)",
              "ours_step_double": "ours step (double)", "ours_step_float": "ours step (float)",
              "daqp_c": "DAQP (C)", "osqp_c": "OSQP codegen (C)"}
    skipped = {}
    if opts.c_peers:
        for key, builder in (("daqp_c", build_daqp), ("osqp_c", build_osqp_codegen)):
            try:
                prog, why = builder(spec, os.path.join(work, key), opts.cc)
            except Exception as exc:  # noqa: BLE001 - a peer that fails to build is skipped
                prog, why = None, f"build failed: {str(exc).splitlines()[0][:200]}"
            if prog is None:
                skipped[labels[key]] = why
            else:
                progs[key] = prog
    rows = _c_rows(progs, inst, opts, os.path.join(work, "runs"), labels)
    if opts.python_peers:
        for name, (factory, what) in PEERS.items():
            try:
                solve = factory(spec)
            except Exception as exc:  # noqa: BLE001 - ImportError or a setup failure
                skipped[name] = f"{type(exc).__name__}: {str(exc)[:160]}"
                continue
            z, it, tm, _ = run_peer(solve, inst.gs, opts.reps_py)
            rows.append(_row(name, "Python", inst, z, it, tm, note=what))
    return {"controller": d.name, "label": inst.label, "nv": spec.nv, "nc": spec.nc,
            "instances": len(inst.gs), "closed_loop_instances": inst.n_closed_loop,
            "step_instances": len(inst.ys), "active_fraction": inst.active_fraction,
            "iterations": {"double": sched.double["iterations"],
                           "float": sched.float["iterations"],
                           "polish_steps": {"double": sched.double.get("polish_steps"),
                                            "float": sched.float.get("polish_steps")},
                           "method": sched.method, "source": src},
            "rows": rows, "skipped": skipped}


def environment() -> dict:
    """Machine and flags, for the report."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "flags": " ".join(HOST_FLAGS), "python": platform.python_version(),
            "timing": "per-instance median over the repetitions, pinned core (taskset)",
            "instructions": "valgrind callgrind Ir per solve"}
