"""The sweep orchestrator: candidates -> tasks on an engine -> rows on disk -> table,
Pareto front, best candidate.

    spec = SweepSpec(plant="amb_cone", axes=parse_axes(["alpha=0.2,0.5", "rho=1,3"], None))
    summary = run_sweep(spec, "sweeps/cone", scheduler="local")

What a sweep writes is listed in :mod:`.store`; besides the table: ``pareto.csv`` (the
front), ``figs/pareto_*.png``, ``summary.json`` and ``best/`` (the recommended candidate's
``design.json`` and ``settings.json``, for ``cli.py generate PLANT --config
best/settings.json --out DIR``).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

from ..progress import bar
from .engine import open_engine
from .metrics import BY_NAME, DEFAULT_GROUPS, columns
from .pareto import best as pick_best
from .pareto import front as pareto_front
from .pareto import plot as pareto_plot
from .space import candidate_key, candidates
from .store import Store, table, write_table
from .task import evaluate

#: Pareto metrics when ``--pareto`` is not given: those of these that are measured (else
#: every numeric metric measured).
DEFAULT_PARETO = ("sens_peak_dB", "load_peak_rel", "load_settle_s", "mc_worst_dev_um",
                  "m4f_step_instr")


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs.

    Attributes
    ----------
    plant : str
        Plant name, ``.py`` path (made absolute) or ``module:ATTR``.
    axes : tuple of Axis
        The grid.
    fixed : dict
        Settings every candidate shares (``--config``, ``--set``).
    groups : tuple of str
        Metric groups.
    random_k : int or None
        Draw this many candidates instead of the whole grid.
    seed : int
        Seed of the random draws and of the Monte Carlo.
    generate : bool
        Generate and certify every candidate's C.
    quick : bool
        Shortened Monte Carlo draws.
    mc_draws : int
        Monte Carlo draws per candidate.
    pareto : tuple of str
        Metrics of the front (default: :data:`DEFAULT_PARETO` that are measured).
    best_by : str or None
        Pick the best by this metric instead of the front's knee.
    """

    plant: str
    axes: tuple = ()
    fixed: Dict[str, Any] = field(default_factory=dict)
    groups: tuple = DEFAULT_GROUPS
    random_k: Optional[int] = None
    seed: int = 6
    generate: bool = False
    quick: bool = False
    mc_draws: int = 200
    pareto: tuple = ()
    best_by: Optional[str] = None

    def task_config(self) -> dict:
        """What, besides plant, settings and seed, a task's result depends on."""
        groups = list(self.groups) + (["cert"] if self.generate and "cert" not in self.groups
                                      else [])
        cfg = {"groups": groups, "generate": self.generate}
        if "mc" in groups:
            cfg.update(quick=self.quick, mc_draws=self.mc_draws)
        return cfg

    def metric_columns(self) -> tuple:
        """The table's metric columns."""
        return columns(self.task_config()["groups"])

    def pareto_metrics(self) -> tuple:
        """The front's metrics."""
        if self.pareto:
            return tuple(self.pareto)
        cols = self.metric_columns()
        return tuple(m for m in DEFAULT_PARETO if m in cols) or \
            tuple(m for m in cols if BY_NAME[m].sense)

    def to_json(self) -> dict:
        """The spec as JSON (sweep.json)."""
        return {"plant": self.plant, "fixed": self.fixed, "random": self.random_k,
                "axes": [{"key": a.key, "values": list(a.values), "lo": a.lo, "hi": a.hi,
                          "log": a.log} for a in self.axes],
                "groups": list(self.groups), "seed": self.seed, "generate": self.generate,
                "quick": self.quick, "mc_draws": self.mc_draws,
                "pareto": list(self.pareto_metrics()), "best_by": self.best_by}


def plan(spec: SweepSpec) -> List[dict]:
    """The candidates, in order: {"settings", "key"}."""
    cfg = spec.task_config()
    return [{"settings": s, "key": candidate_key(spec.plant, s, spec.seed, cfg)}
            for s in candidates(spec.axes, spec.fixed, spec.random_k, spec.seed)]


