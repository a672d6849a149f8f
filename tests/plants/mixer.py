"""A stirred tank: level and temperature, from an inlet valve and a heater.

State x = [h, T] (level [m], temperature [degC]); inputs u = [valve opening (0..1),
heater power]; disturbances d = [leak inflow m^3/s, heat flow in heater units]; both
outputs controlled.  The heater's unit is a parameter (``P_unit`` watts per unit, MW by
default): in W its size is 2e5 times the valve's, and the QP in those units cannot be
generated (the refusal says why and what to write instead); in MW the two are of similar
size and the same plant certifies.
"""
import casadi as ca
import numpy as np

from ofmpc_gen.design.plants import PlantModel, PlantSpec, positive_param

PARAMS = (
    positive_param("A", 0.5, "m^2", "tank area"),
    positive_param("kv", 0.003, "m^3/s", "inflow at full valve opening"),
    positive_param("ko", 0.001, "m^2.5/s", "outflow coefficient (q = ko sqrt(h))"),
    positive_param("P_max", 2e5, "W", "heater power limit"),
    positive_param("P_unit", 1e6, "W", "watts per unit of the heater input (1: W, 1e6: MW)"),
)

RHO_C = 4.18e6   # volumetric heat capacity of water [J/(m^3 K)]
T_IN = 15.0      # inflow temperature [degC]


def build(p):
    """The CasADi model of the tank for the parameter values ``p``."""
    x, u, d, w = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("d", 2), ca.SX.sym("w", 0)
    h, T = x[0], x[1]
    qin = p["kv"] * u[0]
    xdot = ca.vertcat((qin - p["ko"] * ca.sqrt(h) + d[0]) / p["A"],
                      (qin * (T_IN - T) + (u[1] + d[1]) * p["P_unit"] / RHO_C) / (p["A"] * h))
    h0, T0 = 1.0, 30.0
    q0 = p["ko"] * np.sqrt(h0)
    unit = {1.0: "W", 1e3: "kW", 1e6: "MW"}.get(float(p["P_unit"]), f"{p['P_unit']:g} W")
    return PlantModel(
        name="mixer", params=dict(p), x=x, u=u, d=d, w=w, xdot=xdot, y=ca.vertcat(h, T),
        state_names=("h", "T"), input_names=("valve", "heater"), dist_names=("q_leak", "P_in"),
        output_names=("h", "T"), x0=np.array([h0, T0]),
        u0=np.array([q0 / p["kv"], q0 * (T0 - T_IN) * RHO_C / p["P_unit"]]),
        d0=np.zeros(2), w0=np.zeros(0),
        input_limits=(np.zeros(2), np.array([1.0, p["P_max"] / p["P_unit"]])),
        input_units=("-", unit), output_units=("m", "degC"), output_scale=np.array([0.2, 5.0]))


SPEC = PlantSpec(name="mixer", description="tank level and temperature (valve, heater)",
                 params=PARAMS, build=build, design_defaults={"Ts": 2.0})
