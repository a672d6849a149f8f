"""Output sensitivity of the closed loop (seed 4.7.3-4.7.4, Fig. 4.15-4.18, ISO 14839-3).

Linear part: :mod:`ofmpc_gen.design.loop` (the LTI loop of plant and unconstrained
controller, its diagonal S_j = ym_j / w_j of eq. 4.28, the ISO zones).

Simulation part: the way the standard measures it.  A stepped sine (10 um) is added
to one measurement channel of the nonlinear plant + reference controller loop, and
S is the ratio of the two channels' DFT lines at the excitation frequency (a
dual-channel FFT evaluated at the line that carries the excitation).
"""
from __future__ import annotations

import math

import numpy as np

from ...design.loop import (ZONES, controller_ss, diag_sensitivity, loop,  # noqa: F401
                            spectral_radius, zone)
from ...errors import DesignError
from ..simulate import simulate
from .result import Claim, ScenarioResult
from .common import Injected, Picker, design, figure, progress, savefig, sim_plant
from .pid import TAU_INV

CHANNELS = ("z", "x1", "y1", "x2", "y2")


def stepped_sine(d, ctrl, channel: int, freqs, amp: float, pre_s: float, plant=None):
    """Simulate the nonlinear loop with a stepped sine on ``channel``; returns (f, S) arrays."""
    Ts = d.Ts
    segs, k0 = [], int(round(pre_s / Ts))
    for f in freqs:
        periods = max(5, int(math.ceil(0.05 * f)))
        n_meas = int(round(periods / (f * Ts)))
        f_ex = periods / (n_meas * Ts)
        n_settle = max(int(round(0.05 / Ts)), int(round(3.0 / (f_ex * Ts))))
        segs.append((k0, n_settle, n_meas, f_ex))
        k0 += n_settle + n_meas
    sig, phase = np.zeros(k0), 0.0
    for start, ns, nm, f in segs:      # phase-continuous from line to line
        k = np.arange(ns + nm)
        sig[start:start + ns + nm] = amp * np.sin(phase + 2 * np.pi * f * k * Ts)
        phase += 2 * np.pi * f * (ns + nm) * Ts
    e = np.eye(d.model.ny)[channel]
    inj = Injected(ctrl, lambda k: sig[k] * e if k < len(sig) else 0 * e)
    simulate(plant or d.plant, inj, Ts, k0)
    ym = np.array(inj.seen)[:, channel]
    fs, S = [], []
    for start, ns, nm, f in segs:
        k = np.arange(nm)
        ph = np.exp(-2j * np.pi * f * k * Ts)
        a, b = start + ns, start + ns + nm
        S.append(np.sum(_detrend(ym[a:b]) * ph) / np.sum(_detrend(sig[a:b]) * ph))
        fs.append(f)
    return np.array(fs), 20 * np.log10(np.abs(np.array(S)))


def _detrend(x):
    """Remove mean and linear trend (the slow drift of the weight estimate)."""
    k = np.arange(len(x))
    return x - np.polyval(np.polyfit(k, x, 1), k)


def _tag(alpha, rho2):
    return f"a{alpha:g}_rho2_{rho2:g}".replace(".", "p")


SENS_PARAMS = {"alphas": [0.2, 0.5, 0.8], "rho2": [0.0, 1.0, 10.0], "f_min_Hz": 0.1,
               "f_max_Hz": 1000.0, "sweep_alpha": 0.5, "sweep_rho2": 1.0, "sweep_channel": "x1",
               "sweep_amp_um": 10.0, "sweep_points": 12, "pre_s": 0.6, "f_cl_sim_Hz": 0.0}


def _linear_cases(par, ov, f):
    curves, m = {}, {}
    for a in par["alphas"]:
        for r2 in par["rho2"]:
            d = design("amb_cone", {"alpha": a, "rho": math.sqrt(r2)}, ov)
            sys = loop(d)
            if spectral_radius(sys) >= 1:
                raise DesignError("alpha", f"closed loop unstable at alpha={a}, rho^2={r2}")
            curves[(a, r2)] = diag_sensitivity(sys, f)
            tag = _tag(a, r2)
            peaks = curves[(a, r2)].max(axis=1)
            for ch, pk in zip(CHANNELS, peaks):
                m[f"peak_dB_{tag}_{ch}"] = float(pk)
            m[f"zone_{tag}"] = zone(float(peaks.max()))
            i10 = int(np.argmin(abs(f - 10.0)))
            m[f"s10Hz_dB_{tag}"] = float(curves[(a, r2)][:, i10].max())
    o = {"alpha": 0.2, "rho": 1.0, "observer": "reduced", "pid_tau_inv": TAU_INV}
    d = design("amb_cone", o, ov)
    for kind in ("ofmpc", "pid"):
        curves[kind] = diag_sensitivity(loop(d, kind), f)
        for ch, pk in zip(CHANNELS, curves[kind].max(axis=1)):
            m[f"{'ro' if kind == 'ofmpc' else 'pid'}_peak_dB_{ch}"] = float(pk)
    m["ro_vs_pid_max_diff_dB"] = float(np.max(np.abs(curves["ofmpc"] - curves["pid"])))
    return curves, m


