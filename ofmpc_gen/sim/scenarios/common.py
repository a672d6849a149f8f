"""Helpers shared by the scenarios: the reference with the fast exact QP, loop wrappers,
metrics, plotting."""
from __future__ import annotations

import math
import sys
from typing import Any, Callable, List, Mapping, Optional

import numpy as np

from ...design.reference import ExactQP, QPSolution, ReferenceController
from ...design.build import build_design
from ...errors import DesignError


def reference(design, offset_free: bool = True) -> ReferenceController:
    """The Python reference controller with the fast exact QP."""
    return ReferenceController(design, qp_solver=ExactQP(design.qp.H, design.qp.G, design.qp.soft,
                                                         fast=True),
                               offset_free=offset_free)


def _c_design(c_dir: str):
    """The DesignRecord of a generated folder given with ``--c``."""
    import os
    from ...design.record import load_record
    if not os.path.isfile(os.path.join(c_dir, "design.json")):
        raise DesignError("--c", f"{c_dir!r} holds no design.json: run 'cli.py generate ... --out DIR'"
                                 " and 'cli.py build DIR' first")
    return load_record(c_dir)


def matches(c_design, design) -> bool:
    """Same controller: first-move gain K and estimator gain L agree within the design
    tolerance (:data:`~ofmpc_gen.design.drift.DESIGN_RTOL` of each one's largest entry:
    the last bits of a design depend on the CPU's BLAS kernel)."""
    from ...design.drift import drift
    gains = lambda d: {"K": d.K.tolist(), "L": d.est.L.tolist()}  # noqa: E731
    return not drift(gains(c_design), gains(design))


def c_controller(c_dir: str, design):
    """The compiled controller in ``c_dir``; its design must match ``design``."""
    if not matches(_c_design(c_dir), design):
        raise DesignError("--c", f"the controller in {c_dir!r} was generated for another design "
                                 "than this scenario's; generate it with the same --set values")
    from ...toolchain.binding import CController
    return CController(c_dir)


class Picker:
    """``--c DIR`` replaces the Python OF-MPC in every case whose design is DIR's design;
    the other cases (other alpha / rho) run the Python reference.  ``done()`` raises when
    DIR matched no case at all."""

    def __init__(self, c_dir: Optional[str]):
        self.c_dir = c_dir
        self.c_design = _c_design(c_dir) if c_dir else None
        self.used = 0

    def __call__(self, design):
        if self.c_design is not None and matches(self.c_design, design):
            from ...toolchain.binding import CController
            self.used += 1
            return CController(self.c_dir)
        return reference(design)

    def done(self, metrics: dict) -> dict:
        """Add the count of cases that ran the compiled controller to ``metrics``; DesignError if
        ``--c`` matched none."""
        if self.c_dir and not self.used:
            raise DesignError("--c", f"the controller in {self.c_dir!r} matches none of this "
                                     "scenario's designs; generate it with the scenario's --set values")
        metrics["c_controller_cases"] = self.used
        return metrics


class Injected:
    """Controller wrapper adding a known signal to the measurement it receives
    (sensor-side injection of ISO 14839-3); records what the controller saw."""

    def __init__(self, inner, signal: Callable[[int], np.ndarray]):
        self.inner, self.signal, self.k = inner, signal, 0
        self.seen: List[np.ndarray] = []

    def step(self, y, r=None):
        """Add the injected signal to y, record what the controller saw, run the inner controller."""
        ym = np.asarray(y, float) + self.signal(self.k)
        self.k += 1
        self.seen.append(ym)
        return self.inner.step(ym, r)


def progress(name: str, msg: str) -> None:
    """One progress line on stderr: ``[scenario] message`` (none with ``--json``)."""
    from ...progress import line
    line(name, msg, sys.stderr)


