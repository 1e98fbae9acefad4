"""Worker processes with a wall-clock limit a job: the pool `batch` and `tile` run buildings in;
or a dask cluster (`run_on_dask`).

A job that runs past the limit is stopped with its process, a process that dies (a crash
inside a dependency) is noticed, and either way the job is reported and its process replaced,
so that one building never stops a city. Processes are ``spawn``ed: the parent may hold
threads (Open3D, HiGHS) that a fork would copy mid-lock. Each process sends its results down a
pipe of its own, written in the worker's own thread: a process stopped or dead in the middle of
a message then spoils only its own pipe, which goes with it (on one shared queue, a message cut
short left the parent waiting forever for its end).
"""

from __future__ import annotations

import time

__all__ = ["ENGINES", "WorkerPool", "run_jobs", "run_on_dask"]

#: Where jobs can run (`run_jobs`): our process pool, or a dask cluster.
ENGINES = ("process", "dask")


def _worker(function, tasks, results) -> None:
    """A pool process: one job at a time from its own queue, until None. The heavy imports come
    first, so that a job's clock (from its "start") does not pay for them."""
    import open3d  # noqa: F401

    from .. import pipeline  # noqa: F401

    results.send(("ready", None, None))
    while True:
        job = tasks.get()
        if job is None:
            return
        index, payload = job
        results.send(("start", index, None))
        results.send(("done", index, function(payload)))


class WorkerPool:
    """``workers`` processes that each run ``function(payload)`` for one job at a time.

    Parameters
    ----------
    workers : int
    time_limit : float or None
        Seconds a job may run, from the moment its process starts it (None: no limit).
    function : callable
        A module-level function (it is pickled by name): payload -> item. It must not raise.
    lost : callable
        ``lost(payload, status, message, seconds)`` -> the item for a job that was stopped
        (``status="timeout"``) or whose process died (``status="crashed"``).
    """

    def __init__(self, workers: int, time_limit: float | None, function, lost):
        import multiprocessing

        self._context = multiprocessing.get_context("spawn")
        self._time_limit = time_limit
        self._function, self._lost = function, lost
        self._slots = [self._start() for _ in range(workers)]

    def _start(self) -> dict:
        tasks = self._context.Queue()
        results, sender = self._context.Pipe(duplex=False)
        process = self._context.Process(target=_worker, args=(self._function, tasks, sender), daemon=True)
        process.start()
        sender.close()  # the child holds its end: the parent's read then ends when the child dies
        return {"process": process, "tasks": tasks, "results": results, "job": None, "since": None, "ready": False}

    def run(self, jobs, on_done) -> None:
        """Run ``jobs`` ((index, payload) pairs, any iterable: each is taken only when a process
        is free for it); ``on_done(index, item)`` as each ends."""
        from multiprocessing.connection import wait

        pending = iter(jobs)
        upcoming = next(pending, None)
        while upcoming is not None or any(slot["job"] is not None for slot in self._slots):
            for slot in self._slots:
                if slot["job"] is None and upcoming is not None:
                    slot["job"], slot["since"] = upcoming, None
                    slot["tasks"].put(slot["job"])
                    upcoming = next(pending, None)
            ready = wait([slot["results"] for slot in self._slots], timeout=0.2)
            for slot in self._slots:
                if slot["results"] not in ready:
                    continue
                try:
                    kind, index, item = slot["results"].recv()
                except (EOFError, OSError):
                    continue  # the process died: noticed below
                if kind == "ready":
                    slot["ready"] = True
                if slot["job"] is None or slot["job"][0] != index:
                    continue
                if kind == "start":
                    slot["since"] = time.monotonic()
                else:
                    slot["job"] = None
                    on_done(index, item)
            now = time.monotonic()
            self._check_started()
            for k, slot in enumerate(self._slots):
                if slot["job"] is None:
                    if not slot["process"].is_alive():  # died idle: its pipe would wake every wait
                        self._stop(slot)
                        self._slots[k] = self._start()
                    continue
                started = slot["since"] if slot["since"] is not None else now
                over = self._time_limit is not None and now - started > self._time_limit
                dead = not slot["process"].is_alive()
                if not (over or dead):
                    continue
                index, payload = slot["job"]
                code = slot["process"].exitcode
                self._stop(slot)
                self._slots[k] = self._start()
                if over:
                    item = self._lost(payload, "timeout", _timeout_message(self._time_limit), now - started)
                else:
                    item = self._lost(payload, "crashed", f"its worker process died (exit code {code})", now - started)
                on_done(index, item)

    def _check_started(self) -> None:
        """Raise `errors.WorkerStartError` for a process that died before it was ready: the next
        one would die the same way, and every job be reported crashed."""
        from ..errors import WorkerStartError

        for slot in self._slots:
            if slot["ready"] or slot["process"].is_alive():
                continue
            try:  # a process's first message is its "ready": one sent before it died counts
                slot["ready"] = slot["results"].recv()[0] == "ready"
            except (EOFError, OSError):
                raise WorkerStartError(f"a worker process died (exit code {slot['process'].exitcode}) before it could take a "
                                       "job: see its error above (a missing system library, or a script without an "
                                       "'if __name__ == \"__main__\":' guard)") from None

    @staticmethod
    def _stop(slot: dict) -> None:
        # A job put for a process that never read it must not hold this process at its exit.
        slot["tasks"].cancel_join_thread()
        slot["tasks"].close()
        slot["process"].terminate()
        slot["process"].join(5)
        if slot["process"].is_alive():
            slot["process"].kill()
            slot["process"].join()
        slot["results"].close()

    def close(self) -> None:
        for slot in self._slots:
            if slot["job"] is None and slot["process"].is_alive():
                slot["tasks"].put(None)
        for slot in self._slots:
            slot["process"].join(2)
            self._stop(slot)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _timeout_message(time_limit: float) -> str:
    return f"stopped at the time limit of {time_limit:g} s (raise it with time_limit / --time-limit)"


