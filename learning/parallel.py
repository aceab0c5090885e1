"""Independent tasks on a local process pool or a Dask cluster, each result handed back as it
finishes (``qftrack experiment``'s GA runs, ``qftrack track``'s recordings).

:func:`run_tasks` calls ``fn(task, *args)`` for every task and ``finished(task, result)`` in the
order the tasks finish, in this process (``workers`` ≤ 1), on ``workers`` local processes, or
on the Dask cluster at ``scheduler``. Local worker processes die with this one: on Linux each
asks the kernel for SIGKILL when its parent dies (``PR_SET_PDEATHSIG``) and exits at once if
the parent is already gone; elsewhere a thread watches the parent's pid. An exception in this
process (Ctrl-C, SIGTERM) or in a task stops the pool: its running workers get SIGTERM.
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


def _worker(conn: Any, others: list, parent: int, initializer: Callable[..., None] | None,
            initargs: tuple) -> None:
    """A pool process: ``(fn, task, args)`` in, ``(True, result)`` or ``(False, exception)``
    out, until ``None`` or the end of the pipe. ``others``: the parent's ends of the pipes
    (inherited: closed, so that the end of the parent's side is seen)."""
    for c in others:
        c.close()
    die_with_parent(parent)
    if initializer is not None:
        initializer(*initargs)
    while True:
        try:
            job = conn.recv()
        except EOFError:  # the parent closed the pool
            return
        if job is None:
            return
        fn, task, args = job
        try:
            conn.send((True, fn(task, *args)))
        except Exception as exc:  # (an interruption ends the process)
            conn.send((False, exc))


def _run_pool(fn: Callable[..., Any], tasks: list, finished: Callable[[Any, Any], None],
              args: tuple, workers: int, initializer: Callable[..., None] | None,
              initargs: tuple) -> None:
    import multiprocessing
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context()
    procs, conns = [], []
    for _ in range(min(workers, len(tasks))):
        mine, theirs = ctx.Pipe()
        p = ctx.Process(target=_worker, args=(theirs, [*conns, mine], os.getpid(), initializer,
                                              initargs), daemon=True, name="qftrack-worker")
        p.start()
        theirs.close()
        procs.append(p)
        conns.append(mine)
    todo = list(enumerate(tasks))
    busy: dict[Any, int] = {}  # connection -> index of its task
    try:
        while todo or busy:
            for c in conns:
                if c not in busy and todo:
                    k, t = todo.pop(0)
                    c.send((fn, t, args))
                    busy[c] = k
            for c in wait(list(busy) + [p.sentinel for p in procs]):
                if c not in busy:
                    raise RuntimeError("a worker process ended unexpectedly")
                ok, value = c.recv()
                k = busy.pop(c)
                if not ok:
                    raise value
                finished(tasks[k], value)
        for c in conns:
            c.send(None)
    finally:
        # the idle workers end at the end of their pipe (SIGTERM may reach one of their other
        # threads and leave the main one blocked in recv); after an interruption the running
        # tasks get SIGTERM (their clean exit)
        for c in conns:
            c.close()
        for p in procs:
            p.join(timeout=0 if todo or busy else 10)
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join()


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
