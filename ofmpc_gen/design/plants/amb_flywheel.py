"""A strongly gyroscopic rotor on the cone rig's bearings: ``amb_flywheel``.

The seed's cone rotor is slender (Jp / Jd = 0.049), so its whirl modes barely split with
speed and a standstill design holds to 20,000 rpm (``cone-runup``).  A flywheel or a
spindle is not: this plant keeps everything of ``amb_cone`` (bearings, coils, sensors,
geometry b1 = b2 = 55 mm, the same equations, the speed as the model's ``omega``) and
replaces the rotor by a short thick rim:

- a glass-fibre composite rim (density 2,500 kg/m^3), outer radius 40 mm, inner radius
  23 mm, length 90 mm: m = 2500 pi (Ro^2 - Ri^2) L = 0.757 kg (the cone rotor's 0.755 kg,
  so the bearings carry the same weight);
- Jp = m (Ro^2 + Ri^2) / 2 = 8.06e-4 kg m^2, Jd = m (3 (Ro^2 + Ri^2) + L^2) / 12
  = 9.14e-4 kg m^2 about the centre of gravity: Jp / Jd = 0.88;
- speed range to 30,000 rpm (rim speed 126 m/s, well inside what glass-fibre rims take).

The gyroscopic terms are Jp omega / Jd: 0.88 omega here against 0.049 omega on the cone
(at 30,000 rpm 2,770 rad/s, 441 Hz, against 154 rad/s).
"""
from __future__ import annotations

import dataclasses

from . import amb_cone
from .base import PlantSpec

#: The rim rotor (module docstring); everything else as amb_cone.
ROTOR = {"m": 0.757, "Jp": 8.06e-4, "Jd": 9.14e-4}
#: Top of the speed range [rad/s] (30,000 rpm).
OMEGA_MAX = 30000.0 * 2.0 * 3.141592653589793 / 60.0

PARAMS = tuple(dataclasses.replace(p, default=ROTOR[p.name]) if p.name in ROTOR else p
               for p in amb_cone.PARAMS)


def build(p):
    """The amb_cone model with this plant's name (the rotor comes in through ``p``)."""
    return dataclasses.replace(amb_cone.build(p), name="amb_flywheel")


SPEC = PlantSpec(
    name="amb_flywheel",
    description="gyroscopic rim rotor (Jp/Jd = 0.88) on the cone rig's bearings, 0-30 krpm: "
                "10 states, 5 control currents, 8 coils",
    params=PARAMS,
    build=build,
    design_defaults=dict(amb_cone.SPEC.design_defaults),
    schedule_ranges={"omega": (0.0, OMEGA_MAX)},
)
