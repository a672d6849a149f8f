"""The closed-loop simulator: the nonlinear CasADi plant with a controller, one period at a time.

The plant is integrated with the RK4 step of :func:`ofmpc_gen.design.plants.base.rk4_step`
(the function the generated C plant is made from), inputs, disturbances and scheduling
variables held over the period.  Measurement noise is seeded, so every run is
deterministic.  Every scenario runs through :func:`simulate`; its hooks cover what the
scenarios vary:

- ``disturbance(t)``, ``reference(t)``, ``schedule(t)``: d, r and w of each period;
- ``input_offset(t)``: added to the commanded input at the plant (an actuator-side
  disturbance such as the seed's disturbance current);
- ``sensor(k, y)``: what the controller receives instead of y (sensor faults);
- ``stop(t, y_true, x)``: end the run at the start of a period (touchdown).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from ..codegen.abi import SCHEDULE_FLAGS, STEP_FLAGS, codes
from ..design.plants.base import PlantModel, rk4_step
from ..errors import DesignError
from ..validate import int_in

_FLAGS = codes(STEP_FLAGS)
_REFERENCE_FLAGS = {"": 0, "non-finite": _FLAGS["BAD_MEASUREMENT"],
                    "out of range": _FLAGS["OUT_OF_RANGE"]}


@dataclass
class SimResult:
    """One closed-loop run, one row per period.

    Attributes
    ----------
    t : (n,) array
        Time of each period [s].
    x : (n, nx) array
        Plant state at t (plant coordinates).
    y : (n, ny) array
        What the controller received (noise and sensor faults included).
    y_true : (n, ny) array
        Noise-free plant output h(x).
    u : (n, nu) array
        Commanded input.
    u_plant : (n, nu) array
        Input the plant received (u plus the input offset).
    d, w : arrays
        Disturbance and scheduling variables applied.
    xhat, dhat, ut : arrays
        The controller's estimates and input target.
    qp_status : list
        The controller's QP status per period.
    status : (n,) int array
        Step status flags (the C's, or the same flags from the reference's measurement rule).
    x_end : (nx,) array
        State after the last period.
    stopped_at : float
        Time the ``stop`` hook ended the run (NaN: it ran all periods).
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    y_true: np.ndarray
    u: np.ndarray
    u_plant: np.ndarray
    d: np.ndarray
    w: np.ndarray
    xhat: np.ndarray
    dhat: np.ndarray
    ut: np.ndarray
    qp_status: list
    status: np.ndarray
    x_end: np.ndarray = field(repr=False)
    stopped_at: float = float("nan")

    def coil_currents(self, coil) -> np.ndarray:
        """Commanded coil currents i0 + Ku u [A], one row per period."""
        return coil.i0 + self.u @ coil.Ku.T


