"""The linear closed loop of a design (seed 4.7.3-4.7.4, eq. 4.28, ISO 14839-3).

The unconstrained controller is linear (u = -K (x - xt) + ut with the targets linear in
dhat), so the plant's ZOH model plus the controller is an LTI system from a signal w added
to the measurements to the disturbed measurements ym = y + w; its diagonal is the output
sensitivity S_j = ym_j / w_j.  The simulation scenarios, the sweeps and the speed schedule
(:mod:`ofmpc_gen.schedule`) all read the loop from here; python-control evaluates it.

ISO 14839-3:2006 zone limits for the peak of |S|: A/B 9.5 dB (|S| = 3.0), B/C 12 dB (4.0),
C/D 14 dB (5.0).  Only the A/B value is confirmed by the seed itself (section 4.7.3,
citing the standard as [90]); B/C and C/D are the values commonly quoted for the
standard and were not checked against its text here.
"""
from __future__ import annotations

import numpy as np

from ..errors import DesignError

#: ISO 14839-3 zone limits of the sensitivity peak [dB]: below 9.5 A, below 12 B, below 14 C.
ZONES = ((9.5, "A"), (12.0, "B"), (14.0, "C"))


def zone(peak_db: float) -> str:
    """ISO 14839-3 zone (A to D) of a sensitivity peak [dB]."""
    for lim, z in ZONES:
        if peak_db < lim:
            return z
    return "D"


def _gains(d, kind):
    """(Kpos, Kvel, Gd): u = -Kpos y - Kvel v + Gd dhat (unconstrained, r = 0)."""
    T = d.targets.T[:, :d.aug.nd]
    Tx, Tu = T[:d.model.nx], T[d.model.nx:]
    ny = d.model.ny
    K = d.K if kind != "pid" else np.hstack([np.diag(d.pd.Kp), np.diag(d.pd.Kd)])
    return K[:, :ny], K[:, ny:], K @ Tx + Tu, K


def controller_ss(d, kind: str = "ofmpc"):
    """Controller (Ak, Bk, Ck, Dk) from ym to u.  ``kind``: 'ofmpc' (the design's observer)
    or 'pid' (decentralised PDs + the same estimator and targets, Fig. 4.10 b)."""
    a, ny, nx = d.aug, d.model.ny, d.model.nx
    Kp, Kv, Gd, K = _gains(d, kind)
    n = a.Aaug.shape[0]
    if d.qp.Gp is not None:
        return _delta_u_ss(d, K, Gd)
    if kind == "ofmpc" and d.options.estimation.observer == "full":
        Gx = np.hstack([-K, Gd])
        if d.est.form == "current":
            Ik = np.eye(n) - d.est.Lc @ a.Caug
            Acl = a.Aaug + a.Baug @ Gx
            return Acl @ Ik, Acl @ d.est.Lc, Gx @ Ik, Gx @ d.est.Lc
        return a.Aaug + a.Baug @ Gx - d.est.L @ a.Caug, d.est.L, Gx, np.zeros((d.model.nu, ny))
    if d.est.form == "current":
        raise DesignError("estimator", "the sensitivity of the reduced observer / PID loop is "
                                       "implemented for the predictor form only")
    fa = np.diag(d.dfilter.a)
    fb = np.diag((1.0 - d.dfilter.a) / d.dfilter.Ts)
    Ck = np.hstack([np.hstack([np.zeros((d.model.nu, nx)), Gd]), -Kv @ fa, Kv @ fb])
    Dk = -Kp - Kv @ fb
    Z = np.zeros
    Ak = np.block([[a.Aaug - d.est.L @ a.Caug, Z((n, ny)), Z((n, ny))],
                   [Z((ny, n)), fa, -fb], [Z((ny, n)), Z((ny, ny)), Z((ny, ny))]])
    Ak[:n] += a.Baug @ Ck
    Bk = np.vstack([d.est.L + a.Baug @ Dk, fb, np.eye(ny)])
    return Ak, Bk, Ck, Dk


def _delta_u_ss(d, K, Gd):
    """The delta-u form's controller: state [xa; u_prev], u = Gx xa - Kp u_prev with
    Gx = [-K, Gd + Kp Tu] (predictor form, full observer)."""
    if d.options.estimation.observer != "full" or d.est.form != "predictor":
        raise DesignError("formulation", "the sensitivity of the delta-u form is implemented "
                                         "for the full observer in predictor form")
    from .condense import previous_input_gain
    a, nu, ny = d.aug, d.model.nu, d.model.ny
    Kp = previous_input_gain(d.qp)
    Tu = d.targets.T[d.model.nx:, :a.nd]
    Gx = np.hstack([-K, Gd + Kp @ Tu])
    Ck = np.hstack([Gx, -Kp])
    Ak = np.block([[a.Aaug - d.est.L @ a.Caug, np.zeros((a.Aaug.shape[0], nu))],
                   [np.zeros((nu, a.Aaug.shape[0] + nu))]])
    Ak[:a.Aaug.shape[0]] += a.Baug @ Ck
    Ak[a.Aaug.shape[0]:] += Ck
    Bk = np.vstack([d.est.L, np.zeros((nu, ny))])
    return Ak, Bk, Ck, np.zeros((nu, ny))


def _control():
    """python-control, the loop-analysis dependency (``pip install 'ofmpc_gen[analysis]'``)."""
    try:
        import control
    except ImportError:
        raise DesignError("SCENARIO", "the sensitivity analysis needs python-control: "
                                      "pip install 'ofmpc_gen[analysis]'") from None
    return control


def loop(d, kind: str = "ofmpc", model=None) -> "control.StateSpace":
    """Closed loop w -> ym = y + w with the plant ``model`` (default: the design's)."""
    m = model or d.model
    A, B, C = m.A, m.B, m.C
    Ak, Bk, Ck, Dk = controller_ss(d, kind)
    Acl = np.block([[A + B @ Dk @ C, B @ Ck], [Bk @ C, Ak]])
    Bcl = np.vstack([B @ Dk, Bk])
    Ccl = np.hstack([C, np.zeros((C.shape[0], Ak.shape[0]))])
    return _control().ss(Acl, Bcl, Ccl, np.eye(C.shape[0]), m.Ts)


def diag_sensitivity(sys: "control.StateSpace", f: np.ndarray) -> np.ndarray:
    """|S_jj| [dB] at the frequencies ``f`` [Hz], shape (ny, len(f))."""
    resp = _control().frequency_response(sys, 2 * np.pi * f, squeeze=False)
    mag = np.abs(resp.magnitude)  # (outputs, inputs, freqs)
    return 20 * np.log10(np.array([mag[j, j] for j in range(mag.shape[0])]))


def spectral_radius(sys: "control.StateSpace") -> float:
    """Largest |eigenvalue| of a discrete closed loop (below 1: stable)."""
    return float(max(abs(np.linalg.eigvals(sys.A))))


__all__ = ["ZONES", "controller_ss", "diag_sensitivity", "loop", "spectral_radius", "zone"]
