"""The settings a user writes (``--set KEY=VALUE``, a ``--config`` file, keyword arguments
of :mod:`ofmpc_gen.api`) and their one resolution (:func:`resolve`) into plant parameters
and :class:`~ofmpc_gen.design.options.DesignOptions`; the ``--set`` help and the README's
option table.  Like :mod:`.options` it imports no numerical library."""
from __future__ import annotations

import json
from dataclasses import dataclass
from collections.abc import Mapping
from typing import Any, Optional

from ..errors import DesignError
from .options import DesignOptions, option_fields, option_names


def _describe(f) -> str:
    unit = f.metadata.get("unit", "")
    return f.metadata["help"] + (f" [{unit}]" if unit else "")


def options_help() -> str:
    """One line per option for ``--set`` help: name, default, unit and meaning."""
    return "\n".join(f"  {f.name:<12} {_describe(f)} (default {f.default!r})"
                     for f in option_fields())


def options_table() -> str:
    """The README's Markdown table of the design options (tested to match the README)."""
    rows = ["| option | default | meaning |", "|---|---|---|"]
    for f in option_fields():
        default = "-" if f.default is None else f"`{f.default!r}`"
        rows.append(f"| `{f.name}` | {default} | {_describe(f).replace('|', '/')} |")
    return "\n".join(rows)


def parse_value(text: str) -> Any:
    """A --set value: JSON (numbers, lists, true/false) or a bare word."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        pass
    try:
        return float(text)  # accepts 'nan', 'inf' so that validation can name them
    except ValueError:
        return text


def load_config(path: Optional[str]) -> dict:
    """A JSON object of KEY: VALUE design settings (the same keys as --set)."""
    if path is None:
        return {}
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise DesignError("--config", f"cannot read {path!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise DesignError("--config", f"{path!r} is not UTF-8 text") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DesignError("--config", f"{path!r} is not valid JSON (line {exc.lineno}, column "
                                      f"{exc.colno}: {exc.msg})") from None
    if not isinstance(data, dict):
        raise DesignError("--config", f"{path!r} must hold a JSON object of KEY: VALUE settings")
    return data


def parse_sets(items) -> dict:
    """['Ts=1e-3', 'alpha=[0.2,0.2,0.2,0.2,0.2]'] -> {'Ts': 0.001, 'alpha': [...]}"""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise DesignError("--set", f"expected KEY=VALUE, got {item!r}")
        key, _, val = item.partition("=")
        key = key.strip()
        if not key:
            raise DesignError("--set", f"empty key in {item!r}")
        out[key] = parse_value(val.strip())
    return out


@dataclass(frozen=True, eq=False)
class ResolvedOptions(Mapping):
    """Settings resolved once against a plant: its parameters and the validated design
    options.  It reads as the settings themselves (a read-only mapping of what was given),
    so that it passes wherever settings do; :func:`~ofmpc_gen.design.build.build_design`
    takes it without resolving again."""

    plant: Any                          # the PlantSpec they were resolved against
    settings: Mapping[str, Any]
    plant_overrides: Mapping[str, Any]
    options: DesignOptions

    def __getitem__(self, key: str) -> Any:
        return self.settings[key]

    def __iter__(self):
        return iter(self.settings)

    def __len__(self) -> int:
        return len(self.settings)


#: The prefix that names a plant parameter in ``--set`` (``plant.M=1.5``: the cart mass,
#: not the design option M); a bare name that is no design option also names one.
PLANT_PREFIX = "plant."

#: A user value of one of these replaces plant defaults of the keys listed.
_REPLACES = {"alpha": ("Q", "R"), "Q": ("alpha",), "R": ("alpha",),
             "var_wx": ("W0",), "var_wd": ("W0",), "var_wn": ("V0",)}


def resolve(spec, overrides: Optional[Mapping[str, Any]]) -> ResolvedOptions:
    """Split ``overrides`` into plant parameters and design options; apply defaults.

    Parameters
    ----------
    spec : PlantSpec
        The plant (its parameter names and ``design_defaults``).
    overrides : mapping
        ``--set``-style values: plant parameters and design options by name.

    Raises
    ------
    DesignError
        Naming an unknown key (with the known ones) or an invalid option.
    """
    if isinstance(overrides, ResolvedOptions) and overrides.plant is spec:
        return overrides
    overrides = dict(overrides or {})
    pnames = {p.name for p in spec.params}
    known = option_names()
    plant_ov, design_ov = {}, {}
    for k, v in overrides.items():
        if k.startswith(PLANT_PREFIX):
            name = k[len(PLANT_PREFIX):]
            if name not in pnames:
                raise DesignError(k, f"is not a parameter of plant {spec.name}; its "
                                     f"parameters: {', '.join(sorted(pnames)) or 'none'}")
            if name in plant_ov:
                raise DesignError(k, f"given twice (as {name} and {k})")
            plant_ov[name] = v
        elif k in pnames and k not in known:     # a bare name that is no option
            if k in plant_ov:
                raise DesignError(k, f"given twice (as {k} and {PLANT_PREFIX}{k})")
            plant_ov[k] = v
        else:
            design_ov[k] = v
    unknown = sorted(k for k in design_ov if k not in known)
    if unknown:
        raise DesignError(unknown[0], f"unknown option; design options: "
                                      f"{', '.join(sorted(known))}; plant parameters "
                                      f"of {spec.name}: {', '.join(sorted(pnames))}")
    defaults = dict(spec.design_defaults)
    for key in design_ov:
        for dropped in _REPLACES.get(key, ()):
            defaults.pop(dropped, None)
    values = {**defaults, **design_ov}
    values.setdefault("name", None)
    if values["name"] is None:
        values["name"] = spec.name
    bad = sorted(k for k in values if k not in known)
    if bad:                   # a plant default naming no option: a bug in the plant
        raise DesignError("plant", f"{spec.name}: bad design default {bad[0]!r} (no such "
                                   "option)")
    opts = DesignOptions.of(**values)
    return ResolvedOptions(plant=spec, settings=overrides, plant_overrides=plant_ov,
                           options=opts)


__all__ = ["PLANT_PREFIX", "ResolvedOptions", "load_config", "options_help", "options_table",
           "parse_sets", "parse_value", "resolve"]
