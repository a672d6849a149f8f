"""What a sweep measures of a candidate, by group (``--metrics GROUP,...``).

Every measurement is a pure function of the design (and the seed): noise-free runs on the
nonlinear plant with the Python reference controller (exact QP), linear analyses of the
unconstrained loop, the seeded Monte Carlo, and, with ``--generate``, the certified C.

Groups and their columns (``_rel``: a fraction of the output's range, y_range or y_scale):

- ``radius``: ``radius`` of A - B K and ``est_radius`` of the estimator;
- ``sens``: ``sens_peak_dB``, the largest output sensitivity |S_jj| from 0.1 Hz to the
  Nyquist frequency (the ISO 14839-3 measure, python-control), its ``iso_zone`` (A-D),
  and ``noise_u_rms``, the RMS input that the design's measurement noise (V) causes;
- ``load``: after a load step on the disturbance channels (30 % of the actuators' static
  reach, shared between the channels) from steady levitation: ``load_peak_rel``,
  ``load_settle_s`` (until the deviation stays within 2 % of its peak; NaN: not within
  40 000 periods);
- ``impact``: a pulse of the whole reach (shared, alternating signs) for 4 periods:
  ``impact_peak_rel`` and ``impact_settle_s``;
- ``mc``: the mismatch Monte Carlo of ``fault-mismatch-mc`` (amb_cone; k_s +-30 %,
  k_i +-20 %): ``mc_stable_frac``, ``mc_worst_dev_um``, ``mc_max_radius``;
- ``cert`` (``--generate``): the certified schedule, ``qp_iter_double`` / ``qp_iter_float``;
- ``x86`` (``--generate``): ``x86_step_instr``, the most instructions of one ``step`` (double,
  callgrind) over the certificate's closed-loop run;
- ``m4f`` (``--generate``): ``m4f_step_instr`` (float, Cortex-M4F under QEMU, exact) and
  ``m4f_flash_bytes``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Dict, Tuple

import numpy as np


@dataclass(frozen=True)
class Metric:
    """One column of the sweep's table.

    Attributes
    ----------
    name : str
        Column name (unit suffix).
    group : str
        The ``--metrics`` group that measures it.
    sense : {"min", "max", ""}
        Better when smaller or larger ("": not a number, not for Pareto fronts).
    help : str
        What it is, with its unit.
    """

    name: str
    group: str
    sense: str
    help: str


METRICS: Tuple[Metric, ...] = (
    Metric("radius", "radius", "min", "spectral radius of A - B K (nominal loop) [-]"),
    Metric("est_radius", "radius", "min", "spectral radius of the estimator [-]"),
    Metric("sens_peak_dB", "sens", "min", "largest output sensitivity peak, ISO 14839-3 [dB]"),
    Metric("iso_zone", "sens", "", "ISO 14839-3 zone of the peak (A < 9.5 dB < B < 12 < C < 14 < D)"),
    Metric("noise_u_rms", "sens", "min", "RMS input caused by the measurement noise V [input units]"),
    Metric("load_peak_rel", "load", "min", "peak deviation after the load step [range]"),
    Metric("load_settle_s", "load", "min", "settling time (2 % of the peak) after the load step [s]"),
    Metric("impact_peak_rel", "impact", "min", "peak deviation after the impact [range]"),
    Metric("impact_settle_s", "impact", "min", "settling time (2 % of the peak) after the impact [s]"),
    Metric("mc_stable_frac", "mc", "max", "fraction of stable mismatch draws [-]"),
    Metric("mc_worst_dev_um", "mc", "min", "worst deviation over the stable draws [um]"),
    Metric("mc_max_radius", "mc", "min", "largest linear spectral radius over the draws [-]"),
    Metric("qp_iter_double", "cert", "min", "certified QP iterations, double"),
    Metric("qp_iter_float", "cert", "min", "certified QP iterations, float"),
    Metric("x86_step_instr", "x86", "min", "most x86 instructions of one step (double, callgrind)"),
    Metric("m4f_step_instr", "m4f", "min", "most Cortex-M4F instructions of one step (float, QEMU)"),
    Metric("m4f_flash_bytes", "m4f", "min", "Cortex-M4F flash of the controller (float) [B]"),
)
BY_NAME: Dict[str, Metric] = {m.name: m for m in METRICS}
GROUPS: Tuple[str, ...] = tuple(dict.fromkeys(m.group for m in METRICS))
#: Groups measured when ``--metrics`` is not given.
DEFAULT_GROUPS = ("radius", "sens", "load", "impact")
#: Groups that need the generated, certified C (``--generate``).
GENERATED_GROUPS = ("cert", "x86", "m4f")

LOAD_FRAC = 0.3          #: load step, fraction of the static reach (shared)
IMPACT_PERIODS = 4       #: impact length [periods]
SETTLE_BAND = 0.02       #: settling band, fraction of the peak
MAX_PHASE = 40000        #: longest phase of the step runs [periods]
MC_KI_PCT, MC_KS_PCT = 20.0, 30.0


def columns(groups) -> Tuple[str, ...]:
    """The metric columns of ``groups``, in table order."""
    return tuple(m.name for m in METRICS if m.group in groups)


def chunk(d) -> int:
    """Periods simulated between two settling checks: two time constants of the slowest
    mode of the nominal loop and the estimator, within [100, 4000]."""
    rad = min(max(d.closed_loop_radius, d.est.spectral_radius), 1.0 - 1e-9)
    return int(min(max(-2.0 / math.log(rad), 100), 4000))


def radius_metrics(d, seed: int, cfg: dict) -> dict:
    """``radius`` group."""
    return {"radius": d.closed_loop_radius, "est_radius": float(d.est.spectral_radius)}


def _lyapunov(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P = sum_k A^k Q A'^k by Smith's doubling (the loop's states differ by ten orders of
    magnitude in scale, where a direct solve is ill-conditioned); A must be stable."""
    P, Ak = Q.copy(), A.copy()
    for _ in range(64):
        P = P + Ak @ P @ Ak.T
        Ak = Ak @ Ak
        if np.max(np.abs(Ak)) < 1e-30:
            break
    return P


