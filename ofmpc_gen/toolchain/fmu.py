"""``cli.py fmu DIR``: the generated controller as an FMI 2.0 Co-Simulation FMU.

The FMU holds the folder's library C unchanged (``sources/``), an FMI 2.0 wrapper rendered
from ``templates/fmu/`` (one ``<name>_step`` per period Ts), a ``modelDescription.xml``
with the inputs y and r, the outputs u and the status, their units and descriptions from
the design, and a binary for this host (``binaries/<platform>/<name>.so``) compiled with
the same flags as ``cli.py build`` in the folder's default precision, so that every
period's u is the one the ctypes-bound build of that precision returns, bit for bit.
"""
from __future__ import annotations

import hashlib
import os
import platform
import tempfile
import zipfile
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..codegen.env import render
from ..codegen.literals import c_literal
from ..codegen.manifest import files_of, folder_manifest
from ..design.record import DesignRecord, load_record
from ..errors import DesignError
from .compile import compile_library

#: The FMI platform folder of this host's binary.
PLATFORMS = {("Linux", "x86_64"): "linux64", ("Linux", "aarch64"): "linux64",
             ("Darwin", "x86_64"): "darwin64", ("Darwin", "arm64"): "darwin64",
             ("Windows", "AMD64"): "win64"}


@dataclass(frozen=True)
class FmuVariable:
    """One scalar variable of modelDescription.xml."""

    name: str
    vr: int
    causality: str
    type: str
    start: str
    description: str
    unit: str = ""
    initial: str = ""


def host_platform() -> Tuple[str, str]:
    """(FMI platform folder, shared-library suffix) of this machine."""
    key = (platform.system(), platform.machine())
    if key not in PLATFORMS:
        raise DesignError("fmu", f"no FMI 2.0 platform name for {key[0]} {key[1]}")
    return PLATFORMS[key], {"Darwin": ".dylib", "Windows": ".dll"}.get(key[0], ".so")


def default_precision(folder: str, name: str) -> str:
    """The folder's default precision: float where ``<NAME>_DEFAULT_FLOAT`` is 1."""
    path = os.path.join(folder, f"{name}_config.h")
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError:
        raise DesignError("DIR", f"{path!r} not found: not a generated controller folder") from None
    return "float" if f"#define {name.upper()}_DEFAULT_FLOAT 1" in text else "double"


def _units(names: Sequence[str]) -> List[str]:
    return [u for u in dict.fromkeys(names) if u and u != "-"]


def variables(rec: DesignRecord) -> Tuple[List[FmuVariable], Dict[str, int]]:
    """The FMU's variables (y, r, u, status) and the first value reference of each group."""
    info = rec.info
    ny, nu = rec.model.ny, rec.model.nu
    sel = [int(j) for j in rec.targets.Hsel.argmax(axis=1)]
    y0, u0 = np.asarray(info.y0, float), np.asarray(info.u0, float)
    out: List[FmuVariable] = []
    vr = {"y": 0, "r": ny, "u": ny + len(sel)}
    for i in range(ny):
        out.append(FmuVariable(f"y[{i + 1}]", vr["y"] + i, "input", "Real", c_literal(y0[i]),
                               f"measured {info.output_names[i]} (absolute)",
                               info.output_units[i]))
    for k, j in enumerate(sel):
        out.append(FmuVariable(f"r[{k + 1}]", vr["r"] + k, "input", "Real", c_literal(y0[j]),
                               f"reference of {info.output_names[j]} (absolute)",
                               info.output_units[j]))
    for i in range(nu):
        out.append(FmuVariable(f"u[{i + 1}]", vr["u"] + i, "output", "Real", c_literal(u0[i]),
                               f"command {info.input_names[i]}, held over the period",
                               info.input_units[i], "exact"))
    out.append(FmuVariable("status", 0, "output", "Integer", "0",
                           f"{rec.name}_step flags: 0 OK, else the OR of the header's flags",
                           initial="exact"))
    return out, vr


def _context(rec: DesignRecord, digest: str, sources: List[str]) -> dict:
    from ..version import __version__
    vs, vr = variables(rec)
    info = rec.info
    lst = lambda xs: ", ".join(c_literal(float(x)) for x in xs)  # noqa: E731
    sel = [int(j) for j in rec.targets.Hsel.argmax(axis=1)]
    return {"name": rec.name, "NAME": rec.name.upper(), "digest": digest[:16],
            "guid": "{" + f"{digest[:8]}-{digest[8:12]}-{digest[12:16]}-{digest[16:20]}-"
                          f"{digest[20:32]}" + "}",
            "Ts": c_literal(rec.Ts), "stop": c_literal(1000 * rec.Ts),
            "vr_r0": vr["r"], "vr_u0": vr["u"], "vr_end": vr["u"] + rec.model.nu,
            "y_start": lst(info.y0), "r_start": lst(np.asarray(info.y0)[sel]),
            "u_start": lst(info.u0), "variables": vs, "sources": sources,
            "outputs": [i + 1 for i, v in enumerate(vs) if v.causality == "output"],
            "units": _units(list(info.output_units) + list(info.input_units)),
            "description": f"offset-free MPC {rec.name} (ofmpc_gen), Ts = {rec.Ts:g} s",
            "version": __version__}


def write_fmu(folder: str, out: Optional[str] = None) -> str:
    """Write ``out`` (default ``<folder>/<name>.fmu``) for the generated ``folder``;
    returns its path.

    Raises
    ------
    DesignError
        For a folder that is not a single generated controller (a scheduled folder), or
        a host without an FMI platform name.
    """
    if os.path.isfile(os.path.join(folder, "schedule.json")):
        raise DesignError("DIR", "a speed-scheduled folder has a run-time speed input; "
                                 "make an FMU of one cell (DIR/<name>_s<i>)")
    rec = load_record(folder)
    name, entries = folder_manifest(folder)
    lib = files_of(entries, "library")
    srcs = files_of(entries, "library", compiled=True)
    with open(os.path.join(folder, "design.json"), "rb") as fh:
        digest = hashlib.sha256(fh.read()).hexdigest()
    wrapper = f"{name}_fmi2.c"
    ctx = _context(rec, digest, srcs + [wrapper])
    texts = {"modelDescription.xml": render("fmu/modelDescription.xml.j2", ctx),
             f"sources/{wrapper}": render("fmu/fmi2_controller.c.j2", ctx)}
    for f in lib:
        with open(os.path.join(folder, f), encoding="utf-8") as fh:
            texts[f"sources/{f}"] = fh.read()
    plat, suffix = host_platform()
    out = out or os.path.join(folder, f"{name}.fmu")
    with tempfile.TemporaryDirectory() as tmp:
        src_dir = os.path.join(tmp, "sources")
        os.makedirs(src_dir)
        for rel, text in texts.items():
            if rel.startswith("sources/"):
                with open(os.path.join(tmp, rel), "w", encoding="utf-8") as fh:
                    fh.write(text)
        built = compile_library([os.path.join(src_dir, f) for f in srcs + [wrapper]],
                                os.path.join(tmp, "build"), name)
        with open(built.shared_lib, "rb") as fh:
            binary = fh.read()
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for rel in sorted(texts):
            z.writestr(zipfile.ZipInfo(rel, (1980, 1, 1, 0, 0, 0)), texts[rel])
        z.writestr(zipfile.ZipInfo(f"binaries/{plat}/{name}{suffix}", (1980, 1, 1, 0, 0, 0)),
                   binary)
    return out


__all__ = ["FmuVariable", "PLATFORMS", "default_precision", "host_platform", "variables",
           "write_fmu"]
