"""The candidates of a sweep: every combination of the ``--grid`` values, or ``--random K``
seeded draws from them.

A grid axis is ``KEY=V1,V2,...`` (each value as for ``--set``: JSON or a word; commas
inside brackets belong to the value, ``alpha=[0.4,0.2,0.2,0.2,0.2],0.3``), or, with
``--random``, a range ``KEY=LO:HI`` (uniform) or ``KEY=LO:HI:log`` (log-uniform) drawn
with four significant digits.  A candidate is the fixed settings (``--set``,
``--config``) updated by one value per axis; its key (:func:`candidate_key`) names it on
disk, so that a restarted sweep finds what is done.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from dataclasses import dataclass
from typing import Any, List, Mapping, Optional, Sequence, Tuple

from ..errors import DesignError

#: Version of the candidate key: bump when a metric's meaning changes.
KEY_VERSION = 1


@dataclass(frozen=True)
class Axis:
    """One ``--grid`` axis.

    Attributes
    ----------
    key : str
        Design option or plant parameter.
    values : tuple
        The discrete values (empty for a range).
    lo, hi : float or None
        A range for ``--random`` draws.
    log : bool
        Draw the range log-uniformly.
    """

    key: str
    values: Tuple[Any, ...] = ()
    lo: Optional[float] = None
    hi: Optional[float] = None
    log: bool = False

    @property
    def is_range(self) -> bool:
        """Whether the axis is a LO:HI range."""
        return self.lo is not None


def split_top(text: str) -> List[str]:
    """Split at the commas that are not inside brackets or quotes."""
    parts, depth, cur, quote = [], 0, [], False
    for ch in text:
        if ch == '"':
            quote = not quote
        elif not quote and ch in "[{":
            depth += 1
        elif not quote and ch in "]}":
            depth -= 1
        if ch == "," and depth == 0 and not quote:
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    parts.append("".join(cur))
    return [p.strip() for p in parts]


def _range(key: str, text: str) -> Optional[Axis]:
    bits = text.split(":")
    if len(bits) not in (2, 3) or text.startswith(("[", "{", '"')):
        return None
    try:
        lo, hi = float(bits[0]), float(bits[1])
    except ValueError:
        return None
    log = len(bits) == 3
    if log and bits[2] != "log":
        raise DesignError("--grid", f"{key}: a range is LO:HI or LO:HI:log, got {text!r}")
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi) or (log and lo <= 0):
        raise DesignError("--grid", f"{key}: a range needs finite LO < HI (LO > 0 for log), "
                                    f"got {text!r}")
    return Axis(key, lo=lo, hi=hi, log=log)


def parse_axis(text: str) -> Axis:
    """One ``--grid KEY=V1,V2,...`` (or ``KEY=LO:HI[:log]``) argument."""
    from ..design.settings import parse_value
    key, eq, rest = text.partition("=")
    key = key.strip()
    if not eq or not key or not rest.strip():
        raise DesignError("--grid", f"expected KEY=V1,V2,... or KEY=LO:HI, got {text!r}")
    rng = _range(key, rest.strip())
    if rng is not None:
        return rng
    values = split_top(rest)
    if any(not v for v in values):
        raise DesignError("--grid", f"{key}: empty value in {rest!r}")
    return Axis(key, values=tuple(parse_value(v) for v in values))


def parse_axes(texts: Sequence[str], random_k: Optional[int]) -> List[Axis]:
    """All ``--grid`` arguments, checked: a key at most once, ranges only with ``--random``."""
    axes = [parse_axis(t) for t in texts or []]
    seen = set()
    for a in axes:
        if a.key in seen:
            raise DesignError("--grid", f"{a.key} is given twice; list its values once: "
                                        f"--grid {a.key}=V1,V2")
        seen.add(a.key)
        if a.is_range and not random_k:
            raise DesignError("--grid", f"{a.key}: a range LO:HI needs --random K")
    return axes


def _draw(axis: Axis, rng) -> Any:
    if not axis.is_range:
        return axis.values[int(rng.integers(len(axis.values)))]
    u = rng.uniform()
    v = math.exp(math.log(axis.lo) + u * (math.log(axis.hi) - math.log(axis.lo))) if axis.log \
        else axis.lo + u * (axis.hi - axis.lo)
    return float(f"{v:.4g}")


def candidates(axes: Sequence[Axis], fixed: Mapping[str, Any], random_k: Optional[int] = None,
               seed: int = 0) -> List[dict]:
    """The candidates' settings, in sweep order.

    Parameters
    ----------
    axes : sequence of Axis
        The grid (empty: the fixed settings alone).
    fixed : mapping
        ``--config`` and ``--set`` values every candidate shares.
    random_k : int, optional
        Draw this many candidates (seeded, duplicates dropped) instead of the whole grid.
    seed : int
        Seed of the draws.

    Returns
    -------
    list of dict
    """
    if not random_k:
        combos = itertools.product(*[a.values for a in axes])
        return [{**fixed, **{a.key: v for a, v in zip(axes, c)}} for c in combos]
    import numpy as np
    rng = np.random.default_rng(seed)
    out, seen = [], set()
    for _ in range(50 * random_k):
        cand = {**fixed, **{a.key: _draw(a, rng) for a in axes}}
        text = json.dumps(cand, sort_keys=True)
        if text not in seen:
            seen.add(text)
            out.append(cand)
        if len(out) == random_k:
            break
    return out


def plant_identity(plant: str) -> str:
    """The plant as the key sees it: its name, or a .py path's absolute path and content hash."""
    if plant.endswith(".py") and os.path.isfile(plant):
        with open(plant, "rb") as fh:
            digest = hashlib.sha256(fh.read()).hexdigest()[:16]
        return f"{os.path.abspath(plant)}#{digest}"
    return plant


def candidate_key(plant: str, settings: Mapping[str, Any], seed: int,
                  config: Mapping[str, Any]) -> str:
    """Sixteen hex digits naming one task: plant, settings, seed and metric configuration."""
    text = json.dumps({"plant": plant_identity(plant), "settings": settings, "seed": seed,
                       "config": config, "version": KEY_VERSION}, sort_keys=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


__all__ = ["Axis", "KEY_VERSION", "candidate_key", "candidates", "parse_axes", "parse_axis",
           "plant_identity", "split_top"]
