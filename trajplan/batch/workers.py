"""Where a batch's solves run: local processes (one per core, killed with their client) or a Dask cluster."""

from __future__ import annotations

import ctypes
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path

from trajplan.errors import TrajplanError
from trajplan.plan.solve import reuse_freed_memory
from trajplan.robot.urdf import load_robot

CONNECT_TIMEOUT = 5.0  # s: a scheduler that does not answer this fast is reported as unreachable


class SchedulerError(TrajplanError):
    """The Dask scheduler cannot be reached, or the Dask extra is not installed."""


@dataclass(frozen=True, eq=False)
class Workers:
    """Where jobs run: an executor, the exceptions by which it reports a lost worker, and how to stop it.

    ``capacity()`` is how many jobs the workers run at once (None: no limit known, every job is submitted at
    once and a stop cancels those not started); `run_batch` keeps at most that many submitted, so a job
    submitted is a job running and a stop never has queued jobs to take back. ``terminate()`` stops the
    running jobs at once and returns whether they have ended (None, or False: they may still run and finish on
    their own).
    """

    executor: Executor
    lost: tuple[type[BaseException], ...]  # a job failing with one of these is submitted again
    description: str
    capacity: Callable[[], int | None] = lambda: None
    terminate: Callable[[], bool] | None = None


@dataclass(frozen=True, eq=False)
class Stop:
    """A request to stop a batch, set by a signal handler or another thread and polled by `run_batch`.

    ``finish``: start no more solves, let the running ones finish. ``now``: stop the running ones as well, at
    once. ``signals`` lists the signals received (`stop_on_signals`), for the exit code.
    """

    finish: threading.Event = field(default_factory=threading.Event)
    now: threading.Event = field(default_factory=threading.Event)
    signals: list[int] = field(default_factory=list)