def _noise(kind: str, level: float, shape, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if np.all(np.asarray(level) == 0.0):
        return np.zeros(shape)
    if kind == "uniform":
        return rng.uniform(-level, level, size=shape)
    if kind == "gaussian":
        return rng.normal(0.0, level, size=shape)
    raise DesignError("noise", f"must be 'uniform' or 'gaussian', got {kind!r}")


_CACHE: dict = {}


def plant_step(plant: PlantModel, Ts: float, substeps: int = 4):
    """The RK4 step of ``plant`` (cached per plant object, so repeated runs reuse it)."""
    key = (id(plant), float(Ts), int(substeps))
    hit = _CACHE.get(key)
    if hit is None or hit[0] is not plant:
        if len(_CACHE) > 32:
            _CACHE.clear()
        hit = _CACHE[key] = (plant, rk4_step(plant, Ts, substeps), plant.h_function())
    return hit[1], hit[2]


def step_status(controller) -> int:
    """Status flags of the controller's last step: the C's own, or for the Python
    reference the same flags from its measurement rule (its exact QP always converges)."""
    if hasattr(controller, "statuses"):
        return int(controller.statuses[-1])
    flags = _REFERENCE_FLAGS.get(getattr(controller, "fault", ""), 0)
    if getattr(controller, "schedule_fault", False):
        flags |= codes(SCHEDULE_FLAGS)["BAD_SCHEDULE"]
    return flags


def _vec(fn, t, default) -> np.ndarray:
    return default if fn is None else np.asarray(fn(t), float)


def simulate(plant: PlantModel, controller, Ts: float, steps: int, *, x0=None, t0: float = 0.0,
             disturbance: Optional[Callable] = None, reference: Optional[Callable] = None,
             input_offset: Optional[Callable] = None, schedule: Optional[Callable] = None,
             sensor: Optional[Callable] = None, stop: Optional[Callable] = None,
             noise: float = 0.0, noise_kind: str = "uniform", seed: int = 0,
             substeps: int = 4) -> SimResult:
    """Run ``steps`` periods of ``controller.step(y, r) -> (u, info)`` on ``plant``.

    Parameters
    ----------
    plant : PlantModel
        The nonlinear plant.
    controller : object
        ``step(y, r)`` returning the input and a StepInfo (reference, compiled C, PID);
        ``step(y, r, w)`` when it has ``takes_schedule`` (a speed-scheduled controller
        measures w, :mod:`ofmpc_gen.schedule`).
    Ts : float
        Sampling time [s].
    steps : int
        Periods to run.
    x0 : array, optional
        Initial plant state (default the plant's operating point).
    t0 : float
        Time of the first period [s].
    disturbance, reference, input_offset, schedule, sensor, stop : callables
        The hooks of the module docstring.
    noise : float or (ny,) array
        Bound (uniform) or standard deviation (gaussian) of the measurement noise, per
        output if an array.
    noise_kind : {"uniform", "gaussian"}
    seed : int
        Seed of the noise.
    substeps : int
        RK4 sub-steps per period.

    Raises
    ------
    FloatingPointError
        When the state becomes non-finite and no ``stop`` hook ends the run.
    """
    steps = int_in("steps", steps, 1)
    f, h = plant_step(plant, Ts, substeps)
    x = plant.x0.copy() if x0 is None else np.asarray(x0, float).copy()
    wn = _noise(noise_kind, np.asarray(noise, float), (steps, plant.ny), seed)
    zero_d = np.zeros(plant.nd)
    rows = {k: [] for k in ("t", "x", "y", "yt", "u", "up", "d", "w", "xh", "dh", "ut", "qs",
                            "st")}
    stopped = float("nan")
    for k in range(steps):
        t = t0 + k * Ts
        y_true = np.array(h(x), dtype=float).reshape(-1)
        if stop is not None and (not np.all(np.isfinite(x)) or stop(t, y_true, x)):
            stopped = t
            break
        yk = y_true + wn[k]
        if sensor is not None:
            yk = np.asarray(sensor(k, yk), float)
        dk, wk = _vec(disturbance, t, zero_d), _vec(schedule, t, plant.w0)
        rk = None if reference is None else np.asarray(reference(t), float)
        # a scheduled controller also measures the scheduling variables w
        u, info = (controller.step(yk, rk, wk) if getattr(controller, "takes_schedule", False)
                   else controller.step(yk, rk))
        u_plant = u if input_offset is None else u + np.asarray(input_offset(t), float)
        for key, val in (("t", t), ("x", x), ("y", yk), ("yt", y_true), ("u", u),
                         ("up", u_plant), ("d", dk), ("w", wk), ("xh", info.xhat),
                         ("dh", info.dhat), ("ut", info.ut), ("qs", info.qp_status),
                         ("st", step_status(controller))):
            rows[key].append(val)
        x = np.array(f(x, u_plant, dk, wk), dtype=float).reshape(-1)
        if stop is None and not np.all(np.isfinite(x)):
            raise FloatingPointError(f"plant state became non-finite at t = {t:.6g} s")
    return _result(rows, plant, x, stopped)


def _result(rows: dict, plant: PlantModel, x_end: np.ndarray, stopped: float) -> SimResult:
    """The :class:`SimResult` of the rows ``simulate`` collected (one per period)."""
    a = {k: np.array(v) for k, v in rows.items() if k != "qs"}
    shape = {"x": plant.nx, "y": plant.ny, "yt": plant.ny, "u": plant.nu, "up": plant.nu,
             "d": plant.nd, "w": plant.w0.size}
    for k, n in shape.items():
        a[k] = a[k].reshape(len(a["t"]), n)
    return SimResult(t=a["t"], x=a["x"], y=a["y"], y_true=a["yt"], u=a["u"], u_plant=a["up"],
                     d=a["d"], w=a["w"], xhat=a["xh"], dhat=a["dh"], ut=a["ut"],
                     qp_status=rows["qs"], status=a["st"].astype(int), x_end=x_end,
                     stopped_at=stopped)


__all__ = ["SimResult", "plant_step", "simulate", "step_status"]
