"""Where a sweep's tasks run: in this process, on a Dask ``LocalCluster`` or on an existing
Dask cluster (``dask scheduler`` + ``dask worker`` processes).

``--scheduler`` chooses: ``serial``, ``local`` (a LocalCluster of one single-threaded
worker process per usable core, or ``--workers N``), or an address ``tcp://HOST:8786``;
without it, ``DASK_SCHEDULER_ADDRESS`` if set, else ``local``.  The scheduler and the
workers of an external cluster must import the same ``ofmpc_gen`` (install it there, or
start them with ``PYTHONPATH`` pointing at this checkout): the scheduler unpickles the
tasks, so one that cannot import :mod:`ofmpc_gen.sweep` loses every task.  Dask is
imported only here, when a cluster is opened.
"""
from __future__ import annotations

import logging
import os
import uuid
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Optional, Sequence, Tuple

from ..errors import DesignError

SCHEMES = ("tcp://", "tls://", "ucx://", "inproc://", "ws://", "wss://")


def resolve_scheduler(scheduler: Optional[str]) -> str:
    """``serial``, ``local`` or a scheduler address (checked, no connection yet)."""
    s = (scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS", "") or "local").strip()
    if s in ("serial", "local") or s.startswith(SCHEMES):
        return s
    raise DesignError("--scheduler", f"give 'local', 'serial' or an address such as "
                                     f"tcp://HOST:8786, got {s!r}")


def usable_cores() -> int:
    """Cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class SerialEngine:
    """Every task in this process, in order."""

    name = "serial"
    workers = 1

    def run(self, fn: Callable, jobs: Sequence[tuple]) -> Iterator[Tuple[int, Any, Any]]:
        """Yield (index, result, None) for each job ``fn(*job)``."""
        for i, job in enumerate(jobs):
            yield i, fn(*job), None


class DaskEngine:
    """Tasks on a Dask distributed cluster (results as they finish).

    Parameters
    ----------
    client : distributed.Client
        The connected client.
    label : str
        ``local (N workers)`` or the scheduler address, for messages.
    """

    name = "dask"

    def __init__(self, client: Any, label: str):
        self.client, self.label = client, label
        self.workers = max(1, sum(client.nthreads().values()))

    def run(self, fn: Callable, jobs: Sequence[tuple]) -> Iterator[Tuple[int, Any, Any]]:
        """Yield (index, result, None), or (index, None, error) when a worker was lost."""
        from distributed import as_completed
        tag = uuid.uuid4().hex[:8]
        futures = [self.client.submit(fn, *job, key=f"ofmpc-sweep-{tag}-{i}", pure=False)
                   for i, job in enumerate(jobs)]
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures, loop=self.client.loop):
            i = index[fut.key]
            try:
                yield i, fut.result(), None
            except Exception as exc:  # a lost worker, not the candidate: not recorded
                yield i, None, exc
            fut.release()


@contextmanager
def open_engine(scheduler: str, n_workers: Optional[int] = None,
                tasks: int = 0) -> Iterator[Any]:
    """The engine of ``scheduler`` (see :func:`resolve_scheduler`), closed afterwards.

    Parameters
    ----------
    scheduler : str
        ``serial``, ``local`` or an address.
    n_workers : int, optional
        LocalCluster workers (default: the usable cores, at most ``tasks``).
    tasks : int
        Tasks to run (a LocalCluster starts no more workers than that).
    """
    if scheduler == "serial":
        yield SerialEngine()
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise DesignError("--scheduler", "Dask is not installed: pip install "
                                         "'ofmpc_gen[sweep]' (or use --scheduler serial)") from None
    if scheduler == "local":
        n = n_workers or max(1, min(usable_cores(), tasks or usable_cores()))
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster, set_as_default=False)
        try:
            yield DaskEngine(client, f"LocalCluster ({n} workers)")
        finally:
            client.close()
            cluster.close()
        return
    try:
        client = Client(scheduler, timeout="15s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise DesignError("--scheduler", f"cannot reach {scheduler}: {exc}") from None
    try:
        if not client.nthreads():
            client.wait_for_workers(1, timeout=60)
        yield DaskEngine(client, scheduler)
    finally:
        client.close()


__all__ = ["DaskEngine", "SCHEMES", "SerialEngine", "open_engine", "resolve_scheduler",
           "usable_cores"]
