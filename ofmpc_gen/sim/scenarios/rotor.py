"""A strongly gyroscopic rotor against speed: ``rotor-speed``.

On ``amb_flywheel`` (Jp / Jd = 0.88, module docstring of the plant) the OF-MPC designed at
standstill is put in the loop with the plant linearised at each speed of a grid (design
coordinates, the model's ``omega``); the same is done with a design made at that speed
(what a speed-scheduled controller holds at its grid points).  For each: the closed
loop's spectral radius and the ISO 14839-3 output-sensitivity peak (largest |S_jj| over
the channels and 0.1 Hz .. Nyquist), and the closed-loop modal frequencies of the lightly
damped modes (a Campbell diagram with the controller in the loop).  The seed's cone
rotor runs the same grid for reference: its standstill design holds.

Not here: the generated C of a scheduled controller, the interpolation between grid
points and the unbalance rejection (``rotor-runup``).
"""
from __future__ import annotations

import math

import numpy as np

from ...errors import DesignError
from .common import design, figure, progress, savefig
from .result import Claim, ScenarioResult
from .sensitivity import diag_sensitivity, loop, spectral_radius, zone

ROTOR_PARAMS = {"plant": "amb_flywheel", "reference_plant": "amb_cone", "rpm_max": 30000.0,
                "points": 13, "f_min_Hz": 0.1, "zeta_max": 0.3}


def _case(d_design, d_plant, f):
    """(radius, peak dB or inf, lightly damped modal frequencies [Hz])."""
    sys = loop(d_design, model=d_plant.model)
    r = spectral_radius(sys)
    peak = float(diag_sensitivity(sys, f).max()) if r < 1.0 else math.inf
    lam = np.linalg.eigvals(sys.A)
    s = np.log(lam.astype(complex)) / d_plant.Ts
    wn = np.abs(s)
    zeta = np.where(wn > 0, -s.real / np.maximum(wn, 1e-300), 1.0)
    return r, peak, s, wn, zeta


def _sweep(plant, rpms, f, ov, zeta_max):
    d0 = design(plant, {}, ov)
    rows = []
    for rpm in rpms:
        dw = design(plant, {"omega": rpm * 2.0 * math.pi / 60.0}, ov)
        r0, p0, _, _, _ = _case(d0, dw, f)
        rw, pw, s, wn, zeta = _case(dw, dw, f)
        keep = (zeta < zeta_max) & (s.imag > 0)
        rows.append({"rpm": float(rpm), "radius_standstill": r0, "peak_dB_standstill": p0,
                     "radius_scheduled": rw, "peak_dB_scheduled": pw,
                     "modes_Hz": sorted(float(v) for v in s.imag[keep] / (2 * math.pi))})
    return rows


def _first(rows, key, bad):
    hit = [r["rpm"] for r in rows if bad(r[key])]
    return hit[0] if hit else None


def rotor_speed_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """Standstill design vs a design per speed on the gyroscopic rotor (module docstring)."""
    if c_dir:
        raise DesignError("--c", "rotor-speed is a linear analysis; it runs no controller")
    n = 5 if quick else int(par["points"])
    if n < 2 or not float(par["rpm_max"]) > 0:
        raise DesignError("points", "need points >= 2 and rpm_max > 0")
    rpms = np.linspace(0.0, float(par["rpm_max"]), n)
    m = {}
    for tag, plant in (("rotor", par["plant"]), ("ref", par["reference_plant"])):
        progress("rotor-speed", f"{plant}: {n} speeds")
        d = design(plant, {}, ov)
        f = np.logspace(math.log10(float(par["f_min_Hz"])), math.log10(0.475 / d.Ts), 400)
        rows = _sweep(plant, rpms, f, ov, float(par["zeta_max"]))
        m[f"{tag}_plant"] = plant
        m[f"{tag}_rows"] = rows
        m[f"{tag}_standstill_unstable_rpm"] = _first(rows, "radius_standstill", lambda v: v >= 1)
        m[f"{tag}_standstill_leaves_zone_A_rpm"] = _first(rows, "peak_dB_standstill",
                                                          lambda v: not v < 9.5)
        m[f"{tag}_scheduled_max_peak_dB"] = max(r["peak_dB_scheduled"] for r in rows)
        m[f"{tag}_scheduled_max_radius"] = max(r["radius_scheduled"] for r in rows)
        m[f"{tag}_standstill_max_peak_dB"] = max(r["peak_dB_standstill"] for r in rows)
    return ScenarioResult("rotor-speed", m, _claims(m, par), lambda out: _plot(m, out))


