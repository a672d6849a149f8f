"""The files of a generated controller folder and their roles, listed once.

Every consumer takes its file list from here: rendering (:mod:`.render`), the host and
MCU builds, the static checks, the fuzz harness and the generated Makefile and CMake
snippet.  Roles:

- ``library``: the controller itself (what a firmware links); ``.c`` files are compiled,
  ``.h`` / ``.inc`` files are included;
- ``plant``: the nonlinear plant model for software/hardware-in-the-loop runs;
- ``example``: a host program running the controller against the plant;
- ``build``: the Makefile and the CMake snippet;
- ``record``: design.json and certificate.json (what the C was generated from).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import List, Tuple

from ..errors import DesignError


ROLES = ("library", "plant", "example", "build", "record")


@dataclass(frozen=True)
class GeneratedFile:
    """One file of a generated folder.

    Attributes
    ----------
    name : str
        File name inside the folder.
    role : str
        One of :data:`ROLES`.
    source : str
        Where its text comes from: a template under ``templates/``, ``"qp"`` (the QP
        method), ``"casadi"`` (CasADi's code generation) or ``"record"``.
    """

    name: str
    role: str
    source: str

    @property
    def compiled(self) -> bool:
        """Whether the file is a translation unit of its role (a ``.c`` file)."""
        return self.name.endswith(".c")


def manifest(name: str, qp_files: Tuple[str, ...]) -> List[GeneratedFile]:
    """The files of controller ``name``; ``qp_files`` are its QP method's files."""
    t = GeneratedFile
    return [
        t(f"{name}.h", "library", "controller.h.j2"),
        t(f"{name}_config.h", "library", "config.h.j2"),
        t(f"{name}_data.h", "library", "controller_data.h.j2"),
        t(f"{name}_data.c", "library", "controller_data.c.j2"),
        t(f"{name}.c", "library", "controller.c.j2"),
        *(t(f, "library", "qp") for f in qp_files),
        t(f"{name}_plant.h", "plant", "plant.h.j2"),
        t(f"{name}_plant.c", "plant", "plant.c.j2"),
        t(f"{name}_plant_model.h", "plant", "casadi"),
        t(f"{name}_plant_model.c", "plant", "casadi"),
        t("example_main.c", "example", "example_main.c.j2"),
        t("Makefile", "build", "Makefile.j2"),
        t(f"{name}.cmake", "build", "cmake.j2"),
        t("design.json", "record", "record"),
        t("certificate.json", "record", "record"),
    ]


def files_of(entries: List[GeneratedFile], role: str, compiled: bool = None) -> List[str]:
    """Names of the entries with ``role`` (only translation units if ``compiled``)."""
    return [e.name for e in entries if e.role == role
            and (compiled is None or e.compiled == compiled)]


def folder_manifest(folder: str) -> Tuple[str, List[GeneratedFile]]:
    """(controller name, manifest) of a generated folder, from its design.json and
    certificate.json (which names the QP method)."""
    from ..design.record import load_record
    record = load_record(folder)
    name = record.name
    cert = os.path.join(folder, "certificate.json")
    if not os.path.isfile(cert):
        raise DesignError("certificate.json", f"{folder} has none: not a whole generated "
                                              "folder; regenerate it")
    with open(cert, encoding="utf-8") as fh:
        method = json.load(fh).get("method")
    if method is None:
        raise DesignError("certificate.json", f"{cert} names no QP method (\"method\"): it "
                                              "is from an older generator; regenerate it")
    if method == "none":                 # the PID read-off: no QP files
        return name, manifest(name, ())
    return name, manifest(name, qp_files(record, method))


def qp_files(record, method: str) -> Tuple[str, ...]:
    """The QP files of ``record``'s folder with QP method ``method``: the method's, and the
    target QP's with target=constrained (:mod:`.targets`)."""
    from .qp import get_method
    from .targets import has_target_qp, target_files
    files = get_method(method).files(record.name)
    if has_target_qp(record):
        files = (*files, *target_files(record.name))
    return tuple(sorted(files))


def folder_kind(folder: str) -> str:
    """"pid" for a PID read-off folder (``generate --controller pid``: its certificate.json
    says ``"kind": "pid"``), "scheduled" for a speed-scheduled one (``generate --schedule``:
    it has a schedule.json), else "mpc"."""
    if os.path.isfile(os.path.join(folder, "schedule.json")):
        return "scheduled"
    path = os.path.join(folder, "certificate.json")
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as fh:
            if json.load(fh).get("kind") == "pid":
                return "pid"
    return "mpc"


__all__ = ["GeneratedFile", "ROLES", "files_of", "folder_kind", "folder_manifest", "manifest",
           "qp_files"]
