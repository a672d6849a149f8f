"""A sweep's folder: one JSON file per finished candidate, the table, the spec.

    DIR/sweep.json          the sweep (plant, axes, fixed settings, metrics, seed)
    DIR/rows/<key>.json     one finished candidate (written atomically when it finishes)
    DIR/results.csv         the table, every candidate in sweep order
    DIR/results.parquet     the same table (pyarrow)
    DIR/gen/<key>/          with --generate: the candidate's certified C

A restarted sweep with the same ``--out`` reads ``rows/`` and runs only the candidates
whose key has no file there.  The table holds only what the candidates' tasks computed
(no timings), so it is the same on every engine.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
from typing import Any, Dict, List, Mapping, Optional, Sequence

from ..codegen.writer import write_file
from ..errors import DesignError
from ..sim.scenarios.result import clean

#: Files and folders a sweep folder may hold.
OWN = {"sweep.json", "rows", "results.csv", "results.parquet", "pareto.csv", "pareto.parquet",
       "summary.json",
       "best", "gen", "figs"}


def check_folder(out: str) -> None:
    """Refuse ``out`` when it exists and holds something a sweep did not write."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise DesignError("--out", f"{out!r} exists and is not a folder")
    if os.path.isdir(out):
        foreign = sorted(e for e in os.listdir(out) if e not in OWN and not e.startswith("."))
        if foreign:
            raise DesignError("--out", f"{out!r} holds files a sweep did not write "
                                       f"({', '.join(foreign[:5])}); choose a new folder or "
                                       "the folder of an earlier sweep")


class Store:
    """The finished candidates of the sweep in ``out``.

    Parameters
    ----------
    out : str
        The sweep's folder (created).
    """

    def __init__(self, out: str):
        check_folder(out)
        self.out = os.path.abspath(out)
        self.rows_dir = os.path.join(self.out, "rows")
        try:
            os.makedirs(self.rows_dir, exist_ok=True)
        except OSError as exc:
            raise DesignError("--out", f"cannot create {out!r}: {exc.strerror}") from None

    def path(self, key: str) -> str:
        """The file of candidate ``key``."""
        return os.path.join(self.rows_dir, f"{key}.json")

    def done(self) -> Dict[str, dict]:
        """key -> record of every finished candidate (unreadable files are ignored)."""
        out = {}
        for f in sorted(os.listdir(self.rows_dir)):
            if not f.endswith(".json"):
                continue
            try:
                with open(os.path.join(self.rows_dir, f), encoding="utf-8") as fh:
                    rec = json.load(fh)
                out[rec["key"]] = rec
            except (OSError, ValueError, KeyError, TypeError):
                continue
        return out

    def put(self, key: str, settings: Mapping[str, Any], row: Mapping[str, Any]) -> dict:
        """Record a finished candidate; returns the record."""
        rec = {"key": key, "settings": dict(settings), "row": clean(dict(row))}
        write_file(self.path(key), json.dumps(rec, sort_keys=True, indent=1) + "\n")
        return rec

    def write_json(self, name: str, data: Any) -> str:
        """Write ``DIR/name`` as sorted, indented JSON."""
        return write_file(os.path.join(self.out, name),
                          json.dumps(clean(data), sort_keys=True, indent=1) + "\n")


def cell(v: Any) -> Any:
    """A table cell: numbers and words as they are, lists as JSON text, None for missing."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (list, dict)):
        return json.dumps(v, sort_keys=True)
    return v


def table(cands: Sequence[dict], records: Sequence[Optional[dict]], params: Sequence[str],
          metrics: Sequence[str]) -> List[dict]:
    """The rows of the table: id, key, the candidate's parameters, status, error, metrics."""
    rows = []
    for i, (cand, rec) in enumerate(zip(cands, records)):
        r = (rec or {}).get("row") or {"status": "missing", "error": "not run"}
        row = {"id": i, "key": cand["key"]}
        row.update({p: cell(cand["settings"].get(p)) for p in params})
        row.update(status=r.get("status", "failed"), error=r.get("error", ""))
        row.update({m: cell(r.get(m)) for m in metrics})
        rows.append(row)
    return rows


def _csv_text(rows: List[dict], columns: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow(["" if r.get(c) is None else repr(r[c]) if isinstance(r[c], float)
                    else r[c] for c in columns])
    return buf.getvalue()


def _arrow_type(values):
    import pyarrow as pa
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.bool_()
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.int64()
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pa.float64()
    return pa.string()


def write_table(out: str, name: str, rows: List[dict], columns: Sequence[str]) -> List[str]:
    """Write ``name.csv`` and (with pyarrow) ``name.parquet`` into ``out``; their paths."""
    paths = [write_file(os.path.join(out, f"{name}.csv"), _csv_text(rows, columns))]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return paths
    arrays = {}
    for c in columns:
        vals = [r.get(c) for r in rows]
        typ = _arrow_type(vals)
        if typ == pa.string():
            vals = [None if v is None else str(v) for v in vals]
        elif typ == pa.float64():
            vals = [None if v is None else float(v) for v in vals]
        arrays[c] = pa.array(vals, type=typ)
    path = os.path.join(out, f"{name}.parquet")
    tmp = f"{path}.tmp{os.getpid()}"
    pq.write_table(pa.table(arrays), tmp)
    os.replace(tmp, path)
    return paths + [path]


__all__ = ["OWN", "Store", "cell", "check_folder", "table", "write_table"]