def _claims(m, par):
    top = float(par["rpm_max"])
    lost = m["rotor_standstill_unstable_rpm"] or m["rotor_standstill_leaves_zone_A_rpm"]
    return [
        Claim("rotor: standstill design", f"on {m['rotor_plant']} the standstill design loses stability or "
              f"leaves ISO zone A below {top:g} rpm",
              f"unstable from {m['rotor_standstill_unstable_rpm']} rpm, out of zone A from "
              f"{m['rotor_standstill_leaves_zone_A_rpm']} rpm (grid)", lost is not None),
        Claim("rotor: a design per grid speed", "a design at each speed stays stable in "
              "zone A (< 9.5 dB) over the range",
              f"largest peak {m['rotor_scheduled_max_peak_dB']:.2f} dB "
              f"({zone(m['rotor_scheduled_max_peak_dB'])}), radius "
              f"{m['rotor_scheduled_max_radius']:.4f}",
              m["rotor_scheduled_max_peak_dB"] < 9.5 and m["rotor_scheduled_max_radius"] < 1),
        Claim("sec. 4.7.5 (seed: standstill design suffices on its rig)",
              f"{m['ref_plant']}: the standstill design holds zone A to {top:g} rpm",
              f"largest peak {m['ref_standstill_max_peak_dB']:.2f} dB",
              m["ref_standstill_max_peak_dB"] < 9.5),
    ]


def _plot(m, out):
    fig, ax = figure(1, 3, w=15, h=3.6)
    for tag, ls in (("rotor", "-"), ("ref", ":")):
        rows = m[f"{tag}_rows"]
        rpm = [r["rpm"] for r in rows]
        for key, col in (("standstill", "C3"), ("scheduled", "C0")):
            pk = [min(r[f"peak_dB_{key}"], 30.0) for r in rows]
            ax[0, 0].plot(rpm, pk, ls, color=col, label=f"{m[f'{tag}_plant']} {key}")
            ax[0, 1].plot(rpm, [r[f"radius_{key}"] for r in rows], ls, color=col,
                          label=f"{m[f'{tag}_plant']} {key}")
    ax[0, 0].axhline(9.5, color="k", lw=0.7, ls="--")
    ax[0, 0].set(xlabel="speed [rpm]", ylabel="max |S_jj| [dB] (30: unstable)",
                 title="ISO 14839-3 sensitivity peak (A/B at 9.5 dB)")
    ax[0, 1].axhline(1.0, color="k", lw=0.7, ls="--")
    ax[0, 1].set(xlabel="speed [rpm]", ylabel="spectral radius", title="closed loop")
    for r in m["rotor_rows"]:
        ax[0, 2].plot([r["rpm"]] * len(r["modes_Hz"]), r["modes_Hz"], ".", color="C0", ms=3)
    ax[0, 2].set(xlabel="speed [rpm]", ylabel="modal frequency [Hz]",
                 title=f"Campbell, {m['rotor_plant']}, design per speed (zeta < 0.3)")
    ax[0, 0].legend(fontsize=6)
    return [savefig(fig, out, "rotor_speed.png")]


SCENARIOS = {"rotor-speed": (rotor_speed_scenario, ROTOR_PARAMS)}
