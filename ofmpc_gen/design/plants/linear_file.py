"""Linear plants from a file: continuous-time matrices instead of a CasADi module.

``cli.py design plant.npz`` (or ``.json``, ``.mat``) reads one of two forms
(docs/plants.md, "A linear plant from a file"):

* **state space**: ``A`` (nx x nx), ``B`` (nx x nu), ``C`` (ny x nx), optional ``D``
  (must be zero: the MPC needs a strictly proper plant) and ``Bd`` (nx x nd, default
  ``B``: disturbances in the inputs' units);
* **second order** (rotor dynamics, a finite-element model): ``M`` q'' + (``D`` +
  ``omega`` ``G``) q' + ``K`` q = ``Bf`` (u - u0) + ``Bdf`` d, y = y0 + ``Cq`` q, with
  ``M`` (mass, nq x nq, invertible), ``K`` (stiffness: a bearing's negative stiffness
  goes here), optional ``D`` (damping), ``G`` (gyroscopic, scaled by the spin speed
  ``omega`` [rad/s]), ``Bf`` (nq x nu: the actuators' forces per input unit, e.g. the
  force-current factor at each bearing), ``Cq`` (ny x nq, the sensor locations) and
  ``Bdf`` (nq x nd, default ``Bf``).  The states are [q; q'].

Both take the operating point ``x0`` / ``u0`` / ``y0`` (default 0 and ``C x0``), limits
``u_min`` / ``u_max`` (absolute, per input), ``output_scale`` (the outputs' size for the
weights), ``sensor_range`` (|y - y0| a sensor reads; default output_scale, with a
notice), ``controlled``, names
(``state_names``, ``input_names``, ``dist_names``, ``output_names``), units
(``input_units``, ``output_units``), ``name``, ``description``, a sampling time ``Ts`` [s]
and further design defaults ``design`` (a JSON object; in .npz / .mat a JSON string).

A file that cannot be read gets one :class:`~ofmpc_gen.errors.DesignError` naming the key
and what is expected (never a traceback).
"""
from __future__ import annotations

import json
import math
import os
import re
from typing import Any, Dict, Mapping, Optional, Tuple

import numpy as np

from ...errors import DesignError
from .base import Param, PlantModel, PlantSpec

#: The suffixes read as linear plant files.
SUFFIXES = (".npz", ".json", ".mat")

_STATE_SPACE = ("A", "B", "C")
_SECOND_ORDER = ("M", "K", "Bf", "Cq")
_KNOWN = set(_STATE_SPACE) | set(_SECOND_ORDER) | {
    "D", "Bd", "G", "Bdf", "omega", "x0", "u0", "y0", "u_min", "u_max", "output_scale",
    "sensor_range",
    "controlled", "state_names", "input_names", "dist_names", "output_names", "input_units",
    "output_units", "name", "description", "Ts", "design"}