def settle_time(t: np.ndarray, y: np.ndarray, t0: float, band: float,
                final: Optional[float] = None) -> float:
    """Time after t0 until |y - final| stays below ``band`` (nan if never)."""
    y = np.asarray(y, float)
    final = float(np.mean(y[-max(5, len(y) // 20):])) if final is None else final
    idx = np.nonzero(t >= t0)[0]
    out = np.abs(y[idx] - final) > band
    if not np.any(out):
        return 0.0
    last = idx[np.nonzero(out)[0][-1]]
    if last >= len(t) - 1:
        return float("nan")
    return float(t[last + 1] - t0)


def pulse(t0: float, width: float, value) -> Callable[[float], np.ndarray]:
    """A function of time: ``value`` on [t0, t0 + width), zero elsewhere."""
    v = np.asarray(value, float)
    return lambda t: v if t0 <= t < t0 + width - 1e-12 else np.zeros_like(v)


def rms(a) -> float:
    """Root mean square of ``a`` (NaN when empty)."""
    a = np.asarray(a, float)
    return float(np.sqrt(np.mean(a ** 2))) if a.size else float("nan")


def _checked_list(key, val, default, scenario):
    if not isinstance(val, list) or not val:
        raise DesignError(key, f"scenario {scenario}: must be a non-empty list, got {val!r}")
    if all(isinstance(x, str) for x in default):
        if not all(isinstance(x, str) for x in val):
            raise DesignError(key, f"scenario {scenario}: must be a list of names, got {val!r}")
        return val
    bad = [x for x in val if isinstance(x, bool) or not isinstance(x, (int, float))
           or not math.isfinite(float(x))]
    if bad:
        raise DesignError(key, f"scenario {scenario}: must be a list of finite numbers, got {val!r}")
    return [float(x) for x in val]


def split_overrides(overrides: Optional[Mapping[str, Any]], params: Mapping[str, Any],
                    scenario: str):
    """Scenario parameters (with defaults) and the rest (design/plant overrides)."""
    ov = dict(overrides or {})
    own = dict(params)
    for k in list(ov):
        if k in own:
            default = own[k]
            val = ov.pop(k)
            if isinstance(default, (int, float)) and not isinstance(default, bool):
                if isinstance(val, bool) or not isinstance(val, (int, float)) \
                        or not math.isfinite(float(val)):
                    raise DesignError(k, f"scenario {scenario}: must be a finite number, got {val!r}")
                if isinstance(default, int):
                    if not float(val).is_integer() or val < 0:
                        raise DesignError(k, f"scenario {scenario}: must be an integer >= 0, "
                                             f"got {val!r}")
                    val = int(val)
                else:
                    val = float(val)
                if val < 0 and (k.startswith("noise") or k.endswith(("_s", "_ms"))):
                    raise DesignError(k, f"scenario {scenario}: must be >= 0, got {val!r}")
            elif isinstance(default, list):
                val = _checked_list(k, val, default, scenario)
            elif isinstance(default, str) and not isinstance(val, str):
                raise DesignError(k, f"scenario {scenario}: must be a word, got {val!r}")
            own[k] = val
    return own, ov


def design(plant: str, base: Mapping[str, Any], extra: Mapping[str, Any]):
    """build_design with the scenario's settings, then the user's --set values."""
    o = dict(base)
    o.update(extra)
    return build_design(plant, o)


def sim_plant(design, f_cl_hz: float):
    """The plant to simulate: the design's, or the same with a coil current loop of bandwidth
    ``f_cl_hz`` (eq. 4.6) that the design does not know about (the seed designs without it)."""
    if not f_cl_hz:
        return design.plant
    from ...design.plants import get_plant
    return get_plant(design.plant.name).instantiate(dict(design.plant.params, f_cl=float(f_cl_hz)))


def positive(name: str, v, scenario: str) -> float:
    """``v`` as a float if it is > 0, else DesignError naming the scenario parameter."""
    if not v > 0:
        raise DesignError(name, f"scenario {scenario}: must be > 0, got {v!r}")
    return float(v)


def savefig(fig, out_dir: str, fname: str) -> str:
    """Save ``fig`` as ``out_dir/fname`` (created if needed) and close it; returns the path."""
    import os
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise DesignError("--plot", f"cannot create {out_dir!r}: {exc.strerror}") from None
    path = os.path.join(out_dir, fname)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


def figure(rows: int, cols: int = 1, w: float = 7.0, h: float = 2.2):
    """A matplotlib (Agg) figure with rows x cols axes; DesignError when matplotlib is missing."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise DesignError("--plot", "figures need matplotlib: pip install 'ofmpc_gen[plot]'") from None
    fig, ax = plt.subplots(rows, cols, figsize=(w, h * rows), squeeze=False)
    return fig, ax


def sensor_positions(d, x) -> np.ndarray:
    """Noise-free sensor coordinates [z, x1, y1, x2, y2] of plant states (rows)."""
    T = d.plant.state_transform[:5, :5]
    return np.asarray(x)[:, :5] @ T.T


def weight(d) -> float:
    """The rotor weight carried by each radial axis, m g sqrt(1/2) [N] (Appendix A.2)."""
    p = d.plant.params
    return p["m"] * p["grav"] * math.sqrt(0.5)
