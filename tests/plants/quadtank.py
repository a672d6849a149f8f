"""Quadruple-tank process (Johansson 2000), minimum-phase setting: four tank levels [cm],
two pump voltages [V], the two lower levels measured."""
import math
import casadi as ca
import numpy as np
from ofmpc_gen.design.plants import PlantModel, PlantSpec, positive_param

A_T = (28.0, 32.0, 28.0, 32.0)       # cross sections [cm^2]
A_O = (0.071, 0.057, 0.071, 0.057)   # outlet areas [cm^2]
K1, K2, G1, G2, GRAV = 3.33, 3.35, 0.70, 0.60, 981.0
PARAMS = (positive_param("v1", 3.0, "V", "pump 1 operating voltage"),
          positive_param("v2", 3.0, "V", "pump 2 operating voltage"))

def _steady(v1, v2):
    # levels with the pumps at v1, v2 (outflow = inflow per tank)
    q3 = (1 - G2) * K2 * v2; q4 = (1 - G1) * K1 * v1
    h3 = (q3 / A_O[2]) ** 2 / (2 * GRAV); h4 = (q4 / A_O[3]) ** 2 / (2 * GRAV)
    h1 = ((G1 * K1 * v1 + q3) / A_O[0]) ** 2 / (2 * GRAV)
    h2 = ((G2 * K2 * v2 + q4) / A_O[1]) ** 2 / (2 * GRAV)
    return np.array([h1, h2, h3, h4])

def build(p):
    x, u, d, w = ca.SX.sym("h", 4), ca.SX.sym("v", 2), ca.SX.sym("d", 2), ca.SX.sym("w", 0)
    out = [A_O[i] * ca.sqrt(2 * GRAV * ca.fmax(x[i], 1e-6)) for i in range(4)]
    xdot = ca.vertcat(
        (-out[0] + out[2] + G1 * K1 * (u[0] + d[0])) / A_T[0],
        (-out[1] + out[3] + G2 * K2 * (u[1] + d[1])) / A_T[1],
        (-out[2] + (1 - G2) * K2 * (u[1] + d[1])) / A_T[2],
        (-out[3] + (1 - G1) * K1 * (u[0] + d[0])) / A_T[3])
    return PlantModel(name="quadtank", params=dict(p), x=x, u=u, d=d, w=w, xdot=xdot,
                      y=ca.vertcat(x[0], x[1]), state_names=("h1", "h2", "h3", "h4"),
                      input_names=("v1", "v2"), dist_names=("dv1", "dv2"),
                      output_names=("h1", "h2"), x0=_steady(p["v1"], p["v2"]),
                      u0=np.array([p["v1"], p["v2"]]), d0=np.zeros(2), w0=np.zeros(0),
                      input_limits=(np.zeros(2), np.full(2, 10.0)),
                      input_units=("V", "V"), output_units=("cm", "cm"),
                      output_scale=np.array([10.0, 10.0]))

SPEC = PlantSpec(name="quadtank", description="quadruple-tank process (Johansson 2000)",
                 params=PARAMS, build=build, design_defaults={"Ts": 5.0})
