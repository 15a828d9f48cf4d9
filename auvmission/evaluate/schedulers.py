"""Where an evaluation's tasks run: a local process pool or a Dask cluster.

A scheduler runs *items*: ``(item_id, site_key, budget_m, expansion_m, task)``. The problems
they run on are given once as ``shared`` (site key -> the built :class:`SurveyProblem` of that
site, with its bathymetry, features and fitted feature space): the pool unpickles them once per
worker process, Dask scatters each one's pickle to every worker once
(``client.scatter(..., broadcast=True)``), unpickled there once; a task carries only its budget and its :class:`~.tasks.Task`. On the worker the problem at the
task's budget is :func:`~.tasks.with_budget` of the site's problem (kept for the worker's next
task), so a task runs the same arithmetic whichever scheduler runs it.

* ``local``: a :class:`concurrent.futures.ProcessPoolExecutor` (``jobs`` workers; 1 runs in
  this process);
* ``dask``: a :class:`dask.distributed.LocalCluster` of ``jobs`` worker processes (one thread
  each) on this machine;
* ``tcp://host:port`` (any ``scheme://host:port`` Dask accepts): the scheduler of a running
  cluster.

A task that raises is recorded by :func:`~.tasks.run_task` (error, seed, traceback) and the
others go on. A Dask worker that dies has its tasks rerun elsewhere by Dask (up to Dask's
``distributed.scheduler.allowed-failures``); a task lost for good is recorded as failed.
Ctrl-C cancels the pending tasks and closes the pool, the client and the cluster.
"""

from __future__ import annotations

import os
import pickle
import re
from concurrent.futures import ProcessPoolExecutor, as_completed

from ..core.errors import InputError, MissingDependencyError, SchedulerError
from .tasks import _mp_context, lost, run_task, with_budget

#: How to get the Dask extra.
DASK_HINT = ("--scheduler dask needs Dask's distributed scheduler: "
             "pip install 'auvmission[distributed]'")

#: The Dask setting that makes worker processes trim memory aggressively (see DaskScheduler).
PRE_SPAWN_TRIM = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"

_ADDRESS = re.compile(r"^[a-z][a-z0-9+.-]*://\S+$")


def check_scheduler(spec) -> str:
    """``local``, ``dask`` or a scheduler address; anything else is an InputError."""
    s = "local" if spec is None else str(spec).strip()
    if s.lower() in ("local", "dask"):
        return s.lower()
    if _ADDRESS.match(s):
        return s
    raise InputError(f"--scheduler {spec!r}: give 'local', 'dask' or the address of a running "
                     "Dask scheduler, e.g. tcp://10.0.0.5:8786")


def _text(exc) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise MissingDependencyError(DASK_HINT) from None
    return distributed


# ---------------------------------------------------------------------------------------------
# What a worker runs
# ---------------------------------------------------------------------------------------------

_SHARED = None  # the pool's problems (site key -> problem), set by its initializer
_AT_BUDGET: dict = {}  # (id(site problem), budget, expansion) -> (site problem, problem)
_UNPICKLED: dict = {}  # id(pickled site problem) -> (the bytes, the problem)
_LIMITED = False


def _one_thread():
    """One BLAS thread per worker process (the workers are the parallelism)."""
    global _LIMITED
    if not _LIMITED:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1)
        _LIMITED = True


def problem_at(base, budget_m, expansion_m):
    """``base`` at ``budget_m`` (None: ``base`` itself), kept for the next task of the worker."""
    if budget_m is None:
        return base
    key = (id(base), float(budget_m), expansion_m)
    hit = _AT_BUDGET.get(key)
    if hit is None or hit[0] is not base:
        if len(_AT_BUDGET) > 64:
            _AT_BUDGET.clear()
        hit = (base, with_budget(base, budget_m, expansion_m))
        _AT_BUDGET[key] = hit
    return hit[1]


async def _warm_up():
    """Nothing: a Dask worker importing this module to run it imports what the tasks need."""