class _File:
    """The raw entries of one plant file, read with errors that name the key."""

    def __init__(self, path: str, data: Mapping[str, Any]):
        self.path = path
        self.tag = os.path.basename(path)
        self.data = dict(data)
        unknown = sorted(k for k in self.data if k not in _KNOWN)
        if unknown:
            self.fail(unknown[0], f"unknown key; a linear plant file has {', '.join(sorted(_KNOWN))}")

    def fail(self, key: str, message: str):
        raise DesignError(key, f"in {self.tag}: {message}")

    def has(self, key: str) -> bool:
        return key in self.data and self.data[key] is not None

    def matrix(self, key: str, rows: Optional[int], cols: Optional[int],
               default=None) -> np.ndarray:
        """A finite 2-D float array of the given shape (None: any)."""
        if not self.has(key):
            if default is not None:
                return np.asarray(default, dtype=float)
            self.fail(key, "missing (a matrix, list of rows)")
        try:
            a = np.array(self.data[key], dtype=float)
        except (TypeError, ValueError):
            self.fail(key, "must be a numeric matrix (list of rows)")
        if a.ndim == 1 and cols == 1:
            a = a.reshape(-1, 1)
        if a.ndim == 1 and rows == 1:
            a = a.reshape(1, -1)
        if a.ndim == 0 and rows == 1 and cols == 1:
            a = a.reshape(1, 1)
        want = f"{'*' if rows is None else rows}x{'*' if cols is None else cols}"
        if a.ndim != 2 or (rows is not None and a.shape[0] != rows) \
                or (cols is not None and a.shape[1] != cols):
            got = "x".join(map(str, a.shape)) or "a scalar"
            self.fail(key, f"must be a {want} matrix, got {got}")
        if not np.all(np.isfinite(a)):
            self.fail(key, "must contain only finite numbers (found NaN or Inf)")
        return a

    def vector(self, key: str, n: int, default=None) -> Optional[np.ndarray]:
        """A finite vector of length n (a scalar is broadcast), or ``default``."""
        if not self.has(key):
            return None if default is None else np.asarray(default, dtype=float)
        try:
            a = np.array(self.data[key], dtype=float).reshape(-1)
        except (TypeError, ValueError):
            self.fail(key, f"must be a number or a list of {n} numbers")
        if a.size == 1 and n > 1:
            a = np.full(n, float(a[0]))
        if a.size != n:
            self.fail(key, f"must have {n} entries, got {a.size}")
        if not np.all(np.isfinite(a)):
            self.fail(key, "must contain only finite numbers (found NaN or Inf)")
        return a

    def scalar(self, key: str, default: Optional[float] = None) -> Optional[float]:
        if not self.has(key):
            return default
        a = self.vector(key, 1)
        return float(a[0])

    def names(self, key: str, n: int, stem: str) -> Tuple[str, ...]:
        if not self.has(key):
            return tuple(f"{stem}{i + 1}" for i in range(n))
        val = self.data[key]
        if isinstance(val, str):
            val = [val]
        val = [str(v).strip() for v in np.asarray(val, dtype=object).reshape(-1)]
        if len(val) != n:
            self.fail(key, f"must name {n} entries, got {len(val)}")
        bad = [v for v in val if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", v)]
        if bad:
            self.fail(key, f"names must be identifiers (letters, digits, _), got {bad[0]!r}")
        if len(set(val)) != n:
            self.fail(key, "names must differ from each other")
        return tuple(val)

    def units(self, key: str, n: int) -> Optional[Tuple[str, ...]]:
        if not self.has(key):
            return None
        val = self.data[key]
        val = [val] * n if isinstance(val, str) else \
            [str(v) for v in np.asarray(val, dtype=object).reshape(-1)]
        if len(val) != n:
            self.fail(key, f"must give {n} units, got {len(val)}")
        return tuple(val)

    def text(self, key: str, default: str) -> str:
        if not self.has(key):
            return default
        val = self.data[key]
        if isinstance(val, np.ndarray):
            val = val.reshape(-1)[0] if val.size else ""
        return str(val)

    def design(self) -> Dict[str, Any]:
        """The file's design defaults (``design`` plus ``Ts``)."""
        out: Dict[str, Any] = {}
        if self.has("design"):
            val = self.data["design"]
            if isinstance(val, np.ndarray):
                val = str(val.reshape(-1)[0]) if val.size else "{}"
            if isinstance(val, str):
                try:
                    val = json.loads(val)
                except json.JSONDecodeError as exc:
                    self.fail("design", f"must be a JSON object of design options ({exc.msg})")
            if not isinstance(val, dict):
                self.fail("design", "must be an object of design options (KEY: VALUE)")
            out.update(val)
        if self.has("Ts"):
            ts = self.scalar("Ts")
            if not ts > 0:
                self.fail("Ts", f"must be a sampling time > 0 s, got {ts:g}")
            out["Ts"] = ts
        return out


def _read(path: str) -> Mapping[str, Any]:
    tag = os.path.basename(path)
    suffix = os.path.splitext(path)[1].lower()
    if not os.path.isfile(path):
        raise DesignError("plant", f"no such file {path!r}")
    try:
        if suffix == ".json":
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
        elif suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                data = {k: _npz_value(z[k]) for k in z.files}
        else:
            from scipy.io import loadmat
            raw = loadmat(path, squeeze_me=False, chars_as_strings=True)
            data = {k: _mat_value(v) for k, v in raw.items() if not k.startswith("__")}
    except (OSError, ValueError, UnicodeDecodeError, NotImplementedError) as exc:
        raise DesignError("plant", f"cannot read {tag} as a {suffix[1:]} plant file: "
                                   f"{type(exc).__name__}: {exc}") from None
    if not isinstance(data, dict):
        raise DesignError("plant", f"{tag}: must hold an object of KEY: VALUE entries")
    return data


def _npz_value(v):
    """An .npz entry: a string array as str (0-d) or a list of str."""
    if v.dtype.kind in "US":
        return str(v) if v.ndim == 0 else [str(e) for e in v.reshape(-1)]
    return v


def _mat_value(v):
    """A MATLAB value: char arrays as str, cell arrays of char as lists of str."""
    if isinstance(v, np.ndarray) and v.dtype.kind in "US":
        flat = [str(s).strip() for s in v.reshape(-1)]
        return flat[0] if len(flat) == 1 else flat
    if isinstance(v, np.ndarray) and v.dtype == object:
        return [_mat_value(e) for e in v.reshape(-1)]
    return v


def _state_space(f: _File):
    """(A, B, C, Bd, state names, G-part) of either form; G-part is (Minv G-block) or None."""
    if f.has("M"):
        for key in ("A", "B", "C"):
            if f.has(key):
                f.fail(key, "give either A, B, C (state space) or M, K, Bf, Cq (second "
                            "order), not both")
        Mm = f.matrix("M", None, None)
        nq = Mm.shape[0]
        if Mm.shape != (nq, nq):
            f.fail("M", f"must be square, got {Mm.shape[0]}x{Mm.shape[1]}")
        K = f.matrix("K", nq, nq)
        Dm = f.matrix("D", nq, nq, default=np.zeros((nq, nq)))
        Bf = f.matrix("Bf", nq, None)
        Cq = f.matrix("Cq", None, nq)
        Bdf = f.matrix("Bdf", nq, None, default=Bf)
        sv = np.linalg.svd(Mm, compute_uv=False)
        if sv[-1] <= 1e-12 * sv[0]:
            f.fail("M", f"the mass matrix is singular (condition {sv[0] / max(sv[-1], 1e-300):.3g}): "
                        "every coordinate q needs a mass or inertia; condense massless "
                        "coordinates out (Guyan) before writing the file")
        Minv = np.linalg.inv(Mm)
        Z, I = np.zeros((nq, nq)), np.eye(nq)
        A = np.block([[Z, I], [-Minv @ K, -Minv @ Dm]])
        B = np.vstack([np.zeros_like(Bf), Minv @ Bf])
        Bd = np.vstack([np.zeros_like(Bdf), Minv @ Bdf])
        C = np.hstack([Cq, np.zeros_like(Cq)])
        gyro = None
        if f.has("G"):
            G = f.matrix("G", nq, nq)
            gyro = np.block([[Z, Z], [Z, -Minv @ G]])
        given = f.data.get("state_names")
        if given is not None and len(np.asarray(given, dtype=object).reshape(-1)) == nq:
            q = f.names("state_names", nq, "q")       # the coordinates: their rates follow
            names = q + tuple(f"d{n}" for n in q)
        else:
            names = f.names("state_names", 2 * nq, "x") if given is not None else \
                tuple(f"q{i + 1}" for i in range(nq)) + tuple(f"dq{i + 1}" for i in range(nq))
        return A, B, C, Bd, names, gyro
    for key in ("K", "Bf", "Cq", "G", "Bdf"):
        if f.has(key):
            f.fail(key, "is a key of the second-order form, which needs M too")
    A = f.matrix("A", None, None)
    nx = A.shape[0]
    if A.shape != (nx, nx):
        f.fail("A", f"must be square, got {A.shape[0]}x{A.shape[1]}")
    B = f.matrix("B", nx, None)
    C = f.matrix("C", None, nx)
    if f.has("D"):
        D = f.matrix("D", C.shape[0], B.shape[1])
        if np.any(D != 0):
            f.fail("D", "must be zero: the MPC needs a strictly proper plant (no direct "
                        "feedthrough); drop D or add the actuator's lag as a state")
    Bd = f.matrix("Bd", nx, None, default=B)
    return A, B, C, Bd, f.names("state_names", nx, "x"), None


def default_sampling_time(A: np.ndarray) -> float:
    """A sampling time for a plant without one: the 1-2-5 value at or below 0.2 / w_max,
    w_max the largest |eigenvalue| of A [rad/s] (about 30 samples per radian of the fastest
    mode)."""
    w = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    if not math.isfinite(w) or w <= 0.0:
        raise DesignError("Ts", "the plant has no dynamics to take a sampling time from "
                                "(A = 0): give Ts in the file or --set Ts=<seconds>")
    target = 0.2 / w
    exp = math.floor(math.log10(target))
    for mant in (5.0, 2.0, 1.0):
        if mant * 10.0 ** exp <= target * (1 + 1e-12):
            return float(f"{mant * 10.0 ** exp:.3g}")
    return float(f"{10.0 ** exp:.3g}")


def load_linear_plant(path: str) -> PlantSpec:
    """The :class:`PlantSpec` of a linear plant file (``.npz``, ``.json`` or ``.mat``)."""
    f = _File(path, _read(path))
    A, B, C, Bd, state_names, gyro = _state_space(f)
    nx, nu, ny, nd = A.shape[0], B.shape[1], C.shape[0], Bd.shape[1]
    if nu == 0 or ny == 0:
        f.fail("B" if nu == 0 else "C", "the plant needs at least one input and one output")
    x0 = f.vector("x0", nx, default=np.zeros(nx))
    u0 = f.vector("u0", nu, default=np.zeros(nu))
    y0 = f.vector("y0", ny, default=C @ x0)
    limits = None
    if f.has("u_min") or f.has("u_max"):
        if not (f.has("u_min") and f.has("u_max")):
            f.fail("u_max" if f.has("u_min") else "u_min", "give u_min and u_max together")
        lo, hi = f.vector("u_min", nu), f.vector("u_max", nu)
        if np.any(lo >= u0) or np.any(hi <= u0):
            f.fail("u0", f"the operating input {u0.tolist()} must lie strictly inside "
                         f"u_min .. u_max")
        limits = (lo, hi)
    scale = f.vector("output_scale", ny)
    if scale is not None and np.any(scale <= 0):
        f.fail("output_scale", "must be > 0 for every output")
    sensor = f.vector("sensor_range", ny)
    if sensor is not None and np.any(sensor <= 0):
        f.fail("sensor_range", "must be > 0 for every output")
    names = dict(state_names=state_names, input_names=f.names("input_names", nu, "u"),
                 dist_names=f.names("dist_names", nd, "d"),
                 output_names=f.names("output_names", ny, "y"))
    controlled = None
    if f.has("controlled"):
        val = f.data["controlled"]
        val = [val] if isinstance(val, str) else [str(v) for v in np.asarray(val).reshape(-1)]
        unknown = [v for v in val if v not in names["output_names"]]
        if unknown:
            f.fail("controlled", f"{unknown[0]!r} is not an output; outputs: "
                                 f"{', '.join(names['output_names'])}")
        controlled = tuple(val)
    name = f.text("name", re.sub(r"\W", "_", os.path.splitext(f.tag)[0]))
    if not name.isidentifier():
        f.fail("name", f"must be an identifier, got {name!r}")
    design = f.design()
    if "Ts" not in design:
        design["Ts"] = default_sampling_time(A + (gyro * f.scalar("omega", 0.0)
                                                  if gyro is not None else 0.0))
    omega0 = f.scalar("omega", 0.0) if gyro is not None else None
    units = dict(input_units=f.units("input_units", nu), output_units=f.units("output_units", ny))

    def build(p):
        import casadi as ca
        x, u, d = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("d", nd)
        w = ca.SX.sym("w", 1 if gyro is not None else 0)
        Aw = ca.DM(A) + (w[0] * ca.DM(gyro) if gyro is not None else 0)
        xdot = ca.mtimes(Aw, x - ca.DM(x0)) + ca.mtimes(ca.DM(B), u - ca.DM(u0)) \
            + ca.mtimes(ca.DM(Bd), d)
        y = ca.DM(y0) + ca.mtimes(ca.DM(C), x - ca.DM(x0))
        w0 = np.array([p["omega"]]) if gyro is not None else np.zeros(0)
        return PlantModel(name=name, params=dict(p), x=x, u=u, d=d, w=w, xdot=xdot, y=y,
                          x0=x0.copy(), u0=u0.copy(), d0=np.zeros(nd), w0=w0,
                          input_limits=limits, output_scale=scale, sensor_range=sensor,
                          controlled=controlled,
                          **names, **units)

    params = () if gyro is None else (
        Param("omega", omega0, "rad/s", "spin speed (scales G)"),)
    return PlantSpec(name=name, description=f.text("description", f"linear plant from {f.tag}"),
                     params=params, build=build, design_defaults=design)


__all__ = ["SUFFIXES", "default_sampling_time", "load_linear_plant"]