def sens_metrics(d, seed: int, cfg: dict) -> dict:
    """``sens`` group: ISO 14839-3 peak, its zone and the noise-driven input RMS."""
    from ..sim.scenarios.sensitivity import controller_ss, diag_sensitivity, loop, zone
    f = np.logspace(-1.0, math.log10(0.499 / d.Ts), 400)
    peak = float(np.max(diag_sensitivity(loop(d), f)))
    Ak, Bk, Ck, Dk = controller_ss(d)
    A, B, C = d.model.A, d.model.B, d.model.C
    Acl = np.block([[A + B @ Dk @ C, B @ Ck], [Bk @ C, Ak]])
    Bw = np.vstack([B @ Dk, Bk])
    Cu = np.hstack([Dk @ C, Ck])
    V = np.asarray(d.est.V, float)
    P = _lyapunov(Acl, Bw @ V @ Bw.T)
    cov_u = Cu @ P @ Cu.T + Dk @ V @ Dk.T
    return {"sens_peak_dB": peak, "iso_zone": zone(peak),
            "noise_u_rms": float(np.sqrt(np.max(np.diag(cov_u))))}


class _Runner:
    """One noise-free run on the nonlinear plant, simulated chunk by chunk until each phase
    has settled: levitation, then the load step, then the impact."""

    def __init__(self, d):
        from ..design.region import disturbance_reach, run_scale
        from ..sim.scenarios.common import reference
        self.d, self.ctrl, self.n = d, reference(d), chunk(d)
        self.max_phase = MAX_PHASE
        self.Hsel, self.y0 = d.targets.Hsel, d.info.y0
        self.scale = self.Hsel @ run_scale(d)
        self.share = disturbance_reach(d) / d.plant.nd
        self.signs = np.where(np.arange(d.plant.nd) % 2 == 0, 1.0, -1.0)
        self.k_load = self.k_imp = None
        self.x, self.t, self.e, self.stopped = d.plant.x0.copy(), [], [], False

    def disturbance(self, t: float) -> np.ndarray:
        """d(t): the operating point's, the load from k_load, the impact from k_imp."""
        k = int(round(t / self.d.Ts))
        out = np.asarray(self.d.info.d0, float).copy()
        if self.k_load is not None and k >= self.k_load:
            out = out + LOAD_FRAC * self.share
        if self.k_imp is not None and self.k_imp <= k < self.k_imp + IMPACT_PERIODS:
            out = out + self.share * self.signs
        return out

    def _run(self) -> None:
        from ..sim.simulate import simulate
        d, k = self.d, len(self.e)
        res = simulate(d.plant, self.ctrl, d.Ts, self.n, x0=self.x, t0=k * d.Ts,
                       disturbance=self.disturbance,
                       stop=lambda t, y, x: bool(np.max(np.abs(self._dev(y))) > 2.0))
        self.x = res.x_end
        self.t += list(res.t)
        self.e += list(self._dev(res.y_true))
        self.stopped = bool(len(res.t) < self.n)

    def _dev(self, y) -> np.ndarray:
        return (np.asarray(y) - self.y0) @ self.Hsel.T / self.scale

    def levitate(self) -> None:
        """Run until the controlled outputs move less than 1e-5 of their range in a chunk."""
        while not self.stopped and len(self.e) < self.max_phase:
            self._run()
            tail = np.array(self.e[-self.n:])
            if np.max(np.abs(tail - tail[-1])) < 1e-5:
                return

    def phase(self, k0: int) -> Tuple[float, float]:
        """(peak, settling time) after an event at period ``k0``, from the value just before
        it.  Runs until the deviation has stayed inside the band for a chunk and moved less
        than 5 % of the band in it (NaN: not within the longest phase)."""
        nan = float("nan")
        while not self.stopped and len(self.e) - k0 < self.max_phase:
            self._run()
            seg = np.array(self.e[k0:]) - self.e[k0 - 1]
            mag = np.max(np.abs(seg), axis=1)
            band = SETTLE_BAND * float(np.max(mag))
            out = np.nonzero(mag > band)[0]
            last = int(out[-1]) if out.size else 0
            tail = seg[-self.n:]
            if len(seg) - 1 - last >= self.n and np.max(np.abs(tail - tail[-1])) < 0.05 * band:
                return float(np.max(mag)), (last + 1) * self.d.Ts
        if len(self.e) <= k0:
            return nan, nan
        return float(np.max(np.abs(np.array(self.e[k0:]) - self.e[k0 - 1]))), nan


