"""Exothermic CSTR (the MPC literature's nonlinear CSTR, time in hours) at its open-loop
unstable middle steady state: states CA [kmol/m^3], T [K]; input the coolant temperature
Tc [K]; disturbance the feed concentration [kmol/m^3]; measured CA and T, T controlled."""
import math
import casadi as ca
import numpy as np
from scipy.optimize import brentq
from ofmpc_gen.design.plants import PlantModel, PlantSpec, positive_param

K0, E_R, CAI, TI, DH, UA = 34930800.0, 5963.6, 10.0, 298.15, 11.92, 0.3
PARAMS = (positive_param("Tc0", 298.15, "K", "coolant temperature at the operating point"),)

def _steady(tc):
    ca_of = lambda T: CAI / (1 + K0 * math.exp(-E_R / T))
    f = lambda T: (TI - T) + DH * K0 * math.exp(-E_R / T) * ca_of(T) - UA * (T - tc)
    T = brentq(f, 325.0, 355.0)          # the middle (unstable) root
    return np.array([ca_of(T), T])

def build(p):
    x, u, d, w = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("d", 1), ca.SX.sym("w", 0)
    r = K0 * ca.exp(-E_R / x[1]) * x[0]
    xdot = ca.vertcat((CAI + d[0] - x[0]) - r,
                      (TI - x[1]) + DH * r - UA * (x[1] - u[0]))
    return PlantModel(name="cstr", params=dict(p), x=x, u=u, d=d, w=w, xdot=xdot,
                      y=ca.vertcat(x[0], x[1]), state_names=("CA", "T"), input_names=("Tc",),
                      dist_names=("dCAi",), output_names=("CA", "T"), x0=_steady(p["Tc0"]),
                      u0=np.array([p["Tc0"]]), d0=np.zeros(1), w0=np.zeros(0),
                      input_limits=(np.array([273.15]), np.array([343.15])),
                      input_units=("K",), output_units=("kmol/m^3", "K"),
                      output_scale=np.array([2.0, 10.0]), controlled=("T",))

SPEC = PlantSpec(name="cstr", description="exothermic CSTR at its unstable steady state",
                 params=PARAMS, build=build, design_defaults={"Ts": 0.01})