def sensitivity_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """Seed Fig. 4.15-4.18: output sensitivity per channel against the ISO 14839-3 zones, and a
    swept-sine check."""
    lo, hi = float(par["f_min_Hz"]), float(par["f_max_Hz"])
    if not (0 < lo < hi):
        raise DesignError("f_min_Hz", "need 0 < f_min_Hz < f_max_Hz")
    if par["sweep_channel"] not in CHANNELS:
        raise DesignError("sweep_channel", f"one of {', '.join(CHANNELS)}")
    f = np.logspace(math.log10(lo), math.log10(hi), 300 if quick else 600)
    progress("cone-sensitivity", "linear closed loops")
    curves, m = _linear_cases(par, ov, f)
    peaks = [v for k, v in m.items() if k.startswith("peak_dB_")]
    m["max_peak_dB"] = max(peaks)
    ch = CHANNELS.index(par["sweep_channel"])
    a, r2 = float(par["sweep_alpha"]), float(par["sweep_rho2"])
    d = design("amb_cone", {"alpha": a, "rho": math.sqrt(r2)}, ov)
    pick = Picker(c_dir)
    ctrl = pick(d)
    npts = 6 if quick else max(int(par["sweep_points"]), 2)
    fsw = np.logspace(math.log10(max(lo, 5.0)), math.log10(min(hi, 0.45 / d.Ts)), npts)
    progress("cone-sensitivity", f"stepped sine on {par['sweep_channel']}, {npts} lines")
    fs, Ssim = stepped_sine(d, ctrl, ch, fsw, par["sweep_amp_um"] * 1e-6, float(par["pre_s"]),
                            sim_plant(d, par["f_cl_sim_Hz"]))
    Slin = diag_sensitivity(loop(d), fs)[ch]
    m.update({"sweep_f_Hz": fs.tolist(), "sweep_S_dB": Ssim.tolist(), "linear_S_dB": Slin.tolist(),
              "sweep_max_err_dB": float(np.max(np.abs(Ssim - Slin)))})
    pick.done(m)
    return ScenarioResult("cone-sensitivity", m, _claims(m, par),
                          lambda out: _plot(curves, f, par, (fs, Ssim, Slin), out))


def _claims(m, par):
    al, rh = par["alphas"], par["rho2"]
    out = []
    if 1.0 in rh:
        p1 = max(v for k, v in m.items() if k.startswith("peak_dB_") and "_rho2_1_" in k)
        out.append(Claim("Fig. 4.15, sec. 4.7.3", "rho = 1, alpha 0.2 / 0.5 / 0.8: all peaks in "
                         "ISO 14839-3 zone A (< 9.5 dB)", f"largest peak {p1:.2f} dB", p1 < 9.5))
    if 0.2 in al and 0.5 in al and 1.0 in rh:
        lo, hi = m[f"s10Hz_dB_{_tag(0.2, 1.0)}"], m[f"s10Hz_dB_{_tag(0.5, 1.0)}"]
        out.append(Claim("Fig. 4.15", "low-frequency disturbance rejection worse at alpha = 0.2",
                         f"|S| at 10 Hz {lo:.1f} dB (alpha 0.2) vs {hi:.1f} dB (alpha 0.5)", lo > hi))
    if 0.2 in al and 0.0 in rh and 10.0 in rh:
        p = [max(m[f"peak_dB_{_tag(0.2, r)}_{c}"] for c in CHANNELS) for r in (0.0, 1.0, 10.0)]
        out.append(Claim("Fig. 4.16", "larger rho gives lower sensitivity peaks (alpha = 0.2)",
                         "peak " + " / ".join(f"{v:.2f}" for v in p) + " dB for rho^2 = 0 / 1 / 10",
                         p[0] > p[1] > p[2]))
    out.append(Claim("Fig. 4.18", "OF-MPC + reduced observer and the PIDs have similar |S|",
                     f"largest difference {m['ro_vs_pid_max_diff_dB']:.2f} dB",
                     m["ro_vs_pid_max_diff_dB"] < 3.0))
    out.append(Claim("sec. 4.7.3 (method)", "swept-sine measurement on the loop matches |S|",
                     f"stepped sine vs linear model: max error {m['sweep_max_err_dB']:.2f} dB",
                     m["sweep_max_err_dB"] < 1.0))
    return out


def _plot(curves, f, par, sweep, out):
    paths = []
    for name, keys in (("alpha", [(a, 1.0) for a in par["alphas"] if 1.0 in par["rho2"]]),
                       ("rho_a0p2", [(0.2, r) for r in par["rho2"] if 0.2 in par["alphas"]]),
                       ("rho_a0p5", [(0.5, r) for r in par["rho2"] if 0.5 in par["alphas"]]),
                       ("ro_pid", ["ofmpc", "pid"])):
        fig, ax = figure(1, 5, w=15, h=2.8)
        for key in keys:
            lab = key if isinstance(key, str) else f"alpha={key[0]:g}, rho^2={key[1]:g}"
            for j in range(5):
                ax[0, j].semilogx(f, curves[key][j], label=lab, lw=0.9)
        for j, ch in enumerate(CHANNELS):
            ax[0, j].axhline(9.5, ls=":", color="k", lw=0.7)
            ax[0, j].set_title(f"|S_{ch}| [dB]", fontsize=8)
            ax[0, j].set_xlabel("f [Hz]")
        if name == "alpha" and par["sweep_channel"] in CHANNELS:
            j = CHANNELS.index(par["sweep_channel"])
            ax[0, j].semilogx(sweep[0], sweep[1], "kx", label="stepped sine (nonlinear sim)")
        ax[0, 0].legend(fontsize=6)
        paths.append(savefig(fig, out, f"cone_sensitivity_{name}.png"))
    return paths


SCENARIOS = {
    "cone-sensitivity": (sensitivity_scenario, SENS_PARAMS),
}
