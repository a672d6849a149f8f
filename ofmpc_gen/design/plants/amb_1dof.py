"""Single-axis AMB rig of the seed's Chapter 3 (Table 3.1, eq. 3.1-3.2).

State x = [q, v] (displacement [m], velocity [m/s]); input u = control
current i_c [A]; disturbance d = external force f_d [N]; output y = q [m].

Force law, eq. (3.2), with the two opposite electromagnets in differential
driving mode (coil currents i0 + u and i0 - u):

    f_m = Gamma * ((i0 + u)^2 / (q0 - q)^2 - (i0 - u)^2 / (q0 + q)^2) * cos(alpha)

A coil current cannot go negative: when |u| > i0 the weaker coil switches off
(its current is clipped at zero), which is what the seed's load test drives
the rig into (Fig. 3.7).

SEED_NOTES: eq. (3.2) prints Gamma = mu0 n^2 S, but Table 3.1's k_i = 13.65 N/A
and k_q = 11.4 N/mm come out only with Gamma = mu0 n^2 S / 4 (to 0.2 %), the
usual form for a pole pair; that is what is used here.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from .base import CoilMap, Param, PlantModel, PlantSpec, check_bias, positive_param

MU0 = 4e-7 * math.pi  # H/m, vacuum permeability (value used by the seed)

PARAMS = (
    positive_param("m", 3.41, "kg", "equivalent moving mass"),
    positive_param("S", 420e-6, "m^2", "cross-section area at the air gap"),
    positive_param("q0", 0.6e-3, "m", "nominal air gap"),
    positive_param("n", 142.0, "-", "number of turns per coil"),
    positive_param("i0", 0.5, "A", "bias current"),
    Param("pole_angle", math.pi / 8, "rad", "angle of each pole to the centre line (alpha)",
          lower=0.0, upper=math.pi / 2, lower_open=False),
    positive_param("force_scale", 1.0, "-",
                   "multiplies Gamma (model-mismatch studies; 1 = nominal)"),
    positive_param("i_max", 2.0, "A",
                   "coil current limit (not in Table 3.1; chosen so that the seed's "
                   "0.7 A disturbance steps and one-coil-off load tests stay inside it)"),
)


def force_constant(p: Mapping[str, float]) -> float:
    """Gamma = mu0 n^2 S / 4 [N m^2 / A^2] (see module docstring), times ``force_scale``."""
    return p.get("force_scale", 1.0) * MU0 * p["n"] ** 2 * p["S"] / 4.0


def linear_factors(p: Mapping[str, float]) -> tuple:
    """(k_i [N/A], k_q [N/m]) of eq. (3.3) at q = 0, u = 0, from the parameters."""
    gam = force_constant(p) * math.cos(p["pole_angle"])
    k_i = 4.0 * gam * p["i0"] / p["q0"] ** 2
    k_q = 4.0 * gam * p["i0"] ** 2 / p["q0"] ** 3
    return k_i, k_q


def build(p: Mapping[str, float]) -> PlantModel:
    """The CasADi model of the single-axis rig for the parameter values ``p`` (see the module
    docstring)."""
    import casadi as ca  # lazily: the command line lists plants without it
    check_bias(p)
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    d = ca.SX.sym("d", 1)
    w = ca.SX.sym("w", 0)
    q, v = x[0], x[1]
    gam = force_constant(p) * math.cos(p["pole_angle"])
    i_plus = ca.fmax(p["i0"] + u[0], 0.0)
    i_minus = ca.fmax(p["i0"] - u[0], 0.0)
    f_m = gam * (i_plus ** 2 / (p["q0"] - q) ** 2 - i_minus ** 2 / (p["q0"] + q) ** 2)
    xdot = ca.vertcat(v, (f_m + d[0]) / p["m"])
    return PlantModel(
        name="amb_1dof", params=dict(p), x=x, u=u, d=d, w=w, xdot=xdot, y=ca.vertcat(q),
        state_names=("q", "v"), input_names=("u",), dist_names=("f_d",), output_names=("q",),
        x0=np.zeros(2), u0=np.zeros(1), d0=np.zeros(1), w0=np.zeros(0),
        coil=CoilMap(Ku=np.array([[1.0], [-1.0]]), i0=np.full(2, p["i0"]),
                     i_max=p["i_max"], i_min=None),
        input_units=("A",), output_units=("m",),
        output_scale=np.array([p["q0"]]),
        sensor_range=np.array([p["q0"]]),    # the air gap: the rotor cannot leave it
    )


SPEC = PlantSpec(
    name="amb_1dof",
    description="single-axis AMB (seed ch. 3, Table 3.1): x=[q,v], u=control current, d=force",
    params=PARAMS,
    build=build,
    design_defaults={
        # Loop rate of the rig (5 kHz, section 3.4.1). SEED_NOTES: Tables 3.2/3.3 are
        # reproduced only at Ts = 1 ms; tests pin them there with --set Ts=1e-3.
        "Ts": 2e-4,
        "N": 12,
        "M": 12,
        "Q": [[5e6, 0.0], [0.0, 0.1]],
        "R": [[1.0]],
        "P": "dare",
        "W0": [[4e-10, 0, 0], [0, 4e-10, 0], [0, 0, 1.0]],   # Table 3.2
        "V0": [[4e-10]],
        # unused (W0 and V0 are given); the values the defaults were before they came
        # from the ranges, kept so that the checked-in design records the same options
        "var_wd": 1e-4,
        "var_wn": 2.5e-11,
        "rho": 0.0,
    },
)