def _within(function, lost, time_limit: float | None, payload):
    """On a dask worker: ``(function(payload), None)``, run in a thread waited on for
    ``time_limit`` seconds; past it, ``(lost(payload, "timeout", ...), the worker's address)``.
    A thread cannot be stopped: the client restarts that worker (`run_on_dask`)."""
    if time_limit is None:
        return function(payload), None
    import threading

    from distributed import get_worker

    out: dict = {}
    start = time.monotonic()
    thread = threading.Thread(target=lambda: out.setdefault("item", function(payload)), daemon=True)
    thread.start()
    thread.join(time_limit)
    if "item" in out:
        return out["item"], None
    return lost(payload, "timeout", _timeout_message(time_limit), time.monotonic() - start), get_worker().address


def run_on_dask(function, jobs, workers: int, scheduler: str | None = None, time_limit: float | None = None,
                lost=None):
    """``(index, function(payload))`` for each of ``jobs`` ((index, payload) pairs, any iterable)
    on a dask.distributed cluster, as each ends: the cluster at ``scheduler``, the client already
    running in this process, or a LocalCluster of ``workers`` processes (the ``dask`` extra).

    At most twice as many jobs as the cluster has threads are handed out at once, each taken from
    ``jobs`` only then: a tile's buildings are read back one by one, not all held at once.
    ``function`` must not raise. A job still running ``time_limit`` seconds after its worker took
    it up gives ``lost(payload, "timeout", message, seconds)`` (as `WorkerPool`'s), and its worker
    is restarted: the jobs it held are handed to the others.
    """
    from ..errors import require

    require("dask", "dask", "a dask run")
    distributed = require("distributed", "dask", "a dask run")
    own = None
    if scheduler is not None:
        client = own = distributed.Client(scheduler)
    else:
        try:
            client = distributed.default_client()
        except ValueError:
            cluster = distributed.LocalCluster(n_workers=max(workers, 1), threads_per_worker=1, processes=True,
                                               dashboard_address=None)
            client = own = distributed.Client(cluster)
    try:
        pending, index_of, finished = iter(jobs), {}, distributed.as_completed()

        def submit() -> None:
            job = next(pending, None)
            if job is not None:
                future = client.submit(_within, function, lost, time_limit, job[1], pure=False)
                index_of[future.key] = job[0]
                finished.add(future)

        for _ in range(2 * max(sum(client.nthreads().values()), 1)):
            submit()
        for future in finished:
            item, stuck = future.result()
            if stuck is not None:
                client.restart_workers([stuck])
            yield index_of.pop(future.key), item
            future.release()
            submit()
    finally:
        if own is not None:
            cluster = own.cluster
            own.close()
            if cluster is not None and scheduler is None:
                cluster.close()


def run_jobs(function, lost, jobs, count: int, engine: str, workers: int, time_limit: float | None,
             scheduler: str | None, on_done) -> None:
    """``on_done(index, function(payload))`` for each of ``count`` jobs ((index, payload) pairs,
    any iterable) as it ends: on a dask cluster (``engine="dask"``, `run_on_dask`), in this
    process when there is no time limit and one worker, else in a `WorkerPool` that stops a job
    at the limit (``lost`` gives its item)."""
    if not count:
        return
    if engine == "dask":
        for index, item in run_on_dask(function, jobs, workers, scheduler, time_limit, lost):
            on_done(index, item)
    elif workers <= 1 and time_limit is None:
        for index, payload in jobs:
            on_done(index, function(payload))
    else:
        with WorkerPool(min(max(workers, 1), count), time_limit, function, lost) as pool:
            pool.run(jobs, on_done)