def _execute(spec: SweepSpec, store: Store, todo: List[dict], scheduler: str,
             n_workers: Optional[int], total: int) -> Dict[str, Any]:
    """Run the ``todo`` candidates; returns {"engine", "workers", "lost"}."""
    cfg = spec.task_config()
    jobs = []
    for c in todo:
        extra = {"key": c["key"], "gen_dir": os.path.join(store.out, "gen")} \
            if spec.generate else {}
        jobs.append((spec.plant, c["settings"], spec.seed, {**cfg, **extra}))
    lost, failed = [], 0
    with open_engine(scheduler, n_workers, len(todo)) as eng, \
            bar(total, "sweep", "candidate", initial=total - len(todo)) as b:
        for i, row, err in eng.run(evaluate, jobs):
            if err is not None:
                lost.append(f"{todo[i]['key']}: {type(err).__name__}: {err}")
            else:
                store.put(todo[i]["key"], todo[i]["settings"], row)
                failed += row.get("status") != "ok"
            b.update()
            b.set_postfix_str(f"{failed} failed")
        return {"engine": getattr(eng, "label", eng.name), "workers": eng.workers, "lost": lost}


def _best_files(store: Store, spec: SweepSpec, settings: dict) -> dict:
    from ..codegen.writer import write_file
    from ..design.build import build_design
    os.makedirs(os.path.join(store.out, "best"), exist_ok=True)
    design = write_file(os.path.join(store.out, "best", "design.json"),
                        build_design(spec.plant, settings).to_json())
    config = store.write_json(os.path.join("best", "settings.json"), settings)
    return {"design": design, "settings_file": config,
            "generate": f"python cli.py generate {spec.plant} --config {config} --out DIR"}


def finish(spec: SweepSpec, store: Store, cands: Sequence[dict]) -> dict:
    """Table, front, plots and best candidate of the rows on disk; the summary."""
    done = store.done()
    params = [a.key for a in spec.axes]
    metrics = spec.metric_columns()
    rows = table(cands, [done.get(c["key"]) for c in cands], params, metrics)
    pm = spec.pareto_metrics()
    front_ids = pareto_front(rows, pm)
    best_id = pick_best(rows, pm, front_ids, spec.best_by)
    for r in rows:
        r["pareto"], r["best"] = r["id"] in front_ids, r["id"] == best_id
    cols = ["id", "key", *params, "status", "error", *metrics, "pareto", "best"]
    paths = write_table(store.out, "results", rows, cols)
    paths += write_table(store.out, "pareto", [r for r in rows if r["pareto"]], cols)
    figs = pareto_plot(rows, pm, front_ids, best_id, os.path.join(store.out, "figs"),
                       f"{spec.plant}: {len(rows)} candidates") if len(pm) >= 2 else []
    summary = {"plant": spec.plant, "candidates": len(rows),
               "ok": sum(r["status"] == "ok" for r in rows),
               "failed": [{"id": r["id"], "error": r["error"]} for r in rows
                          if r["status"] == "failed"],
               "missing": sum(r["status"] == "missing" for r in rows),
               "pareto_metrics": list(pm), "pareto": front_ids, "best": None,
               "tables": paths, "figures": [os.path.relpath(f, store.out) for f in figs]}
    if best_id is not None:
        b = rows[best_id]
        summary["best"] = {"id": best_id, "settings": cands[best_id]["settings"],
                           "metrics": {m: b[m] for m in metrics},
                           **_best_files(store, spec, cands[best_id]["settings"])}
    return summary


def run_sweep(spec: SweepSpec, out: str, scheduler: str = "local",
              n_workers: Optional[int] = None) -> dict:
    """Run (or resume) the sweep ``spec`` in folder ``out``; returns its summary.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    out : str
        Its folder: finished candidates found there are not run again.
    scheduler : str
        ``serial``, ``local`` or a Dask scheduler address.
    n_workers : int, optional
        LocalCluster size (default: the usable cores).

    Returns
    -------
    dict
        The summary also written to ``out/summary.json`` (plus ``ran``, ``resumed``,
        ``engine``, ``wall_s``, which are not in the file's table).
    """
    t0 = time.perf_counter()
    store = Store(out)
    store.write_json("sweep.json", spec.to_json())
    cands = plan(spec)
    done = store.done()
    todo = [c for c in cands if c["key"] not in done]
    info = {"engine": "none (everything was done)", "workers": 0, "lost": []}
    if todo:
        info = _execute(spec, store, todo, scheduler, n_workers, len(cands))
    summary = finish(spec, store, cands)
    store.write_json("summary.json", summary)
    summary.update(ran=len(todo) - len(info["lost"]), resumed=len(cands) - len(todo),
                   wall_s=time.perf_counter() - t0, **info)
    return summary


__all__ = ["DEFAULT_PARETO", "SweepSpec", "finish", "plan", "run_sweep"]
