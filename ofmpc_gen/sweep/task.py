"""One candidate of a sweep: a pure function of (plant, settings, seed, configuration).

:func:`evaluate` designs the candidate, measures the requested metric groups and, with
``generate``, writes its certified C (:func:`ofmpc_gen.pipeline.generate`) and measures
that.  It never raises: a candidate the design refuses (``alpha = 0``: the MPC does not
stabilise the plant) or whose measurement fails is a row with ``status = "failed"`` and the
message, and the sweep goes on.  Inside it every :func:`ofmpc_gen.workers.parallel_map`
runs in the task's own process (the sweep's parallelism is across candidates) and no
progress is drawn.
"""
from __future__ import annotations

import os
import shutil
import time
from typing import Any, Dict, Mapping

from ..errors import DesignError
from ..progress import quiet
from ..workers import use_engine
from .metrics import DESIGN_GROUPS, GENERATED_GROUPS

#: Closed-loop periods replayed for the instruction counts (the certificate's run).
COST_STEPS = 20


def _message(exc: BaseException) -> str:
    if isinstance(exc, DesignError):
        return str(exc)
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".strip()


def _cost(folder: str, work: str, groups) -> Dict[str, Any]:
    """x86 (callgrind, double) and Cortex-M4F (QEMU, float) instructions of ``step``."""
    from ..bench.mcu import mcu_inputs
    from ..design.record import load_record
    out: Dict[str, Any] = {}
    ys, gs = mcu_inputs(folder, COST_STEPS)
    if "x86" in groups:
        from ..bench.harness import run_callgrind
        from ..bench.ours import build_ours
        rec = load_record(folder)
        progs = build_ours(folder, rec.name, os.path.join(work, "x86"), gs.shape[1], rec.model.nu)
        counts = run_callgrind(progs["step_double"], ys, os.path.join(work, "x86"))
        out["x86_step_instr"] = None if counts is None else int(max(counts))
    if "m4f" in groups:
        from ..toolchain.qemu import count_calls
        cc = count_calls(folder, ys, target="cortex-m4f", precision="float", function="step",
                         work=os.path.join(work, "m4f"))
        out["m4f_step_instr"] = int(cc.summary()["max"])
        out["m4f_flash_bytes"] = int(cc.footprint["flash_bytes"])
    return out


def _generated(plant: str, settings: Mapping[str, Any], cfg: Mapping[str, Any]) -> dict:
    from ..pipeline import generate
    folder = os.path.join(cfg["gen_dir"], cfg["key"])
    _, cert = generate(plant, dict(settings), folder)
    out: Dict[str, Any] = {"qp_iter_double": int(cert.data["double"]["iterations"]),
                           "qp_iter_float": int(cert.data["float"]["iterations"])}
    groups = [g for g in cfg["groups"] if g in ("x86", "m4f")]
    if groups:
        work = os.path.join(cfg["gen_dir"], ".work-" + cfg["key"])
        try:
            out.update(_cost(folder, work, groups))
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return out


def evaluate(plant: str, settings: Mapping[str, Any], seed: int,
             config: Mapping[str, Any]) -> dict:
    """Design and measure one candidate.

    Parameters
    ----------
    plant : str
        Registered name, absolute ``.py`` path or ``module:ATTR``.
    settings : mapping
        Design options and plant parameters of the candidate.
    seed : int
        Seed of the Monte Carlo draws.
    config : mapping
        ``groups`` (metric groups), ``quick``, ``mc_draws``; with ``generate``: ``gen_dir``
        and ``key`` (the candidate's folder is ``gen_dir/key``).

    Returns
    -------
    dict
        ``status`` ("ok" or "failed"), ``error`` (the message, "" when ok), ``seconds``
        (wall time, not part of the table) and the metric columns measured.
    """
    t0 = time.perf_counter()
    row: Dict[str, Any] = {"status": "ok", "error": ""}
    with quiet(), use_engine("serial"):
        stage = "design"
        try:
            from ..design.build import build_design
            d = build_design(plant, dict(settings))
            done = set()
            for group in config["groups"]:
                fn = DESIGN_GROUPS.get(group)
                if fn is None or fn in done:
                    continue
                stage = group
                row.update(fn(d, seed, config))
                done.add(fn)
            if config.get("generate"):
                stage = "generate"
                row.update(_generated(plant, settings, config))
        except Exception as exc:  # one candidate's failure is its row, never the sweep's
            row.update(status="failed", error=f"{stage}: {_message(exc)}")
    row["seconds"] = time.perf_counter() - t0
    return row


__all__ = ["COST_STEPS", "GENERATED_GROUPS", "evaluate"]
