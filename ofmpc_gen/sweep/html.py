"""The sweep's section of ``report --html --sweep DIR``: what was swept, the Pareto plots,
the front and the recommended candidate, read from the sweep's folder alone."""
from __future__ import annotations

import csv
import json
import os

from ..errors import DesignError
from ..sim.html import Section


def _read(path: str, what: str):
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh) if path.endswith(".json") else list(csv.DictReader(fh))
    except (OSError, ValueError) as exc:
        raise DesignError("--sweep", f"cannot read the sweep's {what} {path!r}: {exc}") from None


def _num(text: str):
    try:
        return float(text) if text not in ("", None) else None
    except ValueError:
        return text


def sweep_section(sweep_dir: str) -> Section:
    """The report section of the sweep in ``sweep_dir`` (DesignError if it is none)."""
    if not os.path.isfile(os.path.join(sweep_dir, "summary.json")):
        raise DesignError("--sweep", f"{sweep_dir!r} holds no summary.json: run "
                                     "'cli.py sweep PLANT ... --out DIR' first")
    summary = _read(os.path.join(sweep_dir, "summary.json"), "summary")
    spec = _read(os.path.join(sweep_dir, "sweep.json"), "spec")
    rows = _read(os.path.join(sweep_dir, "results.csv"), "table")
    axes = [a["key"] for a in spec["axes"]]
    pm = summary["pareto_metrics"]
    grid = "; ".join(f"{a['key']} in " + (", ".join(json.dumps(v) for v in a["values"])
                                          if a["values"] else f"[{a['lo']}, {a['hi']}]")
                     for a in spec["axes"]) or "the fixed settings only"
    paras = [f"Sweep of {spec['plant']}: {summary['candidates']} candidates "
             f"({'random draws' if spec['random'] else 'full grid'}: {grid}; shared settings "
             f"{json.dumps(spec['fixed'], sort_keys=True)}); metric groups "
             f"{', '.join(spec['groups'])}{', generated + certified' if spec['generate'] else ''}"
             f". {summary['ok']} designed and measured, {len(summary['failed'])} failed.",
             "Admissible: measured, every Pareto metric finite, ISO 14839-3 zone A, every Monte "
             "Carlo draw stable (where measured). Front: the admissible candidates no other "
             f"beats in all of {', '.join(pm)}. Best: "
             + (f"the admissible candidate with the best {spec['best_by']}." if spec["best_by"]
                else "the front's knee (nearest the utopia point, metrics scaled to the front).")]
    b = summary.get("best")
    if b:
        paras.append(f"Best: #{b['id']} {json.dumps(b['settings'], sort_keys=True)}; "
                     f"generate it with: {b['generate']}")
    figs = [(os.path.join(sweep_dir, f), f"Pareto plot {k + 1}: every measured candidate "
             "(grey: not admissible), the front (red, with ids) and the best (star)")
            for k, f in enumerate(summary["figures"])]
    header = ["id", *axes, *pm, "best"]
    front = [[{"class": "best" if r["best"] == "True" else "pareto"}, r["id"],
              *[r[a] for a in axes], *[_num(r[m]) for m in pm], "yes" if r["best"] == "True"
              else ""] for r in rows if r["pareto"] == "True"]
    metrics = [k for k in rows[0] if k not in ("id", "key", "status", "error", "pareto", "best",
                                                *axes)] if rows else []
    every = [[{"class": "best" if r["best"] == "True" else "pareto" if r["pareto"] == "True"
               else ""}, r["id"], *[r[a] for a in axes], r["status"],
              *[_num(r[m]) for m in metrics], r["error"]] for r in rows]
    return Section("Design sweep", "sweep", paras, figs,
                   [("Pareto front", header, front),
                    ("Every candidate", ["id", *axes, "status", *metrics, "error"], every)])


__all__ = ["sweep_section"]
