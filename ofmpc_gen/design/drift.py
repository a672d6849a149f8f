"""How far a freshly built design is from a design.json that is kept on disk.

The design stage (matrix exponentials, Riccati equations, eigenvalues) runs on numpy's
BLAS / LAPACK, whose kernels differ per CPU in the last bits.  A design.json written on
one machine is therefore not reproduced to the bit on another.  What matters is whether
it is the *same design*: every matrix within :data:`DESIGN_RTOL` of the kept one,
relative to that matrix's largest entry, and every name, size, option and structure
equal.  When it is, the kept text is adopted (:func:`adopt_kept`): everything rendered
and certified from it is a function of that text alone (:mod:`ofmpc_gen.fixedla`), so a
checked-in folder stays current on every machine; when it is not, :func:`design_drift`
names the entries that moved and by how much.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Iterable, List, Optional, Tuple

import numpy as np

from .record import DesignRecord

#: Largest change of a computed matrix, relative to its largest entry, that is still the
#: same design.  Measured over the OpenBLAS kernels Haswell, SkylakeX, Zen, Sandybridge and
#: Prescott (one and two threads): the Kalman gains L move by up to 1e-8 (the cone, the
#: flywheel cells), the flywheel's regulator solution Pi (least squares on an
#: ill-conditioned Sylvester system) by up to 1.8e-5; a changed setting moves them by
#: far more, and the settings themselves (:data:`EXACT_KEYS`) must be equal.
DESIGN_RTOL = 1e-4

#: design.json entries that are inputs, not results: compared exactly.
EXACT_KEYS = ("format", "name", "plant", "plant_ref", "params", "overrides", "options",
              "Ts", "N", "M")


@dataclass(frozen=True)
class Drift:
    """One entry of design.json that differs: its key path and the relative change (inf
    for a change of structure: shape, type, name, size or option)."""

    key: str
    change: float

    def text(self) -> str:
        """``"F moved by 3.2e-06 of its largest entry"`` or ``"N differs"``."""
        if math.isinf(self.change):
            return f"{self.key} differs"
        return f"{self.key} moved by {self.change:.2g} of its largest entry"


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _numeric(v) -> Optional[np.ndarray]:
    """``v`` as a float array when it is a number or a (nested) list of numbers that are
    not all integers, else None."""
    if _is_number(v) and isinstance(v, float):
        return np.array([v], float)
    if isinstance(v, list) and v:
        flat, stack = [], [v]
        while stack:
            x = stack.pop()
            if isinstance(x, list):
                stack.extend(x)
            elif _is_number(x):
                flat.append(x)
            else:
                return None
        if all(isinstance(x, int) for x in flat):
            return None
        try:
            return np.array(v, dtype=float)
        except ValueError:            # ragged
            return None
    return None


def _walk(fresh, kept, key: str, out: List[Drift]) -> None:
    if key in EXACT_KEYS:
        if fresh != kept:
            out.append(Drift(key, math.inf))
        return
    if isinstance(fresh, dict) and isinstance(kept, dict):
        for k in sorted(set(fresh) | set(kept)):
            sub = f"{key}.{k}" if key else str(k)
            if k not in fresh or k not in kept:
                out.append(Drift(sub, math.inf))
            else:
                _walk(fresh[k], kept[k], sub, out)
        return
    a, b = _numeric(fresh), _numeric(kept)
    if (a is None or b is None) and isinstance(fresh, list) and isinstance(kept, list) \
            and len(fresh) == len(kept) and any(isinstance(v, dict) for v in fresh + kept):
        for i, (f, k) in enumerate(zip(fresh, kept)):
            _walk(f, k, f"{key}[{i}]", out)
        return
    if a is None or b is None:
        if fresh != kept:
            out.append(Drift(key, math.inf))
        return
    if a.shape != b.shape or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        if a.shape != b.shape or not np.array_equal(a, b):
            out.append(Drift(key, math.inf))
        return
    diff = float(np.max(np.abs(a - b))) if a.size else 0.0
    if diff == 0.0:
        return
    size = float(np.max(np.abs(b)))
    out.append(Drift(key, diff / size if size > 0.0 else math.inf))


def drift(fresh, kept, rtol: float = DESIGN_RTOL) -> List[Drift]:
    """The entries in which two JSON objects (parsed) differ by more than ``rtol`` (empty:
    the same), largest change first: numbers relative to the largest entry of their array
    (a scalar to itself), everything else and :data:`EXACT_KEYS` exactly."""
    out: List[Drift] = []
    _walk(fresh, kept, "", out)
    return sorted((d for d in out if d.change > rtol), key=lambda d: (-d.change, d.key))


def design_drift(fresh_json: str, kept_json: str, rtol: float = DESIGN_RTOL) -> List[Drift]:
    """The entries in which two design.json texts differ by more than ``rtol`` (empty:
    the same design), largest change first (ValueError when one is not JSON)."""
    return drift(json.loads(fresh_json), json.loads(kept_json), rtol)


def drift_text(drifts: List[Drift], what: str = "design.json", limit: int = 3) -> str:
    """One line: the largest few changes and the tolerance."""
    shown = "; ".join(d.text() for d in drifts[:limit])
    more = f" (and {len(drifts) - limit} more)" if len(drifts) > limit else ""
    return (f"{what} is not what is built now: {shown}{more} (tolerance "
            f"{DESIGN_RTOL:g} of each matrix's largest entry; settings exactly)")


def read_kept(folder: str) -> Optional[str]:
    """The text of ``folder``/design.json, or None when there is none."""
    path = os.path.join(folder, "design.json")
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except OSError:
        return None


def adopt_kept(fresh: DesignRecord, folders: Iterable[str]
               ) -> Tuple[DesignRecord, str, List[Drift]]:
    """(record, design.json text, drift) to render and certify: the first kept design.json
    in ``folders`` that is the same design as ``fresh`` (then with no drift), else
    ``fresh`` itself with the drift from the first kept one (empty when none is kept)."""
    text = fresh.to_json()
    first: Optional[List[Drift]] = None
    for folder in folders:
        kept = read_kept(folder)
        if kept is None:
            continue
        if kept == text:
            return fresh, text, []
        try:
            drifts = design_drift(text, kept)
        except ValueError:           # not JSON: not the same design
            drifts = [Drift("design.json", math.inf)]
        if not drifts:
            return DesignRecord.from_json(kept), kept, []
        if first is None:
            first = drifts
    return fresh, text, first or []


__all__ = ["DESIGN_RTOL", "Drift", "EXACT_KEYS", "adopt_kept", "design_drift", "drift", "drift_text",
           "read_kept"]
