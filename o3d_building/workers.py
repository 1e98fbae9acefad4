"""Worker processes with a wall-clock limit a job: the pool `batch` and `tile` run buildings in.

A job that runs past the limit is stopped with its process, a process that dies (a crash
inside a dependency) is noticed, and either way the job is reported and its process replaced,
so that one building never stops a city. Processes are ``spawn``ed: the parent may hold
threads (Open3D, HiGHS) that a fork would copy mid-lock.
"""

from __future__ import annotations

import time

__all__ = ["WorkerPool"]


def _worker(function, tasks, results) -> None:
    """A pool process: one job at a time from its own queue, until None. The heavy imports come
    first, so that a job's clock (from its "start") does not pay for them."""
    import open3d  # noqa: F401

    from . import pipeline  # noqa: F401

    while True:
        job = tasks.get()
        if job is None:
            return
        index, payload = job
        results.put(("start", index, None))
        results.put(("done", index, function(payload)))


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
        self._results = self._context.Queue()
        self._time_limit = time_limit
        self._function, self._lost = function, lost
        self._slots = [self._start() for _ in range(workers)]

    def _start(self) -> dict:
        tasks = self._context.Queue()
        process = self._context.Process(target=_worker, args=(self._function, tasks, self._results), daemon=True)
        process.start()
        return {"process": process, "tasks": tasks, "job": None, "since": None}

    def run(self, jobs: list, on_done) -> None:
        """Run ``jobs`` ((index, payload) pairs); ``on_done(index, item)`` as each ends."""
        import queue

        pending = list(reversed(jobs))
        while pending or any(slot["job"] is not None for slot in self._slots):
            for slot in self._slots:
                if slot["job"] is None and pending:
                    slot["job"], slot["since"] = pending.pop(), None
                    slot["tasks"].put(slot["job"])
            try:
                kind, index, item = self._results.get(timeout=0.2)
            except queue.Empty:
                kind = None
            for slot in self._slots:
                if kind is not None and slot["job"] is not None and slot["job"][0] == index:
                    if kind == "start":
                        slot["since"] = time.monotonic()
                    else:
                        slot["job"] = None
            if kind == "done":
                on_done(index, item)
            now = time.monotonic()
            for k, slot in enumerate(self._slots):
                if slot["job"] is None:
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
                    item = self._lost(payload, "timeout", f"stopped at the time limit of {self._time_limit:g} s "
                                      "(raise it with time_limit / --time-limit)", now - started)
                else:
                    item = self._lost(payload, "crashed", f"its worker process died (exit code {code})", now - started)
                on_done(index, item)

    @staticmethod
    def _stop(slot: dict) -> None:
        slot["process"].terminate()
        slot["process"].join(5)
        if slot["process"].is_alive():
            slot["process"].kill()
            slot["process"].join()

    def close(self) -> None:
        for slot in self._slots:
            if slot["job"] is None and slot["process"].is_alive():
                slot["tasks"].put(None)
        for slot in self._slots:
            slot["process"].join(2)
            if slot["process"].is_alive():
                self._stop(slot)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