def unpickled(payload: bytes):
    """The problem pickled in ``payload``, unpickled once per worker process."""
    hit = _UNPICKLED.get(id(payload))
    if hit is None or hit[0] is not payload:
        if len(_UNPICKLED) > 16:
            _UNPICKLED.clear()
        hit = (payload, pickle.loads(payload))
        _UNPICKLED[id(payload)] = hit
    return hit[1]


def run_item(base, budget_m, expansion_m, task):
    """One task on the site problem ``base`` (a Dask task's function; never raises for a
    failing planner: the record says what failed). ``base``: the problem, or its pickle (as
    Dask sends it: unpickled here once, so that the worker holds the same arrays as a pool
    worker, writeable and aligned, not views of a received buffer)."""
    _one_thread()
    if isinstance(base, bytes):
        base = unpickled(base)
    return run_task(task, problem_at(base, budget_m, expansion_m))


def _pool_init(payload):
    global _SHARED
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _one_thread()
    _SHARED = pickle.loads(payload)


def _pool_item(site_key, budget_m, expansion_m, task):
    return run_item(_SHARED[site_key], budget_m, expansion_m, task)


# ---------------------------------------------------------------------------------------------
# Schedulers
# ---------------------------------------------------------------------------------------------

class LocalScheduler:
    """Today's process pool (``jobs`` processes; 1, or problems that do not pickle: here)."""

    name = "local"

    def __init__(self, jobs: int | None = None):
        self.jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
        if self.jobs < 1:
            raise InputError("--jobs must be at least 1")

    @property
    def workers(self) -> int:
        return self.jobs

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def info(self) -> dict:
        return {"scheduler": "local", "jobs": self.jobs}

    def run(self, shared: dict, items: list, on_result) -> None:
        """Run every item, calling ``on_result(item_id, record)`` as each finishes."""
        if not items:
            return
        jobs = min(self.jobs, len(items))
        payload = None
        if jobs > 1:
            try:
                payload = pickle.dumps(shared, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # noqa: BLE001 - an unpicklable problem runs in this process
                payload = None
        if payload is None:
            for item_id, site, budget, expansion, task in items:
                on_result(item_id, run_task(task, problem_at(shared[site], budget, expansion)))
            return
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=_mp_context(),
                                   initializer=_pool_init, initargs=(payload,))
        try:
            futures = {pool.submit(_pool_item, site, budget, expansion, task): (item_id, task)
                       for item_id, site, budget, expansion, task in items}
            for fut in as_completed(futures):
                item_id, task = futures[fut]
                try:
                    rec = fut.result()
                except Exception as exc:  # noqa: BLE001 - a worker died; report this task
                    rec = lost(task, exc)
                on_result(item_id, rec)
        except BaseException:
            # Ctrl-C (or a failure of the caller's callback): drop what has not started and stop
            # the workers now instead of waiting for their tasks.
            procs = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                p.terminate()
            raise
        pool.shutdown(wait=True)