@contextmanager
def stop_on_signals(stop: Stop) -> Iterator[Stop]:
    """Turn SIGINT and SIGTERM into ``stop`` while the block runs, then restore the handlers (main thread only).

    The first SIGINT (Ctrl-C) sets ``finish``; a second one, or SIGTERM at any time, sets ``now`` too. The
    handlers only set events: whatever the main thread was doing goes on, and `run_batch` acts on them within
    `POLL_INTERVAL`. Outside `run_batch` (planning the jobs, writing the summary) nothing is cut short.
    """

    def handle(signum: int, frame: object) -> None:
        stop.signals.append(signum)
        if signum != signal.SIGINT or stop.finish.is_set():
            stop.now.set()
        stop.finish.set()

    if threading.current_thread() is not threading.main_thread():  # Python runs signal handlers there only
        yield stop
        return
    previous = {signum: signal.signal(signum, handle) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _start_worker(client: int, warm_up: str | None) -> None:
    """Prepare a local worker process: ignore Ctrl-C, die with the client, set the allocator, load a robot once.

    Ctrl-C on a terminal reaches the whole process group: workers ignore it, and the client decides (finish the
    running solves, or terminate the workers). A worker must not outlive its client (killed with ``kill -9``, it
    cannot terminate them): on Linux the kernel sends SIGKILL when the worker's parent ends (``PR_SET_PDEATHSIG``;
    the parent is the client, or its forkserver, which exits with the client); everywhere, a watchdog thread ends
    the process when its parent changes or the client is gone. Loading the batch's first robot here imports the
    URDF reader (~0.7 s) before any job, so that a job's ``wall_time`` is its own.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        with suppress(OSError, AttributeError):  # no prctl in this libc: the watchdog alone
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if not _alive(client):  # the client ended before the death signal was armed
        os._exit(1)
    threading.Thread(target=_watch_client, args=(client, parent), name="trajplan-watchdog", daemon=True).start()
    reuse_freed_memory()
    if warm_up is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the job that solves with this robot reports its warnings
            with suppress(TrajplanError, OSError):  # the job that needs this robot reports the error
                load_robot(Path(warm_up))


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


TERMINATE_WAIT = 10.0  # s: a guard on waiting for killed workers to end (SIGKILL takes effect at once)


WATCHDOG_PERIOD = 0.5  # s: how soon a worker whose client was killed notices it, where PR_SET_PDEATHSIG is missing


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # the pid now belongs to another user's process
        return False
    return True


def _watch_client(client: int, parent: int) -> None:
    while os.getppid() == parent and _alive(client):
        time.sleep(WATCHDOG_PERIOD)
    os._exit(1)  # orphaned: nobody will collect this worker's results


class _ProcessSlots(Executor):
    """``n`` worker processes, each the single process of its own `ProcessPoolExecutor`, one job at a time.

    A pool of n processes shares its fate: one process killed breaks the pool, and every job in it fails with
    `BrokenProcessPool`, those running on healthy processes too. A pool per process confines a loss to the job
    that process ran: its slot gets a fresh process for the next job, and the others go on.
    """

    def __init__(self, n: int, warm_up: str | None) -> None:
        methods = multiprocessing.get_all_start_methods()
        # A forkserver forks each worker from a clean single-threaded process that has imported trajplan once:
        # forking the client itself (which runs threads: the pools', the progress display's) can deadlock the
        # child, and spawning would import trajplan again for every worker.
        self._context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if self._context.get_start_method() == "forkserver":
            self._context.set_forkserver_preload([__name__])
        self._initargs = (os.getpid(), warm_up)
        self._pools: list[ProcessPoolExecutor | None] = [None] * n
        self._jobs: list[Future | None] = [None] * n

    @property
    def n_slots(self) -> int:
        return len(self._pools)

    def submit(self, fn: Callable, /, *args: object, **kwargs: object) -> Future:
        """Run ``fn(*args, **kwargs)`` on an idle process; raise RuntimeError when every process is busy."""
        slot = next((i for i, job in enumerate(self._jobs) if job is None or job.done()), None)
        if slot is None:
            raise RuntimeError("every worker process is busy")
        pool, last = self._pools[slot], self._jobs[slot]
        broken = last is not None and not last.cancelled() and isinstance(last.exception(), BrokenProcessPool)
        for _ in range(2):  # a process that died while idle shows only when it is given a job
            if pool is None or broken:
                if pool is not None:
                    pool.shutdown(wait=False)
                pool = ProcessPoolExecutor(
                    max_workers=1, mp_context=self._context, initializer=_start_worker, initargs=self._initargs
                )
                self._pools[slot] = pool
            try:
                future = pool.submit(fn, *args, **kwargs)
                break
            except BrokenProcessPool:
                broken = True
        else:  # pragma: no cover - a fresh pool refusing its first job
            raise BrokenProcessPool("a fresh worker process could not be started")
        self._jobs[slot] = future
        return future

    def terminate(self) -> bool:
        """Kill every worker process now (SIGKILL: a stopped process ends too); return whether all have ended."""
        sentinels = []
        for pool in self._pools:
            if pool is None:
                continue
            # Python 3.14 has this as ProcessPoolExecutor.kill_workers(); it does the same.
            processes = list((pool._processes or {}).values())
            for process in processes:
                process.kill()
            sentinels += [process.sentinel for process in processes]
            pool.shutdown(wait=False, cancel_futures=True)
        # Ended, not only signalled: a folder not in place now will never be (what run_batch checks next).
        deadline = time.monotonic() + TERMINATE_WAIT
        while sentinels and time.monotonic() < deadline:
            ready = multiprocessing.connection.wait(sentinels, timeout=deadline - time.monotonic())
            sentinels = [s for s in sentinels if s not in ready]
        return not sentinels

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        for pool in self._pools:
            if pool is not None:
                pool.shutdown(wait=wait, cancel_futures=cancel_futures)


@contextmanager
def local_workers(jobs: int, warm_up: Path | None = None) -> Iterator[Workers]:
    """``jobs`` worker processes, each running one job at a time; on leaving, the processes are stopped.

    A process killed or crashed costs only the job it ran (see `run_batch`'s ``retries``); the next job on its
    slot starts a fresh process. ``warm_up``: a robot file each process loads once when it starts (the batch's
    first), so that no job's time includes importing the URDF reader. Processes start when the first jobs
    are submitted, not here.
    """
    slots = _ProcessSlots(jobs, None if warm_up is None else str(warm_up))
    try:
        yield Workers(slots, (BrokenProcessPool,), f"{jobs} local process(es)", lambda: slots.n_slots, slots.terminate)
    finally:
        slots.shutdown(wait=True, cancel_futures=True)


@contextmanager
def cluster_workers(address: str, timeout: float = CONNECT_TIMEOUT) -> Iterator[Workers]:
    """The workers of the Dask scheduler at ``address`` (``tcp://host:port``), through ``Client.get_executor``.

    The batch keeps as many jobs submitted as the cluster has worker threads (asked at most every
    `CAPACITY_REFRESH` seconds), so that stopping the batch leaves no job queued on a worker. A job running on a
    worker cannot be stopped from the client (Dask does not interrupt a task's thread): on "now", the client
    cancels its jobs and leaves; a solve already running finishes and puts its folder in place on its own.

    Raises
    ------
    SchedulerError
        The scheduler does not answer within ``timeout`` seconds, or dask.distributed is not installed.
    """
    try:
        # Imported here, not at the top: the Dask extra is optional and the rest of trajplan works without it.
        from distributed import Client, KilledWorker
    except ImportError as err:
        raise SchedulerError(
            f"{address}: running on a Dask cluster needs the Dask extra: pip install 'trajplan[dask]' ({err})"
        ) from err
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        raise SchedulerError(f"cannot reach the Dask scheduler at {address} within {timeout:g} s: {err}") from err
    try:
        # pure=False: a resubmitted job gets a new key, instead of the erred result of its first attempt.
        executor = client.get_executor(pure=False)
        threads = _ClusterThreads(client)
        n_workers = len(client.nthreads())
        yield Workers(
            executor,
            (KilledWorker,),
            f"Dask scheduler {address} ({n_workers} workers)",
            threads,
            lambda: executor.shutdown(wait=False) or False,  # cancels; a task running on a worker goes on
        )
        executor.shutdown(wait=False)  # cancels what an interrupt left pending; no-op when all are done
    finally:
        client.close()


CAPACITY_REFRESH = 1.0  # s: how often the batch asks a Dask scheduler how many worker threads it has


class _ClusterThreads:
    """The number of worker threads of a Dask cluster, asked again after `CAPACITY_REFRESH` seconds."""

    def __init__(self, client: object) -> None:
        self._client, self._asked, self._threads = client, -math.inf, 1

    def __call__(self) -> int:
        if time.monotonic() - self._asked >= CAPACITY_REFRESH:
            # At least one: jobs then wait on the scheduler for a worker to join.
            self._threads = max(1, sum(self._client.nthreads().values()))
            self._asked = time.monotonic()
        return self._threads
