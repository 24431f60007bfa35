"""Running independent tasks in this process, in local worker processes, or on a Dask cluster.

The project's one runner for work that splits into independent pieces: the error tables'
dv chunks (:mod:`skyaware_sched.tables.build`), the feasibility's target chunks
(:mod:`skyaware_sched.feasibility.chunks`) and the semester planner's forecast chunks and
weather realisations (:mod:`skyaware_sched.semester`). :func:`run_tasks` returns
``[fn(task, *shared) for task in tasks]`` in task order wherever they ran, so a result never
depends on where or how it was computed (each caller makes its tasks' random streams depend
on the task only). The warnings a task raises in a worker come back with its result and
are raised again here, once each (so :func:`skyaware_sched.notes.collect_warnings` turns them
into notes as it does for work done in this process; a worker's own stderr would print each
once per worker, unasked: bench_semester printed astropy's IERS warning over and over).
"""
from __future__ import annotations

import multiprocessing as mp
import signal
import warnings
from concurrent.futures import ProcessPoolExecutor

from .errors import InputError

__all__ = ["run_tasks"]

#: the shared arguments of the tasks of a local worker process (set by its initializer)
_SHARED: tuple = ()


def run_tasks(fn, tasks, *, shared=(), scheduler=None, workers: int = 1,
              progress=None) -> list:
    """``[fn(task, *shared) for task in tasks]``, in order.

    ``fn`` is a module-level function (it is pickled), ``shared`` the arguments common to
    every task (sent once to each worker). ``scheduler`` None runs here (``workers`` <= 1 or
    a single task) or in ``workers`` local processes (fork: the modules are loaded already);
    otherwise it is a Dask distributed scheduler address (``tcp://host:8786``) or a
    ``distributed.Client``. ``progress(done, total)`` is called after each task run here,
    once at the end otherwise.
    """
    tasks = list(tasks)
    shared = tuple(shared)
    if scheduler is None and (int(workers) <= 1 or len(tasks) <= 1):
        out = []
        for k, task in enumerate(tasks):
            out.append(fn(task, *shared))
            if progress:
                progress(k + 1, len(tasks))
        return out
    if scheduler is None:
        out = _in_processes(fn, tasks, shared, min(int(workers), len(tasks)))
    else:
        out = _on_dask(fn, tasks, shared, scheduler)
    out = _rewarn(out)
    if progress:
        progress(len(tasks), len(tasks))
    return out


def _start_worker(shared):
    """A local worker's initializer: the shared arguments, and the signals left to the parent
    (a worker forked inside :func:`skyaware_sched.interrupts.signals_raise` would turn the
    parent's SIGTERM into an exception in its task; Ctrl-C reaches the whole process group,
    and the parent stops the pool)."""
    global _SHARED
    _SHARED = shared
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _call_with_shared(fn, task):
    return _recording_warnings(fn, task, *_SHARED)


def _recording_warnings(fn, task, *shared):
    """(fn(task, *shared), the distinct (category, message) of the warnings it raised)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = fn(task, *shared)
    raised = []
    for w in caught:
        item = (w.category, str(w.message))
        if item not in raised:
            raised.append(item)
    return result, raised


def _rewarn(pairs) -> list:
    """The results of :func:`_recording_warnings` calls, their warnings raised here once
    each (in task order)."""
    seen = set()
    for _result, raised in pairs:
        for category, message in raised:
            if (category, message) not in seen:
                seen.add((category, message))
                warnings.warn(message, category, stacklevel=3)
    return [result for result, _raised in pairs]


def _in_processes(fn, tasks, shared, workers: int) -> list:
    """The tasks in ``workers`` local processes. An interruption (SIGINT, SIGTERM: see
    :mod:`skyaware_sched.interrupts`) or a failed task stops the pool at once: the queued
    tasks are cancelled and the workers terminated. (Leaving it to the executor's context
    manager, ``shutdown(wait=True)``, ran every queued task first: a SIGTERM'd ``tables
    build`` went on computing for minutes.)"""
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    before = set(mp.active_children())
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_start_worker,
                               initargs=(shared,))
    try:
        futures = [pool.submit(_call_with_shared, fn, task) for task in tasks]
        return [f.result() for f in futures]
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        for worker in set(mp.active_children()) - before:  # this pool's processes
            worker.kill()
        raise
    finally:
        pool.shutdown(wait=True)


def _on_dask(fn, tasks, shared, scheduler) -> list:
    """A Dask distributed cluster (the shared arguments scattered once to every worker)."""
    try:
        # Dask is needed only when a scheduler is given: not imported otherwise
        from distributed import Client
    except ImportError:  # pragma: no cover - dask[distributed] is a dependency
        raise InputError("a Dask scheduler was given but dask.distributed is not installed",
                         field="scheduler") from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout=30) if own else scheduler
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot connect to the Dask scheduler {scheduler!r}: {exc}",
                         field="scheduler") from None
    try:
        remote = client.scatter(list(shared), broadcast=True) if shared else []
        futures = [client.submit(_recording_warnings, fn, task, *remote, pure=False)
                   for task in tasks]
        return client.gather(futures)
    finally:
        if own:
            client.close()