class DaskScheduler:
    """A Dask cluster: a LocalCluster of ``jobs`` processes (``spec`` "dask") or the running
    cluster whose scheduler is at ``spec``."""

    def __init__(self, spec: str = "dask", jobs: int | None = None,
                 timeout_s: float | None = None):
        self.spec = check_scheduler(spec)
        if self.spec == "local":
            raise InputError("DaskScheduler needs 'dask' or a scheduler address")
        self.jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
        if self.jobs < 1:
            raise InputError("--jobs must be at least 1")
        self.timeout_s = timeout_s  # None: Dask's distributed.comm.timeouts.connect
        self.name = "dask" if self.spec == "dask" else self.spec
        self.client = None
        self.cluster = None

    def __enter__(self):
        _import_distributed()
        import logging

        import dask
        from dask.utils import parse_timedelta
        from distributed import Client, LocalCluster

        if self.timeout_s is None:
            self.timeout_s = parse_timedelta(dask.config.get("distributed.comm.timeouts.connect"))
        if self.spec == "dask":
            # Dask's nannies set MALLOC_TRIM_THRESHOLD_ in their workers, which fixes glibc's
            # mmap threshold at 128 kB: every larger numpy temporary is then mapped and unmapped
            # again, and the planners' tasks ran about 1.5 x slower (measured). Not here.
            with dask.config.set({PRE_SPAWN_TRIM: None}):
                self.cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1,
                                            processes=True, dashboard_address=":0",
                                            silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
            self.client.register_plugin(_ignore_ctrl_c(), name="auvmission-ignore-ctrl-c")
            # The workers import auvmission now (unpickling this function does), while this
            # process goes on building the problems.
            self.client.run(_warm_up, wait=False)
        else:
            try:
                self.client = Client(self.spec, timeout=self.timeout_s)
            except (OSError, TimeoutError) as exc:
                raise SchedulerError(f"--scheduler {self.spec}: cannot reach a Dask scheduler "
                                     f"there ({_text(exc)}); start one with `dask scheduler` and "
                                     f"its workers with `dask worker {self.spec}`") from None
            try:
                self.client.wait_for_workers(1, timeout=self.timeout_s)
            except (OSError, TimeoutError):
                self.close()
                raise SchedulerError(f"--scheduler {self.spec}: no worker joined the scheduler "
                                     f"within {self.timeout_s:g} s; start them with "
                                     f"`dask worker {self.spec} --nthreads 1`") from None
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None

    @property
    def workers(self) -> int:
        if self.client is None:
            return self.jobs
        return len(self.client.scheduler_info().get("workers", {})) or self.jobs

    def info(self) -> dict:
        return {"scheduler": self.name, "jobs": self.workers}

    def run(self, shared: dict, items: list, on_result) -> None:
        if not items:
            return
        from distributed import as_completed as dask_completed
        from distributed.comm import CommClosedError

        client = self.client
        futures, scattered = {}, {}
        try:
            scattered = {k: client.scatter(pickle.dumps(v, protocol=pickle.HIGHEST_PROTOCOL),
                                           broadcast=True, hash=False)
                         for k, v in shared.items()}
            for item_id, site, budget, expansion, task in items:
                fut = client.submit(run_item, scattered[site], budget, expansion, task,
                                    pure=False)
                futures[fut] = (item_id, task)
            for fut in dask_completed(list(futures)):
                item_id, task = futures.pop(fut)
                if fut.status == "finished":
                    rec = fut.result()
                else:  # the task was lost for good (e.g. its workers kept dying)
                    exc = fut.exception()
                    rec = lost(task, exc)
                fut.release()
                on_result(item_id, rec)
        except (CommClosedError, TimeoutError) as exc:  # the scheduler went away
            raise SchedulerError(f"--scheduler {self.name}: lost the Dask scheduler "
                                 f"({_text(exc)}); finished tasks are kept: run again with "
                                 "--resume") from None
        except BaseException:
            if futures:
                client.cancel(list(futures), force=True)
            raise
        finally:
            if scattered and client.status == "running":
                client.cancel(list(scattered.values()), force=True)


class _Borrowed:
    """A scheduler someone else entered and will close: used as it is, left open."""

    def __init__(self, scheduler):
        self.scheduler = scheduler

    def __enter__(self):
        return self.scheduler

    def __exit__(self, *exc):
        return False


def _ignore_ctrl_c():
    """A worker plugin: the LocalCluster's workers share this terminal, and Ctrl-C is for the
    process running the evaluation (which cancels the tasks and closes the cluster), not for
    them to die of one by one."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreCtrlC(WorkerPlugin):
        def setup(self, worker):
            import signal
            import threading

            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreCtrlC()


def make_scheduler(spec="local", jobs: int | None = None):
    """The scheduler for ``--scheduler SPEC``; use it as a context manager. ``spec`` may also be
    a scheduler already entered (e.g. one cluster for several evaluations): it is not closed."""
    if isinstance(spec, (LocalScheduler, DaskScheduler)):
        return _Borrowed(spec)
    s = check_scheduler(spec)
    if s == "local":
        return LocalScheduler(jobs)
    _import_distributed()
    return DaskScheduler(s, jobs)
