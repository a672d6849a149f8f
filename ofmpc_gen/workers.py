"""Order-preserving parallel map on a chosen engine.

Used for the certification's independent jobs (exact references, LP vertices) and the
Monte Carlo draws: the result equals ``[fn(x, *args) for x in items]``, in order, on every
engine, because every item is computed by the same function of the same arguments.
``fn`` must be a module-level function (it is pickled to the workers).

Engines (:func:`engine`): the context set by :func:`use_engine`, else ``OFMPC_ENGINE``,
else ``"process"``:

- ``"process"`` (the default): the standard library's process pool.  Workers:
  ``OFMPC_JOBS`` if set, else the usable cores, at most 4; with one worker, or fewer
  than ``min_chunk`` items per worker, the map runs in this process.  Items go in
  contiguous chunks, one per worker, so that each worker pays its start-up once.
- ``"serial"``: in this process (what a sweep's task uses: its parallelism is across
  candidates).
- ``"dask"``: one task per chunk on a Dask distributed cluster: the client given to
  :func:`use_engine`, else a client of ``DASK_SCHEDULER_ADDRESS`` (``tcp://HOST:8786``).
  Chunks as for ``"process"``, with the cluster's threads in place of the cores.
"""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any, Callable, Iterator, List, Optional, Sequence

from .errors import DesignError

#: The engines :func:`parallel_map` knows.
ENGINES = ("process", "serial", "dask")
_ENGINE: ContextVar[Optional[str]] = ContextVar("ofmpc_engine", default=None)
_CLIENT: ContextVar[Any] = ContextVar("ofmpc_dask_client", default=None)
_CLIENTS: dict = {}   # scheduler address -> Client opened from DASK_SCHEDULER_ADDRESS


def workers() -> int:
    """Number of worker processes (``OFMPC_JOBS``, else min(4, usable cores))."""
    env = os.environ.get("OFMPC_JOBS")
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, min(4, n))


def engine() -> str:
    """The engine in force: :func:`use_engine`'s, else ``OFMPC_ENGINE``, else "process"."""
    name = _ENGINE.get() or os.environ.get("OFMPC_ENGINE", "").strip() or "process"
    if name not in ENGINES:
        raise DesignError("OFMPC_ENGINE", f"must be one of {', '.join(ENGINES)}, got {name!r}")
    return name


@contextmanager
def use_engine(name: str, client: Any = None) -> Iterator[None]:
    """Run the :func:`parallel_map` calls of the block on engine ``name``.

    Parameters
    ----------
    name : {"process", "serial", "dask"}
        The engine.
    client : distributed.Client, optional
        With ``"dask"``: the cluster to use (default: ``DASK_SCHEDULER_ADDRESS``).
    """
    if name not in ENGINES:
        raise DesignError("engine", f"must be one of {', '.join(ENGINES)}, got {name!r}")
    t1, t2 = _ENGINE.set(name), _CLIENT.set(client)
    try:
        yield
    finally:
        _CLIENT.reset(t2)
        _ENGINE.reset(t1)


def _chunk(fn: Callable, items: list, args: tuple, tick: Optional[Callable] = None) -> list:
    out = []
    for x in items:
        out.append(fn(x, *args))
        if tick is not None:
            tick(1)
    return out


def _split(items: list, n: int) -> List[list]:
    step = -(-len(items) // n)
    return [items[i:i + step] for i in range(0, len(items), step)]


def dask_client() -> Any:
    """The Dask client of the dask engine (the context's, else ``DASK_SCHEDULER_ADDRESS``'s)."""
    client = _CLIENT.get()
    if client is not None:
        return client
    address = os.environ.get("DASK_SCHEDULER_ADDRESS", "").strip()
    if not address:
        raise DesignError("OFMPC_ENGINE", "the dask engine needs a scheduler: set "
                                          "DASK_SCHEDULER_ADDRESS=tcp://HOST:8786")
    if address not in _CLIENTS:
        from distributed import Client
        _CLIENTS[address] = Client(address, set_as_default=False)
    return _CLIENTS[address]


def _dask_map(fn: Callable, items: list, args: tuple, min_chunk: int, b) -> list:
    from distributed import as_completed
    client = dask_client()
    threads = max(1, sum(client.nthreads().values()))
    chunks = _split(items, min(threads, max(1, len(items) // min_chunk)))
    futures = client.map(_chunk, [fn] * len(chunks), chunks, [args] * len(chunks), pure=False)
    for fut in as_completed(futures, loop=client.loop):
        b.update(len(chunks[futures.index(fut)]))
    return [r for part in client.gather(futures) for r in part]


def _pool_map(fn: Callable, chunks: List[list], args: tuple, b) -> list:
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    with ProcessPoolExecutor(max_workers=len(chunks), mp_context=ctx) as pool:
        futures = [pool.submit(_chunk, fn, c, args) for c in chunks]
        for fut, c in zip(futures, chunks):
            parts = fut.result()
            b.update(len(c))
            yield parts


def parallel_map(fn: Callable, items: Sequence, *args, min_chunk: int = 200,
                 desc: Optional[str] = None) -> List:
    """``[fn(x, *args) for x in items]`` on the :func:`engine` in force, in order.

    Parameters
    ----------
    fn : callable
        A module-level function ``fn(item, *args)``.
    items : sequence
        The items, in order.
    *args
        Extra arguments, the same for every item.
    min_chunk : int
        Fewest items per worker worth a worker ("process" and "dask").
    desc : str, optional
        Label of the progress bar (default: the function's name); a bar is drawn for
        ``min_chunk`` items or more (:mod:`ofmpc_gen.progress`).

    Returns
    -------
    list
        The results, in the order of ``items``.
    """
    from .progress import bar
    items = list(items)
    kind = engine()
    label = desc or getattr(fn, "__name__", "map").strip("_")
    with bar(len(items) if len(items) >= min_chunk else 0, label) as b:
        if kind == "serial" or not items:
            return _chunk(fn, items, args, b.update)
        if kind == "dask":
            return _dask_map(fn, items, args, min_chunk, b)
        n = min(workers(), max(1, len(items) // min_chunk))
        if n <= 1:
            return _chunk(fn, items, args, b.update)
        return [r for part in _pool_map(fn, _split(items, n), args, b) for r in part]


__all__ = ["ENGINES", "dask_client", "engine", "parallel_map", "use_engine", "workers"]
