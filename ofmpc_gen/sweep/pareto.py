"""The Pareto front of a sweep's table and the candidate it recommends.

Admissible: the candidate designed and measured (status ok), every Pareto metric finite
(a load step that does not settle is out), the sensitivity peak in ISO 14839-3 zone A when
it was measured, and every Monte Carlo draw stable when that was measured.  The front is
the admissible candidates that no other admissible one beats in every Pareto metric.
The best candidate is, with ``--best METRIC``, the admissible one best in METRIC; else the
front's knee: the member nearest to the utopia point once each metric is scaled to [0, 1]
over the front.  Ties go to the lower id.
"""
from __future__ import annotations

import math
from typing import List, Optional, Sequence, Tuple

from .metrics import BY_NAME


def _value(row: dict, m: str) -> float:
    v = row.get(m)
    if v is None or isinstance(v, str) or isinstance(v, bool):
        return math.nan
    v = float(v)
    return -v if BY_NAME[m].sense == "max" else v


def admissible(row: dict, metrics: Sequence[str]) -> bool:
    """Whether ``row`` may be on the front (module docstring)."""
    if row.get("status") != "ok":
        return False
    if any(not math.isfinite(_value(row, m)) for m in metrics):
        return False
    if row.get("iso_zone") not in (None, "A"):
        return False
    if row.get("mc_stable_frac") is not None and row["mc_stable_frac"] < 1.0:
        return False
    return True


def front(rows: Sequence[dict], metrics: Sequence[str]) -> List[int]:
    """Ids of the admissible rows that no other admissible row dominates."""
    cand = [r for r in rows if admissible(r, metrics)]
    vals = {r["id"]: [_value(r, m) for m in metrics] for r in cand}
    out = []
    for r in cand:
        a = vals[r["id"]]
        beaten = any(all(x <= y for x, y in zip(vals[o["id"]], a)) and vals[o["id"]] != a
                     for o in cand if o is not r)
        if not beaten:
            out.append(r["id"])
    return out


def best(rows: Sequence[dict], metrics: Sequence[str], front_ids: Sequence[int],
         by: Optional[str] = None) -> Optional[int]:
    """Id of the recommended candidate (module docstring); None when none is admissible."""
    by_id = {r["id"]: r for r in rows}
    if by is not None:
        cand = [r for r in rows if admissible(r, metrics) and math.isfinite(_value(r, by))]
        return min(cand, key=lambda r: (_value(r, by), r["id"]))["id"] if cand else None
    if not front_ids:
        return None
    vals = [[_value(by_id[i], m) for m in metrics] for i in front_ids]
    lo = [min(col) for col in zip(*vals)]
    hi = [max(col) for col in zip(*vals)]
    dist = [math.sqrt(sum(((v - a) / (b - a)) ** 2 if b > a else 0.0
                          for v, a, b in zip(vs, lo, hi))) for vs in vals]
    return min(zip(dist, front_ids))[1]


def pairs(metrics: Sequence[str]) -> List[Tuple[str, str]]:
    """The metric pairs plotted: consecutive ones, and the last with the first (at most 3)."""
    ms = list(metrics)
    if len(ms) < 2:
        return []
    out = [(ms[i], ms[i + 1]) for i in range(len(ms) - 1)]
    if len(ms) > 2:
        out.append((ms[-1], ms[0]))
    return out[:3]


def plot(rows: Sequence[dict], metrics: Sequence[str], front_ids: Sequence[int],
         best_id: Optional[int], out_dir: str, title: str) -> List[str]:
    """One scatter per metric pair: every measured candidate, the front, the best; paths."""
    from ..sim.scenarios.common import figure, savefig
    paths = []
    fr = set(front_ids)
    for k, (mx, my) in enumerate(pairs(metrics)):
        fig, ax = figure(1, 1, w=5.2, h=4.0)
        a = ax[0, 0]
        pts = [(r, r.get(mx), r.get(my)) for r in rows if r.get("status") == "ok"]
        pts = [(r, x, y) for r, x, y in pts if isinstance(x, (int, float))
               and isinstance(y, (int, float))]
        for group, style in (("other", dict(c="0.6", marker="o", s=18, label="not admissible")),
                             ("adm", dict(c="tab:blue", marker="o", s=22, label="admissible")),
                             ("front", dict(c="tab:red", marker="D", s=34, label="Pareto front"))):
            sel = [(x, y) for r, x, y in pts
                   if (r["id"] in fr if group == "front" else
                       (admissible(r, metrics) and r["id"] not in fr) if group == "adm"
                       else not admissible(r, metrics))]
            if sel:
                a.scatter([p[0] for p in sel], [p[1] for p in sel], **style)
        for r, x, y in pts:
            if r["id"] in fr:
                a.annotate(str(r["id"]), (x, y), fontsize=7, xytext=(3, 3),
                           textcoords="offset points")
            if r["id"] == best_id:
                a.scatter([x], [y], marker="*", s=240, facecolors="none", edgecolors="k",
                          label=f"best (#{best_id})")
        a.set_xlabel(f"{mx} ({BY_NAME[mx].sense})", fontsize=8)
        a.set_ylabel(f"{my} ({BY_NAME[my].sense})", fontsize=8)
        a.set_title(title, fontsize=9)
        if a.get_legend_handles_labels()[0]:      # nothing measured: no empty legend
            a.legend(fontsize=7)
        paths.append(savefig(fig, out_dir, f"pareto_{k + 1}_{mx}_vs_{my}.png"))
    return paths


__all__ = ["admissible", "best", "front", "pairs", "plot"]
