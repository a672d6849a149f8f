"""Progress bars of the long runs (sweep, Monte Carlo, certification batches, report).

Bars are tqdm's on stderr, drawn only when they help a person: when stderr is a terminal,
unless ``OFMPC_PROGRESS=0`` (never) or ``OFMPC_PROGRESS=1`` (always, e.g. in a log), and
never inside :func:`quiet` (the commands' ``--json`` and the sweep's tasks use it).
Without tqdm (an optional dependency, extra ``sweep``) a bar is a no-op.

    >>> with bar(200, "fault-mismatch-mc") as b:      # doctest: +SKIP
    ...     for draw in draws:
    ...         b.update()
"""
from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Iterator, Optional

_QUIET: ContextVar[bool] = ContextVar("ofmpc_quiet", default=False)


def enabled() -> bool:
    """Whether a bar would be drawn here and now (see the module docstring)."""
    if _QUIET.get():
        return False
    env = os.environ.get("OFMPC_PROGRESS", "").strip()
    if env in ("0", "1"):
        return env == "1"
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def is_quiet() -> bool:
    """Whether :func:`quiet` (or :func:`set_quiet`) is in force."""
    return _QUIET.get()


def set_quiet(value: bool = True) -> None:
    """Silence (or allow) the bars and progress lines for the rest of this context."""
    _QUIET.set(bool(value))


@contextmanager
def quiet(value: bool = True) -> Iterator[None]:
    """No bars and no progress lines inside the block (``value=False``: no change)."""
    token = _QUIET.set(bool(value) or _QUIET.get())
    try:
        yield
    finally:
        _QUIET.reset(token)


class _NoBar:
    """Stand-in for a tqdm bar when none is drawn."""

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` (nothing happens)."""

    def set_postfix_str(self, s: str) -> None:
        """Show ``s`` after the counter (nothing happens)."""

    def close(self) -> None:
        """Finish the bar (nothing happens)."""


class Bar:
    """A tqdm bar or a no-op with the same three methods.

    Parameters
    ----------
    total : int
        Number of steps (0: no bar).
    desc : str
        Label in front of the counter.
    unit : str
        What a step is (``"draw"``, ``"candidate"``, ...).
    initial : int
        Steps already done (a resumed sweep).
    """

    def __init__(self, total: int, desc: str, unit: str = "it", initial: int = 0):
        self._bar = _NoBar()
        if total > 0 and enabled():
            try:
                from tqdm import tqdm
            except ImportError:
                return
            self._bar = tqdm(total=total, desc=desc, unit=unit, initial=initial,
                             file=sys.stderr, dynamic_ncols=True, leave=True)

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` steps."""
        self._bar.update(n)

    def set_postfix_str(self, s: str) -> None:
        """Show ``s`` after the counter (e.g. the number of failed candidates)."""
        self._bar.set_postfix_str(s)

    def close(self) -> None:
        """Finish the bar."""
        self._bar.close()

    def __enter__(self) -> "Bar":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def bar(total: int, desc: str, unit: str = "it", initial: int = 0) -> Bar:
    """A :class:`Bar` (use it as a context manager)."""
    return Bar(total, desc, unit, initial)


def line(name: str, msg: str, stream: Optional[object] = None) -> None:
    """One progress line ``[name] msg`` on stderr, unless :func:`quiet` is in force."""
    if not _QUIET.get():
        print(f"[{name}] {msg}", file=stream or sys.stderr, flush=True)


__all__ = ["Bar", "bar", "enabled", "is_quiet", "line", "quiet", "set_quiet"]
