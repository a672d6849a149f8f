"""Compile generated C with the host compiler and load it from Python.

``compile_library`` builds a static library (for firmware-style linking) and a
shared library (for ctypes) from a list of C sources, with the strict warning
set of the project by default.  A compiler failure raises :class:`BuildError`
carrying the exact command and the compiler's own message.
"""
from __future__ import annotations

import ctypes
import os
import shlex
import shutil
import subprocess
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

#: Warning set every generated file must pass (docs/generated-c.md).
STRICT_FLAGS: Tuple[str, ...] = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion",
                                 "-Wshadow", "-Werror")


class BuildError(RuntimeError):
    """A build step failed.

    Attributes
    ----------
    command : list of str
        The command that failed, as run.
    output : str
        What the tool printed (stderr, then stdout).
    """

    def __init__(self, command: Sequence[str], output: str, message: str = "build failed"):
        self.command = list(command)
        self.output = output
        super().__init__(f"{message}: {shlex.join(self.command)}\n{output.strip()}")


@dataclass(frozen=True)
class BuildResult:
    """Paths of what :func:`compile_library` produced, and the commands it ran."""

    static_lib: str
    shared_lib: str
    objects: Tuple[str, ...]
    commands: Tuple[Tuple[str, ...], ...]


def find_compiler(cc: Optional[str] = None) -> str:
    """The C compiler to use: ``cc`` if given, else $CC, else cc / gcc / clang on PATH."""
    candidates = [cc] if cc else ([os.environ["CC"]] if os.environ.get("CC") else
                                  ["cc", "gcc", "clang"])
    for c in candidates:
        exe = shutil.which(shlex.split(c)[0]) if c else None
        if exe:
            return c
    raise BuildError(candidates, "", "no C compiler found (set CC or install gcc/clang)")


def _run(cmd: Sequence[str], cwd: Optional[str] = None) -> None:
    try:
        proc = subprocess.run(list(cmd), cwd=cwd, capture_output=True, text=True)
    except OSError as exc:
        raise BuildError(cmd, str(exc), "could not run") from None
    if proc.returncode != 0:
        raise BuildError(cmd, (proc.stderr or "") + (proc.stdout or ""),
                         f"exit status {proc.returncode}")


def compile_library(sources: Sequence[str], out_dir: str, libname: str, *,
                    cc: Optional[str] = None, defines: Sequence[str] = (),
                    include_dirs: Sequence[str] = (), opt: str = "-O2",
                    flags: Sequence[str] = STRICT_FLAGS,
                    extra_flags: Sequence[str] = ()) -> BuildResult:
    """Compile ``sources`` into ``lib<libname>.a`` and ``lib<libname>.so`` in ``out_dir``.

    Parameters
    ----------
    sources : list of str
        C files.
    out_dir : str
        Where objects and libraries go (created if needed).
    libname : str
        Library base name (``amb_cone_qp`` -> ``libamb_cone_qp.a``/``.so``).
    cc : str, optional
        Compiler command (default: :func:`find_compiler`).
    defines : list of str
        Macros, e.g. ``["AMB_CONE_USE_FLOAT"]`` or ``["AMB_CONE_QP_ITERATIONS=9"]``.
    include_dirs : list of str
        Extra ``-I`` directories (each source's own directory is always added).
    opt : str
        Optimisation flag.
    flags : list of str
        Warning/standard flags (default :data:`STRICT_FLAGS`).
    extra_flags : list of str
        Appended after everything else.

    Raises
    ------
    BuildError
        With the failing command and the compiler's message.
    """
    compiler = shlex.split(find_compiler(cc))
    os.makedirs(out_dir, exist_ok=True)
    commands, objects = [], []
    incs = []
    for d in [os.path.dirname(os.path.abspath(s)) for s in sources] + list(include_dirs):
        if "-I" + d not in incs:
            incs.append("-I" + d)
    dflags = ["-D" + d for d in defines]
    for src in sources:
        obj = os.path.join(out_dir, os.path.splitext(os.path.basename(src))[0] + ".o")
        cmd = compiler + list(flags) + [opt, "-fPIC"] + dflags + incs + list(extra_flags) + \
            ["-c", os.path.abspath(src), "-o", obj]
        _run(cmd)
        commands.append(tuple(cmd))
        objects.append(obj)
    static_lib = os.path.join(out_dir, f"lib{libname}.a")
    if os.path.exists(static_lib):
        os.remove(static_lib)
    ar = shutil.which("ar") or shutil.which("gcc-ar") or shutil.which("llvm-ar")
    if ar is None:
        raise BuildError(["ar"], "", "no archiver (ar) found")
    cmd = [ar, "rcs", static_lib] + objects
    _run(cmd)
    commands.append(tuple(cmd))
    shared_lib = os.path.join(out_dir, f"lib{libname}.so")
    cmd = compiler + ["-shared", "-o", shared_lib] + objects + ["-lm"]
    _run(cmd)
    commands.append(tuple(cmd))
    return BuildResult(static_lib=static_lib, shared_lib=shared_lib, objects=tuple(objects),
                       commands=tuple(commands))


def load_library(path: str) -> ctypes.CDLL:
    """Load a shared library built by :func:`compile_library` (absolute path, private handle)."""
    path = os.path.abspath(path)
    if not os.path.isfile(path):
        raise BuildError(["load", path], "no such file", "cannot load library")
    try:
        return ctypes.CDLL(path, mode=getattr(os, "RTLD_LOCAL", 0))
    except OSError as exc:
        raise BuildError(["load", path], str(exc), "cannot load library") from None
