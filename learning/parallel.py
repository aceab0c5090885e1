"""Independent tasks on a local process pool or a Dask cluster, each result handed back as it
finishes (``qftrack experiment``'s GA runs, ``qftrack track``'s recordings).

:func:`run_tasks` calls ``fn(task, *args)`` for every task and ``finished(task, result)`` in the
order the tasks finish, in this process (``workers`` ≤ 1), on ``workers`` local processes, or
on the Dask cluster at ``scheduler``. Local worker processes die with this one: on Linux each
asks the kernel for SIGKILL when its parent dies (``PR_SET_PDEATHSIG``) and exits at once if
the parent is already gone; elsewhere a thread watches the parent's pid. An exception in this
process (Ctrl-C, SIGTERM) or in a task stops the pool: its workers get SIGTERM.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterable, TypeVar

__all__ = ["run_tasks", "die_with_parent"]

T = TypeVar("T")


def die_with_parent(parent: int) -> None:
    """Make this process end when the process ``parent`` ends (a pool's initializer)."""
    if sys.platform.startswith("linux"):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    else:  # pragma: no cover - a watchdog on the parent's pid
        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent:  # (it died before the request)
        os._exit(1)


def _init_pool(parent: int, initializer: Callable[..., None] | None, initargs: tuple) -> None:
    die_with_parent(parent)
    if initializer is not None:
        initializer(*initargs)


def run_tasks(fn: Callable[..., Any], tasks: Iterable[T], finished: Callable[[T, Any], None], *,
              args: tuple = (), workers: int = 1, scheduler: str | None = None,
              initializer: Callable[..., None] | None = None, initargs: tuple = (),
              broadcast: Any = None, error: type[Exception] = RuntimeError) -> None:
    """``finished(task, fn(task, *args))`` for every task, as each finishes.

    ``initializer(*initargs)`` runs first in every local worker process; with a ``scheduler``,
    ``broadcast`` (when given) is scattered once to every Dask worker and passed to ``fn``
    before ``args``. A scheduler that cannot be reached raises ``error`` naming it.
    """
    tasks = list(tasks)
    if scheduler is not None:
        _run_dask(fn, tasks, finished, args, scheduler, broadcast, error)
    elif workers <= 1:
        if initializer is not None:
            initializer(*initargs)
        for task in tasks:
            finished(task, fn(task, *args))
    else:
        _run_pool(fn, tasks, finished, args, workers, initializer, initargs)


def _call(job: tuple[int, Callable[..., Any], Any, tuple]) -> tuple[int, Any]:
    k, fn, task, args = job
    return k, fn(task, *args)


def _run_pool(fn: Callable[..., Any], tasks: list, finished: Callable[[Any, Any], None],
              args: tuple, workers: int, initializer: Callable[..., None] | None,
              initargs: tuple) -> None:
    import multiprocessing

    # leaving the block terminates the pool: SIGTERM to every worker (after an exception
    # here, the running tasks too), then they are joined
    with multiprocessing.Pool(workers, initializer=_init_pool,
                              initargs=(os.getpid(), initializer, initargs)) as pool:
        jobs = [(k, fn, t, args) for k, t in enumerate(tasks)]
        for k, result in pool.imap_unordered(_call, jobs):
            finished(tasks[k], result)


def _run_dask(fn: Callable[..., Any], tasks: list, finished: Callable[[Any, Any], None],
              args: tuple, scheduler: str, broadcast: Any, error: type[Exception]) -> None:
    from dask.distributed import Client, as_completed

    try:
        client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError) as exc:
        raise error(f"--scheduler {scheduler}: cannot connect: {exc}") from exc
    try:
        extra = args if broadcast is None else (client.scatter(broadcast, broadcast=True), *args)
        futures = {client.submit(fn, t, *extra, pure=False): t for t in tasks}
        for fut in as_completed(list(futures)):
            finished(futures[fut], fut.result())
    finally:
        client.close()
