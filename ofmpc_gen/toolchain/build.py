"""Build a generated controller folder: static + shared library, example program.

``build_controller(dir)`` compiles the folder's library sources (its manifest,
:func:`ofmpc_gen.codegen.manifest.folder_manifest`) with the strict flag set into
``dir/build/<precision>/`` and checks that the library calls nothing but sqrt (no
allocator, no stdio).  The plant model and the example are built separately (CasADi's
code is not -Wextra clean).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

from ..codegen.abi import precision_macro
from ..codegen.qp import PRECISIONS
from ..codegen.manifest import files_of, folder_manifest
from ..errors import DesignError
from .compile import BuildError, BuildResult, compile_library, find_compiler, _run

#: Symbols the controller library may import (compilers may emit memcpy/memset for copies).
ALLOWED_IMPORTS = {"sqrt", "sqrtf", "memcpy", "memset", "memmove"}


@dataclass(frozen=True)
class ControllerBuild:
    """What :func:`build_controller` produced: the library, its imports, the example."""

    name: str
    precision: str
    library: BuildResult
    imports: List[str]
    example: Optional[str]


def controller_name(out_dir: str) -> str:
    """The controller name of a generated folder (from its design.json)."""
    return folder_manifest(out_dir)[0]


def library_sources(out_dir: str) -> List[str]:
    """Paths of the folder's library translation units (manifest role ``library``)."""
    _, entries = folder_manifest(out_dir)
    return [os.path.join(out_dir, f) for f in files_of(entries, "library", compiled=True)]


def plant_sources(out_dir: str) -> List[str]:
    """Paths of the folder's plant translation units (manifest role ``plant``)."""
    _, entries = folder_manifest(out_dir)
    return [os.path.join(out_dir, f) for f in files_of(entries, "plant", compiled=True)]


def undefined_symbols(static_lib: str) -> List[str]:
    """Symbols the archive needs from outside itself (not defined by any of its objects)."""
    nm = shutil.which("nm")
    if nm is None:
        raise BuildError(["nm"], "", "nm not found (binutils)")
    out = subprocess.run([nm, static_lib], capture_output=True, text=True, check=True)
    defined, undefined = set(), set()
    for line in out.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[-2] == "U":
            undefined.add(parts[-1])
        elif len(parts) == 3:
            defined.add(parts[-1])
    return sorted(undefined - defined - {"_GLOBAL_OFFSET_TABLE_"})


def folder_precisions(out_dir: str) -> Tuple[str, ...]:
    """The precisions the folder's certificate covers (both, or ("double",) for a
    precision=double folder, whose float build stops with #error); both without one."""
    path = os.path.join(out_dir, "certificate.json")
    if not os.path.isfile(path):
        return PRECISIONS
    with open(path, encoding="utf-8") as fh:
        return tuple(json.load(fh).get("precisions", PRECISIONS))


def build_controller(out_dir: str, precision: str = "double", *, cc: Optional[str] = None,
                     opt: str = "-O2", example: bool = True,
                     extra_defines: Sequence[str] = ()) -> ControllerBuild:
    """Compile the folder's library (strict flags) and its example in ``precision``.

    Raises
    ------
    BuildError
        With the command and the compiler's message; also when the library imports a
        symbol other than sqrt (and the copies compilers emit).
    """
    if precision not in PRECISIONS:
        raise DesignError("precision", f"must be 'double' or 'float', got {precision!r}")
    name = controller_name(out_dir)
    srcs = library_sources(out_dir)
    defines = list(extra_defines) + [precision_macro(name, precision)]
    bdir = os.path.join(out_dir, "build", precision)
    lib = compile_library(srcs, bdir, name, cc=cc, defines=defines, opt=opt)
    imports = undefined_symbols(lib.static_lib)
    bad = [s for s in imports if s not in ALLOWED_IMPORTS]
    if bad:
        raise BuildError(["nm", "-u", lib.static_lib], " ".join(bad),
                         "the controller library calls functions other than sqrt")
    exe = None
    if example:
        exe = os.path.join(bdir, "example")
        compiler = find_compiler(cc).split()
        cmd = compiler + ["-std=c99", "-Wall", "-Wno-unused-parameter", opt,
                          *[f"-D{d}" for d in defines], f"-I{out_dir}", "-o", exe,
                          os.path.join(out_dir, "example_main.c"), *plant_sources(out_dir),
                          lib.static_lib, "-lm"]
        _run(cmd)
    return ControllerBuild(name=name, precision=precision, library=lib, imports=imports,
                           example=exe)
