"""The one home of worker processes: for batch runs and for the analyser's stride maps.

Local workers are a :class:`~concurrent.futures.ProcessPoolExecutor` with the ``forkserver``
start method: each worker is forked from a clean, single-threaded server process, never from
the caller (which may hold MuJoCo, Dask or the Foxglove SDK's threads, and whose at-fork hooks
a Ctrl-C could interrupt), and after the first pool a new one starts in milliseconds. A Dask
cluster's executor (``dask.distributed``, the extra ``dask``) serves through the same code.

Work is handed out with :func:`map_ordered`, whose ``workers`` is the executor itself (passed
explicitly, e.g. one pool opened by a command for all its work), a number of local workers for
this one call, or 1: in this process. Results always come back in input order, so what is
computed does not depend on where it ran.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

#: Where work runs: an executor, a number of local worker processes (None: one per core), or
#: 1 (this process).
Workers = cf.Executor | int | None
#: The start method of every local pool.
START_METHOD = "forkserver"

T = TypeVar("T")
R = TypeVar("R")


class PoolError(ValueError):
    """A bad worker count, or a Dask scheduler that cannot be reached (one line)."""


def _ignore_sigint() -> None:
    """A worker leaves Ctrl-C to the caller, which cancels what has not started."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def local_executor(workers: int | None = None) -> cf.ProcessPoolExecutor:
    """A pool of ``workers`` local processes (default: one per core) that ignore SIGINT.

    Parameters
    ----------
    workers
        The number of processes (None: one per core).

    Returns
    -------
    concurrent.futures.ProcessPoolExecutor
        The pool (``forkserver`` start method).

    Raises
    ------
    PoolError
        ``workers`` is less than 1.
    """
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise PoolError(f"--workers {n} must be at least 1")
    context = multiprocessing.get_context(START_METHOD)
    return cf.ProcessPoolExecutor(n, mp_context=context, initializer=_ignore_sigint)


@contextlib.contextmanager
def executor(workers: int | None = None, scheduler: str | None = None) -> Iterator[cf.Executor]:
    """Local worker processes (default: one per core), or the Dask cluster at ``scheduler``.

    Parameters
    ----------
    workers
        The number of local processes (ignored with ``scheduler``).
    scheduler
        The address of a Dask scheduler (``tcp://host:port``).

    Yields
    ------
    concurrent.futures.Executor
        The local pool or the cluster's executor, shut down (the client closed) afterwards.

    Raises
    ------
    PoolError
        A bad worker count, dask.distributed missing, or the scheduler unreachable.
    """
    if scheduler is None:
        pool = local_executor(workers)
        try:
            yield pool
        except BaseException:  # Ctrl-C, SIGTERM (mjhop.signals) or an error: stop the workers
            stop_workers(pool)
            raise
        pool.shutdown(wait=True)
        return
    try:
        from distributed import Client
    except ImportError:
        raise PoolError("--scheduler needs dask.distributed: pip install 'mjhop[dask]'") from None
    try:
        client = Client(scheduler, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise PoolError(f"cannot connect to the Dask scheduler {scheduler}: {exc}") from None
    try:
        with client.get_executor() as pool:
            yield pool
    finally:
        client.close()


def stop_workers(pool: cf.ProcessPoolExecutor) -> None:
    """End a local pool now: the queued tasks cancelled, the running ones' workers terminated
    (a batch run's log stays as ``FILE.<pid>.part``, never under a final name), all reaped.

    Parameters
    ----------
    pool
        The pool to end.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    for proc in processes:
        proc.join(10)
        if proc.is_alive():
            proc.kill()
            proc.join(10)


def map_ordered(fn: Callable[[T], R], items: Iterable[T], workers: Workers = None) -> list[R]:
    """``[fn(x) for x in items]``, on ``workers`` (see :data:`Workers`), in input order.

    On a pool this call opens, a Ctrl-C or SIGTERM (:mod:`mjhop.signals`), or an error, stops
    the workers at once (:func:`stop_workers`: a task may be a whole continuation, minutes
    long) before it propagates; what they computed is discarded.

    Parameters
    ----------
    fn
        The function to apply (picklable, for worker processes).
    items
        Its arguments.
    workers
        An executor, a number of local processes for this call (None: one per core) or 1
        (this process).

    Returns
    -------
    list
        ``fn(x)`` for each ``x`` of ``items``, in input order.

    Raises
    ------
    PoolError
        ``workers`` is a number less than 1.
    KeyboardInterrupt
        Ctrl-C (or SIGTERM), re-raised after the workers of the pool this call opened stopped.
    """
    if isinstance(workers, cf.Executor):
        return list(workers.map(fn, items))
    if workers == 1:
        return [fn(x) for x in items]
    with executor(workers) as pool:
        return list(pool.map(fn, items))
