"""The decentralised PD read-off of an OF-MPC design as a controller of its own (seed 4.6.3).

The seed: "computationally cheap decentralized controllers can be designed from the
OF-MPC formulation" (Fig. 4.10 b, Table 4.4).  Per output j, with the OF-MPC's estimator,
target selector and derivative filter (the integral action is the estimator's, as in the
OF-MPC):

    du_j = ut_j - Kp_j (y_j - yt_j) - Kd_j (v_j - vt_j),    v = filtered dy/dt,

then the command is shrunk toward du = 0 into the input limits (u = u0 is strictly inside)
by the largest t in (0, 1], the rule of the generated C (``fb_shrink`` of
``<name>.c``), so that it is always feasible.  This class is the Python statement of the
generated PID controller (``generate --controller pid``): the measurement, reference and
fault rules are the reference controller's.
"""
from __future__ import annotations

import numpy as np

from ..errors import DesignError
from .limits import shrink_move
from .record import DesignRecord
from .reference import ReferenceController


def require_pd(design: DesignRecord) -> None:
    """Refuse a design whose PD read-off does not exist (states not [y; dy/dt], or the
    delta-u form, whose first move also acts on the last command)."""
    if design.options.formulation == "delta_u":
        raise DesignError("formulation", "the PID read-off is of the OF-MPC's first-move gain; "
                                         "the delta-u form's also acts on the last command: "
                                         "use formulation=ofmpc, or --controller mpc")
    if design.pd is None or design.dfilter is None:
        raise DesignError("controller", "the PID read-off needs states [y; dy/dt] with y the "
                                        "measured positions (C = [I 0]) and one input per "
                                        "output; use --controller mpc")
    if design.options.constraints.target != "exact":
        raise DesignError("target", "the PID read-off is generated with exact targets (no "
                                    "target QP); use target=exact, or --controller mpc")
    if design.options.constraints.du_max is not None:
        raise DesignError("du_max", "the PID read-off has no rate limit (its command is "
                                    "only shrunk into the input limits); drop du_max, or "
                                    "--controller mpc")


def shrink_into_limits(design: DesignRecord, du: np.ndarray, eps: float) -> np.ndarray:
    """du scaled by the largest t in (0, 1] with every limited row inside (the C's rule)."""
    lim = design.limits
    return shrink_move(lim.A, lim.up, lim.lo, du, eps)


class PidController(ReferenceController):
    """The PD read-off with the OF-MPC's estimator and targets, output shrunk into the
    limits (``saturate=False``: unshrunk, for plants that saturate physically)."""

    def __init__(self, design: DesignRecord, saturate: bool = True):
        require_pd(design)
        self.saturate = saturate
        self.Kpd = np.hstack([np.diag(design.pd.Kp), np.diag(design.pd.Kd)])
        super().__init__(design)

    @property
    def uses_filtered_state(self) -> bool:
        """Always: the PD acts on [y; filtered dy/dt]."""
        return True

    def _command(self, xq, dhat, xt, ut):
        du = ut - self.Kpd @ (xq - xt)
        if self.saturate:
            du = shrink_into_limits(self.d, du, float(np.finfo(np.float64).eps))
        return du, "pid", du


__all__ = ["PidController", "require_pd", "shrink_into_limits"]
