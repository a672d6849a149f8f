"""What later stages know of the nonlinear plant without building it: :class:`PlantInfo`
(part of the :class:`~.record.DesignRecord`, written to design.json)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Optional, Tuple

import numpy as np

from .plants.base import PlantModel


@dataclass(frozen=True, eq=False)
class PlantInfo:
    """What later stages need to know of the nonlinear plant without building it.

    Attributes
    ----------
    name : str
        Plant name.
    ref : str
        How to rebuild it: a registry name, a ``.py`` path or ``module:ATTR``.
    params : mapping
        Every plant parameter value (SI units, see ``cli.py plants``).
    state_names, input_names, dist_names, output_names : tuple of str
        Names of the plant's x, u, d and y.
    output_scale : (ny,) array or None
        Physical range of each output (the air gap of a bearing) [output units].
    state_transform : (nx, nx) array or None
        Plant coordinates -> design coordinates (e.g. sensor coordinates).
    x0, u0, d0, w0 : arrays
        The operating point the design linearised at.
    y0 : array
        h(x0): the controller works with y - y0 and returns u0 + du.
    input_units, output_units : tuple of str
        Units of u and y ("" when the plant does not say).
    """

    name: str
    ref: str
    params: Mapping[str, float]
    state_names: Tuple[str, ...]
    input_names: Tuple[str, ...]
    dist_names: Tuple[str, ...]
    output_names: Tuple[str, ...]
    output_scale: Optional[np.ndarray]
    state_transform: Optional[np.ndarray]
    x0: np.ndarray
    u0: np.ndarray
    d0: np.ndarray
    w0: np.ndarray
    y0: np.ndarray
    input_units: Tuple[str, ...]
    output_units: Tuple[str, ...]

    @classmethod
    def of(cls, plant: PlantModel, ref: str, y0) -> "PlantInfo":
        """The info of a built plant model (``y0`` = h(x0))."""
        return cls(name=plant.name, ref=ref, params={k: float(v) for k, v in plant.params.items()},
                   state_names=tuple(plant.state_names), input_names=tuple(plant.input_names),
                   dist_names=tuple(plant.dist_names), output_names=tuple(plant.output_names),
                   output_scale=None if plant.output_scale is None
                   else np.asarray(plant.output_scale, float),
                   state_transform=None if plant.state_transform is None
                   else np.asarray(plant.state_transform, float),
                   x0=np.asarray(plant.x0, float), u0=np.asarray(plant.u0, float),
                   d0=np.asarray(plant.d0, float), w0=np.asarray(plant.w0, float),
                   y0=np.asarray(y0, float),
                   input_units=tuple(plant.input_units or ("",) * plant.nu),
                   output_units=tuple(plant.output_units or ("",) * plant.ny))

    def input_unit(self) -> str:
        """The inputs' unit when they share one (for messages), else 'input units'."""
        units = set(self.input_units)
        return units.pop() if len(units) == 1 and "" not in units else "input units"

    def build(self) -> PlantModel:
        """Rebuild the CasADi plant model from :attr:`ref` and :attr:`params`."""
        from .plants import get_plant
        spec = get_plant(self.ref)
        return spec.instantiate(dict(self.params))


__all__ = ["PlantInfo"]