def step_metrics(d, seed: int, cfg: dict) -> dict:
    """``load`` and ``impact`` groups: one noise-free run (levitate, load step, impact)."""
    r = _Runner(d)
    r.levitate()
    r.k_load = len(r.e)
    lp, ls = r.phase(r.k_load)
    r.k_imp = len(r.e)
    ip, its = r.phase(r.k_imp) if not r.stopped else (float("nan"),) * 2
    return {"load_peak_rel": lp, "load_settle_s": ls, "impact_peak_rel": ip,
            "impact_settle_s": its}


def mc_metrics(d, seed: int, cfg: dict) -> dict:
    """``mc`` group: the short draws of the mismatch Monte Carlo (no long runs)."""
    from ..sim.scenarios.faults_mc import MC_PARAMS, draws, run_draws
    quick = bool(cfg.get("quick"))
    n = int(cfg.get("mc_draws", MC_PARAMS["n_draws"]))
    par = dict(MC_PARAMS, n_draws=n, seed=seed,
               draw_s=MC_PARAMS["draw_s"] * (0.5 if quick else 1.0))
    cases = run_draws(draws(n, seed, MC_KI_PCT, MC_KS_PCT), par, dict(d.overrides), None, quick)
    stable = [c for c in cases if c["stable"]]
    return {"mc_stable_frac": len(stable) / n,
            "mc_worst_dev_um": max((c["max_dev_um"] for c in stable), default=float("nan")),
            "mc_max_radius": max(c["radius"] for c in cases)}


#: group -> function(design, seed, config) -> {column: value} (design-only groups)
DESIGN_GROUPS: Dict[str, Callable] = {"radius": radius_metrics, "sens": sens_metrics,
                                      "load": step_metrics, "impact": step_metrics,
                                      "mc": mc_metrics}

__all__ = ["BY_NAME", "DEFAULT_GROUPS", "DESIGN_GROUPS", "GENERATED_GROUPS", "GROUPS",
           "METRICS", "Metric", "chunk", "columns", "mc_metrics", "radius_metrics", "sens_metrics",
           "step_metrics"]
